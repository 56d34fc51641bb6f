"""What symmetry saves a sweep: the same sweep with and without it, side by side in one run.

Three sweeps of the granular container (``Chain.container()``: 20 x 4 mm, 100 x 2 mm, 20 x 4 mm
steel beads), ``dp5`` at rtol 1e-12, 201 output times of beads 1, 20, 28, 120 and 140:

- **unloaded**: bead 1 struck at ``lam * 0.2 m/s`` for ``lam`` log-spaced in [1, 8], the
  window of 2 program time units shrunk by ``lam^(-1/5)`` (``studies/sweep_container_lambda.toml``
  with more points and a tighter tolerance);
- **loaded** (``right_wall = 'same'``): a sweep over the impact velocity and the static force
  along the similarity line of the precompressed chain, ``lam * 0.2`` m/s and
  ``F0 = 1 N · lam^(2p/(p+1))`` (static overlaps then scale as ``lam^(2/(p+1))``), the window
  shrunk as above;
- **loaded_v0**: the same line as a sweep over ``(v0, F0)`` with one physical window of 2
  program time units for every point, so the representative (the fastest point) is solved
  at the union of the others' output times mapped onto its clock: ~201 per point, each one
  recorded (and its energy computed), which is what this row costs.

Each sweep runs with symmetry (one representative solved, the other points rescaled;
``verify = 0``, and once more with the default ``verify`` fraction) a few times, median wall
time; and without symmetry on an evenly spread subset of its points (``--direct`` points,
default 40), whose wall time per point, times the number of points, is the direct sweep's time
*extrapolated* (running all 1000 points directly takes minutes on a shared machine; ``--direct
1000`` runs them all). Both runs use the same executor (a pool of ``--workers`` processes),
block size and output files; the direct points are compared with their rescaled twins
(``max |x_sym − x_direct| / max |x_direct|`` over displacements and velocities), and that
disagreement with the solver's own error (dp5 against DOP853, both at rtol 1e-12, on three of
them). Writes ``symmetric_sweeps.nc`` and ``symmetric_sweeps.txt`` (the table printed) to ``--out``.

Usage::

    python studies/symmetric_sweeps.py              # 1000 points per sweep, 40 of them solved directly
    python studies/symmetric_sweeps.py --quick      # 60 points, 6 direct, one repeat
"""

from __future__ import annotations

import argparse
import shutil
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import xarray as xr
from _shared import T_END, V0, write_summary

import chainode as cn
from chainode.sweeps import SweepSpec, open_sweep, sweep
from chainode.sweeps.symmetry import DEFAULT_VERIFY

P = 1.5
RTOL = 1e-12
BEADS = [1, 20, 28, 120, 140]
#: Static force of the loaded chain at lam = 1, N (δ0/δ_dyn ≈ 0.12 at 0.2 m/s; see chainode.loading_ratio).
F0 = 1.0


def base(**more) -> dict:
    return {"chain": "container", "v0": V0, "t_end": cn.PROGRAM_UNITS.to_si(T_END, "time"), "n_out": 201,
            "beads": BEADS, "method": "dp5", "rtol": RTOL, **more}


def lams(n: int) -> np.ndarray:
    return np.geomspace(1.0, 8.0, n)


def unloaded(lam_values, block_size: int, **kw) -> SweepSpec:
    return SweepSpec(base=base(scale_time=True), points=[{"lam": float(x)} for x in lam_values],
                     block_size=block_size, title="symmetric sweeps: unloaded container", **kw)


def loaded(lam_values, block_size: int, **kw) -> SweepSpec:
    points = [{"lam": float(x), "static_force": F0 * float(x) ** (2 * P / (P + 1))} for x in lam_values]
    return SweepSpec(base=base(right_wall="same", scale_time=True), points=points, block_size=block_size,
                     title="symmetric sweeps: loaded container along its similarity line", **kw)


def loaded_v0(lam_values, block_size: int, **kw) -> SweepSpec:
    points = [{"v0": V0 * float(x), "static_force": F0 * float(x) ** (2 * P / (P + 1))} for x in lam_values]
    return SweepSpec(base=base(right_wall="same"), points=points, block_size=block_size,
                     title="symmetric sweeps: loaded container along its similarity line, one window", **kw)


def timed(spec: SweepSpec, folder: Path, workers: int):
    shutil.rmtree(folder, ignore_errors=True)
    t = time.perf_counter()
    r = sweep(spec, folder, workers=workers, progress=False)
    elapsed = time.perf_counter() - t
    if not r.complete or r.failed:
        raise RuntimeError(f"symmetric_sweeps: the sweep did not finish cleanly ({r})")
    return elapsed, r


