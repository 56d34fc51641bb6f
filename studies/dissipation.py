"""Dissipative chains: restitution, the decay of the leading pulse, similarity and where the energy goes.

Four measurements, each against what is known:

- **restitution** of two steel beads (radius 4 mm) against the impact velocity: the
  viscoelastic Hertz law (damping time ``A``) integrated by the chain's solver beside the
  published expansion ``1 − C1 ε + C2 ε²`` (Schwager & Pöschel; Ramírez et al.), the reduced
  equation integrated on its own, and the clipping gain ``(4/15) ε^(5/2)``; the linear dashpot
  on a linear spring (p = 1) against its exact restitution, clipped and unclipped, over the
  damping ratio ``ζ``;
- **decay of the leading pulse** along a long uniform chain: the event-located peak velocity
  and its time at every bead, the pulse's amplitude and speed against the distance, a fitted
  exponential decay length, and the speed against the amplitude (a solitary wave keeps
  ``V ∝ v_m^(1/5)`` while it decays);
- **similarity**: the collapse residual of ``λ = 1, 8`` against the damping constant with the
  constant fixed (the law breaks) and scaled by ``λ^σ`` (restored), for the viscoelastic law
  (``σ = −1/5``) and background damping (``σ = +1/5``);
- **energy lost per section** of the paper's container (20 beads of 4 mm, 100 of 2 mm, 20 of
  4 mm, steel, 0.2 m/s) over T = 2 program time units, for a viscoelastic law and a dashpot
  calibrated to the same restitution of the large beads at 0.2 m/s: each bead's share of the
  dissipated power (half of each of its contacts, all of its background damping) from the
  recorded states, integrated over the output times; its sum is checked against the work
  integrated with the solution.

Files (``--out``, default ``out/dissipation``): ``dissipation.nc`` first, then
``restitution.png``, ``decay.png``, ``similarity.png`` and ``sections.png`` drawn from it.
``--quick`` runs in about a minute.
"""

from __future__ import annotations

import os
import sys
import time
import warnings
from pathlib import Path

import numpy as np
from _shared import PU, T_END, V0, pyplot, study_main, write_summary

import chainode as cn
from chainode import kernel
from chainode.energy_transfer import default_sections
from chainode.plotting import save_figure
from chainode.waves import bead_centres

RADIUS = 4e-3

DEFAULTS = {
    "method": "dp5",
    "rtol": 1e-10,
    "damping_time": 4e-7,
    "velocities": tuple(np.logspace(-3, 1, 13)),
    "zetas": tuple(np.linspace(0.02, 0.9, 12)),
    "decay_beads": 400,
    "decay_time": 1e-7,
    "similarity_chain": (20, 100, 20),
    "similarity_t_end": PU.to_si(T_END, "time"),
    "damping_times": (0.0, 1e-9, 1e-8, 1e-7, 1e-6),
    "background": (0.0, 1e-4, 1e-3, 1e-2, 1e-1),
    "section_chain": (20, 100, 20),
    "section_n_out": 4001,
}
QUICK = {
    "method": "dp5",
    "rtol": 1e-10,
    "damping_time": 4e-7,
    "velocities": (1e-3, 1e-2, 1e-1, 1.0, 10.0),
    "zetas": (0.05, 0.3, 0.6, 0.9),
    "decay_beads": 120,
    "decay_time": 1e-7,
    "similarity_chain": (5, 10, 5),
    "similarity_t_end": 2e-4,
    "damping_times": (0.0, 1e-8, 1e-7),
    "background": (0.0, 1e-2, 1e-1),
    "section_chain": (20, 100, 20),
    "section_n_out": 1001,
}

#: The damping time of the container's viscoelastic law in the section study, s.
SECTION_DAMPING_TIME = 1e-7


def _quiet_solve(*args, **kw):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", cn.SuspectResultWarning)
        return cn.solve(*args, **kw)


