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
``verify = 0``, and once more with the default ``verify`` fraction) a few times, half of them
before the direct sweep and half after it (the host's speed drifts over the direct sweep's half
minute), median wall time, with where it went (planning, solving, rescaling, writing the block files), on
the pool or in this process as the package's rule picks for a sweep of one task (the report says which).
Every sweep writes its block files at the package's default level
(:data:`chainode.encoding.SWEEP_COMPLEVEL`, 0: not compressed, Fletcher-32 checksums); the
symmetric sweep runs as many times more with ``complevel = 2`` (zlib and shuffle, the blocks of
earlier versions), alternating with the default's repeats, its speed-up reported against the same
direct time; one block file's write is timed at both levels. And without
symmetry on every point (``--direct N``: on N evenly spread points only, the direct sweep's
time then *extrapolated* from their time per point, which overstates it: the pool's start is
spread over fewer points). Both runs use the same executor (a pool of ``--workers``
processes), block size and output files; their CPU times (this process and its workers) are
compared too, a ratio that depends less on the machine's load than the wall times.

That rule's crossover is measured too (``--crossover``): the loaded sweep and the loaded_v0 sweep
of 1000 to 8000 points (4 to 32 blocks), each in this process (``workers = 1``) and on the pool
(its workers write the blocks; for loaded_v0 they also record the representative's union in
parts), alternating, wall and CPU time (a wall-time difference within 5 % is called a tie),
with the blocks' size and the union's length beside the package's thresholds
(:data:`chainode.sweeps.writer.PARALLEL_MIN_BYTES`, :data:`chainode.sweeps.worker.SPLIT_MIN_TIMES`).

The direct points are compared with their rescaled twins (``max |x_sym − x_direct| / max
|x_direct|`` of the displacements), and that disagreement with what the direct solve itself
can resolve:

- its *rounding floor*: the same point solved with ``v0`` one ulp higher and one ulp lower
  (at 8 of the points) moves by this much (the container's dynamics amplify every rounding error after
  t ≈ 1.5 program units), so no comparison with a direct solve can show agreement below it;
- its truncation error: dp5 against DOP853, both at rtol 1e-12;
- the same at rtol 1e-13 (three rescaled points against direct solves, and the floor at
  two), where 1e-8 of ``max |x|`` is above the floor.

Prints 'met' or 'NOT met' for each target with its reason. Writes ``symmetric_sweeps.nc``
and ``symmetric_sweeps.txt`` (the report printed) to ``--out``.

Usage::

    python studies/symmetric_sweeps.py                     # 1000 points per sweep, all of them also solved directly
    python studies/symmetric_sweeps.py --sweeps unloaded   # one of the three sweeps
    python studies/symmetric_sweeps.py --direct 40         # the direct time extrapolated from 40 points
    python studies/symmetric_sweeps.py --quick             # 60 points, all direct, one repeat
