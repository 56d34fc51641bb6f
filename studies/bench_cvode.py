"""CVODE at equal error: chainode's direct SUNDIALS path against plain scikit-sundae.

The reference scene (the paper's granular container, impact 0.2 m/s, T = 2 program
time units = 2.0204e-3 s, 201 output times) is integrated by

- ``sksundae Adams dense + numpy RHS`` (the baseline): what a user script does —
  :class:`sksundae.cvode.CVODE` with ``method='Adams'``, the default dense linear
  solver and its finite-difference Jacobian, on the plain vectorised numpy right-hand
  side written below (state ``[x..., v...]``);
- ``cvode-adams [sksundae]``: chainode's portable fallback (scikit-sundae, kernel RHS
  behind a Python callback, band solver with the analytic Jacobian on the interleaved
  state, Newton iteration);
- ``cvode-adams [ctypes]``: chainode's direct path (SUNDIALS through ctypes, compiled
  RHS called from C, fixed-point iteration);
- ``cvode-bdf [ctypes]`` and ``cvode-bdf [sksundae]`` for comparison.

Error = max over output times and beads of ``|x − x_ref| / max |x_ref|``. The
reference is DOP853 at rtol 1e-13; CVODE Adams at rtol 1e-12 checks it (their
disagreement is printed). For each contestant the loosest rtol reaching the target
error is found by a scan in quarter decades and a log-bisection; then all are timed
round-robin (one warm-up, ``--repeats`` timed runs of the whole call, output recording
included), and the medians are compared side by side.

Run: ``python studies/bench_cvode.py [--target 1e-4] [--repeats 5]``.
"""

from __future__ import annotations

import argparse
import math
import statistics
import time
import warnings

import numpy as np
from _shared import check_numpy_rhs as check_baseline  # the one numpy baseline
from _shared import load_average, numpy_rhs_factory

import chainode as cn
from chainode.solvers import resolve_atol

T2 = cn.PROGRAM_UNITS.to_si(2.0, "time")


# ------------------------------------------------------------------ user script
def numpy_rhs(chain: cn.Chain, calls: list | None = None):
    """The baseline user's right-hand side in scikit-sundae's form ``rhs(t, y, yp)``.

    The equations are the numpy ones of ``studies/_shared.py`` (state
    ``[x_1..x_M, v_1..v_M]``, free ends), checked there against the kernel. ``calls[0]``
    counts the calls (scikit-sundae's nfev leaves out the finite-difference Jacobian's).
    """
    f = numpy_rhs_factory(chain)
    calls = [0] if calls is None else calls

    def rhs(t, y, yp):
        calls[0] += 1
        yp[:] = f(t, y)

    return rhs


def check_numpy_rhs(scene: cn.Scene) -> None:
    """The baseline solves the same equations as the kernel (same numbers at a random state)."""
    diff = check_baseline(scene.chain, numpy_rhs_factory(scene.chain))
    if not diff < 1e-13:
        raise RuntimeError(f"the numpy baseline differs from the kernel by {diff:.3g}")


class Baseline:
    """scikit-sundae CVODE Adams, dense linear solver, numpy RHS: one solve per call."""

    label = "sksundae Adams dense + numpy RHS"

    def __init__(self, scene: cn.Scene) -> None:
        self.scene = scene
        self.calls = [0]
        self.rhs = numpy_rhs(scene.chain, self.calls)
        self.M = scene.chain.n_beads

    def __call__(self, rtol: float):
        from sksundae.cvode import CVODE

        s, M = self.scene, self.M
        a = resolve_atol(s, rtol, None)                      # chainode's default atol, in this layout
        atol = np.concatenate([a[0::2], a[1::2]])
        y0 = s.initial_state()
        self.calls[0] = 0
        solver = CVODE(self.rhs, method="Adams", rtol=rtol, atol=atol, max_num_steps=100_000)
        sol = solver.solve(s.times, np.concatenate([y0[0::2], y0[1::2]]))
        if not sol.success or sol.y.shape[0] != s.times.size:
            return None, 0
        return sol.y[:, :M], self.calls[0]


class Chainode:
    """``chainode.solve`` with one CVODE method and implementation."""

    def __init__(self, scene: cn.Scene, method: str, implementation: str) -> None:
        self.scene, self.method, self.impl = scene, method, implementation
        self.label = f"{method} [{implementation}]"

    def __call__(self, rtol: float):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            tr = cn.solve(self.scene, method=self.method, rtol=rtol, implementation=self.impl,
                          raise_on_failure=False)
        if not tr.stats.success:
            return None, 0
        return tr.displacement, tr.stats.nrhs


