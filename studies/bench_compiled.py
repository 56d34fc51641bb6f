"""Work at equal error: compiled DP5(4)+PI against scipy, on the reference scene.

The reference scene (the paper's granular container, impact 0.2 m/s, T = 2 program
time units, 201 output times) is integrated by

- ``DOP853 + numpy RHS``: what a user script does — scipy ``solve_ivp(method="DOP853")``
  on a plain vectorised numpy right-hand side written below;
- ``RK45 (numba RHS)``: chainode's ``'RK45'`` method (scipy's stepper on the compiled kernel);
- ``dp5``: chainode's compiled Dormand–Prince 5(4) with PI control;
- ``verlet``: chainode's compiled velocity Verlet (step ``dt`` instead of ``rtol``).

Error = max over output times and beads of ``|x − x_ref| / max |x_ref|``; the reference
is the better of two methods at tight tolerance (``dp5`` and ``DOP853`` on the compiled
kernel), whose disagreement is printed. For each method the loosest tolerance (or
largest step) reaching the target error is found by a scan and a log-bisection; then
every method is timed round-robin (one warm-up, several repeats, median), whole
:func:`chainode.solve` calls, output recording included.

Run: ``python studies/bench_compiled.py [--target 1e-4] [--repeats 7]``.
"""

from __future__ import annotations

import argparse
import builtins
import math
import statistics
import time
import warnings

import numpy as np
from _shared import check_numpy_rhs, load_average, numpy_rhs_factory
from scipy.integrate import solve_ivp

import chainode as cn
from chainode.files import write_text
from chainode.solvers import resolve_atol

T2 = cn.PROGRAM_UNITS.to_si(2.0, "time")


# ------------------------------------------------------------------ user script
# ------------------------------------------------------------------ methods
class Method:
    """One contender: ``run(knob) -> displacement (n_times, M)``; ``knob`` is rtol or dt."""

    def __init__(self, name, run, knob_name="rtol"):
        self.name, self.run, self.knob_name = name, run, knob_name


def make_methods(scene: cn.Scene) -> list[Method]:
    chain = scene.chain
    M = chain.n_beads
    f_np = numpy_rhs_factory(chain)
    y0_int = scene.initial_state()
    y0_split = np.concatenate([y0_int[0::2], y0_int[1::2]])

    def user_dop853(rtol):
        a = resolve_atol(scene, rtol, None)   # the same absolute tolerances as chainode's
        atol = np.concatenate([a[0::2], a[1::2]])
        sol = solve_ivp(f_np, (scene.t_start, scene.t_end), y0_split, method="DOP853", t_eval=scene.times,
                        rtol=rtol, atol=atol)
        if not sol.success:
            raise RuntimeError(sol.message)
        return sol.y[:M].T

    def chainode_method(name, knob):
        def run(value):
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")   # loose runs are flagged suspect; the error says it
                kw = {"dt": value} if knob == "dt" else {"rtol": value}
                return cn.solve(scene, name, **kw).displacement
        return run

    return [
        Method("DOP853 + numpy RHS", user_dop853),
        Method("RK45 (numba RHS)", chainode_method("RK45", "rtol")),
        Method("dp5", chainode_method("dp5", "rtol")),
        Method("verlet", chainode_method("verlet", "dt"), knob_name="dt"),
    ]


# ------------------------------------------------------------------ error & search
def rel_error(x, x_ref) -> float:
    return float(np.max(np.abs(x - x_ref)) / np.max(np.abs(x_ref)))


def find_knob(method: Method, x_ref, target: float, start: float, factor: float, n_bisect: int = 6):
    """The loosest knob (largest rtol or dt) whose error is <= target.

    Scan ``start, start/factor, ...`` until the error is below ``target``, then bisect
    (in log) between the last failing and the first passing value. The error need not be
    monotone in the knob (DOP853's is not): the answer is a tested value that passes.
    """
    tried = {}

    def err(v):
        if v not in tried:
            try:
                tried[v] = rel_error(method.run(v), x_ref)
            except Exception:                       # a failed run is no point
                tried[v] = math.inf
        return tried[v]

    hi, lo = start, None
    for _ in range(40):
        if err(hi) <= target:
            lo = hi
            break
        hi /= factor
    if lo is None:
        raise RuntimeError(f"{method.name}: no {method.knob_name} down to {hi:.3g} reaches {target:g}")
    bad = lo * factor if lo != start else None
    if bad is not None:
        good = lo
        for _ in range(n_bisect):
            mid = math.sqrt(good * bad)
            if err(mid) <= target:
                good = mid
            else:
                bad = mid
        lo = good
    return lo, tried[lo], len(tried)


