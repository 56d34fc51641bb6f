"""Compiled integrators: Dormand–Prince 5(4) with PI control (``'dp5'``) and velocity Verlet (``'verlet'``).

Both run their whole loop in numba (cached on disk, so a new process does not
compile again) and evaluate the chain only through :mod:`chainode.kernel`. They are
registered with :func:`chainode.solve`:

- ``'dp5'``: Hairer's DOPRI5 — the Dormand–Prince 5(4) pair with local
  extrapolation, FSAL, the PI step-size controller (β = 0.04) and 4th-order dense
  output at the scene's times. Options ``first_step`` and ``max_step`` (s),
  ``max_num_steps`` (accepted steps, default 10 000 000; on the active window at least
  ``ACTIVE_STEPS_PER_BEAD`` = 100 per bead), ``active`` and ``active_norm``.
- ``'verlet'``: fixed-step velocity Verlet. Options ``dt`` (s; default
  :func:`default_verlet_step`), ``max_num_steps`` (default as for ``'dp5'``) and ``active``.
  Steps past the stability limit ``ω_max dt < 2`` are detected during the run and fail the solve.

``active=True`` integrates only the window of beads that move and advances the others
exactly (at rest, or ballistic once their contact forces are negligible; see
``chainode.solvers._active``); ``active=False`` integrates every bead at every step.
Dissipative chains too: the window integrates the dissipated work (and the exact loss of
frozen beads to background damping).
The default (``active=None``) is on for chains of at least :data:`ACTIVE_MIN_BEADS` beads:
on shorter chains the window's bookkeeping can cost more than it saves once the wave has
spread over most of the chain (the 140-bead container over T = 2: about 1.6x slower with
the window, its mean size 94 beads), though a single traverse pays from ~150 beads on;
pass ``active=True`` there.
``active_norm='active'`` (default) measures DP5's error on the window, ``'chain'`` over the
whole chain as a full integration does.

Results (:class:`chainode.solvers.base.Result`): ``SUCCESSFUL``; ``STEP_UNDERFLOW`` (dp5);
``MAX_STEPS_REACHED``; ``UNSTABLE_STEP`` (Verlet's stability limit exceeded); ``NOT_FINITE``
(the state became inf/NaN, verlet).
"""

from __future__ import annotations

import math
import time

import numpy as np

from .. import kernel
from .._jit import subnormals_flushed
from .._validate import finite_scalar
from ..errors import InputError
from ..scene import Scene
from ..trajectory import Recorder, Trajectory
from . import _active, _dopri, _verlet
from .base import MAX_NUM_STEPS, Result, StateTolerance, make_stats, parse_options
from .registry import MethodInfo, register

__all__ = ["DP5_OPTIONS", "VERLET_OPTIONS", "ACTIVE_MIN_BEADS", "ACTIVE_STEPS_PER_BEAD", "MAX_NUM_STEPS",
           "VERLET_SAFETY", "default_verlet_step", "overlap_bound", "run_dp5", "run_verlet"]

DP5_OPTIONS = ("first_step", "max_step", "max_num_steps", "active", "active_norm")
VERLET_OPTIONS = ("dt", "max_num_steps", "active")

#: Chains this long (beads, striker included) integrate only the active window by default;
#: shorter ones have too few beads at rest to gain from it.
ACTIVE_MIN_BEADS = 500

#: Default step limit of a run on the active window: this many accepted steps per bead, when that
#: is more than :data:`MAX_NUM_STEPS`. A traverse takes about 15 steps per bead at rtol 1e-8 (the
#: count grows as rtol^(-1/5)): a traverse of 10^6 beads needs more than 10^7 steps.
ACTIVE_STEPS_PER_BEAD = 100

#: Default Verlet step as a fraction of the stability limit ``2 / ω_max``.
VERLET_SAFETY = 0.05

#: Output buffer of the compiled loops, in floats: compact rows of what the recorder needs (:mod:`._rows`).
_BUFFER_FLOATS = 1 << 22


