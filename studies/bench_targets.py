"""The kernel's performance targets, measured side by side in one run.

Printed, with the machine's load average before and after (the numbers are medians of
whole :func:`chainode.solve` calls timed round-robin; compare the ratios, which share
the machine's state, more than the absolute times):

P1 (reference container, M = 140, T = 2 program time units, 201 outputs, error 1e-4)
    ``dp5`` against a user's scipy ``DOP853`` script on a vectorised numpy RHS, at the
    *best* grid tolerance (the cheapest run meeting the error) and at the *safe* one (the
    loosest tolerance at which that run and every tighter one meet it); target >= 40x.
    And ``dp5`` against its own RHS-only limit: its RHS calls, made as ``kernel.rhs`` calls in a
    compiled loop at the states the run steps through (the start of each accepted step: the run
    resumed one step at a time); target <= 1.5x. An RHS call costs more where more contacts are
    closed, and the steps crowd into the busy part of the run, so the output states (uniform in time)
    would underestimate it: the ratio to that cheaper limit is printed beside. The whole ``solve``
    call and its limit are timed in pairs, next to each other (the host's speed drifts by tens of
    percent within a minute: a limit timed apart from the call would carry that drift into the
    ratio); the median of the pairs' ratios and its quartiles. The rest of the loop is split into
    the attempts' own arithmetic (``_dopri.attempt_arithmetic``) and the rest, from the loop's source.
P3 (traverse of a uniform steel chain, beads 1, M/2, M recorded, dp5 rtol 1e-8, active window)
    M = 1e4, 1e5, 1e6, each in its own process: wall time (target <= 1.5 s at 1e5, <= 20 s
    at 1e6), cost per bead (linear in M: constant), steps, mean window, peak RSS; and the
    solve's memory split into (a) the chain's description, (b) the frozen beads' state (both
    O(M) by nature) and (c) the rest, which should be flat in M (O(window + recorded)).
CVODE Adams, direct path
    At equal error 1e-4: its time against ``dp5`` (best and safe tolerance); its time split
    into ours (RHS calls times the cost of one compiled callback, measured by calling the
    callback itself in a compiled loop) and SUNDIALS' own (the rest).

Run: ``python studies/bench_targets.py [--quick] [--p1 | --p3] [--repeats 5] [--out results]`` (the report
is also written to ``<out>/bench_targets.txt``).
``--quick`` uses a coarse tolerance grid, fewer repeats and P3 up to M = 1e5; ``--p1`` runs P1 and CVODE
only, ``--p3`` P3 only.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import subprocess
import sys
import time
import warnings

import numpy as np
from _shared import check_numpy_rhs, load_average, numpy_rhs_factory
from scipy.integrate import solve_ivp

import chainode as cn
from chainode import kernel
from chainode._jit import subnormals_flushed
from chainode.benchmark import make_reference, safe_index
from chainode.files import write_text
from chainode.solvers import resolve_atol

T2 = cn.PROGRAM_UNITS.to_si(2.0, "time")
TARGET = 1e-4
LINES: list[str] = []


def say(text: str = "") -> None:
    print(text, flush=True)
    LINES.append(text)


def median_time(fn, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def round_robin(fns: dict, repeats: int) -> dict:
    """Median wall time of each callable, timed in turns (one warm-up each)."""
    for fn in fns.values():
        fn()
    times = {k: [] for k in fns}
    for _ in range(repeats):
        for k, fn in fns.items():
            t0 = time.perf_counter()
            fn()
            times[k].append(time.perf_counter() - t0)
    return {k: statistics.median(v) for k, v in times.items()}


# ------------------------------------------------------------------------ P1
def reference_scene() -> cn.Scene:
    return cn.Scene(cn.Chain.container(), impact_velocity=0.2, t_end=T2, n_out=201)


def error(x, ref) -> float:
    return float(np.max(np.abs(x - ref)) / np.max(np.abs(ref)))


def dop853_script(scene: cn.Scene):
    chain = scene.chain
    M = chain.n_beads
    f = numpy_rhs_factory(chain)
    check_numpy_rhs(chain, f)
    y0 = scene.initial_state()
    y0 = np.concatenate([y0[0::2], y0[1::2]])

    def run(rtol):
        a = resolve_atol(scene, rtol, None)
        sol = solve_ivp(f, (scene.t_start, scene.t_end), y0, method="DOP853", t_eval=scene.times, rtol=rtol,
                        atol=np.concatenate([a[0::2], a[1::2]]))
        if not sol.success:
            raise RuntimeError(sol.message)
        return sol.y[:M].T

    return run


def solve_quiet(scene, method, rtol):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return cn.solve(scene, method, rtol=rtol, raise_on_failure=False)


def grid_points(runner, grid, ref) -> list[tuple[float, float, object]]:
    """``(rtol, error, result)`` loosest first."""
    out = []
    for rtol in grid:
        res = runner(rtol)
        x = res.displacement if hasattr(res, "displacement") else res
        out.append((rtol, error(x, ref) if np.all(np.isfinite(x)) else math.inf, res))
    return out


def describe(points, i) -> str:
    return "not met" if i is None else f"rtol {points[i][0]:.3g} (error {points[i][1]:.2e})"


def best_and_safe(points) -> tuple[int | None, int | None]:
    errs = [e for _, e, _ in points]
    meets = [i for i, e in enumerate(errs) if e <= TARGET]
    best = meets[0] if meets else None          # the loosest passing point is the cheapest one
    return best, safe_index(errs, TARGET)


def rhs_loop(P, states):
    """A callable ``run(n)`` that makes ``n`` ``kernel.rhs`` calls in a compiled loop, cycling over ``states``."""
    import numba

    @numba.njit
    def loop(Y, out, P, n):
        j = 0
        for _ in range(n):
            kernel.rhs(Y[j], out, P)
            j += 1
            if j == Y.shape[0]:
                j = 0

    Y = np.ascontiguousarray(states)
    out = np.empty(Y.shape[1])
    loop(Y, out, P, 1)
    return lambda n: loop(Y, out, P, n)


def step_states(scene: cn.Scene, rtol: float, nsteps: int) -> np.ndarray:
    """The state at the start of every accepted step of the dp5 run at ``rtol`` (``nsteps`` steps), shape
    ``(nsteps, 2M)``.

    The compiled loop (:func:`chainode.solvers._dopri.advance`, set up as ``dp5`` sets it up) is
    resumed one accepted step at a time (``max_num_steps`` raised by one each call), which takes the
    run's own steps: the step sizes do not depend on the output times. These are the states the run's
    RHS calls are made near (its stage states lie within one step of them), weighted as its steps are;
    the output states sample the run uniformly in time instead.
    """
    from chainode.solvers import _dopri, compiled
    from chainode.solvers.api import resolve_tolerance
    from chainode.trajectory import Recorder

    P = scene.kernel_params()
    atol = compiled._tolerance(resolve_tolerance(scene, rtol, None), P).expand()
    rec = Recorder(scene, P)
    plan = rec.row_plan(kernel.state_size(P))
    t_end = np.array([scene.t_end])
    y0 = compiled._initial(scene, P, False)
    w = _dopri.new_work(y0, scene.t_start, scene.t_end, 0.0, scene.t_end - scene.t_start)
    out = np.empty((nsteps, y0.size))
    with subnormals_flushed():
        w.s[_dopri.H] = _dopri.initial_step(w, rtol, atol, P)
        Yout = compiled._buffer(1, kernel.state_size(P), rec)
        for k in range(nsteps):
            out[k] = w.y
            status, _ = _dopri.advance(w, t_end, 0, Yout, rtol, atol, k + 1, P, plan)
            if status == _dopri.SUCCESS and k + 1 < nsteps:
                raise RuntimeError(f"bench_targets: the run resumed step by step ended after {k + 1} steps, "
                                   f"not {nsteps}")
    if int(w.n[_dopri.NSTEPS]) != nsteps:
        raise RuntimeError(f"bench_targets: the run resumed step by step took {int(w.n[_dopri.NSTEPS])} steps, "
                           f"not the run's {nsteps}")
    return out


def rhs_cost(P, states, repeats: int) -> float:
    """Median cost (s) of one ``kernel.rhs`` call in a compiled loop, averaged over ``states``."""
    run = rhs_loop(P, states)
    n = max(1, 20000 // len(states)) * len(states)
    return median_time(lambda: run(n), repeats) / n


def attempt_runs(scene, P, state, rtol, h) -> dict:
    """Callables ``run(n)`` of ``n`` attempts of the dp5 loop at ``state`` with a step ``h`` (s), none taken:
    ``"in_place"`` whole attempts without the loop's bookkeeping
    (:func:`chainode.solvers._dopri.attempts_in_place`), ``"arithmetic"`` their vector arithmetic without the
    RHS calls (:func:`chainode.solvers._dopri.attempt_arithmetic`), ``"limit_here"`` their 6 RHS calls each
    at that state, back to back (the RHS-only limit of those attempts)."""
    from chainode.solvers import _dopri

    atol = resolve_atol(scene, rtol, None)
    w = _dopri.new_work(np.ascontiguousarray(state), scene.t_start, scene.t_end, 0.0, scene.t_end)
    _dopri.initial_step(w, rtol, atol, P)
    _dopri.attempts_in_place(w, h, rtol, atol, P, 1)
    _dopri.attempt_arithmetic(w, h, rtol, atol, P, 1)
    here = rhs_loop(P, np.ascontiguousarray(state)[None, :])
    return {"in_place": lambda n: _dopri.attempts_in_place(w, h, rtol, atol, P, n),
            "arithmetic": lambda n: _dopri.attempt_arithmetic(w, h, rtol, atol, P, n),
            "limit_here": lambda n: here(6 * n)}


def paired_limit(fn, P, states, repeats: int, attempts_of=None, steps=None) -> dict:
    """``fn()`` (a dp5 solve) and its RHS-only limit timed in pairs, next to each other.

    Each pair times one call of ``fn`` and, right before or after it (the order alternates), as many
    ``kernel.rhs`` calls in a compiled loop as that solve made (over ``states``); with ``attempts_of``
    (:func:`attempt_runs`), as many attempts without bookkeeping and their arithmetic alone as well. The
    ratio of a pair shares the machine's state; the host's speed can drift by tens of percent within a
    minute, so a limit timed at another moment than the call would not. Returns the medians over the
    pairs of the call's time, its integration's own time (``stats.wall_time``), the limit's time, the
    ratios to the limit, the quartiles of the whole call's ratio, the rest of the loop (integration
    less limit) and the Python around it (call less integration), each the median of the pairs'
    differences, and what chaining an attempt's parts costs (whole attempts less their RHS calls at
    the same state and their arithmetic, also as a ratio to those RHS calls).
    """
    st = fn().stats
    nrhs, attempts = st.nrhs, st.nsteps + st.nreject
    if nrhs == 0 or attempts == 0:
        raise RuntimeError(f"bench_targets: the dp5 run took no step ({st.nsteps} steps, {nrhs} RHS calls): there "
                           "is no RHS-only limit to time")
    run = rhs_loop(P, states)
    run(nrhs)
    parts = {"limit": lambda: run(nrhs)}
    if steps is not None:                       # the same calls at the states the run steps through
        run_steps = rhs_loop(P, steps)
        parts["limit_steps"] = lambda: run_steps(nrhs)
    for name, f in (attempts_of or {}).items():
        parts[name] = (lambda f=f: f(attempts))
    times = {k: [] for k in ("call", "own", *parts)}
    order = ["call", *parts]
    for r in range(repeats):
        for part in (order if r % 2 == 0 else order[::-1]):
            t0 = time.perf_counter()
            if part == "call":
                res = fn()
                times["call"].append(time.perf_counter() - t0)
                times["own"].append(res.stats.wall_time)
            else:
                parts[part]()
                times[part].append(time.perf_counter() - t0)
    ratios = {k: [a / q for a, q in zip(v, times["limit"])] for k, v in times.items() if k != "limit"}
    if steps is not None:
        ratios["steps_call"] = [c / q for c, q in zip(times["call"], times["limit_steps"])]
        ratios["steps_own"] = [o / q for o, q in zip(times["own"], times["limit_steps"])]
    def quartiles(v):
        return statistics.quantiles(v, n=4)[::2] if len(v) > 1 else [v[0]] * 2

    q1, q3 = quartiles(ratios["call"])
    out = {"nrhs": nrhs, "attempts": attempts, "q1": q1, "q3": q3}
    if steps is not None:
        out["steps_q1"], out["steps_q3"] = quartiles(ratios["steps_call"])
    out.update({k: statistics.median(v) for k, v in times.items()})
    out.update({f"ratio_{k}": statistics.median(v) for k, v in ratios.items()})
    if steps is not None:                       # the rest of the loop, within each pair
        out["rest_steps"] = statistics.median(o - q for o, q in zip(times["own"], times["limit_steps"]))
    out["python"] = statistics.median(c - o for c, o in zip(times["call"], times["own"]))
    if "in_place" in times:          # what chaining costs: the attempts whole less their parts, at one state
        extra = [a - q - b for a, q, b in zip(times["in_place"], times["limit_here"], times["arithmetic"])]
        out["chaining"] = statistics.median(extra)
        out["ratio_chaining"] = statistics.median(c / q for c, q in zip(extra, times["limit_here"]))
    return out


def callback_cost(P, states, repeats: int) -> float:
    """Median cost (s) of one call of the direct CVODE path's compiled RHS callback (fake N_Vectors)."""
    import numba

    from chainode.solvers import _sundials

    rhs_cb, _ = _sundials.callbacks(P.kinds, P.spec)
    pack = _sundials.pack_params(P)
    n = states.shape[1]
    y, yd = np.zeros(n), np.zeros(n)
    keep = []

    def nvec(a):                    # N_Vector -> content -> data, as the callback reads it
        content = np.zeros(2, dtype=np.int64)
        content[1] = a.ctypes.data
        vec = np.zeros(3, dtype=np.int64)
        vec[0] = content.ctypes.data
        keep.extend([content, vec])
        return vec.ctypes.data

    vy, vd = nvec(y), nvec(yd)
    cfn = rhs_cb.ctypes

    @numba.njit
    def loop(f, Y, y, vy, vd, ud, n):
        for _ in range(n):
            for j in range(Y.shape[0]):
                y[:] = Y[j]
                f(0.0, vy, vd, ud)

    @numba.njit
    def copies(Y, y, n):
        for _ in range(n):
            for j in range(Y.shape[0]):
                y[:] = Y[j]

    Y = np.ascontiguousarray(states)
    loop(cfn, Y, y, vy, vd, pack.ctypes.data, 1)
    copies(Y, y, 1)
    reps = max(1, 20000 // Y.shape[0])
    t_all = median_time(lambda: loop(cfn, Y, y, vy, vd, pack.ctypes.data, reps), repeats)
    t_copy = median_time(lambda: copies(Y, y, reps), repeats)
    return (t_all - t_copy) / (reps * Y.shape[0])


def p1_and_cvode(quick: bool, repeats: int) -> None:
    scene = reference_scene()
    say("P1 and CVODE: reference container (M = 140, T = 2, 201 outputs), error target 1e-4")
    t0 = time.perf_counter()
    ref = make_reference(scene)
    say(f"  reference: {' and '.join(ref.methods)} at rtol {ref.rtol:g}, disagreement {ref.uncertainty:.1e} "
        f"({time.perf_counter() - t0:.0f} s)")
    step = 0.5 if quick else 0.125
    grid = [10.0 ** -e for e in np.arange(5.0, 11.0 + 1e-9, step)]
    script = dop853_script(scene)
    contenders = {
        "dp5": grid_points(lambda r: solve_quiet(scene, "dp5", r), grid, ref.displacement),
        "DOP853 script": grid_points(script, [g for g in grid if g <= 1e-6], ref.displacement),
        "cvode-adams": grid_points(lambda r: solve_quiet(scene, "cvode-adams", r), grid, ref.displacement),
    }
    chosen = {}
    for name, pts in contenders.items():
        b, s = best_and_safe(pts)
        chosen[name] = (pts, b, s)
        say(f"  {name:14s} best {describe(pts, b)}; safe {describe(pts, s)}")
    if contenders["cvode-adams"][0][2].stats.extra.get("path") != "ctypes":
        say("  (cvode-adams ran the scikit-sundae fallback, not the direct path)")

    fns, labels, same = {}, {}, {}
    for name, (pts, b, s) in chosen.items():
        for tag, i in (("best", b), ("safe", s)):
            if i is None:
                continue
            r = pts[i][0]
            key = f"{name} {tag}"
            labels[key] = (name, r, pts[i])
            if tag == "safe" and i == b:            # the same run: timed once
                same[key] = f"{name} best"
                continue
            if name == "DOP853 script":
                fns[key] = (lambda r=r: script(r))
            else:
                fns[key] = (lambda r=r, m=name: solve_quiet(scene, m, r))
    with subnormals_flushed():                      # as inside the compiled loops (numpy unaffected)
        med = round_robin(fns, repeats)
    med.update({k: med[v] for k, v in same.items()})
    say(f"\n  {'run':20s} {'rtol':>9s} {'error':>9s} {'RHS calls':>10s} {'median s':>9s}")
    for key, t in med.items():
        name, r, (_, e, res) = labels[key]
        nrhs = res.stats.nrhs if hasattr(res, "stats") else "-"
        say(f"  {key:20s} {r:9.3g} {e:9.2e} {nrhs!s:>10s} {t:9.4f}")

    P = scene.kernel_params()
    dp = chosen["dp5"][0][chosen["dp5"][2] if chosen["dp5"][2] is not None else 0][2]
    states = np.empty((dp.time.size, 2 * scene.chain.n_beads))
    states[:, 0::2], states[:, 1::2] = dp.displacement, dp.velocity
    n_pairs = 8 * repeats + 1
    pairs = {}
    with subnormals_flushed():                      # the compiled loops run so
        c_rhs = rhs_cost(P, states, repeats)
        for key in ("dp5 best", "dp5 safe"):
            if key in fns:
                st = labels[key][2][2].stats
                h = (scene.t_end - scene.t_start) / max(st.nsteps, 1)  # the run's mean step
                runs = attempt_runs(scene, P, states[states.shape[0] // 2], labels[key][1], h)
                steps = step_states(scene, labels[key][1], st.nsteps)
                pairs[key] = paired_limit(fns[key], P, states, n_pairs, runs, steps)
    pairs.update({k: pairs[v] for k, v in same.items() if v in pairs})
    say(f"\n  one kernel.rhs call in a compiled loop: {1e9 * c_rhs:.0f} ns (median over the run's output states, "
        "timed alone)")
    for tag in ("best", "safe"):
        k_dp, k_sc = f"dp5 {tag}", f"DOP853 script {tag}"
        if k_dp in med and k_sc in med:
            ratio = med[k_sc] / med[k_dp]
            verdict = "met" if ratio >= 40 else "NOT met"
            say(f"  P1 {tag}: DOP853 script / dp5 = {ratio:.1f}x (target >= 40x: {verdict})")
        if k_dp in pairs:
            pr = pairs[k_dp]
            nrhs, lim, ratio = pr["nrhs"], pr["limit"], pr["ratio_call"]
            ls, r_steps = pr["limit_steps"], pr["ratio_steps_call"]
            nsteps = labels[k_dp][2][2].stats.nsteps
            say(f"  P1 {tag}: dp5 / RHS-only limit = {r_steps:.2f}x, quartiles {pr['steps_q1']:.2f}-"
                f"{pr['steps_q3']:.2f} over {n_pairs} pairs (target <= 1.5x: {'met' if r_steps <= 1.5 else 'NOT met'})")
            say(f"       (a pair: one whole dp5 call, {pr['call']:.4f} s median, and its {nrhs} RHS calls in a "
                f"compiled loop at the states the run steps through, the start of each of its {nsteps} accepted "
                f"steps: {ls:.4f} s median, {1e9 * ls / nrhs:.0f} ns a call; timed next to each other; its "
                f"integration alone, stats.wall_time {pr['own']:.4f} s, {pr['ratio_steps_own']:.2f}x; the whole "
                "call is what the target counts)")
            say(f"       (the same calls at the run's {states.shape[0]} output states instead, which sample it "
                f"uniformly in time where its steps crowd into the busy part: {lim:.4f} s, {1e9 * lim / nrhs:.0f} ns "
                f"a call; dp5 / that = {ratio:.2f}x, quartiles {pr['q1']:.2f}-{pr['q3']:.2f}; integration alone "
                f"{pr['ratio_own']:.2f}x)")
            attempts = pr["attempts"]
            say(f"       per step attempt ({attempts} attempts): RHS calls {1e6 * ls / attempts:.2f} us, the rest "
                f"of the loop {1e6 * pr['rest_steps'] / attempts:.2f} us; outside the loop (Python set-up and results) "
                f"{1e3 * pr['python']:.2f} ms a call")
            if "arithmetic" in pr:
                ra = pr["arithmetic"] / ls
                per = 1e6 * pr["arithmetic"] / attempts
                say(f"       of the rest, the attempts' own arithmetic (stage states, solution, error norm, "
                    f"controller; _dopri.attempt_arithmetic, the loop's source, in the same pairs): {per:.2f} us an "
                    f"attempt, {ra:.2f}x the limit: the RHS calls and it, timed apart, sum to {1 + ra:.2f}x")
                say(f"       the same attempts whole, at the run's middle output state with its mean step, without the "
                    f"loop's bookkeeping (_dopri.attempts_in_place, same pairs): "
                    f"{1e6 * pr['in_place'] / attempts:.2f} us an attempt; less their RHS calls at that state "
                    f"({1e6 * pr['limit_here'] / attempts:.2f} us) and their arithmetic: "
                    f"{1e6 * pr['chaining'] / attempts:+.2f} us, {pr['ratio_chaining']:+.2f}x of those RHS calls, "
                    "is what chaining them costs (each RHS call waits for the stage state before it, each stage "
                    "state for the call before it; calls timed back to back overlap)")
    if "cvode-adams safe" in med or "cvode-adams best" in med:
        with subnormals_flushed():
            c_cb = callback_cost(P, states, repeats)
        for tag in ("best", "safe"):
            k = f"cvode-adams {tag}"
            if k not in med:
                continue
            nrhs = labels[k][2][2].stats.nrhs
            ours, own = nrhs * c_cb, med[k] - nrhs * c_cb
            vs_dp5 = f"; {med[k] / med[f'dp5 {tag}']:.1f}x the time of dp5 {tag}" if f"dp5 {tag}" in med else ""
            say(f"  CVODE Adams {tag}: {med[k]:.4f} s = ours {ours:.4f} s ({nrhs} RHS callbacks x {1e9 * c_cb:.0f} ns)"
                f" + SUNDIALS' own {own:.4f} s ({1e6 * own / nrhs:.2f} us per RHS call){vs_dp5}")


# ------------------------------------------------------------------------ P3
R, D, V0 = 4e-3, 8e-3, 0.2


def traverse_scene(M: int) -> cn.Scene:
    ch2 = cn.Chain.uniform(2, radius=R)
    c = math.sqrt(ch2.k[0] * D**2.5 / ch2.mass[0])
    vs = (16 / 25) ** 0.2 * c**0.8 * (0.68 * V0) ** 0.2          # Nesterenko, peak bead velocity ~0.68 v0
    return cn.Scene(cn.Chain.uniform(M, radius=R), impact_velocity=V0, t_end=1.03 * (M - 1) * D / vs, n_out=101,
                    beads=[1, max(1, M // 2), M])


def _rss_mb() -> float:
    """Resident memory now (MB; NaN where /proc is missing)."""
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("VmRSS:"):
                    return float(line.split()[1]) / 1024.0
    except OSError:
        pass
    return float("nan")


def _array_bytes(obj) -> int:
    """Bytes of the numpy arrays among the fields of ``obj`` (a NamedTuple or a dataclass)."""
    values = obj if isinstance(obj, tuple) else vars(obj).values()
    return sum(v.nbytes for v in values if isinstance(v, np.ndarray))


def _nested_bytes(obj, seen=None) -> int:
    """Bytes of the numpy arrays in ``obj`` and in the tuples, lists, dicts and object attributes it holds."""
    seen = set() if seen is None else seen
    if id(obj) in seen:
        return 0
    seen.add(id(obj))
    if isinstance(obj, np.ndarray):
        return obj.nbytes
    if isinstance(obj, dict):
        return sum(_nested_bytes(v, seen) for v in obj.values())
    if isinstance(obj, (tuple, list)):
        return sum(_nested_bytes(v, seen) for v in obj)
    if hasattr(obj, "__dict__"):
        return _nested_bytes(vars(obj), seen)
    return 0


def p3_child(M: int, repeats: int) -> None:
    """Run in a fresh process: one traverse, warm-up included; prints a JSON line.

    The memory of the traced solve is split into (a) the chain's own description (the
    KernelParams the solve builds; the Chain's arrays, made before it, are counted beside),
    (b) what an exact freeze needs per bead (the frozen beads' ballistic state) and (c) the
    rest, with the parts of (c) known to span the chain (output rows, atol, initial state).
    """
    import resource
    import tracemalloc

    from chainode.solvers import _active, compiled
    from chainode.trajectory import Recorder

    warnings.simplefilter("ignore")
    scene = traverse_scene(M)
    small = traverse_scene(200)
    kw = {"rtol": 1e-8, "active": True}      # ~15 steps a bead: the default step limit follows M
    cn.solve(small, "dp5", **kw)                                    # compile / load the cache outside the timing
    made = []
    new_active_work = _active.new_active_work

    def keep(*args, **kwargs):                                      # the run's ActiveWork, to measure (b)
        made.append(new_active_work(*args, **kwargs))
        return made[-1]

    initial, tolerance = compiled._initial, compiled._tolerance
    held = {}                                                       # what the solve allocates, to measure

    def keep_initial(*args):
        held["initial state"] = initial(*args)
        return held["initial state"]

    def keep_tolerance(*args):
        held["atol"] = tolerance(*args)
        return held["atol"]

    advance = _active.advance_dp5
    phase = {}                                                      # peaks: set-up, integration, after it

    def split_peak(*args):                                          # the peak up to here goes to its phase
        phase["setup" if not phase else "loop"] = max(phase.get("loop", 0), tracemalloc.get_traced_memory()[1])
        tracemalloc.reset_peak()
        out = advance(*args)
        phase["loop"] = max(phase.get("loop", 0), tracemalloc.get_traced_memory()[1])
        tracemalloc.reset_peak()
        return out

    rss_before = _rss_mb()
    _active.new_active_work, _active.advance_dp5 = keep, split_peak
    compiled._initial, compiled._tolerance = keep_initial, keep_tolerance
    tracemalloc.start()                                             # numpy's arrays are traced too
    tr = cn.solve(scene, "dp5", **kw)
    phase["after"] = tracemalloc.get_traced_memory()[1]             # results, checks of the trajectory
    tracemalloc.stop()
    _active.new_active_work, _active.advance_dp5 = new_active_work, advance
    compiled._initial, compiled._tolerance = initial, tolerance
    traced_peak = max(phase.values())
    loop_peak = phase["loop"]
    P = scene.kernel_params()
    aw = made[-1]
    n_state = kernel.state_size(P)
    params_b = _array_bytes(P)                                      # (a), built inside the solve
    chain_b = _array_bytes(scene.model_chain)                       # (a), the user's, made before it
    freeze_b = aw.xf.nbytes + aw.vf.nbytes + aw.tf.nbytes           # (b)
    rest_b = traced_peak - params_b - freeze_b                      # (c)
    loop_rest_b = loop_peak - params_b - freeze_b                   # (c) from the integration on
    rec = Recorder(scene, P)                                        # the solve's output rows: compact, per
    rec.row_plan()                                                  # recorded bead
    out_b = compiled._buffer(scene.times.size, n_state, rec).nbytes
    memo = {k: v for k, v in getattr(scene, "_memo", {}).items() if k != "kernel_params"}
    spans = {"output rows": out_b,
             "atol": held["atol"].values.nbytes,                   # the tolerances the loop reads (compact or not)
             "initial state": held["initial state"].nbytes,        # the state the window's buffer is built from
             "scene memo": _nested_bytes(list(memo.values()))}     # what the solve keeps per scene (checks)
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        tr = cn.solve(scene, "dp5", **kw)
        times.append(time.perf_counter() - t0)
    ex = tr.stats.extra
    reached = bool(np.nanmax(np.abs(tr.velocity[:, -1])) > 0.1 * V0)
    print(json.dumps({"M": M, "wall": statistics.median(times), "walls": times, "steps": tr.stats.nsteps,
                      "attempts": tr.stats.nsteps + tr.stats.nreject, "mean": ex["active_mean"],
                      "buffer_beads": ex["buffer_beads"],
                      "rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0, "rss_before": rss_before,
                      "traced_mb": traced_peak / 2**20, "params_b": params_b, "chain_b": chain_b, "freeze_b": freeze_b,
                      "rest_b": rest_b, "loop_rest_b": loop_rest_b, "setup_mb": phase["setup"] / 2**20,
                      "after_mb": phase["after"] / 2**20,
                      "spans": spans, "reached": reached, "energy_error": float(tr.energy_error)}))


def p3(sizes, repeats: int) -> None:
    say("\nP3: traverse of a uniform steel chain (dp5 rtol 1e-8, active window; beads 1, M/2, M recorded)")
    say("  each M in a fresh process; 'solve MB' is the peak of the arrays one solve allocates (tracemalloc),")
    say("  'peak RSS' the process's, numba's compiler and loaded code included")
    say(f"  {'M':>8s} {'wall s':>8s} {'us/bead':>8s} {'us/attempt':>10s} {'steps':>9s} {'mean window':>11s} "
        f"{'solve MB':>8s} {'peak RSS MB':>11s} {'reached':>7s}")
    rows = {}
    for M in sizes:
        reps = repeats if M <= 100_000 else 1
        out = subprocess.run([sys.executable, __file__, "--p3-child", str(M), "--repeats", str(reps)],
                             capture_output=True, text=True)
        if out.returncode != 0:
            say(f"  {M:8d} failed: {out.stderr.strip().splitlines()[-1] if out.stderr.strip() else out.returncode}")
            continue
        r = json.loads(out.stdout.strip().splitlines()[-1])
        rows[M] = r
        say(f"  {M:8d} {r['wall']:8.3f} {1e6 * r['wall'] / M:8.2f} {1e6 * r['wall'] / r['attempts']:10.2f} "
            f"{r['steps']:9d} {r['mean']:11.1f} {r['traced_mb']:8.1f} {r['rss_mb']:11.0f} {r['reached']!s:>7s}")
    for M, limit in ((100_000, 1.5), (1_000_000, 20.0)):
        if M in rows:
            w = rows[M]["wall"]
            say(f"  P3 M = {M}: {w:.2f} s (target <= {limit:g} s: {'met' if w <= limit else 'NOT met'})")
    ms = sorted(rows)
    if len(ms) > 1:
        per = [rows[m]["wall"] / m for m in ms]
        say(f"  cost per bead from M = {ms[0]} to {ms[-1]}: x{per[-1] / per[0]:.2f} (linear in M: x1)")
    if not ms:
        return
    say("\n  memory of the solve, split: (a) the chain's own description (KernelParams built by the solve; the")
    say("  Chain's arrays, made before it, beside), (b) what an exact freeze needs per bead (the frozen beads'")
    say("  ballistic state), (c) everything else = solve MB - (a) - (b), of which the parts that span the chain")
    say("  (the solve's peak is the largest of three phases': the set-up before the integration, the integration,")
    say("  the checks of the trajectory after it (whole peaks, MB); the columns after them split the integration's")
    say("  (c): MB of the parts that span the chain, and the rest)")
    say(f"  {'M':>8s} {'(a) B/bead':>10s} {'Chain B/bead':>12s} {'(b) B/bead':>10s} {'(c) MB':>8s} {'set-up':>7s} "
        f"{'integr.':>7s} {'after':>7s} {'output rows':>11s} {'atol':>6s} {'y0':>6s} {'memo':>6s} {'rest MB':>8s} "
        f"{'buffer':>6s} "
        f"{'peak RSS MB':>11s}")
    for M in ms:
        r = rows[M]
        sp = r["spans"]
        rest = r["loop_rest_b"] - sum(sp.values())
        say(f"  {M:8d} {r['params_b'] / M:10.1f} {r['chain_b'] / M:12.1f} {r['freeze_b'] / M:10.1f} "
            f"{r['rest_b'] / 2**20:8.2f} {r['setup_mb']:7.1f} "
            f"{(r['loop_rest_b'] + r['params_b'] + r['freeze_b']) / 2**20:7.1f} {r['after_mb']:7.1f} "
            f"{sp['output rows'] / 2**20:11.2f} "
            f"{sp['atol'] / 2**20:6.2f} {sp['initial state'] / 2**20:6.2f} {sp['scene memo'] / 2**20:6.2f} "
            f"{rest / 2**20:8.2f} "
            f"{r['buffer_beads']:6d} {r['rss_mb']:11.0f}")
    lo_m, hi_m = ms[0], ms[-1]
    c_lo, c_hi = rows[lo_m]["rest_b"], rows[hi_m]["rest_b"]
    flat = c_hi <= 1.25 * c_lo + 2**20
    say(f"  (c) from M = {lo_m} to {hi_m}: {c_lo / 2**20:.2f} -> {c_hi / 2**20:.2f} MB (flat in M, "
        f"O(window + recorded): {'met' if flat else 'NOT met'}; flat: at most 1.25x + 1 MB)")
    r = rows[hi_m]
    rest = [r2["loop_rest_b"] - sum(r2["spans"].values()) for r2 in (rows[lo_m], r)]
    loop_flat = rest[1] <= 1.25 * rest[0] + 2**20
    say(f"  the integration's (c) without the output rows, atol, y0 and the scene's memo: {rest[0] / 2**20:.2f} -> "
        f"{rest[1] / 2**20:.2f} MB (flat in M: {'met' if loop_flat else 'NOT met'})")
    say(f"  (a) {r['params_b'] / hi_m:.0f} B a bead (KernelParams) + {r['chain_b'] / hi_m:.0f} B a bead (Chain); "
        f"(b) {r['freeze_b'] / hi_m:.0f} B a bead (x, v, t of each frozen bead)")
    lo_r = rows[lo_m]
    phases = {"set-up": "setup_mb", "after": "after_mb"}
    for name, key in phases.items():                # each phase's own (c): its peak - (a) - (b)
        c = [(x[key] * 2**20 - x["params_b"] - x["freeze_b"]) / 2**20 for x in (lo_r, r)]
        say(f"  (c) of the {name} phase: {c[0]:.2f} -> {c[1]:.2f} MB")
    growing = [k for k in r["spans"] if r["spans"][k] > 1.25 * lo_r["spans"][k] + 2**18]
    if growing:
        say("  parts of (c) that grow with M (measured sizes, MB): " + ", ".join(
            f"{k} {lo_r['spans'][k] / 2**20:.2f} -> {r['spans'][k] / 2**20:.2f}" for k in growing))
    else:
        say("  no part of (c) grows with M (output rows, atol, y0, the scene's memo: measured sizes)")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--out", default=None, help="folder to write the printed report to (bench_targets.txt)")
    only = ap.add_mutually_exclusive_group()
    only.add_argument("--p1", action="store_true", help="run P1 and CVODE only")
    only.add_argument("--p3", action="store_true", help="run P3 only (the traverses)")
    ap.add_argument("--p3-child", type=int, default=None, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.p3_child is not None:
        p3_child(args.p3_child, args.repeats)
        return 0
    warnings.simplefilter("ignore", cn.SuspectResultWarning)
    repeats = min(args.repeats, 3) if args.quick else args.repeats
    say(f"chainode {cn.__version__}; {load_average()} (start)")
    if not args.p3:
        p1_and_cvode(args.quick, repeats)
    if not args.p1:
        p3((10_000, 100_000) if args.quick else (10_000, 100_000, 1_000_000), repeats)
    say(f"\n{load_average()} (end); ratios are within this run; a loaded machine inflates the absolute times")
    if args.out:
        write_text(os.path.join(args.out, "bench_targets.txt"), "\n".join(LINES) + "\n", make_folder=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