def time_round_robin(calls: dict, repeats: int) -> dict:
    """Median and minimum wall time of each call, measured interleaved after one warm-up each."""
    for c in calls.values():
        c()
    times = {name: [] for name in calls}
    for _ in range(repeats):
        for name, c in calls.items():
            t0 = time.perf_counter()
            c()
            times[name].append(time.perf_counter() - t0)
    return {n: (statistics.median(v), min(v)) for n, v in times.items()}


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--target", type=float, default=1e-4, help="relative error to reach (default 1e-4)")
    ap.add_argument("--repeats", type=int, default=7, help="timed repeats per method (default 7)")
    ap.add_argument("--ref-rtol", type=float, default=1e-13, help="rtol of the two reference runs")
    ap.add_argument("--save", default=None, help="also write the printed report to this text file")
    args = ap.parse_args(argv)
    lines = []

    def print(*parts):                      # the report goes to stdout and, with --save, to a file
        text = " ".join(str(p) for p in parts)
        lines.append(text)
        builtins.print(text, flush=True)

    scene = cn.Scene(cn.Chain.container(), impact_velocity=0.2, t_end=T2, n_out=201)
    print(f"{load_average()} (start)")
    print(f"scene: container, M = {scene.chain.n_beads}, v0 = 0.2 m/s, T = {T2:.5g} s, "
          f"{scene.times.size} output times")
    diff = check_numpy_rhs(scene.chain, numpy_rhs_factory(scene.chain))
    print(f"numpy RHS vs kernel: max relative difference {diff:.2e}")

    ref_a = cn.solve(scene, "dp5", rtol=args.ref_rtol).displacement
    ref_b = cn.solve(scene, "DOP853", rtol=args.ref_rtol).displacement
    agreement = rel_error(ref_a, ref_b)
    print(f"reference: dp5 and DOP853 (numba RHS) at rtol {args.ref_rtol:g} agree to {agreement:.2e}")
    x_ref = ref_a

    methods = make_methods(scene)
    dt0 = cn.solvers.compiled.default_verlet_step(scene)
    chosen = {}
    for m in methods:
        if m.knob_name == "dt":
            knob, err, n = find_knob(m, x_ref, args.target, start=dt0, factor=2.0)
        else:
            knob, err, n = find_knob(m, x_ref, args.target, start=1e-4, factor=10 ** 0.5)
        chosen[m.name] = (knob, err)
        print(f"  {m.name:22s} {m.knob_name} = {knob:.3e} -> error {err:.2e}  ({n} runs)")

    calls = {m.name: (lambda m=m: m.run(chosen[m.name][0])) for m in methods}
    timing = time_round_robin(calls, args.repeats)
    print(f"\ntime to error <= {args.target:g} (median / min of {args.repeats}, one warm-up; whole solve calls):")
    for name, (med, mn) in timing.items():
        print(f"  {name:22s} {med * 1e3:9.2f} ms  / {mn * 1e3:9.2f} ms   error {chosen[name][1]:.2e}")
    dp5 = timing["dp5"][0]
    ratios = {
        "DOP853+numpy / dp5": timing["DOP853 + numpy RHS"][0] / dp5,
        "RK45(numba) / dp5": timing["RK45 (numba RHS)"][0] / dp5,
        "verlet / dp5": timing["verlet"][0] / dp5,
    }
    print("\nratios of medians:")
    for k, v in ratios.items():
        print(f"  {k:22s} {v:7.1f}x")
    print(f"{load_average()} (end)")
    if args.save:
        write_text(args.save, "\n".join(lines) + "\n")
    return {"agreement": agreement, "chosen": chosen, "timing": timing, "ratios": ratios}


if __name__ == "__main__":
    main()
