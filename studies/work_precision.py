"""Work–precision study: every chainode method on four scenes, and two baselines.

For each scene (:func:`chainode.benchmark.benchmark_scene`: the granular container, a
precompressed chain against a wall, a stiff chain of heavy and light beads, a
1000-bead uniform chain) every registered method runs over its tolerance grid (velocity
Verlet over step sizes) with :func:`chainode.benchmark.work_precision`: one untimed
solve for errors and statistics, a warm-up, then several timed runs (median and
spread). Errors are against a reference made by two independent methods at rtol 1e-13,
whose disagreement is printed.

On the reference scene (the container) two "user scripts" run side by side with
chainode in the same process:

- scipy ``solve_ivp(method="DOP853")`` on a plain vectorised numpy right-hand side
  (the one of ``studies/_shared.py``, checked against the kernel);
- scikit-sundae CVODE (Adams, dense linear solver) on the same numpy RHS.

The study prints the time to error 1e-4 of the fastest chainode method against the
first, and of chainode's ``cvode-adams`` against the second.

Outputs (``--out``, default ``results/work_precision``): one netCDF file per scene
(method × tolerance), PNG charts (error against time, against RHS calls, achieved
against requested tolerance, energy error over time), a markdown table; with
``--docs`` the container's charts are also copied to ``docs/_static/wp_*.png``.

Run: ``python studies/work_precision.py [--quick] [--scenes container stiff] [--repeats 3]``.
"""

from __future__ import annotations

import argparse
import math
import os
import statistics
import time
import warnings

import numpy as np
from _shared import add_docs_option, check_docs_option, check_numpy_rhs, docs_copy, numpy_rhs_factory
from scipy.integrate import solve_ivp

import chainode as cn
from chainode import benchmark as B
from chainode.files import write_json, write_text
from chainode.solvers import resolve_atol

TARGET = 1e-4

#: Tolerance grids: the full grid for fast methods, shorter ones where a run costs seconds.
FULL = (1e-3, 1e-4, 1e-5, 1e-6, 1e-7, 1e-8, 1e-9, 1e-10)
SHORT = (1e-3, 1e-4, 1e-5, 1e-6)


def scene_settings(name: str, scene: cn.Scene, quick: bool) -> dict:
    """Per-method grids for one scene (slow methods get fewer, looser tolerances).

    scipy's methods step in Python: their tight tolerances cost seconds per run, Radau's
    (an implicit method with a sparse LU per step) tens of seconds.
    """
    h = B.verlet_step_scale(scene)
    verlet = tuple(f * h for f in ((0.5, 0.1, 0.02) if quick else B.DEFAULT_DT_FRACTIONS))
    if quick:
        full, scipy_grid, radau = (1e-3, 1e-5, 1e-7, 1e-9), (1e-3, 1e-5, 1e-7), (1e-3, 1e-5)
    elif name == "long":
        full, scipy_grid, radau = FULL[:-1], SHORT[:-1], (1e-3,)
    else:
        full, scipy_grid, radau = FULL, FULL, SHORT[:3]
    out = {}
    for m in B.integrators():  # not the reduced models: they take neither a tolerance nor a step
        info = cn.solvers.get_method(m)
        if not info.adaptive:
            out[m] = verlet
        elif m == "Radau":
            out[m] = radau
        elif info.backend == "scipy":
            out[m] = scipy_grid
        else:
            out[m] = full
    return out


# ----------------------------------------------------------------------- baselines
def _timed(fn, repeats: int, warmup: int = 1) -> tuple[float, float, float]:
    for _ in range(warmup):
        fn()
    ts = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
    return min(ts), statistics.median(ts), max(ts)