# ---------------------------------------------------------------- restitution
def _pair_restitution(law, v: float, *, p: float = 1.5, k: float | None = None, method: str, rtol: float) -> float:
    """Coefficient of restitution of two equal 4 mm steel beads meeting at ``v`` (m s-1) under ``law``."""
    chain = cn.Chain.uniform(2, radius=RADIUS, law=law, p=p, k=k)
    tc = cn.two_body_collision(chain.mass[0], chain.mass[1], chain.k[0], p, v)["contact_time"]
    traj = _quiet_solve(
        cn.Scene(chain, impact_velocity=v, t_end=2.0 * tc, n_out=3),
        method=method,
        rtol=min(rtol, 1e-11),
        energy_bound=None,
    )
    return float((traj.velocity[-1, 1] - traj.velocity[-1, 0]) / v)


def restitution(velocities, zetas, damping_time: float, *, method: str, rtol: float) -> dict:
    """The viscoelastic e(v) and the dashpot e(ζ) (see the module docs)."""
    pair = cn.Chain.uniform(2, radius=RADIUS)
    k, mu = float(pair.k[0]), float(pair.mass[0]) / 2
    law = cn.ViscoelasticHertz(damping_time=damping_time)
    e = np.array([_pair_restitution(law, float(v), method=method, rtol=rtol) for v in velocities])
    eps = np.array([cn.viscoelastic_epsilon(damping_time, k, mu, float(v)) for v in velocities])
    k_lin = 1e6  # N/m: a linear spring
    e_dash = []
    for z in zetas:
        c = 2.0 * float(z) * np.sqrt(k_lin * mu)
        e_dash.append(_pair_restitution(cn.Dashpot(c=c), 0.2, p=1.0, k=k_lin, method=method, rtol=rtol))
    return {
        "e": e,
        "eps": eps,
        "series": np.array([cn.restitution_series(x) for x in eps]),
        "reduced": np.array([cn.dimensionless_restitution(x) for x in eps]),
        "clipping": np.array([cn.clipping_gain(x) for x in eps]),
        "e_dash": np.array(e_dash),
        "exact_clipped": np.array([cn.dashpot_restitution(float(z), clipped=True) for z in zetas]),
        "exact_unclipped": np.array([cn.dashpot_restitution(float(z)) for z in zetas]),
    }


# ---------------------------------------------------------------- the decay of the leading pulse
def decay(n_beads: int, damping_time: float, *, method: str, rtol: float) -> dict:
    """Peak velocity and its time at every bead of a long viscoelastic chain struck at ``V0``."""
    chain = cn.Chain.uniform(n_beads, radius=RADIUS, law=cn.ViscoelasticHertz(damping_time=damping_time))
    elastic = cn.nesterenko_wave(cn.Chain.uniform(2, radius=RADIUS), 0.68 * V0)
    t_end = 1.4 * n_beads * 2 * RADIUS / elastic.speed  # the decaying wave slows down
    scene = cn.Scene(chain, impact_velocity=V0, t_end=t_end, n_out=21)
    traj = _quiet_solve(scene, method=method, rtol=rtol)
    ev = cn.locate_events(traj)
    t_pk = ev.peak_velocity_time.values
    v_pk = ev.peak_velocity.values
    x = bead_centres(chain)
    beads = np.arange(1, n_beads + 1)
    # the pulse forms over the first ~10 beads; fit beyond, away from the free far end
    fit = (beads >= 15) & (beads <= n_beads - 10) & np.isfinite(t_pk)
    slope, icpt = np.polyfit(beads[fit], np.log(v_pk[fit]), 1)
    decay_length = -1.0 / slope  # in beads
    model = np.exp(icpt + slope * beads)
    fit_resid = float(np.max(np.abs(v_pk[fit] / model[fit] - 1)))
    # the viscoelastic loss per collision grows as eps ∝ v^(1/5): d ln v / dn = −κ v^(1/5), so v^(−1/5) is
    # linear in n and v_m = v_0 (1 + n/n0)^(−5), an algebraic decay
    b, a = np.polyfit(beads[fit], v_pk[fit] ** -0.2, 1)
    algebraic = (a + b * beads) ** -5.0
    alg_resid = float(np.max(np.abs(v_pk[fit] / algebraic[fit] - 1)))
    # local speed: a straight line through the peak times over 11 beads around each bead
    speed = np.full(n_beads, np.nan)
    for i in range(5, n_beads - 5):
        sl = slice(i - 5, i + 6)
        if np.all(np.isfinite(t_pk[sl])):
            speed[i] = np.polyfit(t_pk[sl], x[sl], 1)[0]
    ok = fit & np.isfinite(speed)
    speed_exponent = float(np.polyfit(np.log(v_pk[ok]), np.log(speed[ok]), 1)[0])
    return {
        "bead": beads,
        "distance": x - x[0],
        "peak_time": t_pk,
        "peak_velocity": v_pk,
        "speed": speed,
        "decay_length": float(decay_length),
        "fit_amplitude": float(np.exp(icpt)),
        "fit_residual": fit_resid,
        "algebraic_v0": float(a**-5.0),
        "algebraic_n0": float(a / b),
        "algebraic_residual": alg_resid,
        "speed_exponent": speed_exponent,
        "lost": float(traj.dissipated[-1] / traj.energy[0]),
        "energy_error": float(traj.energy_error),
        "nesterenko_speed": float(cn.nesterenko_wave(cn.Chain.uniform(2, radius=RADIUS), float(v_pk[fit][0])).speed),
    }