def _buffer(n_times: int, n_state: int, rec: Recorder | None = None) -> np.ndarray:
    """The output buffer: rows of ``n_state`` floats (whole states), or ``rec``'s compact rows.

    With ``rec``, a row is :attr:`Recorder.row_width` floats; the buffer holds as many rows as
    :data:`_BUFFER_FLOATS` allows, except for a recorded sensor force, whose roundoff threshold is
    relative to the largest force of the rows stored together: then as many as whole states would.
    """
    width = n_state if rec is None else rec.row_width
    per = n_state if rec is None or rec.sensor is not None else width
    rows = max(1, min(n_times, _BUFFER_FLOATS // max(per, 1)))
    return np.empty((rows, width))


def _tolerance(atol, P: kernel.KernelParams) -> StateTolerance:
    """``atol`` (the solver contract's) as a :class:`StateTolerance` of the chain of ``P``."""
    if isinstance(atol, StateTolerance):
        return atol
    M = P.inv_mass.shape[0]
    return StateTolerance(np.ascontiguousarray(atol, dtype=float), M, kernel.state_size(P) - 2 * M)


def _initial(scene: Scene, P: kernel.KernelParams, active: bool) -> np.ndarray:
    """The initial state a loop starts from: the whole chain's (with the work, if a state), or on the
    active window only the first beads up to the last one that moves (the rest rest: the window's
    buffer is built from it, :func:`chainode.solvers._active.window_state`)."""
    if active:
        return scene.initial_state(0, scene.initial_extent)
    return kernel.work_state(scene.initial_state(), P)


def _active_options(options: dict, norm_allowed: bool, n_beads: int) -> tuple[bool, str]:
    active = options.get("active")
    if active is None:
        active = n_beads >= ACTIVE_MIN_BEADS
    if not isinstance(active, (bool, np.bool_)):
        raise InputError(f"active: expected True (integrate the moving window only), False (every bead) "
                         f"or None (True from {ACTIVE_MIN_BEADS} beads on), got {active!r}")
    norm = options.get("active_norm", "active") if norm_allowed else "active"
    if norm not in ("active", "chain"):
        raise InputError(f"active_norm: expected 'active' (error measured on the window) or 'chain' "
                         f"(over every bead, as a full integration), got {norm!r}")
    return bool(active), norm


def _step_limit(options: dict, limit: int, active: bool, n_beads: int) -> int:
    """``max_num_steps`` of a run: the option as given; by default, on the active window, at least
    ``ACTIVE_STEPS_PER_BEAD`` per bead (a traverse takes steps in proportion to the chain's length)."""
    if active and options.get("max_num_steps") is None:
        return max(limit, ACTIVE_STEPS_PER_BEAD * n_beads)
    return limit


def _too_many_steps(limit: int, t_reached: float, t_start: float, t_end: float) -> str:
    """The message of a run stopped by ``max_num_steps``: the option, where the run stood, and the
    limit the whole run would need at the pace so far."""
    done = (t_reached - t_start) / (t_end - t_start)
    text = (f"too many steps: max_num_steps = {limit} reached at t = {t_reached:.6g} s, "
            f"{100 * done:.3g} % of the way to t_end = {t_end:.6g} s")
    if done > 0:
        need = limit / done
        text += f"; at this pace the run needs about {need:.3g} steps: pass max_num_steps={math.ceil(1.2 * need):d}"
    return text


# ------------------------------------------------------------------------ dp5
def run_dp5(scene: Scene, rtol: float, atol: np.ndarray | StateTolerance, options: dict) -> Trajectory:
    """Integrate ``scene`` with the compiled DOPRI5 loop (the solver contract of :mod:`.registry`)."""
    span = scene.t_end - scene.t_start
    opts = parse_options(options, span)
    max_num_steps, first_step = opts.max_num_steps, opts.first_step
    h_max = span if opts.max_step is None else min(span, opts.max_step)
    P = scene.kernel_params()
    active, norm = _active_options(options, norm_allowed=True, n_beads=scene.model_chain.n_beads)
    max_num_steps = _step_limit(options, max_num_steps, active, scene.model_chain.n_beads)
    rec = Recorder(scene, P)
    plan = rec.row_plan(0 if active else kernel.state_size(P))
    times = np.ascontiguousarray(scene.times, dtype=float)
    tol = _tolerance(atol, P)
    atol = tol.values if active or not tol.compact else tol.whole()   # the window reads the compact form
    Yout = _buffer(times.size, kernel.state_size(P), rec)

    t0 = time.perf_counter()
    y0 = _initial(scene, P, active)
    aw = _active.new_active_work(y0, P, atol, norm) if active else None
    h0 = _dopri.GUESS if first_step is None else min(first_step, h_max)
    w = _dopri.new_work(y0 if aw is None else _active.window_state(y0, aw), scene.t_start, scene.t_end, h0, h_max)
    with subnormals_flushed():   # see chainode._jit: the precursor's subnormal tail
        if active:                   # (the whole chain's loop starts itself: _dopri.advance)
            h_guess = _active.dp5_initial_step(w, aw, rtol, atol, P)
            w.s[_dopri.H] = w.s[_dopri.H_FIRST] = h_guess if first_step is None else h0
        j, status = 0, _dopri.BUFFER_FULL
        while status in (_dopri.BUFFER_FULL, _active.WORK_FULL):
            if status == _active.WORK_FULL:         # the window outgrew the work buffer
                w, aw = _active.enlarge_dp5(w, aw, P, atol)
            if active:
                status, n_filled = _active.advance_dp5(w, aw, times, j, Yout, rtol, atol, max_num_steps, P, plan)
            else:
                status, n_filled = _dopri.advance(w, times, j, Yout, rtol, atol, max_num_steps, P, plan)
            rec.record_rows(j, Yout[:n_filled])
            j += n_filled
    wall = time.perf_counter() - t0

    t_reached = float(w.s[_dopri.T])
    result = _DP5_RESULTS[int(status)]
    message = ""
    if result is Result.STEP_UNDERFLOW:
        message = (f"step size underflow: the step {w.s[_dopri.H]:.3g} s is below the roundoff of "
                   f"t = {t_reached:.6g} s")
    elif result is Result.MAX_STEPS_REACHED:
        message = _too_many_steps(max_num_steps, t_reached, scene.t_start, scene.t_end)
    stats = make_stats(
        method="dp5", backend="compiled", result=result, rtol=rtol, atol=tol,
        nrhs=int(w.n[_dopri.NRHS]), njac=0, nsteps=int(w.n[_dopri.NSTEPS]),
        nreject=int(w.n[_dopri.NREJECT]), wall_time=wall, t_reached=t_reached, detail=message,
        extra={"first_step": float(w.s[_dopri.H_FIRST]), "last_step": float(w.s[_dopri.H_OLD]),
               **(_active.active_stats(aw) if active else {"active": False})},
    )
    return rec.trajectory(stats)


# --------------------------------------------------------------------- verlet
def overlap_bound(chain, energy: float) -> tuple[np.ndarray, float, float]:
    """Largest overlaps (m) the contacts of ``chain`` can reach with energy ``energy`` (J).

    :meth:`chainode.Chain.overlap_bounds`: ``(bead–bead contacts, left wall, right wall)``.
    """
    return chain.overlap_bounds(energy)


def default_verlet_step(scene: Scene) -> float:
    """The default Verlet step (s): :data:`VERLET_SAFETY` times the stability limit ``2 / ω_max``.

    ``ω_max`` is the Gershgorin bound :func:`chainode.kernel.frequency_bound_sq_at` on
    the chain linearised at the overlaps of :func:`overlap_bound` — every contact at
    the largest overlap the scene's energy allows, plus its precompression. Without
    precompression the overlaps scale as ``v^(2/(p+1))`` and the step as
    ``v^(-(p-1)/(p+1))``: the default step follows the similarity law exactly.
    A chain with no stiffness at all (at rest, no precompression) gets one step per
    output interval.
    """
    from ..chain import blocks

    P = scene.kernel_params()
    chain, e = scene.model_chain, scene.initial_energy()
    M = chain.n_beads
    omega2 = 0.0
    for i0, i1 in blocks(0, M):             # the rows a block at a time (the bounds of their contacts only)
        c0 = max(i0 - 1, 0)
        d, d_left, d_right = chain.overlap_bounds(e, c0, min(i1, M - 1))
        omega2 = max(omega2, kernel.frequency_bound_sq_rows(d, d_left, d_right, P, i0, i1, c0))
    if not omega2 > 0.0:
        return float(np.min(np.diff(scene.times))) if scene.times.size > 1 else scene.t_end - scene.t_start
    return VERLET_SAFETY * _verlet.STABILITY_LIMIT / math.sqrt(omega2)


def run_verlet(scene: Scene, rtol: float, atol: np.ndarray | StateTolerance, options: dict) -> Trajectory:
    """Integrate ``scene`` with compiled velocity Verlet (the solver contract of :mod:`.registry`)."""
    max_num_steps = parse_options(options, scene.t_end - scene.t_start).max_num_steps
    if options.get("dt") is not None:
        dt, dt_default = finite_scalar("dt", options["dt"], positive=True, unit="s"), False
    else:
        dt, dt_default = default_verlet_step(scene), True
    P = scene.kernel_params()
    active, _ = _active_options(options, norm_allowed=False, n_beads=scene.model_chain.n_beads)
    max_num_steps = _step_limit(options, max_num_steps, active, scene.model_chain.n_beads)
    rec = Recorder(scene, P)
    plan = rec.row_plan()
    times = np.ascontiguousarray(scene.times, dtype=float)
    Yout = _buffer(times.size, kernel.state_size(P), rec)

    t0 = time.perf_counter()
    y0 = _initial(scene, P, active)
    atol = _tolerance(atol, P).values             # (the window's tolerances only: Verlet has no error norm)
    aw = _active.new_active_work(y0, P, atol) if active else None
    w = _verlet.new_work(y0 if aw is None else _active.window_state(y0, aw), scene.t_start)
    with subnormals_flushed(enabled=dt >= np.finfo(float).tiny):   # a subnormal dt must stay a step
        j, status = 0, _verlet.BUFFER_FULL
        while status in (_verlet.BUFFER_FULL, _active.WORK_FULL):
            if status == _active.WORK_FULL:         # the window outgrew the work buffer
                w, aw = _active.enlarge_verlet(w, aw, P, atol)
            if active:
                status, n_filled = _active.advance_verlet(w, aw, times, j, Yout, scene.t_end, dt, max_num_steps, P,
                                                          atol, plan)
            else:
                status, n_filled = _verlet.advance(w, times, j, Yout, scene.t_end, dt, max_num_steps, P, plan)
            rec.record_rows(j, Yout[:n_filled])
            j += n_filled
    wall = time.perf_counter() - t0

    t_reached = float(w.s[_verlet.T])
    omega_h = float(w.s[_verlet.OMEGA_H_MAX])
    result = _VERLET_RESULTS[int(status)]
    message = ""
    if result is Result.UNSTABLE_STEP:
        h = float(w.s[_verlet.H_WORST])
        limit = _verlet.STABILITY_LIMIT * h / omega_h
        message = (f"dt: the step {h:.4g} s is beyond velocity Verlet's stability limit 2/omega_max = "
                   f"{limit:.4g} s at t = {float(w.s[_verlet.T_WORST]):.6g} s (omega_max dt = {omega_h:.3g} >= 2, "
                   f"omega_max from the contact stiffness there)")
    elif result is Result.CONVERGENCE_FAILURES:
        message = (f"dt: the implicit velocity update of the dissipative contacts did not converge in "
                   f"{_verlet.MAX_ITERATIONS} iterations at t = {t_reached:.6g} s: the step {dt:.4g} s is too "
                   "large for the damping; reduce dt")
    elif result is Result.NOT_FINITE:
        message = f"the state became inf or NaN by t = {t_reached:.6g} s (dt = {dt:.4g} s)"
    elif result is Result.MAX_STEPS_REACHED:
        message = _too_many_steps(max_num_steps, t_reached, scene.t_start, scene.t_end)
    # The step really taken: dt is cut to land on every output time (h = gap / ceil(gap / dt) per gap)
    edges = np.unique(np.concatenate([[scene.t_start], times[(times > scene.t_start) & (times < t_reached)],
                                      [t_reached]]))
    gaps = np.diff(edges)
    gaps = gaps[gaps > 0]
    dt_used = float(np.max(gaps / np.maximum(np.ceil(gaps / dt * (1.0 - 1e-12)), 1.0))) if gaps.size else dt
    stats = make_stats(
        method="verlet", backend="compiled", result=result, rtol=float("nan"), atol=None,
        nrhs=int(w.n[_verlet.NRHS]), njac=0, nsteps=int(w.n[_verlet.NSTEPS]), nreject=0,
        wall_time=wall, t_reached=t_reached, detail=message,
        extra={"dt": dt_used, "dt_requested": dt, "dt_clipped": bool(dt_used < dt * (1 - 1e-9)),
               "dt_default": dt_default, "omega_dt_max": omega_h,
               **(_active.active_stats(aw) if active else {"active": False})},
    )
    return rec.trajectory(stats)


#: The result of each code of the compiled loops.
_DP5_RESULTS = {_dopri.SUCCESS: Result.SUCCESSFUL, _dopri.STEP_UNDERFLOW: Result.STEP_UNDERFLOW,
                _dopri.TOO_MANY_STEPS: Result.MAX_STEPS_REACHED}
_VERLET_RESULTS = {_verlet.SUCCESS: Result.SUCCESSFUL, _verlet.TOO_MANY_STEPS: Result.MAX_STEPS_REACHED,
                   _verlet.UNSTABLE: Result.UNSTABLE_STEP, _verlet.NOT_FINITE: Result.NOT_FINITE,
                   _verlet.NOT_CONVERGED: Result.CONVERGENCE_FAILURES}

register(MethodInfo(name="dp5", backend="compiled", run=run_dp5, options=DP5_OPTIONS,
                    description="compiled Dormand–Prince 5(4) with Hairer's PI step control and dense output"))
register(MethodInfo(name="verlet", backend="compiled", run=run_verlet, options=VERLET_OPTIONS, adaptive=False,
                    description="compiled fixed-step velocity Verlet (symplectic); option dt in s"))
