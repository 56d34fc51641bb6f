"""scipy ``solve_ivp`` methods (DOP853, RK45, LSODA, Radau) on the shared kernel.

The solver objects are stepped here, one step at a time, so that steps and rejected
attempts can be counted (``solve_ivp`` reports neither) and a failure keeps what was
reached. Output values come from each method's own dense output.
"""

from __future__ import annotations

import time

import numpy as np
from scipy.integrate import DOP853, LSODA, RK45, Radau

from .. import kernel
from ..trajectory import Recorder
from .base import SHARED_OPTIONS, Result, make_stats, parse_options
from .registry import MethodInfo, register

__all__ = ["SCIPY_METHODS"]

_CLASSES = {"DOP853": DOP853, "RK45": RK45, "LSODA": LSODA, "Radau": Radau}
_OPTIONS = tuple(o for o in SHARED_OPTIONS if o != "min_step")

#: Output times evaluated at once from one step's dense output.
_BATCH = 8


def _run(name: str):
    cls = _CLASSES[name]

    def run(scene, rtol, atol, options):
        P = scene.kernel_params()
        counter = kernel.Counter()
        y0 = kernel.work_state(scene.initial_state(), P)
        rec = Recorder(scene, P)
        times = scene.times
        opts = parse_options(options, scene.t_end - scene.t_start)
        max_num_steps = opts.max_num_steps
        kw = {k: v for k, v in (("first_step", opts.first_step), ("max_step", opts.max_step)) if v is not None}
        if name == "LSODA" and y0.size <= kernel.LBAND:
            # LSODA rejects a band wider than the state ("illegal input", istate -3): one bead
            # has two state entries, fewer than lband = 3, so its 2x2 Jacobian goes in dense
            fun, jac = kernel.scipy_functions(P, counter, jac="dense")
            kw.update(jac=jac)
        elif name == "LSODA":
            fun, jac = kernel.scipy_functions(P, counter, jac="banded")
            lband, uband = kernel.bands(P)
            kw.update(jac=jac, lband=lband, uband=uband)
        elif name == "Radau":
            fun, jac = kernel.scipy_functions(P, counter, jac="sparse")
            kw.update(jac=jac)
        else:
            fun, _ = kernel.scipy_functions(P, counter)
        t0 = time.perf_counter()
        j = 0
        while j < times.size and times[j] <= scene.t_start:
            rec.record(j, y0)
            j += 1
        solver = cls(fun, scene.t_start, y0, scene.t_end, rtol=rtol, atol=atol, **kw)
        # Stage evaluations per step attempt of the explicit RK pairs (K[1:] and f_new)
        stages = getattr(cls, "n_stages", None) if name in ("RK45", "DOP853") else None
        nsteps, nreject, message, result = 0, 0, "", Result.SUCCESSFUL
        while solver.status == "running":
            before = counter.nrhs
            try:
                msg = solver.step()
            except (RuntimeError, ArithmeticError, np.linalg.LinAlgError) as exc:
                # scipy's own linear algebra gave up (Radau's LU on a subnormal step, ...): a failed run
                message = f"{name} step failed at t = {solver.t:.6g} s: {type(exc).__name__}: {exc}"
                result = _exception_result(name, exc)
                break
            if solver.status == "failed":
                message, result = str(msg), _scipy_result(str(msg))
                break
            nsteps += 1
            if nsteps >= max_num_steps and solver.status == "running":
                message = f"too many steps: max_num_steps = {max_num_steps} reached"
                result = Result.MAX_STEPS_REACHED
            if stages:
                nreject += max(0, (counter.nrhs - before) // stages - 1)
            t_now = solver.t
            if j < times.size and times[j] <= t_now:
                k = int(np.searchsorted(times, t_now, side="right"))
                sol = solver.dense_output()
                # evaluate in small batches: memory stays bounded by what is recorded
                for a in range(j, k, _BATCH):
                    b = min(a + _BATCH, k)
                    Y = sol(times[a:b]).T if b - a > 1 else sol(times[a])[None, :]
                    if b == k and times[k - 1] == t_now:  # the step ends on an output time
                        Y[-1] = solver.y
                    rec.record_many(a, Y)
                j = k
            if result is Result.MAX_STEPS_REACHED:
                break
        wall = time.perf_counter() - t0
        if solver.status == "finished" and j < times.size:
            result, message = Result.ENDED_EARLY, ""
        stats = make_stats(
            method=name, backend="scipy", result=result, rtol=rtol, atol=atol,
            nrhs=counter.nrhs, njac=counter.njac, nsteps=nsteps,
            nreject=nreject if stages else None, wall_time=wall, t_reached=float(solver.t), detail=message,
            extra={"scipy_nfev": int(solver.nfev), "scipy_njev": int(getattr(solver, "njev", 0)),
                   "scipy_nlu": int(getattr(solver, "nlu", 0))},
        )
        return rec.trajectory(stats)

    return run


def _exception_result(name: str, exc: BaseException) -> Result:
    """The :class:`Result` of an exception from a step: the LU of an implicit method, or an overflow."""
    if isinstance(exc, np.linalg.LinAlgError) or (isinstance(exc, RuntimeError) and name in ("Radau", "LSODA")):
        return Result.LINEAR_SOLVER_FAILED
    if isinstance(exc, ArithmeticError):
        return Result.NOT_FINITE
    return Result.SOLVER_FAILED


def _scipy_result(message: str) -> Result:
    """The :class:`Result` of a scipy solver's failure message."""
    if "step size is less than spacing" in message or "step size" in message.lower():
        return Result.STEP_UNDERFLOW
    return Result.SOLVER_FAILED


SCIPY_METHODS = {
    name: register(MethodInfo(name=name, backend="scipy", run=_run(name), options=_OPTIONS,
                              description=desc))
    for name, desc in [
        ("DOP853", "scipy explicit Runge–Kutta 8(5,3) (Hairer's DOP853)"),
        ("RK45", "scipy explicit Runge–Kutta 5(4) (Dormand–Prince), no PI control"),
        ("LSODA", "scipy LSODA (Adams/BDF switching) with the analytic band Jacobian"),
        ("Radau", "scipy implicit Radau IIA (order 5) with the analytic sparse Jacobian"),
    ]
}
