"""Where methods fail, and whether chainode notices: a failure map.

Five cases, each run through :func:`chainode.solve` with ``raise_on_failure=False`` and
classified by :func:`chainode.benchmark.classify` (ok / failed / silently wrong):

1. velocity Verlet beyond its step limit (the container, steps around
   :func:`chainode.benchmark.verlet_step_scale`): the solver must stop with a status;
2. the stiff chain (heavy beads with light ones between them) at mass ratios 10..1e4:
   step counts of explicit and implicit methods at rtol 1e-3, and which of them stay
   within a step budget;
3. loose tolerances on the container (rtol 0.1 .. 1e-6): wave-speed error (arrival time at
   the last bead), energy drift, and the energy check that flags the run;
4. long runs of a closed, precompressed chain: BDF's numerical damping (energy falling
   linearly in time) against velocity Verlet's bounded energy error;
5. CVODE running out of steps (``max_num_steps``);
6. twenty beads between two walls over many traverses (contacts open and close thousands
   of times): energy and trajectory errors of Verlet, dp5 and Adams against two references
   and the horizon of :func:`chainode.perturbation_growth` — does Verlet suit long runs?
7. the stiff chain with masses that follow from steel's density, struck (fast modes
   excited) and loaded slowly by a heavy soft striker (fast modes unexcited).

Outputs in ``--out`` (default ``results/stability``): ``stability_*.png``, a markdown failure
map ``stability.md`` and ``stability.json``. ``--quick`` runs smaller versions.

Run: ``python studies/stability.py [--quick]``.
"""

from __future__ import annotations

import argparse
import math
import os
import time
import warnings

import numpy as np
from _shared import add_docs_option, check_docs_option, docs_copy

import chainode as cn
from chainode import benchmark as B
from chainode.files import write_json, write_text
from chainode.plotting import save_figure

warnings.simplefilter("ignore", cn.SuspectResultWarning)


def run(scene, method, **kw):
    """One solve that never raises for a solver failure; returns (trajectory, class name)."""
    tr = cn.solve(scene, method, raise_on_failure=False, **kw)
    return tr


def record(tr, rtol=math.nan, err=math.nan, unc=0.0) -> dict:
    s = tr.stats
    rc = B.classify(s.success, s.suspect, err, rtol, unc)
    return {"method": s.method, "class": B.CLASS_NAMES[rc], "status": s.status, "message": s.message,
            "nsteps": s.nsteps, "nrhs": s.nrhs, "energy_error": float(s.energy_error), "suspect": bool(s.suspect),
            "error": err}


def stiff_scene(ratio: float, quick: bool) -> cn.Scene:
    base = B.benchmark_scene("stiff", quick=quick)
    ch = base.chain
    heavy = float(ch.mass.max())
    mass = np.where(ch.radius < 1e-3, heavy / ratio, heavy)
    return base.with_(chain=cn.Chain(radius=ch.radius, mass=mass, k=ch.k, p=ch.p, static_force=ch.static_force))


# --------------------------------------------------------------------------- cases
def case_verlet(quick: bool) -> dict:
    scene = B.benchmark_scene("container", quick=quick)
    h = B.verlet_step_scale(scene)
    ref = B.make_reference(scene)
    rows = []
    for f in np.geomspace(0.05, 8.0, 9 if quick else 17):
        tr = run(scene, "verlet", dt=float(f * h))
        r = record(tr, err=B.displacement_error(tr, ref), unc=ref.uncertainty)
        r["dt_over_scale"] = float(f)
        rows.append(r)
    ok = [r["dt_over_scale"] for r in rows if r["class"] != "failed"]
    return {"step_scale": h, "rows": rows, "largest_stable_factor": max(ok) if ok else math.nan}


def case_stiff(quick: bool, budget: int) -> dict:
    ratios = (1e1, 1e2, 1e3, 1e4)
    methods = [m for m in ("dp5", "RK45", "DOP853", "cvode-adams", "LSODA", "cvode-bdf", "Radau")
               if m in cn.available_methods()]
    rows = []
    for ratio in ratios:
        scene = stiff_scene(ratio, quick)
        for m in methods:
            r = record(run(scene, m, rtol=1e-3))
            rb = run(scene, m, rtol=1e-3, max_num_steps=budget)
            r.update(ratio=ratio, budget_class=record(rb)["class"], budget_message=rb.stats.message)
            rows.append(r)
    return {"ratios": ratios, "methods": methods, "rows": rows, "budget": budget}


