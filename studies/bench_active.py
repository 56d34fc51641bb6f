"""Traverses of long uniform chains: the active window against full integration.

A uniform steel chain (``Chain.uniform(M)``, radius 4 mm) is struck at bead 1 with 0.2 m/s
and integrated until the solitary wave reaches bead M. The traverse time comes from
the solitary-wave speed ``V_s = (16/25)^(1/5) c^(4/5) v_m^(1/5)`` (``c² = k d^(5/2)/m``),
with the wave's peak bead velocity ``v_m`` measured on a short chain (the wave an
impact forms is slower than the impact: ``v_m ≈ 0.7 v0``), plus 3 %.

Printed, in one run:

1. the calibration (``v_m``, ``V_s`` by the formula and as measured between two beads);
2. wall time per traverse of compiled DP5 (rtol 1e-8) with the active window, for
   M = 1000 … 100 000 (median of ``--repeats``; wall time per bead, to see the growth),
   and of Verlet (default step) with the active window;
3. full integration (``active=False``) of the M = 10 000 traverse, once: the ratio, and
   the difference of the two runs at the recorded beads (1, M/2, M) next to the error of
   each against an active run at rtol 1e-11;
4. error per tolerance against M: both DP5 variants at rtol 1e-6 and 1e-8 over a
   traverse of M = 250, 500, 1000 beads, against full DP5 at rtol 1e-12.

Run: ``python studies/bench_active.py [--repeats 3] [--skip-full]``.
"""

from __future__ import annotations

import argparse
import math
import statistics
import time
import warnings

import numpy as np
from _shared import load_average

import chainode as cn

V0 = 0.2          # impact velocity, m s-1
RADIUS = 4e-3     # m
D = 2 * RADIUS


def wave_speed_formula(v_m: float) -> float:
    """Nesterenko's solitary-wave speed (m s-1) on the uniform steel chain for peak bead velocity ``v_m``."""
    chain = cn.Chain.uniform(2, radius=RADIUS)
    c = math.sqrt(chain.k[0] * D**2.5 / chain.mass[0])
    return (16 / 25) ** 0.2 * c**0.8 * v_m**0.2


def calibrate() -> tuple[float, float, float]:
    """``(v_m, V_s formula, V_s measured)`` on a 400-bead chain."""
    M = 400
    t_end = 1.2 * 300 * D / wave_speed_formula(0.7 * V0)
    beads = list(range(100, 301, 50))
    scene = cn.Scene(cn.Chain.uniform(M, radius=RADIUS), impact_velocity=V0, t_end=t_end, n_out=4001, beads=beads)
    tr = cn.solve(scene, method="dp5", rtol=1e-10)
    v_m = float(np.nanmax(tr.velocity[:, 1:]))
    t_peak = [float(tr.time[np.argmax(tr.velocity[:, i])]) for i in range(len(beads))]
    measured = (beads[-1] - beads[1]) * D / (t_peak[-1] - t_peak[1])
    return v_m, wave_speed_formula(v_m), measured


