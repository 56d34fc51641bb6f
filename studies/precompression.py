"""How precompression breaks self-similarity: the paper's Fig. 3 and a loading curve.

A static force F0 pushes bead 1 of the container against a wall at the right
(``Chain.container(right_wall="same")``); every contact sits at its own static overlap
``δ0_c = (F0/k_c)^(1/p)``. The static overlap is a length scale of its own, so
``X(t; λ v0) = λ^(2/(p+1)) X(λ^((p−1)/(p+1)) t; v0)`` fails, the more so the larger
``δ0`` is against the overlap ``δ_dyn`` the impact brings (:func:`chainode.loading_ratio`).

1. The paper's Fig. 3: its ``l0 = 1e-4`` has no unit. Read in program units
   (1e-4 × 10 µm = 1 nm) the scaling is barely broken; read in mm (100 nm) it is broken
   badly. Both readings are run (F0 from ``static_force_for_overlap(l0, contact=1)``),
   at λ = 1, 6, 8.
2. What the paper lacks: the collapse residual and the fitted exponents against
   ``δ0/δ_dyn`` over six decades.
3. The check: scaling the static force by ``λ^(2p/(p+1))`` (``δ0`` by ``λ^(2/(p+1))``)
   restores the collapse to the solver's accuracy.

Beside the displacement residual relative to the largest ``|x|`` (which late drift
reaches, so it under-reports a change of the wave) the study measures the wave itself:
the velocity residual of each bead relative to its own peak over the first traverse, and
the shift of the event-located arrival times (a change of the wave's speed).

Files (``--out``, default ``out/precompression``): ``fig3_<reading>_<fixed|scaled>.nc``
(the runs on the scaled grid), ``fig3_<reading>_raw.nc`` (the same runs over the whole
window), ``fig3_<reading>_collapse.nc`` (every collapse measure, labelled),
``loading.nc`` (the loading curve), and the figures ``fig3.png`` and ``loading.png``
drawn from them. Axes are in the paper's program units (1 = 10 µm, 1.0102 ms,
9.899 mm/s). ``--quick`` runs in well under a minute.
"""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path

import numpy as np
from _shared import BEAD, PU, T_END, V0, pyplot, save_whole_window_runs, study_main, write_summary

import chainode as cn
from chainode.plotting import axis_label, plot_collapse_along_chain, positive_part, save_figure

#: The paper's l0 = 1e-4 in its two readings, in m.
READINGS = {"program_units": 1e-4 * PU.length, "mm": 1e-4 * 1e-3}
READING_TEXT = {"program_units": "l0 = 1e-4 program units = 1 nm", "mm": "l0 = 1e-4 mm = 100 nm"}

DEFAULTS = {
    "method": "dp5",
    "rtol": 1e-10,
    "n_out": 1001,
    "t_end": T_END,
    "fig3_lams": (1.0, 6.0, 8.0),
    "fit_lams": (1.0, 2.0, 4.0, 8.0),
    "ratios": tuple(np.logspace(-6, 0, 13)),
}
QUICK = {
    "method": "dp5",
    "rtol": 1e-8,
    "n_out": 201,
    "t_end": 1.5,
    "fig3_lams": (1.0, 8.0),
    "fit_lams": (1.0, 2.0, 8.0),
    "ratios": (1e-4, 1e-2, 1.0),
}

#: The exponents of a fit are drawn only where the best collapse it finds leaves less than this
#: (largest residual at the fitted exponents, relative to the largest |x|): beyond it no power
#: law describes the runs and the fitted numbers mean nothing.
FIT_MEANINGFUL = 0.1


def _wave_measures(res) -> dict[str, float]:
    """The three measures of a collapse the figures show: drift-normalised x, the wave's v, its arrival."""
    return {
        "displacement_global": res.measure("displacement", "global", "all"),
        "velocity_first": res.measure("velocity", "bead", "first_traverse"),
        "arrival_shift": res.arrival_shift_max,
    }


def _scene(chain: cn.Chain, n_out: int, t_end: float = T_END) -> cn.Scene:
    return cn.Scene(chain, impact_velocity=V0, t_end=PU.to_si(t_end, "time"), n_out=n_out)