# ---------------------------------------------------------------- similarity
def similarity(sizes, t_end: float, damping_times, background, *, rtol: float) -> dict:
    """Collapse residual of ``λ = 1, 8`` against the damping constant, fixed and scaled (dp5)."""
    out = {}
    for name, values in (("viscoelastic", damping_times), ("background", background)):
        fixed, scaled, fixed_first, scaled_first = [], [], [], []
        for c in values:
            kw = (
                {"law": cn.ViscoelasticHertz(damping_time=float(c))}
                if name == "viscoelastic"
                else {"background_damping": float(c)}
            )
            chain = cn.Chain.container(*sizes, **kw)
            scene = cn.Scene(chain, impact_velocity=V0, t_end=t_end, n_out=201)
            for target, first, scale in ((fixed, fixed_first, False), (scaled, scaled_first, True)):
                sweep = cn.lambda_sweep(scene, (1.0, 8.0), method="dp5", rtol=min(rtol, 1e-11), scale_damping=scale)
                res = cn.collapse_residual(sweep)
                target.append(res.max)
                first.append(res.measure("displacement", norm="global", window="first_traverse"))
        out[name] = tuple(np.array(x) for x in (fixed, scaled, fixed_first, scaled_first))
    return out


# ---------------------------------------------------------------- energy lost per section
def bead_power(Y: np.ndarray, P: kernel.KernelParams) -> np.ndarray:
    """Each bead's share of the dissipated power (W), for states ``Y`` (n, 2M): half of each of its
    contacts' ``(F − F_elastic) δ̇`` and all of its background damping ``η v²``."""
    X, V = Y[:, 0 : 2 * P.inv_mass.shape[0] : 2], Y[:, 1 : 2 * P.inv_mass.shape[0] : 2]
    f = kernel.forces(X, P, v=V)
    f_el = kernel.forces(X, P)
    pc = (f - f_el) * (V[:, :-1] - V[:, 1:])
    pb = P.drag * V * V
    pb[:, :-1] += 0.5 * pc
    pb[:, 1:] += 0.5 * pc
    return pb