def baseline_curves(scene: cn.Scene, ref: B.Reference, rtols, repeats: int) -> dict:
    """Error and median time of the two user scripts over ``rtols``."""
    import sksundae as sun

    chain = scene.chain
    M = chain.n_beads
    f_np = numpy_rhs_factory(chain)
    diff = check_numpy_rhs(chain, f_np)
    print(f"  numpy RHS against the kernel: max relative difference {diff:.2e}")
    y0i = scene.initial_state()
    y0 = np.concatenate([y0i[0::2], y0i[1::2]])
    tspan = np.asarray(scene.times)

    def split_atol(rtol):
        a = resolve_atol(scene, rtol, None)  # the same absolute tolerances as chainode's
        return np.concatenate([a[0::2], a[1::2]])

    def dop853(rtol):
        sol = solve_ivp(
            f_np, (scene.t_start, scene.t_end), y0, method="DOP853", t_eval=tspan, rtol=rtol, atol=split_atol(rtol)
        )
        return sol.y[:M].T if sol.success else None

    def rhsfn(t, y, yp):
        yp[:] = f_np(t, y)

    def sundae(rtol):
        solver = sun.cvode.CVODE(
            rhsfn, method="Adams", linsolver="dense", rtol=rtol, atol=split_atol(rtol), max_num_steps=100_000
        )
        sol = solver.solve(tspan, y0)
        return sol.y[:, :M] if sol.success else None

    out = {}
    for label, run in (("scipy DOP853 + numpy RHS", dop853), ("scikit-sundae dense + numpy RHS", sundae)):
        errs, meds = [], []
        for rtol in rtols:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                x = run(rtol)
                if x is None:
                    errs.append(math.nan)
                    meds.append(math.nan)
                    continue
                err = float(np.max(np.abs(x - ref.displacement)) / ref.scale)
                med = _timed(lambda run=run, rtol=rtol: run(rtol), repeats)[1]
            errs.append(err)
            meds.append(med)
            print(f"  {label:>32} rtol={rtol:.0e}  t={med:.3g} s  err={err:.2e}")
        i = B.safe_index(errs, TARGET)
        out[label] = {
            "rtol": list(rtols),
            "error": errs,
            "time": meds,
            "time_to_target": B.time_to_error(errs, meds, TARGET),
            "safe_rtol": math.nan if i is None else rtols[i],
            "safe_time": math.nan if i is None else meds[i],
        }
    return out


def time_to_error_markdown(safe: dict, baselines: dict | None = None) -> str:
    """The time-to-error table of one scene: best and safe setting, and both against ``dp5``'s safe time."""

    def g(x, fmt=".2g"):
        return "—" if not (isinstance(x, float) and math.isfinite(x)) else format(x, fmt)

    rows = [(m, r["best_time"], r["best_setting"], r["safe_time"], r["safe_setting"]) for m, r in safe.items()]
    for label, b in (baselines or {}).items():
        rows.append((label, b["time_to_target"], math.nan, b["safe_time"], b["safe_rtol"]))
    ref = safe.get("dp5", {}).get("safe_time", math.nan)
    rows.sort(key=lambda r: (not math.isfinite(r[3]), r[3] if math.isfinite(r[3]) else r[1]))
    lines = [
        f"| method | best time to {TARGET:g} (s) | best setting | safe time (s) | safe setting | safe / dp5 safe |",
        "|---|---|---|---|---|---|",
    ]
    for m, bt, bs, st, ss in rows:
        ratio = st / ref if math.isfinite(st) and math.isfinite(ref) else math.nan
        lines.append(f"| {m} | {g(bt)} | {g(bs, '.3g')} | {g(st)} | {g(ss, '.3g')} | {g(ratio)} |")
    return "\n".join(lines) + "\n"