def delta_dyn(chain: cn.Chain) -> float:
    """The dynamic overlap scale of contact 1 at V0: the two-body collision's largest overlap, m."""
    return cn.two_body_collision(chain.mass[0], chain.mass[1], chain.k[0], float(chain.p[0]), V0)["delta_max"]


def run(
    out: Path,
    *,
    method: str,
    rtol: float,
    n_out: int,
    t_end: float,
    fig3_lams,
    fit_lams,
    ratios,
    executor=None,
    verbose: bool = True,
) -> dict:
    out.mkdir(parents=True, exist_ok=True)
    chain = cn.Chain.container(right_wall="same")
    d_dyn = delta_dyn(chain)
    numbers: dict[str, float] = {"delta_dyn": d_dyn}
    kw = {"method": method, "rtol": rtol, "executor": executor}
    if verbose:
        print("chainode: precompression and self-similarity (container, wall at the right, F0 on bead 1)")
        print(f"  dynamic overlap of contact 1 at {V0} m/s: delta_dyn = {d_dyn:.4g} m; {method}, rtol {rtol:g}")
    # 1. the paper's Fig. 3, both readings of l0
    for name, l0 in READINGS.items():
        F0 = chain.static_force_for_overlap(l0, contact=1)
        loaded = chain.with_static_force(F0)
        loaded.check_static_equilibrium()
        scene = _scene(loaded, n_out, t_end)
        fixed = cn.lambda_sweep(scene, fig3_lams, **kw)
        scaled = cn.lambda_sweep(scene, fig3_lams, scale_precompression=True, **kw)
        r_fixed, r_scaled = cn.collapse_residual(fixed), cn.collapse_residual(scaled)
        ratio = cn.loading_ratio(loaded, V0)
        w_fixed, w_scaled = _wave_measures(r_fixed), _wave_measures(r_scaled)
        est = cn.verify(fixed.runs[0])  # the reference run's own global error: the floor of every measure
        numbers.update(
            {
                f"{name}_F0": F0,
                f"{name}_ratio": ratio,
                f"{name}_residual": r_fixed.max,
                f"{name}_residual_bead28": float(r_fixed.per_bead_max[list(r_fixed.bead).index(BEAD)]),
                f"{name}_restored_residual": r_scaled.max,
                f"{name}_velocity_first": w_fixed["velocity_first"],
                f"{name}_arrival_shift": w_fixed["arrival_shift"],
                f"{name}_restored_velocity_first": w_scaled["velocity_first"],
                f"{name}_restored_arrival_shift": w_scaled["arrival_shift"],
                f"{name}_verify_displacement": est.displacement,
                f"{name}_verify_velocity": est.velocity,
            }
        )
        for tag, sw, r in (("fixed", fixed, r_fixed), ("scaled", scaled, r_scaled)):
            ds = cn.to_dataset(
                list(sw.runs),
                lam=list(sw.lams),
                attrs={
                    "title": f"Precompressed container, {READING_TEXT[name]}, delta0 {tag} with lam",
                    "comment": (
                        f"F0 = {F0:.6g} N on bead 1, wall at the right; static overlap of contact 1 = "
                        f"{l0:g} m, {ratio:.4g} delta_dyn. delta0_scaling = {tag}."
                    ),
                    "references": "the granular-container paper, Fig. 3",
                    "delta0_scaling": tag,
                    "static_overlap_contact1": float(l0),
                    "loading_ratio": float(ratio),
                    "collapse_max": float(r.max),
                },
            )
            cn.save_dataset(ds, out / f"fig3_{name}_{tag}.nc", overwrite=True)
        cd = r_fixed.data.copy()
        cd.attrs.update(
            {
                "title": f"Collapse measures of the precompressed container, {READING_TEXT[name]}, delta0 fixed",
                "comment": "chainode.collapse_residual(...).data of the fixed runs",
                "loading_ratio": float(ratio),
            }
        )
        write_summary(cd, out / f"fig3_{name}_collapse.nc")
        # the same runs over the whole window on one clock, for the raw picture
        save_whole_window_runs(
            scene,
            fig3_lams,
            out / f"fig3_{name}_raw.nc",
            method=method,
            rtol=rtol,
            attrs={
                "title": f"Precompressed container, {READING_TEXT[name]}, every run over the whole window",
                "comment": f"F0 = {F0:.6g} N on bead 1, wall at the right; the fixed runs on one physical output grid",
                "references": "the granular-container paper, Fig. 3",
                "loading_ratio": float(ratio),
            },
        )
        if verbose:
            print(f"  {READING_TEXT[name]}: F0 = {F0:.4g} N, delta0/delta_dyn = {ratio:.3g}")
            print(
                f"      delta0 fixed : collapse residual {r_fixed.max:.3e} (bead {BEAD}: "
                f"{numbers[f'{name}_residual_bead28']:.3e}); the wave: velocity per bead, first traverse "
                f"{w_fixed['velocity_first']:.3e}, arrival times {w_fixed['arrival_shift']:.3e}"
            )
            print(
                f"      delta0 scaled by lam^(2/(p+1)) (F0 by lam^(2p/(p+1))): {r_scaled.max:.3e}; velocity "
                f"{w_scaled['velocity_first']:.3e}, arrival times {w_scaled['arrival_shift']:.3e}"
            )
            print(f"      the 0.2 m/s run: {est}")
    # 2. the loading curve, 3. its restoration
    ratios = np.asarray(ratios, dtype=float)
    lam_cmp = np.asarray([lm for lm in fit_lams if lm != fit_lams[0]])
    res_lam = np.full((ratios.size, lam_cmp.size), np.nan)
    res_max, restored = np.full(ratios.size, np.nan), np.full(ratios.size, np.nan)
    res_rms = np.full(ratios.size, np.nan)
    wave = {
        k: np.full(ratios.size, np.nan)
        for k in ("velocity_first", "arrival_shift", "restored_velocity_first", "restored_arrival_shift")
    }
    fits = {
        k: np.full(ratios.size, np.nan)
        for k in ("amplitude", "time", "amplitude_stderr", "time_stderr", "amplitude_loo", "time_loo", "residual_max")
    }
    F0s = np.empty(ratios.size)
    t0 = time.perf_counter()
    for i, q in enumerate(ratios):
        F0s[i] = chain.static_force_for_overlap(q * d_dyn, contact=1)
        scene = _scene(chain.with_static_force(F0s[i]), n_out, t_end)
        sw = cn.lambda_sweep(scene, fit_lams, **kw)
        r = cn.collapse_residual(sw)
        res_lam[i] = r.per_lam_max[1:]
        res_max[i] = r.max
        res_rms[i] = r.per_lam_rms[-1]
        last = r.data.sel(lam=fit_lams[-1])  # the wave measures of the largest lam
        wave["velocity_first"][i] = float(last["velocity_residual"].sel(norm="bead", window="first_traverse").max())
        wave["arrival_shift"][i] = float(abs(last["relative_arrival_shift"]).max())
        f = cn.fit_exponents(sw)
        for k in fits:
            fits[k][i] = getattr(f, k)
        rr = cn.collapse_residual(cn.lambda_sweep(scene, (fit_lams[0], fit_lams[-1]), scale_precompression=True, **kw))
        restored[i] = rr.max
        wave["restored_velocity_first"][i] = rr.measure("velocity", "bead", "first_traverse")
        wave["restored_arrival_shift"][i] = rr.arrival_shift_max
        if verbose:
            print(
                f"  delta0/delta_dyn = {q:8.2e}: lam = {lam_cmp[-1]:g}: residual {res_lam[i, -1]:.3e}, velocity "
                f"(first traverse, per bead) {wave['velocity_first'][i]:.3e}, arrival "
                f"{wave['arrival_shift'][i]:.2e}; "
                f"fitted exponents {f.amplitude:.5f} ± {max(f.amplitude_stderr, f.amplitude_loo):.0e}, "
                f"{f.time:.5f} ± {max(f.time_stderr, f.time_loo):.0e} (collapse at them {f.residual_max:.2g}); "
                f"delta0 scaled: {restored[i]:.2e}"
            )
    rising = np.diff(res_lam[:, -1]) > 0
    n_up = int(np.argmin(rising)) if not rising.all() else rising.size
    numbers["monotone_up_to_ratio"] = float(ratios[n_up])
    e = cn.scaling_exponents(1.5)
    import xarray as xr

    ds = xr.Dataset(
        {
            "residual": (
                ("ratio", "lam"),
                res_lam,
                {
                    "long_name": "collapse residual against lam = 1, delta0 fixed "
                    "(max over time and beads, relative to max |x|)",
                    "units": "1",
                },
            ),
            "residual_max": (("ratio",), res_max, {"long_name": "collapse residual, max over lam", "units": "1"}),
            "residual_rms": (
                ("ratio",),
                res_rms,
                {
                    "long_name": "RMS collapse residual over time and beads, largest lam, relative to max |x|",
                    "units": "1",
                },
            ),
            "restored_residual": (
                ("ratio",),
                restored,
                {"long_name": "collapse residual with delta0 scaled by lam^(2/(p+1)) (largest lam)", "units": "1"},
            ),
            "velocity_first": (
                ("ratio",),
                wave["velocity_first"],
                {
                    "long_name": "velocity residual per bead amplitude over the first traverse, largest lam, "
                    "delta0 fixed",
                    "units": "1",
                },
            ),
            "arrival_shift": (
                ("ratio",),
                wave["arrival_shift"],
                {
                    "long_name": "largest relative shift of the event-located arrival times, largest lam, delta0 fixed",
                    "units": "1",
                },
            ),
            "restored_velocity_first": (
                ("ratio",),
                wave["restored_velocity_first"],
                {
                    "long_name": "velocity residual per bead amplitude over the first traverse, delta0 scaled",
                    "units": "1",
                },
            ),
            "restored_arrival_shift": (
                ("ratio",),
                wave["restored_arrival_shift"],
                {"long_name": "largest relative shift of the event-located arrival times, delta0 scaled", "units": "1"},
            ),
            "static_force": (("ratio",), F0s, {"long_name": "static force F0", "units": "N"}),
            **{
                f"fit_{k}": (
                    ("ratio",),
                    v,
                    {
                        "long_name": f"fitted {k.replace('_', ' ')} exponent"
                        if "_" not in k
                        else f"fitted exponent: {k.replace('_', ' ')}",
                        "units": "1",
                    },
                )
                for k, v in fits.items()
            },
        },
        coords={
            "ratio": ("ratio", ratios, {"long_name": "loading ratio delta0/delta_dyn of contact 1", "units": "1"}),
            "lam": ("lam", lam_cmp, {"long_name": "impact velocity factor lambda", "units": "1"}),
        },
        attrs={
            "title": "Self-similarity of the precompressed container against the loading ratio",
            "comment": (
                f"delta_dyn = {d_dyn:.6g} m: largest overlap of a two-body collision of beads 1 and 2 "
                f"at {V0} m/s. Exponents fitted from lam = {list(fit_lams)}."
            ),
            "references": "the granular-container paper",
            "solver_method": method,
            "rtol": float(rtol),
            "delta_dyn": float(d_dyn),
            "theory_amplitude": e.amplitude,
            "theory_time": e.time,
            "fit_meaningful_below": FIT_MEANINGFUL,
            **{k: float(v) for k, v in numbers.items()},
        },
    )
    write_summary(ds, out / "loading.nc")
    if verbose:
        print(
            f"  loading curve (lam = {lam_cmp[-1]:g}): rises monotonically from delta0/delta_dyn = {ratios[0]:.3g} "
            f"to {ratios[n_up]:.3g} ({np.log10(ratios[n_up] / ratios[0]):.1f} decades)"
            + ("" if rising.all() else "; beyond it the residual saturates at O(1): the collapse is lost")
            + f" ({time.perf_counter() - t0:.1f} s)"
        )
        print(f"  wrote {out / 'loading.nc'} and fig3_*.nc")
    return numbers