def sections(sizes, n_out: int, *, method: str, rtol: float) -> dict:
    """Energy lost per section of the container by two laws with the same restitution of the large beads."""
    big = cn.Chain.uniform(2, radius=RADIUS)
    k, mu = float(big.k[0]), float(big.mass[0]) / 2
    visco = cn.ViscoelasticHertz(damping_time=SECTION_DAMPING_TIME)
    e_big = _pair_restitution(visco, V0, method=method, rtol=rtol)
    laws = {"viscoelastic": visco, "dashpot": cn.Dashpot.from_restitution(e_big, V0, k, mu)}
    t_end = PU.to_si(T_END, "time")
    res = {"restitution": e_big, "laws": list(laws), "dashpot_c": laws["dashpot"].c}
    rows, sums, store = [], [], []
    for law in laws.values():
        chain = cn.Chain.container(*sizes, law=law)
        scene = cn.Scene(chain, impact_velocity=V0, t_end=t_end, n_out=n_out)
        traj = _quiet_solve(scene, method=method, rtol=rtol)
        P = scene.kernel_params()
        Y = np.empty((traj.time.size, 2 * chain.n_beads))
        Y[:, 0::2], Y[:, 1::2] = traj.displacement, traj.velocity
        pw = bead_power(Y, P)
        w_bead = np.trapezoid(pw, traj.time, axis=0)
        secs = default_sections(chain)
        e0 = float(traj.energy[0])
        rows.append([w_bead[a - 1 : b].sum() / e0 for a, b in secs.values()])
        K, U = cn.energy_transfer.bead_energies(Y[-1], P)
        store.append([(K + U)[a - 1 : b].sum() / e0 for a, b in secs.values()])
        sums.append((float(w_bead.sum() / e0), float(traj.dissipated[-1] / e0), float(traj.energy_error)))
    res.update(
        section_names=list(secs),
        lost=np.array(rows),
        stored=np.array(store),
        quadrature=np.array([s[0] for s in sums]),
        integrated=np.array([s[1] for s in sums]),
        balance=np.array([s[2] for s in sums]),
    )
    return res


