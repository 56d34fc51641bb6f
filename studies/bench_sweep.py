"""Throughput of a parameter sweep: one process against a process pool, side by side.

The sweep: the granular container (``Chain.container()``: 20 x 4 mm, 100 x 2 mm, 20 x 4 mm
steel beads), bead 1 struck at ``lam * 0.2 m/s`` for ``lam`` log-spaced in [1, 8], window
of 2 program time units (2.0204e-3 s) shrunk by ``lam^(-1/5)`` (the self-similar time),
beads 28 and 140 recorded at 201 output times. Each repeat runs the whole sweep once in
this process (``workers=1``) and once on a process pool, into fresh directories, and
counts points per second of wall time, block writes included. Medians and minima over
repeats; the CPU time of both runs (this process and its workers) shows the pool's own
cost whatever else the machine is doing.

Usage::

    python studies/bench_sweep.py                 # 1000 points, 2 workers
    python studies/bench_sweep.py --points 100    # a quick run
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import sys
import tempfile
import time
from pathlib import Path

import chainode as cn
from chainode.sweeps import SweepSpec, open_sweep, sweep
from chainode.sweeps.worker import warm_up


def container_lambda_sweep(n_points: int, method: str, rtol: float, block_size: int) -> SweepSpec:
    return SweepSpec(
        base={"chain": "container", "v0": 0.2, "t_end": 2.0204e-3, "scale_time": True, "n_out": 201,
              "beads": [28, 140], "method": method, "rtol": rtol},
        grid={"lam": {"start": 1.0, "stop": 8.0, "num": n_points, "spacing": "log"}},
        block_size=block_size, title="benchmark: container lambda sweep",
        use_symmetry=False)   # the throughput of solves (studies/symmetric_sweeps.py: what symmetry saves)


def cpu_seconds() -> float:
    """CPU time (user + system) of this process and of its finished children, in s."""
    a, b = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return a.ru_utime + a.ru_stime + b.ru_utime + b.ru_stime


def timed_sweep(spec: SweepSpec, out: Path, workers: int) -> tuple[float, float]:
    """Wall time and CPU time (this process and its workers) of the whole sweep, in s."""
    c0, t0 = cpu_seconds(), time.perf_counter()
    r = sweep(spec, out, workers=workers, progress=False)
    elapsed, cpu = time.perf_counter() - t0, cpu_seconds() - c0
    if not r.complete or r.computed != spec.n_points:
        raise RuntimeError(f"bench_sweep: the sweep did not finish ({r})")
    return elapsed, cpu


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--points", type=int, default=1000, help="points of the lambda sweep (default 1000)")
    ap.add_argument("--workers", type=int, default=2, help="processes of the pool (default 2)")
    ap.add_argument("--block-size", type=int, default=25, help="points per block (default 25)")
    ap.add_argument("--repeats", type=int, default=1, help="repeats of the side-by-side pair (default 1)")
    default_method = "dp5" if "dp5" in cn.available_methods() else "RK45"
    ap.add_argument("--method", default=default_method, help=f"integration method (default {default_method})")
    ap.add_argument("--rtol", type=float, default=1e-8, help="relative tolerance (default 1e-8)")
    args = ap.parse_args(argv)

    spec = container_lambda_sweep(args.points, args.method, args.rtol, args.block_size)
    warm_up(args.method)  # the compiled code is loaded before any timing, here and (by fork) in workers
    serial, pooled, serial_cpu, pooled_cpu = [], [], [], []
    load = os.getloadavg()[0]
    with tempfile.TemporaryDirectory(prefix="chainode-bench-sweep-") as tmp:
        for k in range(args.repeats):
            wall, cpu = timed_sweep(spec, Path(tmp) / f"pool{k}", args.workers)
            pooled.append(wall)
            pooled_cpu.append(cpu)
            wall, cpu = timed_sweep(spec, Path(tmp) / f"one{k}", 1)
            serial.append(wall)
            serial_cpu.append(cpu)
            print(f"  repeat {k + 1}: one process {serial[-1]:.2f} s, {args.workers} workers {pooled[-1]:.2f} s, "
                  f"ratio {serial[-1] / pooled[-1]:.2f}", flush=True)
        ds = open_sweep(Path(tmp) / "pool0")
        n_ok, e_max = int(ds.success.sum()), float(ds.energy_error.max())
        nbytes = ds.nbytes
    t1, tp = statistics.median(serial), statistics.median(pooled)
    parent_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    child_mb = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024
    print(f"chainode sweep benchmark: {args.points} points of the container lambda sweep, method "
          f"{args.method} (rtol {args.rtol:g}), blocks of {args.block_size}, beads [28, 140]")
    print(f"  {n_ok}/{args.points} points succeeded; largest energy error {e_max:.2e}; "
          f"dataset {nbytes / 2**20:.1f} MiB")
    print(f"  one process     {t1:8.2f} s   {args.points / t1:8.1f} points/s")
    print(f"  {args.workers} workers       {tp:8.2f} s   {args.points / tp:8.1f} points/s")
    print(f"  speed-up        {t1 / tp:8.2f} x   (wall time, median of {args.repeats}; load average "
          f"{load:.1f} on {os.cpu_count()} cores at the start)")
    print(f"  speed-up (best) {min(serial) / min(pooled):8.2f} x   (fastest run of each, the least disturbed by "
          "other work on the machine)")
    c1, cp = statistics.median(serial_cpu), statistics.median(pooled_cpu)
    print(f"  CPU time        one process {c1:.2f} s, pool {cp:.2f} s (parent and workers): the pool costs "
          f"{cp / c1 - 1:+.1%} CPU; on {args.workers} idle cores it could run at most "
          f"{min(args.workers, args.workers * c1 / cp):.2f} x")
    print(f"  peak memory     parent {parent_mb:.0f} MiB, largest worker {child_mb:.0f} MiB (max RSS)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