# ----------------------------------------------------------------------------- main
def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="small scenes and short grids (about a minute)")
    ap.add_argument("--scenes", nargs="+", default=list(B.BENCHMARK_SCENES), choices=B.BENCHMARK_SCENES)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--out", default="results/work_precision")
    add_docs_option(ap, "wp_container_")
    ap.add_argument("--no-baselines", action="store_true")
    args = ap.parse_args(argv)
    check_docs_option(ap, args)
    os.makedirs(args.out, exist_ok=True)
    summary: dict = {"target_error": TARGET, "scenes": {}}
    t_all = time.perf_counter()
    tables = []
    for name in args.scenes:
        scene = B.benchmark_scene(name, quick=args.quick)
        print(f"\n== {name}: {scene.model_chain.n_beads} beads, T = {scene.t_end:.4g} s, {scene.times.size} outputs")
        t0 = time.perf_counter()
        ref = B.make_reference(scene)
        print(
            f"  reference {ref.methods} at rtol {ref.rtol:g}: uncertainty {ref.uncertainty:.2e} ({ref.wall_time:.2f} s)"
        )
        ds = B.work_precision(
            scene,
            settings=scene_settings(name, scene, args.quick),
            repeats=args.repeats,
            reference=ref,
            name=name,
            progress=lambda s: print("  " + s),
        )
        B.save_benchmark(ds, os.path.join(args.out, f"wp_{name}.nc"))
        paths = B.plot_work_precision(ds, os.path.join(args.out, f"wp_{name}"))
        table = B.markdown_table(ds)
        tte = B.time_to_error_table(ds, TARGET)
        safe = B.time_to_error_summary(ds, TARGET)
        comp = {str(m): float(c) for m, c in zip(ds["method"].values, ds["compile_time"].values)}
        horizon = cn.perturbation_growth(scene, rtol=1e-6)
        summary["scenes"][name] = {
            "reference_uncertainty": ref.uncertainty,
            "time_to_target": tte,
            "time_to_target_best_and_safe": safe,
            "compile_time": comp,
            "max_growth": horizon.max_growth,
            "horizon_rtol_1e-8": horizon.horizon(1e-8),
            "wall_time": time.perf_counter() - t0,
        }
        print(f"  time to error {TARGET:g} (s): " + ", ".join(f"{m} {t:.3g}" for m, t in tte.items()))
        print(f"  time to error {TARGET:g}, best and safe tolerance:")
        for m, r in safe.items():
            print(
                f"    {m:>12}: best {r['best_time']:.3g} s (setting {r['best_setting']:.3g}), "
                f"safe {r['safe_time']:.3g} s (setting {r['safe_setting']:.3g})"
            )
        print(
            f"  perturbation growth over the window: max {horizon.max_growth:.3g}; an error of 1e-8 at the "
            f"impact reaches 1 % at t = {horizon.horizon(1e-8):.4g} s (window end {scene.t_end:.4g} s)"
        )
        print("  compile/first-call overhead (s): " + ", ".join(f"{m} {t:.2g}" for m, t in comp.items()))
        if args.docs and name == "container" and not args.quick:
            docs_copy(args, paths, "")
        if name == "container" and not args.no_baselines:
            base = baseline_curves(scene, ref, FULL[1:] if not args.quick else (1e-3, 1e-5, 1e-7, 1e-9), args.repeats)
            summary["baselines"] = base
            fastest = min((t, m) for m, t in tte.items() if math.isfinite(t))
            t_dop = base["scipy DOP853 + numpy RHS"]["time_to_target"]
            t_sun = base["scikit-sundae dense + numpy RHS"]["time_to_target"]
            t_cv = tte.get("cvode-adams", math.nan)
            summary["ratios"] = {
                "fastest_method": fastest[1],
                "dop853_numpy_over_fastest": t_dop / fastest[0],
                "sundae_dense_over_cvode_adams": t_sun / t_cv,
            }
            print(f"\n  time to error {TARGET:g} on the reference scene:")
            print(f"    fastest chainode method {fastest[1]}: {fastest[0]:.3g} s")
            print(f"    scipy DOP853 + numpy RHS: {t_dop:.3g} s  -> ratio {t_dop / fastest[0]:.1f}x (target >= 20x)")
            print(
                f"    chainode cvode-adams: {t_cv:.3g} s; scikit-sundae dense + numpy RHS: {t_sun:.3g} s "
                f"-> ratio {t_sun / t_cv:.1f}x (target >= 4x)"
            )
            s_dp5 = safe.get("dp5", {}).get("safe_time", math.nan)
            s_dop = base["scipy DOP853 + numpy RHS"]["safe_time"]
            s_sun, s_cv = (
                base["scikit-sundae dense + numpy RHS"]["safe_time"],
                safe.get("cvode-adams", {}).get("safe_time", math.nan),
            )
            summary["ratios"].update(
                {"dop853_numpy_over_dp5_safe": s_dop / s_dp5, "sundae_dense_over_cvode_adams_safe": s_sun / s_cv}
            )
            print(
                f"    at the safe tolerances: scipy DOP853 + numpy RHS {s_dop:.3g} s / dp5 {s_dp5:.3g} s = "
                f"{s_dop / s_dp5:.1f}x; scikit-sundae {s_sun:.3g} s / cvode-adams {s_cv:.3g} s = "
                f"{s_sun / s_cv:.1f}x"
            )
        tt_md = time_to_error_markdown(safe, summary.get("baselines") if name == "container" else None)
        print(tt_md)
        tables.append(
            f"## {name}\n\nreference: {' + '.join(ref.methods)} at rtol {ref.rtol:g}, "
            f"uncertainty {ref.uncertainty:.2e}\n\n### time to error {TARGET:g}\n\n{tt_md}\n"
            f"### every run\n\n{table}"
        )
    write_text(
        os.path.join(args.out, "work_precision.md"),
        f"# Work–precision tables\n\ntarget error {TARGET:g}; times are medians of "
        f"{args.repeats} warm runs, in s\n\n" + "\n".join(tables),
    )
    summary["total_wall_time"] = time.perf_counter() - t_all
    write_json(os.path.join(args.out, "summary.json"), summary, indent=1, sort_keys=False, default=float)
    print(f"\ntotal {summary['total_wall_time']:.1f} s; outputs in {args.out}")
    return summary


if __name__ == "__main__":
    main()