def case_loose(quick: bool) -> dict:
    scene = B.benchmark_scene("container", quick=quick)
    ref = B.make_reference(scene)
    last = int(scene.bead_labels[-1])
    ref_tr = cn.solve(scene, ref.methods[0], rtol=1e-12)
    t_ref = ref_tr.arrival_time(last)
    rows = []
    methods = [m for m in cn.available_methods() if cn.solvers.get_method(m).adaptive]
    for m in methods:
        for rtol in (1e-1, 3e-2, 1e-2, 1e-3, 1e-4, 1e-6):
            tr = run(scene, m, rtol=rtol)
            err = B.displacement_error(tr, ref)
            r = record(tr, rtol, err, ref.uncertainty)
            r.update(rtol=rtol, wave_speed_error=(abs(tr.arrival_time(last) - t_ref) / (t_ref - scene.t_start)
                                                  if tr.stats.success else math.nan))
            rows.append(r)
    return {"methods": methods, "rows": rows, "arrival_time_ref": t_ref}


def damping_scene(quick: bool) -> cn.Scene:
    chain = cn.Chain.uniform(5, 4e-3, left_wall="same", right_wall="same", static_force=10.0)
    return cn.Scene(chain, impact_velocity=0.2, t_end=5e-3 if quick else 2e-2, n_out=201)