# ---------------------------------------------------------------- the run
def run(
    out: Path,
    *,
    method: str,
    rtol: float,
    damping_time: float,
    velocities,
    zetas,
    decay_beads: int,
    decay_time: float,
    similarity_chain,
    similarity_t_end: float,
    damping_times,
    background,
    section_chain,
    section_n_out: int,
    verbose: bool = True,
) -> Path:
    import xarray as xr
    from tqdm import tqdm

    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    steps = tqdm(total=4, desc="dissipation", disable=not verbose, leave=False)
    r = restitution(velocities, zetas, damping_time, method=method, rtol=rtol)
    steps.update()
    d = decay(decay_beads, decay_time, method=method, rtol=rtol)
    steps.update()
    s = similarity(similarity_chain, similarity_t_end, damping_times, background, rtol=rtol)
    steps.update()
    sec = sections(section_chain, section_n_out, method=method, rtol=rtol)
    steps.update()
    steps.close()
    wall = time.perf_counter() - t0

    one = {"units": "1"}
    ds = xr.Dataset(
        {
            "restitution": ("velocity", r["e"], {**one, "long_name": "viscoelastic restitution, chainode's solver"}),
            "epsilon": (
                "velocity",
                r["eps"],
                {**one, "long_name": "dimensionless damping (3/2) A (k/mu)^(2/5) v^(1/5)"},
            ),
            "restitution_series": ("velocity", r["series"], {**one, "long_name": "1 - C1 eps + C2 eps^2 (published)"}),
            "restitution_reduced": (
                "velocity",
                r["reduced"],
                {**one, "long_name": "reduced equation integrated on its own (force clipped)"},
            ),
            "clipping_gain": ("velocity", r["clipping"], {**one, "long_name": "(4/15) eps^(5/2): clipping's gain"}),
            "dashpot_restitution": ("zeta", r["e_dash"], {**one, "long_name": "dashpot on a linear spring, solver"}),
            "dashpot_exact_clipped": ("zeta", r["exact_clipped"], {**one, "long_name": "exact, force clipped at 0"}),
            "dashpot_exact_unclipped": ("zeta", r["exact_unclipped"], {**one, "long_name": "exact, force may pull"}),
            "distance": ("bead", d["distance"], {"units": "m", "long_name": "distance of the bead from bead 1"}),
            "peak_time": (
                "bead",
                d["peak_time"],
                {"units": "s", "long_name": "event-located time of the peak velocity"},
            ),
            "peak_velocity": ("bead", d["peak_velocity"], {"units": "m s-1", "long_name": "peak velocity of the bead"}),
            "pulse_speed": (
                "bead",
                d["speed"],
                {"units": "m s-1", "long_name": "local speed of the peak (fit over 11 beads)"},
            ),
            "collapse_viscoelastic_fixed": (
                "damping_time",
                s["viscoelastic"][0],
                {**one, "long_name": "collapse residual, A fixed"},
            ),
            "collapse_viscoelastic_scaled": (
                "damping_time",
                s["viscoelastic"][1],
                {**one, "long_name": "collapse residual, A scaled by lam^(-1/5)"},
            ),
            "collapse_background_fixed": (
                "background_damping",
                s["background"][0],
                {**one, "long_name": "collapse residual, eta fixed"},
            ),
            "collapse_background_scaled": (
                "background_damping",
                s["background"][1],
                {**one, "long_name": "collapse residual, eta scaled by lam^(1/5)"},
            ),
            "collapse_viscoelastic_fixed_first": (
                "damping_time",
                s["viscoelastic"][2],
                {**one, "long_name": "collapse residual over the first traverse, A fixed"},
            ),
            "collapse_viscoelastic_scaled_first": (
                "damping_time",
                s["viscoelastic"][3],
                {**one, "long_name": "collapse residual over the first traverse, A scaled"},
            ),
            "collapse_background_fixed_first": (
                "background_damping",
                s["background"][2],
                {**one, "long_name": "collapse residual over the first traverse, eta fixed"},
            ),
            "collapse_background_scaled_first": (
                "background_damping",
                s["background"][3],
                {**one, "long_name": "collapse residual over the first traverse, eta scaled"},
            ),
            "section_lost": (
                ("law", "section"),
                sec["lost"],
                {**one, "long_name": "energy dissipated in the section by T, fraction of the impact's"},
            ),
            "section_stored": (
                ("law", "section"),
                sec["stored"],
                {**one, "long_name": "energy left in the section at T, fraction of the impact's"},
            ),
            "lost_quadrature": (
                "law",
                sec["quadrature"],
                {**one, "long_name": "sum of the section losses (power quadrature of the outputs)"},
            ),
            "lost_integrated": (
                "law",
                sec["integrated"],
                {**one, "long_name": "dissipated work integrated with the solution"},
            ),
            "energy_balance": ("law", sec["balance"], {**one, "long_name": "max |E + W - E0| / E0 of the run"}),
        },
        coords={
            "velocity": (
                "velocity",
                np.asarray(velocities, dtype=float),
                {"units": "m s-1", "long_name": "impact velocity"},
            ),
            "zeta": ("zeta", np.asarray(zetas, dtype=float), {**one, "long_name": "damping ratio c/(2 sqrt(k mu))"}),
            "bead": ("bead", d["bead"], {**one, "long_name": "bead label (1-based)"}),
            "damping_time": (
                "damping_time",
                np.asarray(damping_times, dtype=float),
                {"units": "s", "long_name": "viscoelastic damping time A at lam = 1"},
            ),
            "background_damping": (
                "background_damping",
                np.asarray(background, dtype=float),
                {"units": "kg s-1", "long_name": "background damping eta at lam = 1"},
            ),
            "law": ("law", np.array(sec["laws"]), {"long_name": "contact law"}),
            "section": ("section", np.array(sec["section_names"]), {"long_name": "section of the container"}),
        },
    )
    ds.attrs = {
        "title": "Dissipative granular chains: restitution, pulse decay, similarity, losses per section",
        "comment": (
            f"steel beads of radius {RADIUS} m unless said; restitution: viscoelastic A = "
            f"{damping_time:g} s, dashpot on k = 1e6 N/m at 0.2 m/s; decay: {decay_beads} beads, "
            f"A = {decay_time:g} s, struck at {V0} m/s; similarity: container {similarity_chain}, "
            f"lam = 1, 8, dp5; sections: container {section_chain}, {V0} m/s, T = {T_END} program "
            f"time units, viscoelastic A = {SECTION_DAMPING_TIME:g} s and a dashpot of the same "
            "restitution of the large beads"
        ),
        "solver_method": method,
        "rtol": float(rtol),
        "damping_time_restitution": float(damping_time),
        "decay_damping_time": float(decay_time),
        "decay_length_beads": d["decay_length"],
        "decay_fit_amplitude": d["fit_amplitude"],
        "decay_fit_residual": d["fit_residual"],
        "decay_algebraic_v0": d["algebraic_v0"],
        "decay_algebraic_n0": d["algebraic_n0"],
        "decay_algebraic_residual": d["algebraic_residual"],
        "speed_amplitude_exponent": d["speed_exponent"],
        "decay_lost": d["lost"],
        "decay_energy_error": d["energy_error"],
        "section_restitution": sec["restitution"],
        "section_dashpot_c": float(sec["dashpot_c"]),
        "section_damping_time": SECTION_DAMPING_TIME,
        "wall_time": wall,
    }
    path = write_summary(ds, out / "dissipation.nc")
    if verbose:
        _report(ds, path)
    return path