def traverse_scene(M: int, speed: float, n_out: int = 101) -> cn.Scene:
    t_end = 1.03 * (M - 1) * D / speed
    return cn.Scene(cn.Chain.uniform(M, radius=RADIUS), impact_velocity=V0, t_end=t_end, n_out=n_out,
                    beads=[1, max(1, M // 2), M])


def timed(scene: cn.Scene, repeats: int, **kw) -> tuple[float, cn.Trajectory]:
    """Median wall time (s) of whole :func:`chainode.solve` calls after one warm-up, and the last result."""
    tr = cn.solve(scene, **kw)
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        tr = cn.solve(scene, **kw)
        times.append(time.perf_counter() - t0)
    return statistics.median(times), tr


def reached_end(tr: cn.Trajectory) -> bool:
    return bool(np.nanmax(np.abs(tr.velocity[:, -1])) > 0.1 * V0)


def rel(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.nanmax(np.abs(a - b)) / np.nanmax(np.abs(b)))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--skip-full", action="store_true", help="do not run the full integration at M = 10 000")
    args = ap.parse_args()
    warnings.simplefilter("ignore", cn.SuspectResultWarning)
    print(f"{load_average()} (start)")

    v_m, vs_formula, vs_measured = calibrate()
    print(f"wave: v_m = {v_m:.4f} m/s ({v_m / V0:.3f} v0); V_s formula {vs_formula:.1f} m/s, "
          f"measured {vs_measured:.1f} m/s ({100 * (vs_measured / vs_formula - 1):+.2f} %)")
    speed = vs_measured

    print("\nactive window, one traverse (wall time: median of whole solve() calls)")
    print(f"{'M':>7} {'T (ms)':>8} {'method':>7} {'wall (s)':>9} {'us/bead':>8} {'steps':>8} "
          f"{'mean act':>8} {'max act':>7} {'energy err':>10} reached")
    results = {}
    for M in (1000, 3000, 10000, 30000, 100000):
        scene = traverse_scene(M, speed)
        reps = args.repeats if M <= 30000 else max(1, args.repeats - 1)
        for method, kw in (("dp5", {"rtol": 1e-8}), ("verlet", {})):
            wall, tr = timed(scene, reps, method=method, active=True, **kw)
            results[M, method] = (wall, tr)
            ex = tr.stats.extra
            print(f"{M:>7} {1e3 * scene.t_end:>8.2f} {method:>7} {wall:>9.3f} {1e6 * wall / M:>8.2f} "
                  f"{tr.stats.nsteps:>8} {ex['active_mean']:>8.1f} {ex['active_max']:>7} "
                  f"{tr.energy_error:>10.2e} {reached_end(tr)}")
    w1, w100 = results[1000, "dp5"][0], results[100000, "dp5"][0]
    print(f"dp5 growth of the traverse cost from M = 1000 to 100 000: x{w100 / w1:.0f} "
          f"(linear: x100, quadratic: x10000)")
    tr100 = results[100000, "dp5"][1]
    attempts = tr100.stats.nsteps + tr100.stats.nreject
    print(f"P3 (studies/bench_targets.py measures it in fresh processes): dp5 traverse of 10^5 beads {w100:.2f} s, "
          f"{1e6 * w100 / attempts:.2f} us per attempt (target <= 1.5 s: {'met' if w100 <= 1.5 else 'NOT met'})")

    if not args.skip_full:
        M = 10000
        scene = traverse_scene(M, speed)
        t0 = time.perf_counter()
        full = cn.solve(scene, method="dp5", rtol=1e-8, active=False)
        wall_full = time.perf_counter() - t0
        wall_act, act = results[M, "dp5"]
        tight = cn.solve(scene, method="dp5", rtol=1e-11, active=True)
        print(f"\nM = {M}: full DP5 {wall_full:.2f} s, active DP5 {wall_act:.3f} s: ratio {wall_full / wall_act:.0f}x "
              f"(steps {full.stats.nsteps} / {act.stats.nsteps})")
        print(f"  at beads 1, M/2, M: |active - full| {rel(act.displacement, full.displacement):.2e}; "
              f"against active rtol 1e-11: full {rel(full.displacement, tight.displacement):.2e}, "
              f"active {rel(act.displacement, tight.displacement):.2e}; energy error full "
              f"{full.energy_error:.2e}, active {act.energy_error:.2e}")

    print("\nerror per tolerance against M (traverse of M beads, error vs full DP5 at rtol 1e-12)")
    print(f"{'M':>6} {'rtol':>7} {'full err':>9} {'active err':>10} {'full E err':>10} {'active E err':>12}")
    for M in (250, 500, 1000):
        scene = traverse_scene(M, speed, n_out=51).with_(beads=None)
        ref = cn.solve(scene, method="dp5", rtol=1e-12, active=False).displacement
        for rtol in (1e-6, 1e-8):
            f = cn.solve(scene, method="dp5", rtol=rtol, active=False)
            a = cn.solve(scene, method="dp5", rtol=rtol, active=True)
            print(f"{M:>6} {rtol:>7.0e} {rel(f.displacement, ref):>9.2e} {rel(a.displacement, ref):>10.2e} "
                  f"{f.energy_error:>10.2e} {a.energy_error:>12.2e}")
    print(f"{load_average()} (end)")


if __name__ == "__main__":
    main()