# ------------------------------------------------------------------ harness
def error(x, x_ref) -> float:
    if x is None:
        return math.nan
    return float(np.max(np.abs(x - x_ref)) / np.max(np.abs(x_ref)))


def loosest_rtol(run, x_ref, target: float, start: float = 1e-4, stop: float = 1e-13) -> tuple[float, float]:
    """The loosest rtol with error <= target: quarter-decade scan, then log-bisection."""
    exps = np.arange(math.log10(start), math.log10(stop) - 1e-9, -0.25)
    prev = None
    for e in exps:
        r = 10.0 ** e
        err = error(run(r)[0], x_ref)
        if err <= target:
            lo, hi, best = r, prev, (r, err)          # lo passes, hi fails (looser)
            break
        prev = r
    else:
        return math.nan, math.nan
    if hi is not None:
        for _ in range(3):
            mid = math.sqrt(lo * hi)
            err = error(run(mid)[0], x_ref)
            if err <= target:
                lo, best = mid, (mid, err)
            else:
                hi = mid
    return best


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--target", type=float, default=1e-4, help="target error (default 1e-4)")
    ap.add_argument("--repeats", type=int, default=5, help="timed runs per contestant (default 5)")
    args = ap.parse_args(argv)

    print(f"{load_average()} (start)")
    scene = cn.Scene(cn.Chain.container(), impact_velocity=0.2, t_end=T2, n_out=201)
    check_numpy_rhs(scene)
    ok, why = cn.solvers.cvode.fast_path_status()
    print(f"direct SUNDIALS path: {'available' if ok else 'UNAVAILABLE: ' + why}")
    ref = cn.solve(scene, method="DOP853", rtol=1e-13)
    check = cn.solve(scene, method="cvode-adams", rtol=1e-12, implementation="ctypes" if ok else "sksundae")
    x_ref = ref.displacement
    print(f"reference: DOP853 rtol 1e-13; CVODE Adams rtol 1e-12 agrees to {error(check.displacement, x_ref):.1e}")

    contestants = [Baseline(scene), Chainode(scene, "cvode-adams", "sksundae")]
    if ok:
        contestants.append(Chainode(scene, "cvode-adams", "ctypes"))
    contestants.append(Chainode(scene, "cvode-bdf", "sksundae"))
    if ok:
        contestants.append(Chainode(scene, "cvode-bdf", "ctypes"))

    settings = {}
    for c in contestants:
        c(1e-6)                                               # compile / load before anything is judged
        r, e = loosest_rtol(c, x_ref, args.target)
        settings[c.label] = (r, e, c(r)[1] if math.isfinite(r) else 0)
        print(f"  {c.label:34s} rtol {r:.3g} -> error {e:.2e}")

    times = {c.label: [] for c in contestants}
    for c in contestants:                                      # warm-up
        if math.isfinite(settings[c.label][0]):
            c(settings[c.label][0])
    for _ in range(args.repeats):                              # round-robin: load noise hits all alike
        for c in contestants:
            r = settings[c.label][0]
            if not math.isfinite(r):
                continue
            t0 = time.perf_counter()
            c(r)
            times[c.label].append(time.perf_counter() - t0)

    base = statistics.median(times[contestants[0].label])
    print(f"\nequal error {args.target:g} on the reference scene (M = 140, T = 2, 201 outputs); "
          f"median of {args.repeats} runs")
    print(f"{'contestant':34s} {'rtol':>9s} {'error':>9s} {'RHS calls':>10s} {'median s':>9s} {'min s':>8s} "
          f"{'speed-up':>9s}")
    for c in contestants:
        r, e, nrhs = settings[c.label]
        ts = times[c.label]
        if not ts:
            print(f"{c.label:34s} {'-':>9s}")
            continue
        med = statistics.median(ts)
        print(f"{c.label:34s} {r:9.3g} {e:9.2e} {nrhs:10d} {med:9.4f} {min(ts):8.4f} {base / med:8.1f}x")
    if ok:
        fast = statistics.median(times["cvode-adams [ctypes]"])
        ratio = base / fast
        verdict = "met" if ratio >= 4 else "NOT met"
        print(f"\nratio baseline / cvode-adams [ctypes] = {ratio:.1f} (target >= 4): {verdict}")
        fb = statistics.median(times["cvode-adams [sksundae]"])
        print(f"ratio cvode-adams [sksundae] / cvode-adams [ctypes] = {fb / fast:.1f}")
    print(f"{load_average()} (end)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