def _report(ds, path: Path) -> None:
    a = ds.attrs
    print(f"chainode: dissipative chains ({a['solver_method']}, rtol {a['rtol']:g}; {a['wall_time']:.1f} s)")
    print(f"  restitution, viscoelastic A = {a['damping_time_restitution']:g} s (4 mm steel pair):")
    for v, e, eps, ser, red, clip in zip(
        ds.velocity.values,
        ds.restitution.values,
        ds.epsilon.values,
        ds.restitution_series.values,
        ds.restitution_reduced.values,
        ds.clipping_gain.values,
    ):
        print(
            f"    v = {v:<8.3g} eps = {eps:.4f}  e = {e:.6f}  series {ser:.6f}  e - series = {e - ser:+.2e} = "
            f"clipping gain {clip:.2e} {(e - ser - clip) / eps**3:+.2f} eps^3;  reduced eq. {red:.6f} "
            f"(diff {e - red:+.1e})"
        )
    print("  restitution, dashpot on a linear spring (p = 1):")
    for z, e, ec, eu in zip(
        ds.zeta.values,
        ds.dashpot_restitution.values,
        ds.dashpot_exact_clipped.values,
        ds.dashpot_exact_unclipped.values,
    ):
        print(f"    zeta = {z:.3f}  e = {e:.8f}  exact (clipped) {ec:.8f} (diff {e - ec:+.1e})  unclipped {eu:.8f}")
    print(f"  decay of the leading pulse, {ds.bead.size} beads, A = {a['decay_damping_time']:g} s, {V0} m/s:")
    for b in (10, 25, 50, 100, 200, 300, 400):
        if b <= ds.bead.size - 5:
            i = b - 1
            print(
                f"    bead {b:>4}: peak velocity {ds.peak_velocity.values[i]:.5f} m/s, speed "
                f"{ds.pulse_speed.values[i]:.1f} m/s"
            )
    print(
        f"    fitted decay v_m ∝ exp(-n/L): L = {a['decay_length_beads']:.1f} beads (max deviation "
        f"{a['decay_fit_residual']:.1%}); algebraic v_m = v0 (1 + n/n0)^-5 (loss per collision ∝ v^(1/5)): "
        f"v0 = {a['decay_algebraic_v0']:.4f} m/s, n0 = {a['decay_algebraic_n0']:.0f} beads (max deviation "
        f"{a['decay_algebraic_residual']:.2%})"
    )
    print(
        f"    speed ∝ v_m^{a['speed_amplitude_exponent']:.3f} (solitary wave: 0.2); "
        f"{a['decay_lost']:.1%} of the energy lost in the window (balance {a['decay_energy_error']:.1e})"
    )
    print(
        "  similarity (lam = 1, 8): collapse residual, damping fixed / scaled by lam^sigma, whole window "
        "[first traverse]:"
    )
    for name, coord, unit in (("viscoelastic", "damping_time", "s   "), ("background", "background_damping", "kg/s")):
        label = "A" if name == "viscoelastic" else "eta"
        for j, c in enumerate(ds[coord].values):
            f, sc = ds[f"collapse_{name}_fixed"].values[j], ds[f"collapse_{name}_scaled"].values[j]
            f1, s1 = ds[f"collapse_{name}_fixed_first"].values[j], ds[f"collapse_{name}_scaled_first"].values[j]
            print(f"    {name:<12} {label:>3} = {c:<8.2g} {unit}  {f:.2e} / {sc:.2e}   [{f1:.2e} / {s1:.2e}]")
    print(
        f"  energy lost per section of the container by T = 2 (both laws give the large beads e = "
        f"{a['section_restitution']:.5f} at {V0} m/s; dashpot c = {a['section_dashpot_c']:.4g} N s/m):"
    )
    for j, law in enumerate(ds.law.values):
        parts = ", ".join(
            f"{s} {ds.section_lost.values[j, i]:.4f} (still held {ds.section_stored.values[j, i]:.4f})"
            for i, s in enumerate(ds.section.values)
        )
        print(
            f"    {law:<12} lost {parts}; sum {ds.lost_quadrature.values[j]:.5f} against the integrated work "
            f"{ds.lost_integrated.values[j]:.5f} (balance {ds.energy_balance.values[j]:.1e})"
        )
    print(f"  wrote {path}")


