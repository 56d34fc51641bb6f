"""Compiled fixed-step velocity Verlet (Störmer–Verlet, leapfrog in kick–drift–kick form).

One step of size ``h`` for ``ẍ = a(x)``::

    v_(n+1/2) = v_n + (h/2) a(x_n)
    x_(n+1)   = x_n + h v_(n+1/2)
    v_(n+1)   = v_(n+1/2) + (h/2) a(x_(n+1))

Velocity-dependent (dissipative) contact forces ``a(x, v)``: the last half kick is made
implicit, the trapezoidal rule on the velocities::

    v_(n+1) = v_(n+1/2) + (h/2) a(x_(n+1), v_(n+1))

solved by fixed-point iteration from ``v_(n+1/2) + (h/2) a_n`` to a relative change of
:data:`VELOCITY_RTOL` (one RHS call per iteration; it contracts by about
``(h/2) max(∂a/∂v)``, far below 1 at any stable step of a weakly damped chain). With
``x_(n+1) = x_n + h v_n + (h²/2) a_n`` and ``v_(n+1) = v_n + (h/2)(a_n + a_(n+1))`` the
scheme stays of order 2, and for elastic forces it *is* velocity Verlet (the
iteration is not run). The dissipated work, the state's last entry, is integrated by
the trapezoidal rule from the power at the two ends of the step (order 2 too).

It is symplectic and time-reversible (elastic forces), of order 2, and costs one evaluation of
:func:`chainode.kernel.rhs` per step (the acceleration at the new positions is the
next step's first). Energy errors stay bounded, O((ω h)²), instead of drifting —
as long as the step is below the stability limit ``ω_max h < 2`` of the highest
linearised frequency. The loop checks that limit before every step with
:func:`chainode.kernel.frequency_bound_sq` (a Gershgorin upper bound on ω_max² at the
current overlaps) and stops with :data:`UNSTABLE` rather than return a wrong answer.

The steps land on every output time: the interval to the next output is cut into
``ceil(Δt / dt)`` equal steps, so the step is ``dt`` or slightly less.
Like :mod:`chainode.solvers._dopri`, the loop is resumable through a
:class:`VerletWork` and an output buffer.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from .. import _rows, kernel
from .._jit import borrowed, njit

__all__ = ["VerletWork", "new_work", "advance", "STABILITY_LIMIT", "VELOCITY_RTOL", "MAX_ITERATIONS",
           "SUCCESS", "BUFFER_FULL", "TOO_MANY_STEPS", "UNSTABLE", "NOT_FINITE", "NOT_CONVERGED"]

_jit = njit

SUCCESS = 0          #: reached t_end with every output written
BUFFER_FULL = 1      #: the output buffer is full; call advance again
TOO_MANY_STEPS = -3  #: max_num_steps steps taken (same code as the other backends)
UNSTABLE = -4        #: ω_max h reached the stability limit
NOT_FINITE = -5      #: the state became inf or NaN
NOT_CONVERGED = -7   #: the implicit velocity update of a dissipative chain did not converge (same code as CVODE's)

#: Relative change of the velocities at which the implicit half kick stops iterating.
VELOCITY_RTOL = 1e-14
#: Iterations of the implicit half kick before the step counts as failed.
MAX_ITERATIONS = 60

#: Velocity Verlet is linearly stable for ω h < 2.
STABILITY_LIMIT = 2.0

# slots of VerletWork.s and VerletWork.n
T, OMEGA_H_MAX, T_WORST, H_WORST = range(4)   # floats
NSTEPS, NRHS = range(2)                       # integers


class VerletWork(NamedTuple):
    """The loop's state: ``y`` at time ``s[T]``, ``dydt`` its derivative (accelerations in the
    odd slots), ``scratch`` (M − 1 floats for the frequency bound), ``s`` floats (time in s,
    largest ω_max h seen, the time and step where it was seen, in s) and ``n`` integers
    (steps, RHS calls).
    """

    y: np.ndarray
    dydt: np.ndarray
    scratch: np.ndarray
    s: np.ndarray
    n: np.ndarray
    vhalf: np.ndarray


def new_work(y0: np.ndarray, t0: float) -> VerletWork:
    """A fresh :class:`VerletWork` at ``(t0, y0)``; :func:`advance` evaluates the first acceleration."""
    n = y0.shape[0]
    s = np.zeros(4)
    s[T] = t0
    return VerletWork(y=np.array(y0, dtype=float), dydt=np.zeros(n), scratch=np.zeros(max(n // 2 - 1, 1)),
                      s=s, n=np.zeros(2, dtype=np.int64), vhalf=np.zeros(max(n // 2, 1)))


@_jit
def _step(w, h, P):
    """One kick–drift–kick step of size ``h`` (s); one RHS call (more for a dissipative chain).

    Returns False if the implicit half kick of a dissipative chain did not converge.
    """
    m = P.inv_mass.shape[0]
    if w.y.shape[0] > 2 * m:
        return _step_dissipative(w, h, P)
    _step_window(w, h, P, 0, m, 0, m - 1)
    return True


@_jit
def _step_dissipative(w, h, P):
    """The step with the implicit (trapezoidal) last half kick and the dissipated work (module docstring)."""
    m = P.inv_mass.shape[0]
    return _step_dissipative_window(w, h, P, 0, m, 0, m - 1)


@_jit
def _step_dissipative_window(w, h, P, lo, hi, c_lo, c_hi, off=0):
    """:func:`_step_dissipative` for the beads ``lo .. hi−1`` under the contacts ``c_lo .. c_hi−1``.

    The work vectors hold the beads from ``off`` on (:func:`chainode.kernel.rhs_window`), the
    dissipated work last: ``dydt``'s last entry must hold the power dissipated in that window at
    the step's start (:func:`chainode.kernel.window_power`); the work advances by the trapezoidal rule.
    """
    y, a, vh = w.y, w.dydt, w.vhalf
    n = y.shape[0] - 1
    power_old = a[n]
    for i in range(lo - off, hi - off):
        vh[i] = y[2 * i + 1] + 0.5 * h * a[2 * i + 1]
        y[2 * i] += h * vh[i]
        y[2 * i + 1] = vh[i] + 0.5 * h * a[2 * i + 1]
    converged = False
    for _ in range(MAX_ITERATIONS):
        kernel._rhs_window(y, a, P, lo, hi, c_lo, c_hi, off)
        w.n[NRHS] += 1
        change, size = 0.0, 0.0
        for i in range(lo - off, hi - off):
            v_new = vh[i] + 0.5 * h * a[2 * i + 1]
            change = max(change, abs(v_new - y[2 * i + 1]))
            size = max(size, abs(v_new))
            y[2 * i + 1] = v_new
        if change <= VELOCITY_RTOL * size:
            converged = True
            break
    y[n] += 0.5 * h * (power_old + a[n])
    w.n[NSTEPS] += 1
    return converged


@_jit
def _step_window(w, h, P, lo, hi, c_lo, c_hi, off=0):
    """:func:`_step` for the beads ``lo .. hi−1`` under the contacts ``c_lo .. c_hi−1``
    (:func:`chainode.kernel.rhs_window`; the work vectors hold the beads from ``off`` on); the other
    beads are not touched."""
    y, a = w.y, w.dydt
    for i in range(lo - off, hi - off):
        y[2 * i + 1] += 0.5 * h * a[2 * i + 1]
        y[2 * i] += h * y[2 * i + 1]
    kernel._rhs_window(y, a, P, lo, hi, c_lo, c_hi, off)
    for i in range(lo - off, hi - off):
        y[2 * i + 1] += 0.5 * h * a[2 * i + 1]
    w.n[NSTEPS] += 1
    w.n[NRHS] += 1


@_jit
def _stable(w, h, P):
    """Record ``ω_max h`` at the current state; False past the stability limit."""
    return _stable_window(w, h, P, 0, w.y.shape[0] // 2)


@_jit
def _stable_window(w, h, P, lo, hi, off=0):
    """:func:`_stable` with ω_max bounded over the beads ``lo .. hi−1`` (the ones integrated; the work
    vectors hold the beads from ``off`` on)."""
    omega_h = math.sqrt(kernel.frequency_bound_sq_window(w.y, P, w.scratch, lo, hi, off)) * h
    if omega_h > w.s[OMEGA_H_MAX]:
        w.s[OMEGA_H_MAX] = omega_h
        w.s[T_WORST] = w.s[T]
        w.s[H_WORST] = h
    return omega_h < STABILITY_LIMIT


@_jit
def _finite(y):
    return _finite_range(y, 0, y.shape[0])


@_jit
def _finite_range(y, s0, s1):
    for i in range(s0, s1):
        if not math.isfinite(y[i]):
            return False
    return True


@_jit
def substeps(t_from, target, dt, room):
    """Steps from ``t_from`` to ``target`` (s): ``ceil((target − t_from)/dt)`` of equal size ``h <= dt``.

    The count is kept in floating point, so that a step far below the interval (even
    one whose count overflows an integer) still gives ``h <= dt``; when it exceeds the
    ``room`` left under ``max_num_steps``, ``room + 1`` is returned so that the loop stops
    on the limit with steps of the requested size.
    """
    n = np.ceil((target - t_from) / dt * (1.0 - 1e-12))
    if not n >= 1.0:
        n = 1.0
    h = (target - t_from) / n
    if n > room:
        return max(room, 0) + 1, h
    return int(n), h


@_jit
def advance(w, t_out, j, Yout, t_end, dt, max_num_steps, P, plan):
    """Step until every output from ``t_out[j]`` on is written and ``t_end`` reached,
    or until ``Yout`` is full.

    Parameters
    ----------
    w : VerletWork
        The loop's state, updated in place.
    t_out : ndarray
        Increasing output times (s) within ``[t0, t_end]``.
    j : int
        Index of the next output; it goes to ``Yout[0]``.
    Yout : ndarray, shape (n_buffer, n_row)
        Output buffer of compact rows (:mod:`chainode._rows`, laid out by ``plan``).
    t_end : float
        End of the run, in s.
    dt : float
        Largest step, in s.
    max_num_steps : int
        Limit of steps over the whole run.
    P : KernelParams
    plan : RowPlan
        What a row holds (:class:`chainode._rows.RowPlan`).

    Returns
    -------
    status : int
        :data:`SUCCESS`, :data:`BUFFER_FULL`, :data:`TOO_MANY_STEPS`, :data:`UNSTABLE`
        or :data:`NOT_FINITE`.
    n_filled : int
        Rows of ``Yout`` written.
    """
    w, P, plan = borrowed(w), borrowed(P), borrowed(plan)      # no reference counts (chainode._jit.borrowed)
    t_out, Yout = borrowed(t_out), borrowed(Yout)
    s, cnt = w.s, w.n
    n_filled = 0
    if cnt[NRHS] == 0:
        kernel.rhs(w.y, w.dydt, P)
        cnt[NRHS] = 1
    while True:
        while j < t_out.shape[0] and n_filled < Yout.shape[0] and t_out[j] <= s[T]:
            _rows.full_row(Yout[n_filled], plan, P, s[T], w.y)
            j += 1
            n_filled += 1
        if n_filled == Yout.shape[0] and j < t_out.shape[0]:
            return BUFFER_FULL, n_filled
        if s[T] >= t_end:
            return SUCCESS, n_filled
        target = t_out[j] if j < t_out.shape[0] else t_end
        t_from = s[T]
        n_sub, h = substeps(t_from, target, dt, max_num_steps - cnt[NSTEPS])
        for k in range(n_sub):
            if cnt[NSTEPS] >= max_num_steps:
                return TOO_MANY_STEPS, n_filled
            if not _stable(w, h, P):
                return UNSTABLE, n_filled
            if not _step(w, h, P):
                return NOT_CONVERGED, n_filled
            s[T] = target if k == n_sub - 1 else t_from + (k + 1) * h
        if not _finite(w.y):
            return NOT_FINITE, n_filled