def disagreement(a: xr.Dataset, b: xr.Dataset, q: str) -> np.ndarray:
    """Per point: max |a − b| / max |b| of quantity ``q``."""
    x, y = a[q].values, b[q].values
    return np.max(np.abs(x - y), axis=(1, 2)) / np.max(np.abs(y), axis=(1, 2))


def solver_error(spec: SweepSpec, indices) -> tuple[float, float]:
    """max over the points of |dp5 − DOP853| / max |DOP853| (both at RTOL) of displacements and of velocities."""
    from chainode.params import scene_from_params

    worst = {"displacement": 0.0, "velocity": 0.0}
    for i in indices:
        scene = scene_from_params(spec.point_params(int(i)))
        a = cn.solve(scene, method="dp5", rtol=RTOL)
        b = cn.solve(scene, method="DOP853", rtol=RTOL)
        for q in worst:
            x, y = getattr(a, q), getattr(b, q)
            worst[q] = max(worst[q], float(np.max(np.abs(x - y)) / np.max(np.abs(y))))
    return worst["displacement"], worst["velocity"]


def measure(name: str, make, n: int, n_direct: int, repeats: int, workers: int, block_size: int, tmp: Path) -> dict:
    values = lams(n)
    spec = make(values, block_size, verify=0.0)
    sym_times = []
    for k in range(repeats):
        t, r = timed(spec, tmp / f"{name}_sym{k}", workers)
        sym_times.append(t)
        if k:
            shutil.rmtree(tmp / f"{name}_sym{k}")
    t_verify, rv = timed(make(values, block_size, verify=DEFAULT_VERIFY), tmp / f"{name}_verify", workers)
    pick = np.unique(np.round(np.linspace(0, n - 1, min(n_direct, n))).astype(int))
    direct_spec = make(values[pick], block_size, use_symmetry=False)
    t_direct, rd = timed(direct_spec, tmp / f"{name}_direct", workers)
    sym = open_sweep(tmp / f"{name}_sym0").isel(point=pick)
    direct = open_sweep(tmp / f"{name}_direct")
    gap = disagreement(sym, direct, "displacement")
    early = direct.time.values <= cn.PROGRAM_UNITS.to_si(1.5, "time")
    gap_early = disagreement(sym.isel(time=early), direct.isel(time=early), "displacement")
    gap_v = disagreement(sym, direct, "velocity")
    err, err_v = solver_error(direct_spec, [0, len(pick) // 2, len(pick) - 1])
    per_point = t_direct / len(pick)
    t_sym = statistics.median(sym_times)
    return {"sweep": name, "n_points": n, "n_direct": len(pick), "t_sym": t_sym, "t_sym_min": min(sym_times),
            "t_verify": t_verify, "n_verified": rv.verified, "verify_residual": rv.verify_residual,
            "t_direct_subset": t_direct, "t_direct": per_point * n, "extrapolated": len(pick) < n,
            "speedup": per_point * n / t_sym, "speedup_verify": per_point * n / t_verify,
            "solved": r.solved, "rescaled": r.rescaled, "gap_max": float(np.max(gap)),
            "gap_median": float(np.median(gap)), "solver_error": err, "gap_velocity": float(np.max(gap_v)),
            "solver_error_velocity": err_v, "flagged": rv.flagged, "gap_early": float(np.max(gap_early)),
            "gap_tighter": tighter(make, values)}


def tighter(make, values) -> float:
    """The displacement gap of three rescaled points against direct solves, all at rtol 1e-13."""
    from chainode.params import scene_from_params

    spec = make(values, 16)
    fastest = int(np.argmax(values))
    rep = cn.solve(scene_from_params(spec.point_params(fastest)), method="dp5", rtol=1e-13)
    worst = 0.0
    for i in (0, len(values) // 3, 2 * len(values) // 3):
        b = cn.solve(scene_from_params(spec.point_params(i)), method="dp5", rtol=1e-13)
        if spec.point_params(i).get("scale_time") or "lam" in spec.point_params(i):
            a = cn.rescale(rep, values[i] / values[fastest]).displacement
        else:   # one physical window: the fastest run at the times the slower one maps onto
            f = values[i] / values[fastest]
            scene = scene_from_params({**spec.point_params(fastest), "n_out": 2})
            mapped = rep.scene.t_start + f ** 0.2 * (b.time - b.scene.t_start)
            r2 = cn.solve(scene.with_(t_out=tuple(mapped), t_end=float(mapped[-1])), method="dp5", rtol=1e-13)
            a = r2.displacement * f ** 0.8
        worst = max(worst, float(np.max(np.abs(a - b.displacement)) / np.max(np.abs(b.displacement))))
    return worst


def report(rows: list[dict], workers: int, block_size: int) -> str:
    lines = [f"symmetric sweeps: container, dp5 rtol {RTOL:g}, 201 output times of beads {BEADS}; {workers} workers, "
             f"block_size {block_size}; wall times of whole sweeps (block files written), medians of the repeats",
             "sweep     points solved rescaled t_sym (s)  t_direct (s)                speed-up   with verify "
             "(checks, residual, flagged)",
             ]
    for w in rows:
        how = (f"{w['t_direct']:8.1f} (extrapolated from {w['n_direct']:3d})" if w["extrapolated"]
               else f"{w['t_direct']:8.1f} (all points)          ")
        lines.append(f"{w['sweep']:<9} {w['n_points']:6d} {w['solved']:6d} {w['rescaled']:8d} {w['t_sym']:9.2f}  "
                     f"{how} {w['speedup']:7.0f}x   {w['speedup_verify']:6.0f}x ({w['n_verified']}, "
                     f"{w['verify_residual']:.1e}, {w['flagged']})")
    lines.append("agreement of the rescaled points with direct solves (max over the direct points), beside the "
                 "solver's own error (dp5 against DOP853, 3 points):")
    lines.append("sweep     displacement: sym-direct (median)  solver  t<=1.5 pu  at rtol 1e-13   "
                 "velocity: sym-direct  solver")
    for w in rows:
        lines.append(f"{w['sweep']:<9} {w['gap_max']:20.1e} ({w['gap_median']:.1e})  {w['solver_error']:7.1e}  "
                     f"{w['gap_early']:9.1e}  {w['gap_tighter']:13.1e}   {w['gap_velocity']:18.1e}  "
                     f"{w['solver_error_velocity']:7.1e}")
    ok = all(w["gap_max"] <= 1e-8 for w in rows)
    ok_early = all(w["gap_early"] <= 1e-8 for w in rows)
    ok_tight = all(w["gap_tighter"] <= 1e-8 for w in rows)
    within = all(w["gap_max"] <= max(w["solver_error"], 1e-15) for w in rows)
    lines.append(f"rescaled displacements within the solver's own error: {'yes' if within else 'NO'}; within 1e-8 "
                 f"of max|x| at rtol 1e-12: {'yes' if ok else 'NO'} over the whole window, "
                 f"{'yes' if ok_early else 'NO'} up to t = 1.5 program units; at rtol 1e-13: "
                 f"{'yes' if ok_tight else 'NO'}")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="60 points per sweep, 6 direct, one repeat")
    ap.add_argument("--out", default="results/symmetric_sweeps", help="output folder")
    ap.add_argument("--points", type=int, default=None, help="points per sweep (default 1000; quick 60)")
    ap.add_argument("--direct", type=int, default=None, help="points solved directly (default 40; quick 6)")
    ap.add_argument("--repeats", type=int, default=None, help="repeats of the symmetric sweeps (default 3)")
    ap.add_argument("--workers", type=int, default=2, help="worker processes of both runs (default 2)")
    ap.add_argument("--block-size", type=int, default=250, help="points per block file (default 250)")
    args = ap.parse_args(argv)
    n = args.points or (60 if args.quick else 1000)
    n_direct = args.direct or (6 if args.quick else 40)
    repeats = args.repeats or (1 if args.quick else 3)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="symmetric_sweeps_") as d:
        tmp = Path(d)
        timed(unloaded(lams(4), args.block_size, verify=0.0), tmp / "warm", args.workers)   # imports, compiled code
        rows = [measure(name, make, n, n_direct, repeats, args.workers, args.block_size, tmp)
                for name, make in (("unloaded", unloaded), ("loaded", loaded), ("loaded_v0", loaded_v0))]
    text = report(rows, args.workers, args.block_size)
    ds = xr.Dataset({k: ("sweep", np.array([w[k] for w in rows])) for k in rows[0] if k != "sweep"},
                    coords={"sweep": ("sweep", np.array([w["sweep"] for w in rows], dtype=object))})
    for k in ds.data_vars:
        ds[k].attrs["long_name"] = k.replace("_", " ")
        if k.startswith("t_"):
            ds[k].attrs["units"] = "s"
    ds.attrs.update(title="chainode symmetric sweeps: with and without symmetry", rtol=RTOL, workers=args.workers,
                    block_size=args.block_size, comment="t_direct is extrapolated from n_direct points when "
                    "extrapolated = 1; speedup = t_direct / t_sym (verify = 0); speedup_verify with the default "
                    "verify fraction")
    ds["extrapolated"] = ds["extrapolated"].astype(np.int8)
    write_summary(ds, out / "symmetric_sweeps.nc")
    (out / "symmetric_sweeps.txt").write_text(text + "\n", encoding="utf-8")
    print(text)
    print(f"wrote symmetric_sweeps.nc and symmetric_sweeps.txt to {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