def make_figures(out: Path) -> list[Path]:
    """Draw ``fig3.png`` and ``loading.png`` from the netCDF files in ``out``."""
    import xarray as xr

    plt = pyplot()
    written = []
    names = [n for n in READINGS if (out / f"fig3_{n}_fixed.nc").exists()]
    fig, ax = plt.subplots(4, len(names), figsize=(6.8 * len(names), 15.5), squeeze=False, layout="constrained")
    colours = ["k", "tab:blue", "tab:red", "tab:green"]
    for col, name in enumerate(names):
        ds = cn.load_dataset(out / f"fig3_{name}_fixed.nc")
        raw_path = out / f"fig3_{name}_raw.nc"
        raw = cn.load_dataset(raw_path) if raw_path.exists() else ds
        rs = cn.rescale_dataset(ds)
        rsc = cn.rescale_dataset(cn.load_dataset(out / f"fig3_{name}_scaled.nc"))
        with xr.open_dataset(out / f"fig3_{name}_collapse.nc") as cd:
            cd = cd.load()
        ratio = ds.attrs["loading_ratio"]
        lm_last = float(ds.lam.values[-1])
        for j, lm in enumerate(ds.lam.values):
            c = colours[j % len(colours)]
            lab = f"λ = {lm:g} ({V0 * lm:g} m/s)"
            ax[0, col].plot(
                PU.from_si(raw.time_phys.sel(lam=lm), "time"),
                PU.from_si(raw.displacement.sel(lam=lm, bead=BEAD), "length"),
                color=c,
                label=lab,
            )
            ax[1, col].plot(
                PU.from_si(rs.time_phys.sel(lam=lm), "time"),
                PU.from_si(rs.displacement.sel(lam=lm, bead=BEAD), "length"),
                color=c,
                label=f"{lab}, δ0 fixed",
            )
            ax[2, col].plot(
                PU.from_si(rs.time_phys.sel(lam=lm), "time"),
                PU.from_si(rs.velocity.sel(lam=lm, bead=BEAD), "velocity"),
                color=c,
                label=f"{lab}, δ0 fixed",
            )
        for row, q, kind in ((1, "displacement", "length"), (2, "velocity", "velocity")):
            ax[row, col].plot(
                PU.from_si(rsc.time_phys.sel(lam=lm_last), "time"),
                PU.from_si(rsc[q].sel(lam=lm_last, bead=BEAD), kind),
                ":",
                color="0.5",
                lw=2,
                label=f"λ = {lm_last:g}, δ0 × λ^(4/5)",
            )
        x_res = float(cd["displacement_residual"].sel(norm="global", window="all").max())
        v_res = float(cd["velocity_residual"].sel(norm="bead", window="first_traverse").max())
        ax[0, col].set(
            title=f"{READING_TEXT[name]} (δ0/δ_dyn = {ratio:.2g})\nbead {BEAD}, raw, over the whole window",
            xlabel=axis_label("t", "time"),
            ylabel=axis_label(f"x_{BEAD}", "length"),
        )
        ax[1, col].set(
            title=f"displacement collapsed with the unloaded law: {x_res:.2g} of max |x|",
            xlabel=axis_label("λ^(1/5) t", "time"),
            ylabel=axis_label(f"λ^(-4/5) x_{BEAD}", "length"),
        )
        ax[2, col].set(
            title=f"velocity collapsed: the wave is {v_res:.2g} off its own peak (first traverse)",
            xlabel=axis_label("λ^(1/5) t", "time"),
            ylabel=axis_label(f"v_{BEAD} / λ", "velocity"),
        )
        plot_collapse_along_chain(cd, ax[3, col], lam=lm_last)
        ax[3, col].set_title(f"λ = {lm_last:g}, δ0 fixed: the break along the chain (per bead)", fontsize="medium")
        for row in range(3):
            ax[row, col].legend(fontsize=8, loc=("upper left", "lower right", "upper right")[row])
    fig.suptitle(
        "precompressed container (wall at the right, F0 on bead 1): the paper's Fig. 3 in both readings "
        "of l0, with the wave's velocity and arrival times",
        fontsize="medium",
    )
    p = out / "fig3.png"
    save_figure(fig, p, dpi=100)
    written.append(p)

    with xr.open_dataset(out / "loading.nc") as ld:
        ld = ld.load()
    fig, ax = plt.subplots(1, 3, figsize=(18, 5), layout="constrained")
    q = ld.ratio.values
    lam_last = float(ld.lam.values[-1])
    for lm in ld.lam.values:
        ax[0].loglog(q, positive_part(ld.residual.sel(lam=lm)), "o-", label=f"δ0 fixed, λ = {lm:g}")
    ax[0].loglog(q, positive_part(ld.restored_residual), "s--", color="0.4", label=f"δ0 × λ^(4/5), λ = {lam_last:g}")
    ax[0].set(
        xlabel=axis_label("δ0 / δ_dyn (contact 1)", None),
        ylabel=axis_label("max |Δx| / max |x|", None),
        title="displacement residual (relative to the largest |x|, late drift included)",
    )
    ax[1].loglog(
        q,
        positive_part(ld.velocity_first),
        "o-",
        color="tab:red",
        label=f"velocity / own peak, first traverse, λ = {lam_last:g}",
    )
    ax[1].loglog(
        q, positive_part(ld.arrival_shift), "^-", color="k", label=f"|arrival shift| / arrival time, λ = {lam_last:g}"
    )
    ax[1].loglog(
        q, positive_part(ld.restored_velocity_first), "s--", color="tab:red", alpha=0.5, label="velocity, δ0 × λ^(4/5)"
    )
    ax[1].loglog(
        q, positive_part(ld.restored_arrival_shift), "v--", color="0.3", alpha=0.5, label="arrival, δ0 × λ^(4/5)"
    )
    ax[1].set(
        xlabel=axis_label("δ0 / δ_dyn (contact 1)", None),
        ylabel=axis_label("residual", None),
        title="the wave: velocity per bead and arrival times",
    )
    for a in ax[:2]:
        for name in READINGS:
            key = f"{name}_ratio"
            if key in ld.attrs:
                a.axvline(ld.attrs[key], color="0.75", lw=1, zorder=0)
                a.text(
                    ld.attrs[key],
                    0.02,
                    " " + READING_TEXT[name].split(" = ")[-1],
                    rotation=90,
                    va="bottom",
                    ha="right",
                    fontsize=8,
                    color="0.4",
                    transform=a.get_xaxis_transform(),
                )
        a.legend(fontsize=8, loc="upper center", bbox_to_anchor=(0.5, -0.14), ncol=2)
    bar = float(ld.attrs.get("fit_meaningful_below", FIT_MEANINGFUL))
    good = np.asarray(ld.fit_residual_max.values) < bar
    for k, marker, colour in (("amplitude", "o", "tab:blue"), ("time", "s", "tab:orange")):
        err = np.fmax(ld[f"fit_{k}_stderr"].values, np.nan_to_num(ld[f"fit_{k}_loo"].values))
        ax[2].errorbar(
            q[good],
            ld[f"fit_{k}"].values[good],
            yerr=err[good],
            fmt=marker + "-",
            color=colour,
            capsize=3,
            label=f"fitted {k} exponent (± larger of curvature and jackknife error)",
        )
    for val, txt, ls in (
        (ld.attrs["theory_amplitude"], "Hertz, unloaded: 2/(p+1) = 0.8", "--"),
        (ld.attrs["theory_time"], "Hertz, unloaded: (p-1)/(p+1) = 0.2", ":"),
        (1.0, "linear chain: amplitude 1", "-."),
        (0.0, "linear chain: time 0", "-."),
    ):
        ax[2].axhline(val, color="0.6", lw=0.8, ls=ls, label=txt)
    dropped = q[~good]
    note = (
        f"\nnot drawn where the best collapse leaves > {bar:g} of max |x| (δ0/δ_dyn ≥ {dropped.min():.2g})"
        if dropped.size
        else ""
    )
    ax[2].set_xscale("log")
    ax[2].set_xlim(q.min() / 2, q.max() * 2)
    ax[2].set(
        xlabel=axis_label("δ0 / δ_dyn (contact 1)", None),
        ylabel=axis_label("exponent", None),
        title="exponents fitted by minimising the collapse residual" + note,
    )
    ax[2].legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.14), ncol=2)
    fig.suptitle(
        f"self-similarity of the precompressed container against the loading ratio "
        f"({ld.attrs.get('solver_method', '')}, rtol {ld.attrs.get('rtol', float('nan')):g})",
        fontsize="medium",
    )
    p = out / "loading.png"
    save_figure(fig, p, dpi=110)
    written.append(p)
    return written


def main(argv: list[str] | None = None) -> int:
    return study_main(__doc__, "precompression", run, make_figures, DEFAULTS, QUICK, argv,
                      quick_help="a fast, looser run (seconds)", docs_prefix="similarity_", workers=True,
                      figures_from=lambda out, _result: (out,))


if __name__ == "__main__":
    os.environ.setdefault("MPLBACKEND", "Agg")
    sys.exit(main())