def make_figures(nc_path: Path, out: Path) -> list[Path]:
    """Draw the four figures from the saved ``dissipation.nc``."""
    from chainode.encoding import read_netcdf

    plt = pyplot()
    ds = read_netcdf(nc_path)
    paths = []

    fig, ax = plt.subplots(1, 3, figsize=(15, 4))
    v = ds.velocity.values
    ax[0].semilogx(v, ds.restitution, "o", label="chainode (dp5)")
    ax[0].semilogx(v, ds.restitution_series, "-", label="1 − C1 ε + C2 ε² (Schwager & Pöschel)")
    ax[0].semilogx(v, ds.restitution_reduced, "--", label="reduced equation")
    ax[0].set(
        xlabel="impact velocity (m/s)",
        ylabel="restitution e",
        title=f"viscoelastic, A = {ds.attrs['damping_time_restitution']:g} s",
    )
    ax[0].legend(fontsize=8)
    eps = ds.epsilon.values
    ax[1].semilogx(eps, ds.restitution - ds.restitution_series, "o", label="e − series (chainode)")
    ax[1].semilogx(eps, ds.clipping_gain - 0.5 * eps**3, "-", label="(4/15) ε^(5/2) − 0.5 ε³")
    ax[1].semilogx(eps, ds.clipping_gain, ":", label="(4/15) ε^(5/2): clipping alone")
    ax[1].set(xlabel="ε", ylabel="e − (1 − C1 ε + C2 ε²)", title="beyond the second-order series")
    ax[1].legend(fontsize=8)
    z = ds.zeta.values
    ax[2].plot(z, ds.dashpot_restitution, "o", label="chainode (dp5)")
    ax[2].plot(z, ds.dashpot_exact_clipped, "-", label="exact, clipped at F = 0")
    ax[2].plot(z, ds.dashpot_exact_unclipped, "--", label="exact, pulling allowed")
    ax[2].set(xlabel="damping ratio ζ", ylabel="restitution e", title="dashpot on a linear spring")
    ax[2].legend(fontsize=8)
    for a in ax:
        a.grid(alpha=0.3)
    fig.tight_layout()
    paths.append(out / "restitution.png")
    save_figure(fig, paths[-1], dpi=100)

    fig, ax = plt.subplots(1, 3, figsize=(15, 4))
    n = ds.bead.values
    ax[0].semilogy(n, ds.peak_velocity, ".", label="peak velocity")
    fit = ds.attrs["decay_fit_amplitude"] * np.exp(-n / ds.attrs["decay_length_beads"])
    ax[0].semilogy(n, fit, ":", label=f"exp(−n/L), L = {ds.attrs['decay_length_beads']:.0f} beads")
    alg = ds.attrs["decay_algebraic_v0"] * (1 + n / ds.attrs["decay_algebraic_n0"]) ** -5.0
    ax[0].semilogy(n, alg, "-", label=f"v0 (1 + n/n0)^−5, n0 = {ds.attrs['decay_algebraic_n0']:.0f}")
    ax[0].set(xlabel="bead", ylabel="peak velocity (m/s)", title="amplitude of the leading pulse")
    ax[0].legend(fontsize=8)
    ax[1].plot(n, ds.pulse_speed, ".")
    ax[1].set(xlabel="bead", ylabel="pulse speed (m/s)", title="speed of the leading pulse")
    ok = np.isfinite(ds.pulse_speed.values) & (n >= 15) & (n <= n.max() - 10)  # the fit's range
    ax[2].loglog(ds.peak_velocity.values[ok], ds.pulse_speed.values[ok], ".", label="measured")
    vm = ds.peak_velocity.values[ok]
    ax[2].loglog(vm, ds.pulse_speed.values[ok][0] * (vm / vm[0]) ** 0.2, "-", label="∝ v_m^(1/5)")
    ax[2].set(
        xlabel="peak velocity (m/s)",
        ylabel="speed (m/s)",
        title=f"fitted exponent {ds.attrs['speed_amplitude_exponent']:.3f}",
    )
    ax[2].legend(fontsize=8)
    for a in ax:
        a.grid(alpha=0.3)
    fig.tight_layout()
    paths.append(out / "decay.png")
    save_figure(fig, paths[-1], dpi=100)

    fig, ax = plt.subplots(1, 2, figsize=(11, 4))
    for a, (coord, name, sig) in zip(
        ax, (("damping_time", "viscoelastic", "λ^(−1/5)"), ("background_damping", "background", "λ^(1/5)"))
    ):
        c = ds[coord].values
        keep = c > 0
        a.loglog(c[keep], ds[f"collapse_{name}_fixed"].values[keep], "o-", label="constant fixed")
        a.loglog(c[keep], ds[f"collapse_{name}_scaled"].values[keep], "s-", label=f"constant × {sig}")
        a.loglog(
            c[keep],
            ds[f"collapse_{name}_fixed_first"].values[keep],
            "o--",
            color="C0",
            alpha=0.6,
            label="constant fixed, first traverse",
        )
        a.loglog(
            c[keep],
            ds[f"collapse_{name}_scaled_first"].values[keep],
            "s--",
            color="C1",
            alpha=0.6,
            label=f"constant × {sig}, first traverse",
        )
        a.axhline(
            float(ds[f"collapse_{name}_fixed"].values[~keep][0]) if (~keep).any() else np.nan,
            color="gray",
            ls=":",
            label="elastic",
        )
        a.set(
            xlabel=f"{ds[coord].attrs['long_name']} ({ds[coord].attrs['units']})", ylabel="collapse residual (λ = 1, 8)"
        )
        a.legend(fontsize=8)
        a.grid(alpha=0.3)
    fig.tight_layout()
    paths.append(out / "similarity.png")
    save_figure(fig, paths[-1], dpi=100)

    fig, ax = plt.subplots(figsize=(7, 4))
    secs = ds.section.values
    width = 0.8 / ds.law.size
    for j, law in enumerate(ds.law.values):
        ax.bar(np.arange(secs.size) + j * width, ds.section_lost.values[j], width, label=f"{law}: lost")
    ax.set_xticks(np.arange(secs.size) + 0.4 - width / 2)
    ax.set_xticklabels(secs)
    ax.set(ylabel="fraction of the impact energy", title="energy dissipated per section of the container by T = 2")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3, axis="y")
    fig.tight_layout()
    paths.append(out / "sections.png")
    save_figure(fig, paths[-1], dpi=100)
    return paths


def main(argv: list[str] | None = None) -> int:
    return study_main(
        __doc__,
        "dissipation",
        run,
        make_figures,
        DEFAULTS,
        QUICK,
        argv,
        quick_help="fewer points, shorter chains (about a minute)",
        docs_prefix="dissipation_",
    )


if __name__ == "__main__":
    os.environ.setdefault("MPLBACKEND", "Agg")
    sys.exit(main())