def case_damping(quick: bool) -> dict:
    scene = damping_scene(quick)
    h = B.verlet_step_scale(scene)
    runs = {}
    for label, m, kw in (("cvode-bdf", "cvode-bdf", {"rtol": 1e-6}), ("cvode-adams", "cvode-adams", {"rtol": 1e-6}),
                         ("dp5", "dp5", {"rtol": 1e-6}), ("verlet dt=0.05 h", "verlet", {"dt": 0.05 * h})):
        if m not in cn.available_methods():
            continue
        tr = run(scene, m, **kw)
        e = (tr.energy - tr.energy[0]) / tr.energy[0]
        r = record(tr)
        n = e.size
        r.update(end_drift=float(e[-1]), half_drift=float(e[n // 2]),
                 growth=float(np.mean(np.abs(e[3 * n // 4:])) / max(np.mean(np.abs(e[n // 4:n // 2])), 1e-300)),
                 series=e.tolist())
        runs[label] = r
    return {"time": scene.times.tolist(), "runs": runs}


def case_out_of_steps(quick: bool) -> dict:
    scene = B.benchmark_scene("container", quick=quick)
    rows = []
    for m in ("cvode-adams", "cvode-bdf", "dp5", "DOP853"):
        if m not in cn.available_methods():
            continue
        for n in (100, 1000, 100_000):
            r = record(run(scene, m, rtol=1e-8, max_num_steps=n))
            r["max_num_steps"] = n
            rows.append(r)
    return {"rows": rows}


#: Time a wave takes to cross 20 steel beads of radius 4 mm struck at 0.2 m/s, s.
WALLS_TRAVERSE = 2.96e-4


def case_long_walls(quick: bool) -> dict:
    """Twenty beads between two walls for many traverses: does Verlet suit long runs?

    Contacts open and close thousands of times. Each method's energy error and its
    trajectory error against a dp5 rtol-1e-12 reference are measured up to 1, 3, 5, 10 and
    ``n`` traverses, with the two references' own disagreement and the horizon of
    :func:`chainode.perturbation_growth` beside them.
    """
    n_tr = 12 if quick else 50
    chain = cn.Chain.uniform(20, left_wall="same", right_wall="same")
    scene = cn.Scene(chain, impact_velocity=0.2, t_end=n_tr * WALLS_TRAVERSE, n_out=n_tr * 20 + 1)
    marks = [k for k in (1, 3, 5, 10, n_tr) if k <= n_tr]
    ref = cn.solve(scene, "dp5", rtol=1e-12, energy_bound=None)
    ref2 = cn.solve(scene, "DOP853", rtol=1e-12, energy_bound=None)
    X = float(np.max(np.abs(ref.displacement)))

    def upto(tr, k, what="error"):
        m = scene.times <= k * WALLS_TRAVERSE + 1e-15
        if what == "energy":
            e = tr.energy
            return float(np.max(np.abs(e[m] - e[0])) / abs(e[0]))
        return float(np.max(np.abs(tr.displacement[m] - ref.displacement[m])) / X)

    growth = cn.perturbation_growth(scene.with_(t_end=min(10, n_tr) * WALLS_TRAVERSE, n_out=201), rtol=1e-6)
    out = {"traverses": marks, "reference_disagreement": [upto(ref2, k) for k in marks],
           "horizon_1e-6": growth.horizon(1e-6) / WALLS_TRAVERSE,
           "horizon_1e-9": growth.horizon(1e-9) / WALLS_TRAVERSE,
           "growth_10": growth.max_growth, "runs": {}}
    dt0 = cn.solvers.compiled.default_verlet_step(scene)
    for label, method, kw in (("verlet default dt", "verlet", {}), ("verlet dt/5", "verlet", {"dt": dt0 / 5}),
                              ("dp5 rtol 1e-6", "dp5", {"rtol": 1e-6}), ("dp5 rtol 1e-9", "dp5", {"rtol": 1e-9}),
                              ("cvode-adams rtol 1e-6", "cvode-adams", {"rtol": 1e-6})):
        t = time.perf_counter()
        tr = cn.solve(scene, method, energy_bound=None, raise_on_failure=False, **kw)
        wall = time.perf_counter() - t
        out["runs"][label] = {"wall_time": wall, "nrhs": tr.stats.nrhs,
                              "energy": [upto(tr, k, "energy") for k in marks],
                              "error": [upto(tr, k) for k in marks]}
    return out


def case_stiff_density(quick: bool) -> dict:
    """Stiff chains whose masses follow from steel's density, excited and not.

    ``excited``: the benchmark's stiff chain with the light beads' masses those of steel
    spheres of radius 0.4 mm (1000 times lighter than the 4 mm ones), struck at 0.2 m/s:
    the impact excites the light beads' fast modes. ``unexcited``: the same beads without
    precompression, pushed by a heavy, soft striker (100 heavy masses, a contact 1e-3 times
    as stiff, 0.02 m/s) so that the load rises over many fast periods and the fast modes
    follow it adiabatically. Steps and time of explicit and implicit methods at rtol 1e-6.
    """
    base = B.benchmark_scene("stiff", quick=quick)
    ch = base.chain
    steel = cn.Chain.from_beads(ch.radius, cn.STEEL, static_force=ch.static_force)
    excited = base.with_(chain=steel)
    free = cn.Chain.from_beads(ch.radius, cn.STEEL)
    striker = cn.Striker(radius=4e-3 * 100 ** (1 / 3), velocity=0.02, k=1e-3 * float(steel.k.max()))
    unexcited = cn.Scene(free, striker=striker, t_end=base.t_end, n_out=base.times.size)
    out = {"mass_ratio": float(steel.mass.max() / steel.mass.min())}
    for name, scene in (("excited", excited), ("unexcited", unexcited)):
        ref = cn.solve(scene, "dp5", rtol=1e-11, energy_bound=None)
        rows = {}
        for method in ("dp5", "DOP853", "cvode-adams", "cvode-bdf", "Radau", "LSODA"):
            if method not in cn.available_methods():
                continue
            t = time.perf_counter()
            tr = cn.solve(scene, method, rtol=1e-6, energy_bound=None, raise_on_failure=False)
            wall = time.perf_counter() - t
            err = (float(np.max(np.abs(tr.displacement - ref.displacement)) / np.max(np.abs(ref.displacement)))
                   if tr.stats.success else math.nan)
            rows[method] = {"nsteps": tr.stats.nsteps, "nrhs": tr.stats.nrhs, "wall_time": wall, "error": err,
                            "success": bool(tr.stats.success)}
        out[name] = rows
    return out


# --------------------------------------------------------------------------- charts
def charts(res: dict, out: str) -> list[str]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    paths = []
    mark = {"ok": ("o", None), "silently wrong": ("X", "red"), "failed": ("v", "k")}

    fig, ax = plt.subplots(figsize=(6.4, 4.4))
    rows = res["verlet"]["rows"]
    for cls, (mk, ec) in mark.items():
        sel = [r for r in rows if r["class"] == cls]
        y = [r["energy_error"] if cls != "failed" else 1.0 for r in sel]
        ax.plot([r["dt_over_scale"] for r in sel], y, mk, mec=ec, label=cls, ms=7)
    ax.axvline(1.0, color="0.5", ls=":", label="2/ω estimate")
    ax.set(xscale="log", yscale="log", xlabel="dt / (2/ω_max estimate)", ylabel="energy error (failed: at 1)",
           title="velocity Verlet near its step limit (container)")
    ax.legend(fontsize=8)
    fig.tight_layout()
    paths.append(os.path.join(out, "stability_verlet.png"))
    save_figure(fig, paths[-1])

    fig, ax = plt.subplots(figsize=(6.4, 4.4))
    st = res["stiff"]
    for m in st["methods"]:
        sel = [r for r in st["rows"] if r["method"] == m]
        ax.plot([r["ratio"] for r in sel], [r["nsteps"] for r in sel], "o-", label=m)
        for r in sel:
            if r["class"] == "silently wrong":
                ax.plot(r["ratio"], r["nsteps"], "X", color="none", mec="red", ms=9)
    r0 = st["ratios"]
    ax.plot(r0, [30 * (x / r0[0]) ** 0.5 for x in r0], "k--", lw=0.8, label="∝ (mass ratio)^1/2")
    ax.axhline(st["budget"], color="0.5", ls=":", label=f"step budget {st['budget']}")
    ax.set(xscale="log", yscale="log", xlabel="heavy / light mass ratio", ylabel="accepted steps (rtol 1e-3)",
           title="stiff chain: steps against mass ratio")
    ax.legend(fontsize=7, ncol=2)
    fig.tight_layout()
    paths.append(os.path.join(out, "stability_stiff.png"))
    save_figure(fig, paths[-1])

    fig, axs = plt.subplots(1, 2, figsize=(10, 4.2))
    lo = res["loose"]
    for m in lo["methods"]:
        sel = [r for r in lo["rows"] if r["method"] == m]
        (ln,) = axs[0].plot([r["rtol"] for r in sel], [r["energy_error"] for r in sel], "o-", label=m, ms=4)
        axs[1].plot([r["rtol"] for r in sel], [r["wave_speed_error"] for r in sel], "o-", ms=4, color=ln.get_color())
        for r in sel:
            if r["class"] == "silently wrong":
                axs[0].plot(r["rtol"], r["energy_error"], "X", color="none", mec="red", ms=8)
    axs[0].axhline(1e-3, color="0.5", ls=":", label="energy_bound")
    axs[0].set(xscale="log", yscale="log", xlabel="rtol", ylabel="energy error", title="loose tolerances: energy")
    axs[1].set(xscale="log", yscale="log", xlabel="rtol", ylabel="relative arrival-time error, last bead",
               title="loose tolerances: wave speed")
    axs[0].legend(fontsize=7, ncol=2)
    fig.tight_layout()
    paths.append(os.path.join(out, "stability_loose.png"))
    save_figure(fig, paths[-1])

    fig, ax = plt.subplots(figsize=(6.4, 4.4))
    t = np.array(res["damping"]["time"])
    for label, r in res["damping"]["runs"].items():
        ax.plot(t, r["series"], lw=1, label=label)
    ax.axhline(0, color="k", lw=0.5)
    ax.set(xlabel="time (s)", ylabel="(E(t) − E(0)) / E(0)", title="long run, closed precompressed chain (rtol 1e-6)")
    ax.legend(fontsize=8)
    fig.tight_layout()
    paths.append(os.path.join(out, "stability_damping.png"))
    save_figure(fig, paths[-1])
    return paths


def failure_map(res: dict) -> str:
    L = ["# Failure map", "", "| case | method | setting | class | detail |", "|---|---|---|---|---|"]
    v = res["verlet"]
    for r in v["rows"]:
        detail = r["message"][:90] if r["class"] == "failed" else f"energy error {r['energy_error']:.1e}"
        L.append(f"| Verlet step limit | verlet | dt = {r['dt_over_scale']:.3g} × {v['step_scale']:.3g} s | "
                 f"{r['class']} | {detail} |")
    for r in res["stiff"]["rows"]:
        L.append(f"| stiff chain, mass ratio {r['ratio']:.0e} | {r['method']} | rtol 1e-3 | {r['class']} | "
                 f"{r['nsteps']} steps, {r['nrhs']} RHS; budget {res['stiff']['budget']}: {r['budget_class']} |")
    for r in res["loose"]["rows"]:
        L.append(f"| loose tolerance | {r['method']} | rtol {r['rtol']:.0e} | {r['class']} | energy error "
                 f"{r['energy_error']:.1e}, wave-speed error {r['wave_speed_error']:.1e}, displacement error "
                 f"{r['error']:.1e} |")
    for label, r in res["damping"]["runs"].items():
        L.append(f"| long run (damping) | {label} | | {r['class']} | energy change at the end {r['end_drift']:+.2e}, "
                 f"at half time {r['half_drift']:+.2e} |")
    for r in res["out_of_steps"]["rows"]:
        L.append(f"| out of steps | {r['method']} | max_num_steps {r['max_num_steps']} | {r['class']} | "
                 f"{r['message'][:100]} |")
    return "\n".join(L) + "\n"


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--out", default="results/stability")
    ap.add_argument("--budget", type=int, default=1000, help="step budget of the stiff case")
    add_docs_option(ap, "wp_stability_")
    args = ap.parse_args(argv)
    check_docs_option(ap, args)
    os.makedirs(args.out, exist_ok=True)
    t0 = time.perf_counter()
    res = {}
    for name, fn in (("verlet", lambda: case_verlet(args.quick)),
                     ("stiff", lambda: case_stiff(args.quick, args.budget)),
                     ("loose", lambda: case_loose(args.quick)), ("damping", lambda: case_damping(args.quick)),
                     ("out_of_steps", lambda: case_out_of_steps(args.quick)),
                     ("long_walls", lambda: case_long_walls(args.quick)),
                     ("stiff_density", lambda: case_stiff_density(args.quick))):
        t = time.perf_counter()
        res[name] = fn()
        print(f"{name}: {time.perf_counter() - t:.1f} s")
    paths = charts(res, args.out)
    fm = failure_map(res)
    write_text(os.path.join(args.out, "stability.md"), fm)
    write_json(os.path.join(args.out, "stability.json"), res, default=float, indent=None, sort_keys=False)
    docs_copy(args, paths, "wp_")
    print(fm)
    print(f"Verlet: largest stable step {res['verlet']['largest_stable_factor']:.3g} × the 2/ω estimate")
    for label, r in res["damping"]["runs"].items():
        print(f"damping {label}: end {r['end_drift']:+.2e}, half {r['half_drift']:+.2e}")
    lw = res["long_walls"]
    print(f"long walls run: traverses {lw['traverses']}; references disagree {lw['reference_disagreement']}; "
          f"horizon (1 %) of rtol 1e-6: {lw['horizon_1e-6']:.3g} traverses, of 1e-9: {lw['horizon_1e-9']:.3g}")
    for label, r in lw["runs"].items():
        print(f"  {label:<24} {r['wall_time']:.3g} s  energy {' '.join(f'{x:.1e}' for x in r['energy'])}  "
              f"error {' '.join(f'{x:.1e}' for x in r['error'])}")
    sd = res["stiff_density"]
    print(f"stiff chain, steel density (mass ratio {sd['mass_ratio']:.0f}), rtol 1e-6:")
    for case in ("excited", "unexcited"):
        print(f"  {case}: " + ", ".join(f"{m} {r['nsteps']} steps {r['wall_time']:.3g} s err {r['error']:.1e}"
                                        for m, r in sd[case].items()))
    print(f"total {time.perf_counter() - t0:.1f} s; outputs in {args.out}")
    return res


if __name__ == "__main__":
    main()