"""

from __future__ import annotations

import argparse
import contextlib
import os
import resource
import shutil
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import xarray as xr
from _shared import T_END, V0, load_average, write_summary

import chainode as cn
from chainode.params import scene_from_params, solver_settings
from chainode.sweeps import SweepSpec, open_sweep, sweep
from chainode.sweeps import worker as sweep_worker
from chainode.sweeps import writer as sweep_writer
from chainode.sweeps.run import _template_layout
from chainode.sweeps.symmetry import (
    DEFAULT_VERIFY,
    FLOOR_FACTOR,
    MAX_UNION_BYTES,
    floor_params,
    plan_groups,
    recorded_bytes,
)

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


def cpu_seconds() -> float:
    """CPU time (user + system, s) of this process and of its finished children (the sweeps' pool workers)."""
    me, kids = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return me.ru_utime + me.ru_stime + kids.ru_utime + kids.ru_stime


def timed(spec: SweepSpec, folder: Path, workers: int):
    """Run ``spec`` into ``folder``: (wall time s, CPU time s, SweepResult)."""
    shutil.rmtree(folder, ignore_errors=True)
    c, t = cpu_seconds(), time.perf_counter()
    r = sweep(spec, folder, workers=workers, progress=False)
    elapsed, cpu = time.perf_counter() - t, cpu_seconds() - c
    if not r.complete or r.failed:
        raise RuntimeError(f"symmetric_sweeps: the sweep did not finish cleanly ({r})")
    return elapsed, cpu, r


def disagreement(a: xr.Dataset, b: xr.Dataset, q: str) -> np.ndarray:
    """Per point: max |a − b| / max |b| of quantity ``q``."""
    x, y = a[q].values, b[q].values
    return np.max(np.abs(x - y), axis=(1, 2)) / np.max(np.abs(y), axis=(1, 2))


def direct_solve(params: dict, rtol: float, method: str = "dp5"):
    """A point solved directly, as a sweep's worker solves it (its solver settings, ``rtol`` and ``method``)."""
    settings = {**solver_settings(params), "rtol": rtol, "method": method}
    return cn.solve(scene_from_params(params), **settings)


def relative(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.max(np.abs(a - b)) / np.max(np.abs(b)))


def solver_error(spec: SweepSpec, indices) -> tuple[float, float]:
    """max over the points of |dp5 − DOP853| / max |DOP853| (both at RTOL) of displacements and of velocities."""
    worst = {"displacement": 0.0, "velocity": 0.0}
    for i in indices:
        params = spec.point_params(int(i))
        a, b = direct_solve(params, RTOL), direct_solve(params, RTOL, "DOP853")
        for q in worst:
            worst[q] = max(worst[q], relative(getattr(a, q), getattr(b, q)))
    return worst["displacement"], worst["velocity"]


#: The perturbations of the impact velocity that measure the direct solve's rounding floor, in ulps.
ULPS = (1, -1)
#: Points (evenly spread over the direct ones) at which the rounding floor is measured.
FLOOR_POINTS = 8


def rounding_floor(spec: SweepSpec, indices, rtol: float) -> tuple[float, float]:
    """(max, median) over the points and :data:`ULPS` of max |x(v0 + k ulp) − x(v0)| / max |x(v0)| (dp5, ``rtol``)."""
    gaps = []
    for i in indices:
        params = spec.point_params(int(i))
        ref = direct_solve(params, rtol).displacement
        gaps += [relative(direct_solve(floor_params(params, k), rtol).displacement, ref) for k in ULPS]
    return float(np.max(gaps)), float(np.median(gaps))


def phase_times(results) -> dict:
    """The median over the runs of each phase's wall time (s)."""
    return {k: statistics.median(r.timings[k] for r in results) for k in results[0].timings}


#: The compression level of the sweep run beside the default's (zlib and shuffle, the earlier default of blocks).
COMPRESSED = 2


def measure(name: str, make, n: int, n_direct: int, repeats: int, workers: int, block_size: int, tmp: Path) -> dict:
    values = lams(n)
    spec = make(values, block_size, verify=0.0)
    packed = make(values, block_size, verify=0.0, complevel=COMPRESSED)
    sym_times, sym_cpu, sym_results, packed_times, packed_results = [], [], [], [], []

    def symmetric(k: int) -> None:
        t, c, r = timed(spec, tmp / f"{name}_sym{k}", workers)
        sym_times.append(t), sym_cpu.append(c), sym_results.append(r)
        if k:
            shutil.rmtree(tmp / f"{name}_sym{k}")
        t, _, r = timed(packed, tmp / f"{name}_packed", workers)      # the same sweep, its blocks compressed
        packed_times.append(t), packed_results.append(r)
        shutil.rmtree(tmp / f"{name}_packed")

    # Half the repeats before the direct sweep and half after it: the host's speed drifts over the direct
    # sweep's half minute, and the median of the symmetric sweep's repeats then samples both sides of it.
    before = (repeats + 1) // 2
    for k in range(before):
        symmetric(k)
    t_verify, _, rv = timed(make(values, block_size, verify=DEFAULT_VERIFY), tmp / f"{name}_verify", workers)
    pick = np.unique(np.round(np.linspace(0, n - 1, min(n_direct, n))).astype(int))
    direct_spec = make(values[pick], block_size, use_symmetry=False)
    t_direct, c_direct, rd = timed(direct_spec, tmp / f"{name}_direct", workers)
    for k in range(before, repeats):
        symmetric(k)
    sym = open_sweep(tmp / f"{name}_sym0").isel(point=pick)
    direct = open_sweep(tmp / f"{name}_direct")
    gap = disagreement(sym, direct, "displacement")
    early = direct.time.values <= cn.PROGRAM_UNITS.to_si(1.5, "time")
    gap_early = disagreement(sym.isel(time=early), direct.isel(time=early), "displacement")
    gap_v = disagreement(sym, direct, "velocity")
    three = [int(pick[0]), int(pick[len(pick) // 2]), int(pick[-1])]
    err, err_v = solver_error(spec, three)
    spread = np.unique(pick[np.round(np.linspace(0, len(pick) - 1, min(FLOOR_POINTS, len(pick)))).astype(int)])
    floor, floor_median = rounding_floor(spec, spread, RTOL)
    floor_tight, _ = rounding_floor(spec, three[:2], 1e-13)
    scale = n / len(pick)
    t_sym, c_sym = statistics.median(sym_times), statistics.median(sym_cpu)
    phases = phase_times(sym_results)
    t_packed = statistics.median(packed_times)
    paths = write_paths(tmp / f"{name}_sym0" / "block_000000.nc", tmp)
    return {"sweep": name, "n_points": n, "n_direct": len(pick), "complevel": spec.complevel,
            "t_sym": t_sym, "t_sym_min": min(sym_times),
            "ran_on": sym_results[0].workers,
            "cpu_sym": c_sym, "t_writing": phases["writing"], "t_planning": phases["planning"],
            "t_solving": phases["solving"], "t_rescaling": phases["rescaling"],
            "t_verify": t_verify, "n_verified": rv.verified, "verify_residual": rv.verify_residual,
            "verify_floor": rv.verify_floor, "t_direct_run": t_direct, "t_direct": t_direct * scale,
            "cpu_direct": c_direct * scale, "extrapolated": len(pick) < n,
            "speedup": t_direct * scale / t_sym, "speedup_cpu": c_direct * scale / c_sym,
            "speedup_verify": t_direct * scale / t_verify,
            "t_sym_complevel2": t_packed, "t_writing_complevel2": phase_times(packed_results)["writing"],
            "speedup_complevel2": t_direct * scale / t_packed,
            "solved": sym_results[0].solved, "rescaled": sym_results[0].rescaled, "gap_max": float(np.max(gap)),
            "gap_median": float(np.median(gap)), "solver_error": err, "gap_velocity": float(np.max(gap_v)),
            "solver_error_velocity": err_v, "flagged": rv.flagged, "gap_early": float(np.max(gap_early)),
            "floor": floor, "floor_median": floor_median, "floor_tighter": floor_tight, "n_floor": len(spread),
            "gap_tighter": tighter(make, values), **paths}


def tighter(make, values) -> float:
    """The displacement gap of three rescaled points against direct solves, all at rtol 1e-13."""
    spec = make(values, 16)
    fastest = int(np.argmax(values))
    rep = direct_solve(spec.point_params(fastest), 1e-13)
    worst = 0.0
    for i in (0, len(values) // 3, 2 * len(values) // 3):
        b = direct_solve(spec.point_params(i), 1e-13)
        if spec.point_params(i).get("scale_time") or "lam" in spec.point_params(i):
            a = cn.rescale(rep, values[i] / values[fastest]).displacement
        else:   # one physical window: the fastest run at the times the slower one maps onto
            f = values[i] / values[fastest]
            scene = scene_from_params({**spec.point_params(fastest), "n_out": 2})
            mapped = rep.scene.t_start + f ** 0.2 * (b.time - b.scene.t_start)
            r2 = cn.solve(scene.with_(t_out=tuple(mapped), t_end=float(mapped[-1])), method="dp5", rtol=1e-13)
            a = r2.displacement * f ** 0.8
        worst = max(worst, relative(a, b.displacement))
    return worst


def _bare_write(ds: xr.Dataset, path: Path, filters: bool) -> None:
    """``ds`` written with netCDF4 directly: the package's chunks, dtypes and attributes, the filters of a sweep's
    blocks at the default level (:data:`~chainode.encoding.SWEEP_COMPLEVEL`) or none."""
    import netCDF4

    from chainode.encoding import SWEEP_COMPLEVEL, netcdf_encoding

    enc = netcdf_encoding(ds, SWEEP_COMPLEVEL)
    with netCDF4.Dataset(path, "w", format="NETCDF4") as d:
        for dim, size in ds.sizes.items():
            d.createDimension(dim, size)
        for name, var in ds.variables.items():
            attrs = {k: v for k, v in var.attrs.items()}
            if var.dtype.kind == "O":
                v = d.createVariable(name, str, var.dims)
                v.setncatts(attrs)
                v[:] = var.values
                continue
            e = enc[name]
            fill = False if "_FillValue" in e and e["_FillValue"] is None else None
            v = d.createVariable(name, var.dtype, var.dims, zlib=filters and e.get("zlib", False),
                                 complevel=e.get("complevel", 4), shuffle=filters and e.get("shuffle", False),
                                 fletcher32=filters and e.get("fletcher32", False), chunksizes=e.get("chunksizes"),
                                 fill_value=fill)
            v.setncatts(attrs)
            v[:] = var.values
        d.setncatts(ds.attrs)


def write_paths(block: Path, tmp: Path, repeats: int = 5) -> dict:
    """Median wall times (s) of writing one block file's content: through the package (atomic, flushed) at the
    default level of a sweep's blocks and at :data:`COMPRESSED`, through xarray with the package's encoding at the
    default level, with netCDF4 directly (the same filters and chunks), and without filters."""
    from chainode.encoding import SWEEP_COMPLEVEL, netcdf_encoding
    from chainode.sweeps.store import read_block, write_block

    ds = read_block(block)
    for var in ds.variables.values():
        var.encoding = {}
    ways = {
        "package": lambda p: write_block(ds, p),
        "package_complevel2": lambda p: write_block(ds, p, complevel=COMPRESSED),
        "xarray": lambda p: ds.to_netcdf(p, engine="netcdf4", encoding=netcdf_encoding(ds, SWEEP_COMPLEVEL)),
        "netcdf4": lambda p: _bare_write(ds, p, filters=True),
        "unfiltered": lambda p: _bare_write(ds, p, filters=False),
    }
    out = {"block_mb": sum(v.nbytes for v in ds.variables.values()) / 2**20}
    for name, write in ways.items():
        times = []
        for k in range(repeats + 1):     # the first: a warm-up
            path = tmp / f"write_{name}_{k}.nc"
            t = time.perf_counter()
            write(path)
            times.append(time.perf_counter() - t)
            if name.startswith("package"):       # the file a sweep leaves, at each level
                out[f"file_mb_{name}"] = path.stat().st_size / 2**20
            path.unlink()
        out[f"write_{name}"] = statistics.median(times[1:])
    return out


def verdict(ok: bool) -> str:
    return "met" if ok else "NOT met"


@contextlib.contextmanager
def pool_forced(split: bool):
    """The package's rule for a sweep of one task set aside: its blocks written on the pool whatever their size,
    and (``split``) a long union recorded in parts whatever its length."""
    saved = sweep_writer.PARALLEL_MIN_BYTES, sweep_worker.SPLIT_MIN_TIMES
    sweep_writer.PARALLEL_MIN_BYTES = 0
    if split:
        sweep_worker.SPLIT_MIN_TIMES = 0
    try:
        yield
    finally:
        sweep_writer.PARALLEL_MIN_BYTES, sweep_worker.SPLIT_MIN_TIMES = saved


#: The sweeps whose crossover is measured, and whether their pool runs also record the union in parts.
CROSSOVER = {"loaded": False, "loaded_v0": True}


def crossover(sizes, repeats: int, workers: int, block_size: int, tmp: Path) -> list[dict]:
    """Each sweep of :data:`CROSSOVER` at each size, in this process and on the pool, alternating: medians."""
    rows = []
    for name, split in CROSSOVER.items():
        for n in sizes:
            spec = SWEEPS[name](lams(n), block_size, verify=0.0)
            layout = _template_layout(spec)
            groups, _ = plan_groups(spec, layout, fraction=0.0)
            if len(groups) != 1:          # a union past MAX_UNION_BYTES is split: several tasks, outside the rule
                rows.append({"sweep": name, "n_points": n, "n_groups": len(groups)})
                continue
            union = int(groups[0].union.size)
            here, pooled, cpu_here, cpu_pooled = [], [], [], []
            for _ in range(repeats):
                t, c, _ = timed(spec, tmp / f"x_{name}_here", 1)
                here.append(t), cpu_here.append(c)
                with pool_forced(split):
                    t, c, r = timed(spec, tmp / f"x_{name}_pool", workers)
                cpu_pooled.append(c)
                if r.workers != workers:      # (main refuses sizes of one block, which the pool never writes)
                    raise RuntimeError(f"symmetric_sweeps: --crossover: the pool ran on {r.workers} worker(s), not "
                                       f"{workers}, for {n} points in {spec.n_blocks} blocks")
                pooled.append(t)
            shutil.rmtree(tmp / f"x_{name}_here"), shutil.rmtree(tmp / f"x_{name}_pool")
            rows.append({"sweep": name, "n_points": n, "n_groups": 1, "n_blocks": spec.n_blocks, "split": split,
                         "mib": recorded_bytes(layout, n) / 2**20, "union": union,
                         "t_here": statistics.median(here), "t_pool": statistics.median(pooled),
                         "cpu_here": statistics.median(cpu_here), "cpu_pool": statistics.median(cpu_pooled)})
    return rows


#: A wall-time difference the crossover calls a tie: below what this kind of shared host resolves between
#: alternating runs of the same sweep.
TIE = 0.05


def faster(c: dict) -> str:
    """Which way a crossover row goes: ``'pool'``, ``'this process'`` or ``'tie'`` (within :data:`TIE`)."""
    if abs(c["t_pool"] - c["t_here"]) <= TIE * min(c["t_pool"], c["t_here"]):
        return "tie"
    return "pool" if c["t_pool"] < c["t_here"] else "this process"


def crossover_lines(rows: list[dict], workers: int, repeats: int) -> list[str]:
    lines = [f"the rule for a sweep of one task, measured: each sweep in this process (workers = 1) and on a pool of "
             f"{workers} workers (the rule set aside: its workers write the blocks, and for loaded_v0 record the "
             f"representative's union in parts), alternating, median of {repeats} (wall s; a tie within "
             f"{100 * TIE:.0f} %; CPU s of this process and its workers)",
             "sweep      points blocks  MiB of blocks  union times  this process     pool  faster (wall)  "
             "CPU s: this process   pool"]
    several = [c for c in rows if c["n_groups"] != 1]
    rows = [c for c in rows if c["n_groups"] == 1]
    for c in rows:
        lines.append(f"{c['sweep']:<10} {c['n_points']:6d} {c['n_blocks']:6d} {c['mib']:14.1f} {c['union']:12d} "
                     f"{c['t_here']:13.2f} {c['t_pool']:8.2f}  {faster(c):<13s}  {c['cpu_here']:19.2f} "
                     f"{c['cpu_pool']:6.2f}")
    for name in CROSSOVER:
        mine = [c for c in rows if c["sweep"] == name]
        first = next((c for c in mine if all(faster(d) == "pool" for d in mine if d["n_points"] >= c["n_points"])),
                     None)
        if not mine:
            lines.append(f"  {name}: no size measured (each was several groups)")
            continue
        what = (f"{first['n_points']} points on ({first['mib']:.0f} MiB of blocks, {first['union']} union times)"
                if first else f"none of these sizes (up to {mine[-1]['n_points']} points)")
        lines.append(f"  {name}: the pool is faster by more than {100 * TIE:.0f} % from {what}")
    for c in several:
        lines.append(f"  {c['sweep']} of {c['n_points']} points: {c['n_groups']} groups (a union is split past "
                     f"MAX_UNION_BYTES = {MAX_UNION_BYTES / 2**20:.0f} MiB of recording), several tasks, which the "
                     "pool solves side by side: outside this rule, not measured")
    lines.append(f"  the package's rule: a pool for the writes from {sweep_writer.PARALLEL_MIN_BYTES / 2**20:.0f} MiB "
                 f"of blocks (PARALLEL_MIN_BYTES), a union recorded in parts from {sweep_worker.SPLIT_MIN_TIMES} times "
                 "(SPLIT_MIN_TIMES), else this process")
    return lines


def report(rows: list[dict], workers: int, block_size: int, loads: tuple[str, str], cross: list[dict] = (),
           cross_repeats: int = 0) -> str:
    level = rows[0]["complevel"]
    lines = [f"symmetric sweeps: container, dp5 rtol {RTOL:g}, 201 output times of beads {BEADS}; {workers} workers, "
             f"block_size {block_size}; wall times of whole sweeps (block files written at the default complevel "
             f"{level}{', not compressed' if level == 0 else ''}), medians of the repeats",
             f"{loads[0]} at the start, {loads[1]} at the end",
             "sweep     points solved rescaled t_sym (s) [writing planning solving rescaling]  t_direct (s)"
             "                   speed-up  CPU speed-up  with verify (checks, residual, floor, flagged)"]
    for w in rows:
        how = (f"{w['t_direct']:8.1f} (extrapolated from {w['n_direct']:4d})" if w["extrapolated"]
               else f"{w['t_direct']:8.1f} (measured, all {w['n_points']:4d})")
        lines.append(f"{w['sweep']:<9} {w['n_points']:6d} {w['solved']:6d} {w['rescaled']:8d} {w['t_sym']:9.2f} "
                     f"[{w['t_writing']:5.2f} {w['t_planning']:5.2f} {w['t_solving']:5.2f} {w['t_rescaling']:5.2f}]"
                     f"        {how} {w['speedup']:7.0f}x {w['speedup_cpu']:9.0f}x   {w['speedup_verify']:6.0f}x "
                     f"({w['n_verified']}, {w['verify_residual']:.1e}, {w['verify_floor']:.1e}, {w['flagged']})")
    def ran(w: dict) -> str:
        return "in this process" if w["ran_on"] == 1 else f"on {w['ran_on']} workers"

    lines.append("where the symmetric sweeps ran (the package's rule for a sweep of one task; the direct sweeps on the "
                 f"pool of {workers}): " + ", ".join(f"{w['sweep']} {ran(w)}" for w in rows))
    if cross:
        lines.extend(crossover_lines(cross, workers, cross_repeats))
    lines.append(f"the symmetric sweep with its block files compressed (complevel {COMPRESSED}: zlib and shuffle; the "
                 "same repeats, median), its speed-up against the same t_direct beside the default's (complevel "
                 f"{level}): " + ", ".join(
                     f"{w['sweep']} {w['t_sym_complevel2']:.2f} s ({w['t_writing_complevel2']:.2f} s writing), "
                     f"{w['speedup_complevel2']:.0f}x, against {w['t_sym']:.2f} s ({w['t_writing']:.2f} s), "
                     f"{w['speedup']:.0f}x" for w in rows))
    lines.append(f"one block file written (median of 5, ms): through the package (xarray, the package's encoding, "
                 f"atomic and flushed to disk) at the default complevel {level} / the same at complevel {COMPRESSED} "
                 f"/ xarray with the default's encoding / netCDF4 directly, the same filters (Fletcher-32"
                 f"{', zlib, shuffle' if level else ''}) and chunks / netCDF4 without filters; then the size of the "
                 f"package's file at complevel {level} / at {COMPRESSED}")
    for w in rows:
        lines.append(f"{w['sweep']:<9} {w['block_mb']:.1f} MiB of arrays: {1e3 * w['write_package']:6.1f} / "
                     f"{1e3 * w['write_package_complevel2']:6.1f} / "
                     f"{1e3 * w['write_xarray']:6.1f} / {1e3 * w['write_netcdf4']:6.1f} / "
                     f"{1e3 * w['write_unfiltered']:6.1f}; files {w['file_mb_package']:.2f} / "
                     f"{w['file_mb_package_complevel2']:.2f} MiB")
    lines.append("agreement of the rescaled points with direct solves (max over the direct points), beside what the "
                 f"direct solve itself resolves: its rounding floor (v0 moved one ulp up and down, at {FLOOR_POINTS} "
                 "points) and its truncation error (dp5 against DOP853, 3 points)")
    lines.append("sweep     displacement: sym-direct (median)  floor (median)      dp5-DOP853  t<=1.5 pu   "
                 "rtol 1e-13: sym-direct  floor   velocity: sym-direct  dp5-DOP853")
    for w in rows:
        lines.append(f"{w['sweep']:<9} {w['gap_max']:20.1e} ({w['gap_median']:.1e})  {w['floor']:7.1e} "
                     f"({w['floor_median']:.1e})  {w['solver_error']:10.1e}  {w['gap_early']:9.1e}   "
                     f"{w['gap_tighter']:19.1e}  {w['floor_tighter']:6.1e}   {w['gap_velocity']:18.1e}  "
                     f"{w['solver_error_velocity']:10.1e}")
    lines.append("targets:")
    for w in rows:
        name = w["sweep"]
        lines.append(f"  {name}: speed-up >= 100x (block files at the default complevel {w['complevel']}): "
                     f"{verdict(w['speedup'] >= 100)} ({w['speedup']:.0f}x wall, "
                     f"{w['speedup_cpu']:.0f}x CPU; at complevel {COMPRESSED} {w['speedup_complevel2']:.0f}x wall; "
                     f"of t_sym = {w['t_sym']:.2f} s, {w['t_writing']:.2f} s wrote the "
                     f"block files, {w['t_solving']:.2f} s solved the representative, {w['t_planning']:.2f} s planned "
                     f"the groups, {w['t_rescaling']:.2f} s rescaled)")
        # what the pieces of a sweep of one task (one group) add up to: the representative is solved (in parts,
        # on the workers, for a long union) after the planning, and the block files are written after it, whole
        # blocks shared out as evenly as the workers allow (with several groups, "solving" holds waits the
        # writes overlap)
        if w["solved"] == 1:
            n_blocks = -(-w["n_points"] // block_size)
            ran = max(int(w["ran_on"]), 1)
            rounds = -(-n_blocks // ran)                 # blocks one process writes after one another, at least
            before = w["t_planning"] + w["t_solving"]
            least = {k: before + rounds * w[k] for k in ("write_package", "write_netcdf4")}
            where = ("in this process, one after another" if ran == 1
                     else f"on {ran} workers ({rounds} after one another on one of them)")
            lines.append(f"  {name}: its pieces, timed apart (one block's write after the sweeps, the host's speed "
                         f"moving in between): planning and solving {before:.2f} s, then {n_blocks} "
                         f"block file(s) at {1e3 * w['write_package']:.0f} ms each (complevel {w['complevel']}) "
                         f"{where}: {least['write_package']:.2f} s together, a speed-up of "
                         f"{w['t_direct'] / least['write_package']:.0f}x; with netCDF4's own time for a block "
                         f"(netCDF4 directly, the same filters, {1e3 * w['write_netcdf4']:.0f} ms) "
                         f"{w['t_direct'] / least['write_netcdf4']:.0f}x")
        # the rule of the sweep's own check (the largest gap within FLOOR_FACTOR times the direct solve's rounding
        # floor), with the solver's measured truncation error in place of the check's 1e-6 bar
        within = w["gap_max"] <= max(FLOOR_FACTOR * w["floor"], w["solver_error"])
        lines.append(f"  {name}: within the solver's own error at rtol {RTOL:g}: {verdict(within)} (sym-direct max "
                     f"{w['gap_max']:.1e}, median {w['gap_median']:.1e} over {w['n_direct']} points; the direct "
                     f"solve's rounding floor max {w['floor']:.1e}, median {w['floor_median']:.1e} over "
                     f"{w['n_floor']} points x {len(ULPS)} perturbations; its truncation error "
                     f"{w['solver_error']:.1e}; "
                     f"met if the max is within {FLOOR_FACTOR:g}x the floor's max, the sweep check's rule, or within "
                     "the truncation error)")
        if w["gap_max"] <= 1e-8:
            why = "every rescaled point agrees with its direct solve to 1e-8"
        elif w["floor"] > 1e-8:
            why = (f"the direct solve itself moves by up to {w['floor']:.1e} of max|x| when v0 changes by one ulp, so "
                   "no comparison with it can show less")
        else:
            why = (f"the largest of {w['n_direct']} gaps, {w['gap_max']:.1e}, is the tail of comparisons each as "
                   f"uncertain as the direct solve's rounding floor (median {w['floor_median']:.1e}, max "
                   f"{w['floor']:.1e} over {w['n_floor'] * len(ULPS)} samples)")
        lines.append(f"  {name}: <= 1e-8 of max|x| at rtol {RTOL:g}: {verdict(w['gap_max'] <= 1e-8)} ({why})")
        lines.append(f"  {name}: <= 1e-8 of max|x| at rtol 1e-13: {verdict(w['gap_tighter'] <= 1e-8)} "
                     f"(sym-direct {w['gap_tighter']:.1e}; the direct solve's rounding floor there "
                     f"{w['floor_tighter']:.1e})")
    return "\n".join(lines)


SWEEPS = {"unloaded": unloaded, "loaded": loaded, "loaded_v0": loaded_v0}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="60 points per sweep, one repeat")
    ap.add_argument("--out", default="results/symmetric_sweeps", help="output folder")
    ap.add_argument("--points", type=int, default=None, help="points per sweep (default 1000; quick 60)")
    ap.add_argument("--direct", type=int, default=None,
                    help="points solved directly (default: all; fewer: the direct time extrapolated from them)")
    ap.add_argument("--sweeps", default=",".join(SWEEPS),
                    help=f"which sweeps, comma-separated (default: all of {', '.join(SWEEPS)})")
    ap.add_argument("--repeats", type=int, default=None,
                    help="repeats of the symmetric sweeps, half before the direct sweep, half after it (default 4)")
    ap.add_argument("--workers", type=int, default=2, help="worker processes of both runs (default 2)")
    ap.add_argument("--block-size", type=int, default=250, help="points per block file (default 250)")
    ap.add_argument("--crossover", default=None,
                    help="sweep sizes (points, comma-separated) at which the rule for a sweep of one task is measured "
                    "(default 1000,2000,4000,8000; quick 300,600; 'none' to skip)")
    args = ap.parse_args(argv)
    names = [x.strip() for x in args.sweeps.split(",") if x.strip()]
    unknown = [x for x in names if x not in SWEEPS]
    if unknown or not names:
        ap.error(f"--sweeps: expected some of {', '.join(SWEEPS)}, got {args.sweeps!r}")
    n = args.points or (60 if args.quick else 1000)
    n_direct = args.direct or n
    repeats = args.repeats or (1 if args.quick else 4)
    text_sizes = args.crossover or ("300,600" if args.quick else "1000,2000,4000,8000")
    try:
        sizes = [] if text_sizes == "none" else [int(x) for x in text_sizes.split(",") if x.strip()]
    except ValueError:
        sizes = [0]
    if any(x <= args.block_size for x in sizes):   # one block: the rule writes it here, there is no pool to time
        ap.error(f"--crossover: expected sweep sizes of more than one block ({args.block_size} points, "
                 f"--block-size), comma-separated, or 'none'; got {text_sizes!r}")
    cross_repeats = 1 if args.quick else 3
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    load_start = load_average()
    with tempfile.TemporaryDirectory(prefix="symmetric_sweeps_") as d:
        tmp = Path(d)
        for make in SWEEPS.values():   # imports, compiled code
            timed(make(lams(4), args.block_size, verify=0.0), tmp / "warm", args.workers)
        rows = [measure(name, SWEEPS[name], n, n_direct, repeats, args.workers, args.block_size, tmp)
                for name in names]
        cross = crossover(sizes, cross_repeats, args.workers, args.block_size, tmp) if sizes else []
    text = report(rows, args.workers, args.block_size, (load_start, load_average()), cross, cross_repeats)
    ds = xr.Dataset({k: ("sweep", np.array([w[k] for w in rows])) for k in rows[0] if k != "sweep"},
                    coords={"sweep": ("sweep", np.array([w["sweep"] for w in rows], dtype=object))})
    for k in ds.data_vars:
        ds[k].attrs["long_name"] = k.replace("_", " ")
        if k.startswith(("t_", "cpu_", "write_")):
            ds[k].attrs["units"] = "s"
        elif k == "block_mb" or k.startswith("file_mb_"):
            ds[k].attrs["units"] = "MiB"
    ds.attrs.update(title="chainode symmetric sweeps: with and without symmetry", rtol=RTOL, workers=args.workers,
                    block_size=args.block_size, load_average_start=load_start, load_average_end=load_average(),
                    cores=os.cpu_count() or 0,
                    comment="t_direct (and cpu_direct) measured over all points when extrapolated = 0, else "
                    "extrapolated from n_direct points; speedup = t_direct / t_sym (verify = 0); speedup_cpu the "
                    "same of CPU times (the process and its workers); speedup_verify with the default verify "
                    "fraction; complevel: the block files' compression level of those sweeps (the package's default); "
                    "t_sym_complevel2 and speedup_complevel2: the same symmetric sweep with its blocks at complevel 2; "
                    "write_package_complevel2: one block file written at complevel 2; file_mb_package "
                    "(file_mb_package_complevel2): the size of that file at the default level (at complevel 2); "
                    "floor: the direct solve's own "
                    "rounding floor (v0 moved by one ulp up and down)")
    ds["extrapolated"] = ds["extrapolated"].astype(np.int8)
    cross = [c for c in cross if c["n_groups"] == 1]
    if cross:
        for k in ("n_points", "n_blocks", "mib", "union", "t_here", "t_pool", "cpu_here", "cpu_pool"):
            ds[f"crossover_{k}"] = ("crossover", np.array([c[k] for c in cross]),
                                    {"long_name": f"rule crossover: {k.replace('_', ' ')}",
                                     **({"units": "s"} if k.startswith(("t_", "cpu_")) else
                                        {"units": "MiB"} if k == "mib" else {})})
        ds["crossover_sweep"] = ("crossover", np.array([c["sweep"] for c in cross], dtype=object))
        ds.attrs.update(parallel_min_bytes=sweep_writer.PARALLEL_MIN_BYTES,
                        split_min_times=sweep_worker.SPLIT_MIN_TIMES)
    write_summary(ds, out / "symmetric_sweeps.nc")
    (out / "symmetric_sweeps.txt").write_text(text + "\n", encoding="utf-8")
    print(text)
    print(f"wrote symmetric_sweeps.nc and symmetric_sweeps.txt to {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
