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
from .._validate import finite_scalar, positive_count
from ..errors import InputError
from ..trajectory import Recorder, SolverStats
from .registry import MethodInfo, register, scalar_atol

__all__ = ["SCIPY_METHODS"]

_CLASSES = {"DOP853": DOP853, "RK45": RK45, "LSODA": LSODA, "Radau": Radau}
_OPTIONS = ("first_step", "max_step", "max_num_steps")

#: Output times evaluated at once from one step's dense output.
_BATCH = 8

#: Default limit of accepted steps of one solve: far above any ordinary run.
MAX_NUM_STEPS = 10_000_000


def _run(name: str):
    cls = _CLASSES[name]

    def run(scene, rtol, atol, options):
        P = scene.kernel_params()
        counter = kernel.Counter()
        y0 = scene.initial_state()
        rec = Recorder(scene, P)
        times = scene.times
        kw = {}
        max_num_steps = positive_count("max_num_steps", options.get("max_num_steps", MAX_NUM_STEPS))
        for opt in ("first_step", "max_step"):
            if options.get(opt) is not None:
                kw[opt] = finite_scalar(opt, options[opt], positive=True, unit="s")
        span = scene.t_end - scene.t_start
        if "max_step" in kw and span / kw["max_step"] > max_num_steps:
            raise InputError(f"max_step: {kw['max_step']!r} s needs at least {span / kw['max_step']:.3g} steps over "
                             f"the window of {span!r} s, more than max_num_steps = {max_num_steps}; raise "
                             "max_num_steps or the step")
        if kw.get("first_step", 0.0) > span:
            raise InputError(f"first_step: {kw['first_step']!r} s exceeds the time window t_end - t_start = "
                             f"{span!r} s; give a smaller step or None (estimated)")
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
        nsteps, nreject, message, status = 0, 0, "", 0
        while solver.status == "running":
            before = counter.nrhs
            try:
                msg = solver.step()
            except (RuntimeError, ArithmeticError, np.linalg.LinAlgError) as exc:
                # scipy's own linear algebra gave up (Radau's LU on a subnormal step, ...): a failed run
                message, status = f"{name} step failed at t = {solver.t:.6g} s: {type(exc).__name__}: {exc}", -1
                break
            if solver.status == "failed":
                message, status = str(msg), -1
                break
            nsteps += 1
            if nsteps >= max_num_steps and solver.status == "running":
                message, status = (f"too many steps: max_num_steps = {max_num_steps} reached; raise "
                                   "max_num_steps or loosen rtol"), -3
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
            if status == -3:
                break
        wall = time.perf_counter() - t0
        success = solver.status == "finished" and j == times.size
        if solver.status == "finished" and not success:
            status, message = -2, "the solver finished before the last output time"
        if success:
            message = "The solver successfully reached the end of the integration interval."
        stats = SolverStats(
            method=name, backend="scipy", rtol=rtol,
            atol=scalar_atol(atol),
            nrhs=counter.nrhs, njac=counter.njac, nsteps=nsteps,
            nreject=nreject if stages else None, wall_time=wall, success=success,
            status=status, message=message, t_reached=float(solver.t),
            extra={"scipy_nfev": int(solver.nfev), "scipy_njev": int(getattr(solver, "njev", 0)),
                   "scipy_nlu": int(getattr(solver, "nlu", 0))},
        )
        return rec.trajectory(stats)

    return run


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
