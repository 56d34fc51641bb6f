"""Compiled Dormand–Prince 5(4) with Hairer's PI step-size control (DOPRI5).

The whole integration loop runs in numba and evaluates the chain through
:func:`chainode.kernel.rhs`. It follows Hairer's DOPRI5 (Hairer, Nørsett & Wanner,
*Solving Ordinary Differential Equations I*, 2nd ed., section II.4 and the code
``dopri5.f``):

- the 5(4) pair of Dormand & Prince with local extrapolation (the step goes on
  with the 5th-order solution) and FSAL (the last stage is the next step's first);
- the error estimate ``err = sqrt(mean((e_i / sk_i)²))`` with
  ``sk_i = atol_i + rtol · max(|y_i|, |y_new,i|)`` — the RMS norm of DOPRI5 and
  of scipy's ``RK45``; its sum runs in 8 lanes combined in a fixed order (:func:`_lane_sum`),
  not serially as in ``dopri5.f`` (the steps differ from a serial sum's at rounding level);
- the PI controller ``h_new = h / fac``, ``fac = err^α · err_old^(−β) / safe``
  clipped to ``[1/facmax, 1/facmin]``, with ``β = 0.04``, ``α = 0.2 − 0.75 β``,
  ``safe = 0.9``, ``facmin = 0.2``, ``facmax = 10``; after a rejection the step
  only shrinks (``h / min(1/facmin, err^α / safe)``) and the next accepted step does
  not grow;
- the 4th-order continuous extension of Dormand & Prince / Shampine for output
  at any time inside a step;
- Hairer's starting-step guess (``hinit``).

The loop does the least work per step that gives these numbers: the error vector's terms
``E1 k1 + … + E6 k6`` are formed in the pass that forms the 5th-order solution (which reads
those stages anyway), the last term, the scaling and the squares in the norm's one pass; the
dense-output coefficients only on steps that hold an output time; it moves to the next step
by swapping the state and FSAL buffers instead of copying them. The stage sequence, the norm
and the controller are compiled into :func:`advance` (numba-level inlining of the one source
the active window uses too): a compiled call taking :class:`DP5Work` and
:class:`~chainode.kernel.KernelParams` increfs and decrefs each of their arrays, which cost
about as much as the norm itself. The loop is resumable: :func:`advance` integrates until it has written every
requested output or its output buffer is full, keeping everything it needs to go
on (state, FSAL stage, dense-output coefficients, step size, controller memory)
in a :class:`DP5Work`. That keeps the memory of a long run to one buffer of
output states, and lets later code drive the same loop in pieces.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from .. import _rows, kernel
from .._jit import borrowed, njit, njit_inline, njit_numpy_errors

__all__ = ["DP5Work", "new_work", "work_vectors", "aligned_zeros", "ALIGN", "GUESS", "initial_step", "advance",
           "attempt_arithmetic", "attempts_in_place",
           "SUCCESS", "BUFFER_FULL", "STEP_UNDERFLOW", "TOO_MANY_STEPS",
           "SAFE", "BETA", "ALPHA", "FACMIN", "FACMAX"]

_jit = njit
_jit_numpy_errors = njit_numpy_errors
_jit_inline = njit_inline

# ---------------------------------------------------------------- status codes
SUCCESS = 0            #: reached t_end with every output written
BUFFER_FULL = 1        #: the output buffer is full; call advance again
STEP_UNDERFLOW = -1    #: the step became smaller than the time's roundoff
TOO_MANY_STEPS = -3    #: max_num_steps accepted steps taken (same code as the scipy backend)

# ------------------------------------------------------- controller (DOPRI5)
SAFE = 0.9
BETA = 0.04
ALPHA = 0.2 - 0.75 * BETA
FACMIN = 0.2           # the step shrinks at most by this factor ...
FACMAX = 10.0          # ... and grows at most by this one
UROUND = 2.3e-16       # DOPRI5's unit roundoff, for the step-underflow test

# ------------------------------------------------ Dormand–Prince coefficients
C2, C3, C4, C5 = 1.0 / 5.0, 3.0 / 10.0, 4.0 / 5.0, 8.0 / 9.0
A21 = 1.0 / 5.0
A31, A32 = 3.0 / 40.0, 9.0 / 40.0
A41, A42, A43 = 44.0 / 45.0, -56.0 / 15.0, 32.0 / 9.0
A51, A52, A53, A54 = 19372.0 / 6561.0, -25360.0 / 2187.0, 64448.0 / 6561.0, -212.0 / 729.0
A61, A62, A63, A64, A65 = (9017.0 / 3168.0, -355.0 / 33.0, 46732.0 / 5247.0, 49.0 / 176.0,
                           -5103.0 / 18656.0)
# 5th-order weights (= the last row of A: FSAL)
B1, B3, B4, B5, B6 = 35.0 / 384.0, 500.0 / 1113.0, 125.0 / 192.0, -2187.0 / 6784.0, 11.0 / 84.0
# error weights: 5th minus 4th order
E1, E3, E4, E5, E6, E7 = (71.0 / 57600.0, -71.0 / 16695.0, 71.0 / 1920.0, -17253.0 / 339200.0,
                          22.0 / 525.0, -1.0 / 40.0)
# continuous extension
D1, D3, D4, D5, D6, D7 = (-12715105075.0 / 11282082432.0, 87487479700.0 / 32700410799.0,
                          -10690763975.0 / 1880347072.0, 701980252875.0 / 199316789632.0,
                          -1453857185.0 / 822651844.0, 69997945.0 / 29380423.0)

# ------------------------------------------- slots of DP5Work.s and DP5Work.n
T, T_OLD, H, H_OLD, ERR_OLD, T_END, H_MAX, H_FIRST = range(8)     # floats
NSTEPS, NREJECT, NRHS, REJECTED, STARTED = range(5)      # integers

#: ``new_work``'s first step for "Hairer's guess" (:func:`initial_step`, taken by :func:`advance`): no step is
#: negative (a test ``h > 0`` would miss a subnormal step, which reads as zero with subnormals flushed).
GUESS = -1.0


class DP5Work(NamedTuple):
    """Everything the loop carries from one step (and one :func:`advance` call) to the next.

    ``y`` the state at ``s[T]``; ``k1`` its derivative (FSAL); ``k`` the stages 2..7;
    ``y_stage``, ``y_new`` scratch states (after the stages ``y_stage`` holds the error vector's
    part ``E1 k1 + … + E6 k6`` (:func:`_error_partial`), which the norm replaces by its terms:
    over a window ``lo .. hi−1`` only those entries are overwritten, and the next attempt's
    stages write them again before any RHS reads them); ``rcont`` the 5 dense-output coefficient
    vectors of the last accepted step ``[s[T_OLD], s[T]]`` (computed only when an output
    time lies inside it); ``s`` floats (time, last
    time, next step, last step, previous error, end time, largest step, first step, all in s
    except the error); ``n`` integers (accepted steps, rejected attempts, RHS calls,
    whether the last attempt was rejected, whether a step was taken); ``edge`` the
    displacements (m) of the first and last integrated bead at the 7 stages of the last
    attempt (what an integration over a window of the chain checks at its ends).
    """

    y: np.ndarray
    k1: np.ndarray
    k: np.ndarray
    y_stage: np.ndarray
    y_new: np.ndarray
    rcont: np.ndarray
    s: np.ndarray
    n: np.ndarray
    edge: np.ndarray


#: Alignment (bytes) of the loop's state vectors: a cache line, and the width of the widest vector
#: registers (AVX-512). numpy aligns to 16 bytes only, and a vector load that straddles two cache lines
#: is split in two.
ALIGN = 64


def aligned_zeros(shape) -> np.ndarray:
    """A C-contiguous float64 array of zeros of ``shape`` whose data starts on an :data:`ALIGN`-byte boundary.

    The stage updates and the error norm stream over these vectors with the widest vector loads (a
    load that straddles two cache lines is split in two). Rows of a 2-D array are aligned too
    when a row is a multiple of 64 bytes long.

    Parameters
    ----------
    shape : int or tuple of int
        Shape of the array.

    Returns
    -------
    ndarray
        A view of a slightly longer allocation (its ``base``), zero-filled.
    """
    dims = (int(shape),) if isinstance(shape, (int, np.integer)) else tuple(int(d) for d in shape)
    size = math.prod(dims)
    raw = np.zeros(size + ALIGN // 8)
    start = (-raw.__array_interface__["data"][0] % ALIGN) // 8
    flat = raw[start:start + size]
    return flat if len(dims) == 1 else flat.reshape(dims)


def new_work(y0: np.ndarray, t0: float, t_end: float, h0: float, h_max: float) -> DP5Work:
    """A fresh :class:`DP5Work` at ``(t0, y0)`` with first step ``h0`` (s; :data:`GUESS` for Hairer's guess).

    ``k1`` must still be filled with ``rhs(y0)``: :func:`advance` does it on a work that has made
    no RHS call yet (with the guess of :func:`initial_step` when ``h0`` is :data:`GUESS`), as does a call of
    :func:`initial_step` before it (the caller then sets ``s[H]``: ``h0`` is not read). The state vectors are
    :data:`ALIGN`-byte aligned: views of one :func:`aligned_zeros` block, each starting on a boundary
    (one allocation instead of six).
    """
    n = y0.shape[0]
    s = np.empty(H_FIRST + 1)
    s[[T, T_OLD, H, H_OLD, ERR_OLD, T_END, H_MAX, H_FIRST]] = (t0, t0, h0, 0.0, 1e-4, t_end, h_max, h0)
    y, k1, y_stage, y_new, k, rcont = work_vectors(n)
    y[:] = y0
    return DP5Work(y, k1, k, y_stage, y_new, rcont, s, np.zeros(5, dtype=np.int64), np.zeros((7, 2)))


def work_vectors(n: int) -> tuple[np.ndarray, ...]:
    """Zeroed ``y, k1, y_stage, y_new`` (``n`` floats each), ``k`` (6, n) and ``rcont`` (5, n) for a
    :class:`DP5Work` of states of length ``n``: views of one :func:`aligned_zeros` block, each vector
    starting on an :data:`ALIGN`-byte boundary (one allocation instead of six)."""
    per = ALIGN // 8
    pad = -(-n // per) * per                      # a vector's length rounded up to whole boundaries
    k_len = -(-6 * n // per) * per
    block = aligned_zeros(4 * pad + k_len + 5 * n)
    k = block[4 * pad:4 * pad + 6 * n].reshape(6, n)
    rcont = block[4 * pad + k_len:4 * pad + k_len + 5 * n].reshape(5, n)
    return block[:n], block[pad:pad + n], block[2 * pad:2 * pad + n], block[3 * pad:3 * pad + n], k, rcont


@_jit
def initial_step(w, rtol, atol, P):
    """Fill ``w.k1 = f(y0)`` and return Hairer's starting step guess (s); 2 RHS calls.

    ``h = 0.01 ‖y‖/‖f‖``, then one explicit Euler step estimates the second
    derivative and ``h = min(100 h, (0.01 / max(‖f'‖, ‖f‖))^(1/5), h_max)``.
    """
    M = w.y.shape[0] // 2
    return initial_step_window(w, rtol, atol, P, 0, M, 0, M - 1, 1.0)


@_jit
def initial_step_window(w, rtol, atol, P, lo, hi, c_lo, c_hi, atol_scale, off=0):
    """:func:`initial_step` on the beads ``lo .. hi−1`` (contacts ``c_lo .. c_hi−1``, see
    :func:`chainode.kernel.rhs_window`), with the absolute tolerance multiplied by ``atol_scale``;
    the work vectors (and ``atol``) hold the beads from ``off`` on."""
    y, f0 = w.y, w.k1
    f1, y1 = w.k[0], w.y_new
    s0, s1 = 2 * (lo - off), 2 * (hi - off)
    kernel.rhs_window(y, f0, P, lo, hi, c_lo, c_hi, off)
    dnf = 0.0
    dny = 0.0
    for i in range(s0, s1):
        sk = atol[i] * atol_scale + rtol * abs(y[i])
        dnf += (f0[i] / sk) ** 2
        dny += (y[i] / sk) ** 2
    span = w.s[T_END] - w.s[T]
    h_max = w.s[H_MAX]
    if dnf <= 1e-10 or dny <= 1e-10:
        h = 1e-6 * span
    else:
        h = math.sqrt(dny / dnf) * 0.01
    h = min(h, h_max)
    if not h > 0.0:  # ‖f‖ overflowed (an absolute tolerance near the smallest double): a tiny trial step
        h = min(1e-6 * span, h_max)
    for i in range(y.shape[0]):
        y1[i] = y[i]
    for i in range(s0, s1):
        y1[i] = y[i] + h * f0[i]
    kernel.rhs_window(y1, f1, P, lo, hi, c_lo, c_hi, off)
    der2 = 0.0
    for i in range(s0, s1):
        sk = atol[i] * atol_scale + rtol * abs(y[i])
        der2 += ((f1[i] - f0[i]) / sk) ** 2
    der2 = math.sqrt(der2) / h
    der12 = max(der2, math.sqrt(dnf))
    h1 = max(1e-6 * span, h * 1e-3) if der12 <= 1e-15 else (0.01 / der12) ** 0.2
    w.n[NRHS] += 2
    return min(100.0 * h, h1, h_max)


@_jit
def _dense(w, t, out):
    """The continuous extension of the last accepted step, evaluated at time ``t``."""
    _dense_range(w, t, out, 0, out.shape[0])


@_jit
def _dense_range(w, t, out, s0, s1):
    """:func:`_dense` for the states ``s0 .. s1−1`` only."""
    theta = (t - w.s[T_OLD]) / w.s[H_OLD]
    theta1 = 1.0 - theta
    r = w.rcont
    for i in range(s0, s1):
        out[i] = _dense_value(r[0, i], r[1, i], r[2, i], r[3, i], r[4, i], theta, theta1)


@_jit_inline
def _dense_value(y, dy, bspl, c3, c4, theta, theta1):
    """Hairer's continuous extension at ``θ = theta`` (``theta1 = 1 − θ``) from its five coefficients at one
    state, evaluated in his order: the one formula of :func:`_dense_range` and :func:`_dense_at`."""
    return y + theta * (dy + theta1 * (bspl + theta * (c3 + theta1 * c4)))


@_jit
def _emit(w, t_out, j, Yout, n_filled, P, plan):
    """Write the rows (:mod:`chainode._rows`, laid out by ``plan``) of the outputs ``t_out[j], ...`` that lie in
    ``(t_old, t]`` into ``Yout``.

    Returns the new ``(j, n_filled)``. An output time equal to ``t`` gets the state
    itself; one at the start gets the initial state; the others the dense output (through
    ``plan.scratch``).
    """
    return _emit_state(w, w.y, t_out, j, Yout, n_filled, P, plan)


@_jit
def _emit_state(w, y, t_out, j, Yout, n_filled, P, plan):
    """:func:`_emit` with the state at ``s[T]`` in ``y``."""
    t = w.s[T]
    while j < t_out.shape[0] and n_filled < Yout.shape[0] and t_out[j] <= t:
        state = y
        if not (t_out[j] == t or w.n[STARTED] == 0):
            _dense(w, t_out[j], plan.scratch)
            state = plan.scratch
        _rows.full_row(Yout[n_filled], plan, P, t_out[j], state)
        j += 1
        n_filled += 1
    return j, n_filled


@_jit
def _emit_step_output(w, y_old, k1, y, f3, f4, f5, f6, k7, t_out, j, row, P, plan):
    """Write the row of the one output ``t_out[j]`` inside the step ``y_old → y`` just taken (stages ``k1``,
    ``f3 .. f6``, ``k7``; the step recorded in ``w.s``) into ``row``: its dense output (:func:`_dense_at`),
    without the step's coefficient vectors, straight into the row when it holds every bead (else through
    ``plan.scratch``)."""
    t = t_out[j]
    h = w.s[H_OLD]
    theta = (t - w.s[T_OLD]) / h
    M, n = P.inv_mass.shape[0], y.shape[0]
    if plan.beads.shape[0] == M:            # a row of every bead (sorted, so in order): the state goes straight in
        _dense_at(row, y_old, k1, y, f3, f4, f5, f6, k7, h, theta, 0, 2 * M)
        work = 0.0
        if n > 2 * M:                       # the dissipated work, a state after the beads'
            _dense_at(plan.scratch, y_old, k1, y, f3, f4, f5, f6, k7, h, theta, 2 * M, n)
            work = plan.scratch[2 * M]
        _rows.placed_row(row, plan, P, t, work)
    else:
        _dense_at(plan.scratch, y_old, k1, y, f3, f4, f5, f6, k7, h, theta, 0, n)
        _rows.full_row(row, plan, P, t, plan.scratch)


@_jit_inline
def _unsigned_range(s0, s1):
    """``s0, s1`` (``0 <= s0 <= s1``) as unsigned integers: array indices from ``range`` of these need no
    negative-index wrap-around, so the loops over a window's states vectorise without views."""
    return np.uint64(s0), np.uint64(s1)


@_jit
def _stages(y, k1, yn, k7, w, h, P, lo, hi, c_lo, c_hi, off=0):
    """One Dormand–Prince step of size ``h`` from ``y`` (derivative ``k1``) on the beads
    ``lo .. hi−1`` under the contacts ``c_lo .. c_hi−1`` (:func:`chainode.kernel.rhs_window`).

    The 5th-order solution goes into ``yn``, its derivative (stage 7) into ``k7``, stages
    2..6 into ``w.k[0..4]``; the displacements of beads ``lo`` and ``hi − 1`` at the 7
    stages go to ``w.edge``. States outside the window are not touched; over the whole
    chain the dissipated work (a state after the beads') is stepped too. 6 RHS calls. The vectors
    hold the beads from ``off`` on (:func:`chainode.kernel.rhs_window`).
    """
    _stage_sequence(y, k1, yn, k7, w, h, P, lo, hi, c_lo, c_hi, off)


@_jit_inline
def _stage_sequence(y, k1, yn, k7, w, h, P, lo, hi, c_lo, c_hi, off):
    """The body of :func:`_stages` (inlined into it): :func:`_stage_updates` on the work vectors of ``w``."""
    k = w.k
    _stage_updates(y, k1, yn, k7, w.y_stage, k[0], k[1], k[2], k[3], k[4], w.edge, w.n, h, P, lo, hi, c_lo, c_hi,
                   off)


@_jit_inline
def _stage_updates(y, k1, yn, k7, ys, f2, f3, f4, f5, f6, edge, cnt, h, P, lo, hi, c_lo, c_hi, off, rhs=True):
    """The stage sequence on the work vectors themselves: ``ys`` (``DP5Work.y_stage``), the stages
    ``f2 .. f6`` (rows 0..4 of ``DP5Work.k``), ``edge`` and the counts ``cnt`` (``DP5Work.n``).

    Inlined into :func:`_stages`, and into :func:`advance` with the whole chain's bounds
    ``0, M, 0, M − 1`` and offset 0, constants there that let the compiler drop every index
    wrap-around and bound test from the stage updates and from the inlined RHS. :func:`advance`
    takes the vectors out of its :class:`DP5Work` once, before its loop, borrowed
    (:func:`chainode._jit.borrowed`): a new reference to an array (an inlined function's argument,
    the swap of the state buffers) otherwise costs an atomic increment and decrement of its count,
    about 18 of them an attempt on the container.

    ``rhs`` False (a constant where it is given: the compiler drops the branches) leaves the RHS calls
    out, the stages read as they are: the attempt's arithmetic alone (:func:`attempt_arithmetic`).

    The stage updates index with unsigned integers (:func:`_unsigned_range`): numba then
    needs no negative-index wrap-around and the loops vectorise, over a window starting past
    the first bead too (about twice as fast there), without making array views (whose cost
    would eat the gain on a window of a few tens of beads).
    """
    s0, s1 = 2 * (lo - off), 2 * (hi - off)
    a, b = s0, s1 - 2
    if lo == 0 and hi == P.inv_mass.shape[0]:
        s1 = y.shape[0]                     # the whole chain: the dissipated work too, if it is a state
    r0, r1 = _unsigned_range(s0, s1)
    edge[0, 0], edge[0, 1] = y[a], y[b]
    _stage_state_2(ys, y, k1, h, r0, r1)
    edge[1, 0], edge[1, 1] = ys[a], ys[b]
    if rhs:
        kernel._rhs_window(ys, f2, P, lo, hi, c_lo, c_hi, off)
    _stage_state_3(ys, y, k1, f2, h, r0, r1)
    edge[2, 0], edge[2, 1] = ys[a], ys[b]
    if rhs:
        kernel._rhs_window(ys, f3, P, lo, hi, c_lo, c_hi, off)
    _stage_state_4(ys, y, k1, f2, f3, h, r0, r1)
    edge[3, 0], edge[3, 1] = ys[a], ys[b]
    if rhs:
        kernel._rhs_window(ys, f4, P, lo, hi, c_lo, c_hi, off)
    _stage_state_5(ys, y, k1, f2, f3, f4, h, r0, r1)
    edge[4, 0], edge[4, 1] = ys[a], ys[b]
    if rhs:
        kernel._rhs_window(ys, f5, P, lo, hi, c_lo, c_hi, off)
    _stage_state_6(ys, y, k1, f2, f3, f4, f5, h, r0, r1)
    edge[5, 0], edge[5, 1] = ys[a], ys[b]
    if rhs:
        kernel._rhs_window(ys, f6, P, lo, hi, c_lo, c_hi, off)
    _solution_and_error_partial(yn, ys, y, k1, f3, f4, f5, f6, h, r0, r1)
    edge[6, 0], edge[6, 1] = yn[a], yn[b]
    if rhs:
        kernel._rhs_window(yn, k7, P, lo, hi, c_lo, c_hi, off)
        cnt[NRHS] += 6


# The states at which the stages are evaluated (Butcher rows 2..6), and the 5th-order solution with the
# error vector's first part: the vector passes of an attempt, apart from its RHS calls and the norm.
@_jit_inline
def _stage_state_2(ys, y, k1, h, r0, r1):
    for i in range(r0, r1):
        ys[i] = y[i] + h * A21 * k1[i]


@_jit_inline
def _stage_state_3(ys, y, k1, f2, h, r0, r1):
    for i in range(r0, r1):
        ys[i] = y[i] + h * (A31 * k1[i] + A32 * f2[i])


@_jit_inline
def _stage_state_4(ys, y, k1, f2, f3, h, r0, r1):
    for i in range(r0, r1):
        ys[i] = y[i] + h * (A41 * k1[i] + A42 * f2[i] + A43 * f3[i])


@_jit_inline
def _stage_state_5(ys, y, k1, f2, f3, f4, h, r0, r1):
    for i in range(r0, r1):
        ys[i] = y[i] + h * (A51 * k1[i] + A52 * f2[i] + A53 * f3[i] + A54 * f4[i])


@_jit_inline
def _stage_state_6(ys, y, k1, f2, f3, f4, f5, h, r0, r1):
    for i in range(r0, r1):
        ys[i] = y[i] + h * (A61 * k1[i] + A62 * f2[i] + A63 * f3[i] + A64 * f4[i] + A65 * f5[i])


@_jit_inline
def _solution_and_error_partial(yn, ys, y, k1, f3, f4, f5, f6, h, r0, r1):
    for i in range(r0, r1):
        yn[i] = y[i] + h * (B1 * k1[i] + B3 * f3[i] + B4 * f4[i] + B5 * f5[i] + B6 * f6[i])
        ys[i] = _error_partial(k1, f3, f4, f5, f6, i)


@_jit_inline
def _error_partial(k1, f3, f4, f5, f6, i):
    """``E1 k1 + E3 k3 + E4 k4 + E5 k5 + E6 k6`` at state ``i``, summed left to right: the error vector
    without its last term ``E7 k7`` (and without the factor ``h``), computed in the pass that forms the
    5th-order solution, which reads those stages anyway."""
    return E1 * k1[i] + E3 * f3[i] + E4 * f4[i] + E5 * f5[i] + E6 * f6[i]


@_jit_inline
def _lane_sum(q, s0, s1):
    """``Σ q[s0 .. s1−1]`` in :data:`LANES` = 8 lanes: lane ``l`` sums ``q[s0 + l], q[s0 + l + 8], ...``
    in index order (from 0.0), and the lanes are combined as ``((l0 + l1) + (l2 + l3)) + ((l4 + l5) + (l6 + l7))``.

    A fixed order, so the sum is deterministic (the same bits on every run and machine), with eight
    independent chains of additions instead of one.
    """
    a0 = a1 = a2 = a3 = a4 = a5 = a6 = a7 = 0.0
    i = s0
    while i + 8 <= s1:
        a0 += q[i]
        a1 += q[i + 1]
        a2 += q[i + 2]
        a3 += q[i + 3]
        a4 += q[i + 4]
        a5 += q[i + 5]
        a6 += q[i + 6]
        a7 += q[i + 7]
        i += 8
    r = s1 - i
    if r > 0:
        a0 += q[i]
    if r > 1:
        a1 += q[i + 1]
    if r > 2:
        a2 += q[i + 2]
    if r > 3:
        a3 += q[i + 3]
    if r > 4:
        a4 += q[i + 4]
    if r > 5:
        a5 += q[i + 5]
    if r > 6:
        a6 += q[i + 6]
    return ((a0 + a1) + (a2 + a3)) + ((a4 + a5) + (a6 + a7))


@_jit_numpy_errors
def _quotient(a, b):
    """``a / b`` with numpy's division semantics (``b = 0`` gives inf or nan, no exception), in any caller.

    So small that the compiler inlines it, with those semantics: a loop dividing through it vectorises
    in a caller compiled with Python's (which would test every divisor for zero first).
    """
    return a / b


@_jit_inline
def _error_norm(y, k1, yn, k7, w, h, rtol, atol, s0, s1, atol_scale, count):
    """The error of the step just attempted, over the states ``s0 .. s1−1``.

    ``sqrt(Σ (e_i / sk_i)² / count)`` with the error vector ``e = h Σ E_j k_j`` (4th minus 5th
    order) and ``sk_i = atol_scale atol_i + rtol max(|y_i|, |yn_i|)``.

    ``w.y_stage[s0:s1]`` must hold ``E1 k1 + … + E6 k6`` (:func:`_error_partial`, written by the
    stage sequence's last pass): ``e_i = h (y_stage_i + E7 k7_i)``, the same bits as the whole sum
    left to right. One vectorised pass (unsigned indices, :func:`_unsigned_range`) replaces them by
    the terms ``(e_i / sk_i)²``; :func:`_lane_sum` adds those in its fixed order of 8 lanes.
    ``k1`` is not read (the argument keeps the stage functions' signature). The division has
    numpy's semantics (:func:`_quotient`: ``sk_i = 0`` gives inf or nan, a rejected step, instead
    of an exception), which is what lets it vectorise. Compiled into each caller (:func:`advance`
    and the active window's loop): a call would pay a reference-count update of every array of
    :class:`DP5Work`, as much as the norm's own work on a window of a few tens of beads.
    """
    return _error_norm_of(y, yn, k7, w.y_stage, h, rtol, atol, s0, s1, atol_scale, count)


@_jit_inline
def _error_norm_of(y, yn, k7, q, h, rtol, atol, s0, s1, atol_scale, count):
    """:func:`_error_norm` with ``DP5Work.y_stage`` given as ``q`` (see :func:`_stage_updates`)."""
    r0, r1 = _unsigned_range(s0, s1)
    for i in range(r0, r1):
        e = h * (q[i] + E7 * k7[i])
        sk = atol[i] * atol_scale + rtol * max(abs(y[i]), abs(yn[i]))
        q[i] = _quotient(e, sk) ** 2
    return math.sqrt(_lane_sum(q, s0, s1) / count)


@_jit
def _dense_coefficients(y, k1, yn, k7, w, h, s0, s1):
    """The continuous extension of the step ``y → yn`` of size ``h`` into ``w.rcont`` (states ``s0 .. s1−1``)."""
    r = w.rcont
    k3, k4, k5, k6 = w.k[1], w.k[2], w.k[3], w.k[4]
    i0, i1 = _unsigned_range(s0, s1)
    for i in range(i0, i1):
        dy, bspl, c3, c4 = _dense_terms(y, k1, yn, k3, k4, k5, k6, k7, h, i)
        r[0, i] = y[i]
        r[1, i] = dy
        r[2, i] = bspl
        r[3, i] = c3
        r[4, i] = c4


@_jit_inline
def _dense_terms(y, k1, yn, k3, k4, k5, k6, k7, h, i):
    """Hairer's coefficients 2..5 of the continuous extension of the step ``y → yn`` at state ``i`` (the first
    is ``y[i]``): what :func:`_dense_coefficients` stores in ``rcont`` and :func:`_dense_at` evaluates at once."""
    dy = yn[i] - y[i]
    bspl = h * k1[i] - dy
    return (dy, bspl, dy - h * k7[i] - bspl,
            h * (D1 * k1[i] + D3 * k3[i] + D4 * k4[i] + D5 * k5[i] + D6 * k6[i] + D7 * k7[i]))


@_jit_inline
def _dense_at(out, y, k1, yn, k3, k4, k5, k6, k7, h, theta, s0, s1):
    """The continuous extension of the step ``y → yn`` of size ``h`` at ``θ = theta`` into ``out`` (states
    ``s0 .. s1−1``), straight from the stages: the numbers :func:`_dense_coefficients` then :func:`_dense`
    give, bit for bit, without writing the five coefficient vectors (which, at every output, would push
    the loop's own vectors out of the first-level cache)."""
    theta1 = 1.0 - theta
    i0, i1 = _unsigned_range(s0, s1)
    for i in range(i0, i1):
        dy, bspl, c3, c4 = _dense_terms(y, k1, yn, k3, k4, k5, k6, k7, h, i)
        out[i] = _dense_value(y[i], dy, bspl, c3, c4, theta, theta1)


@_jit_inline
def _holds_output(t_out, j, t_new):
    """Whether the next output ``t_out[j]`` lies before the end ``t_new`` of the step just accepted
    (then the step needs its dense output)."""
    return j < t_out.shape[0] and t_out[j] < t_new


@_jit
def _accepted(w, h, t_new):
    """Record the step ``[s[T], t_new]`` of size ``h`` as taken."""
    _accepted_at(w.s, h, t_new)


@_jit_inline
def _accepted_at(s, h, t_new):
    """:func:`_accepted` on ``DP5Work.s``."""
    s[T_OLD] = s[T]
    s[H_OLD] = h
    s[T] = t_new


def _control_impl(s, cnt, h, err):
    """Hairer's step-size control after an attempt of size ``h`` with error norm ``err``.

    Returns True if the step is accepted (``err <= 1``): ``s[H]`` is then the next step
    (PI controller; no growth right after a rejection), the step counts are updated and
    the caller must still move to the step's end. Otherwise ``s[H]`` shrinks (by the I part
    only; by ``FACMIN`` after an overflow) and the rejection is counted. :func:`advance` compiles
    the same source into its loop (``_control_inline``). ``s`` and ``cnt`` are ``DP5Work.s`` and
    ``DP5Work.n`` (:func:`_control` takes the :class:`DP5Work`).
    """
    if not math.isfinite(err):              # overflow in a stage: shrink as much as allowed
        cnt[NREJECT] += 1
        cnt[REJECTED] = 1
        s[H] = h * FACMIN
        return False
    fac_err = err ** ALPHA
    if err <= 1.0:                          # accepted: PI controller
        fac = fac_err / s[ERR_OLD] ** BETA
        fac = max(1.0 / FACMAX, min(1.0 / FACMIN, fac / SAFE))
        h_new = h / fac
        s[ERR_OLD] = max(err, 1e-4)
        cnt[NSTEPS] += 1
        cnt[STARTED] = 1
        if cnt[REJECTED] == 1:              # no growth right after a rejection
            h_new = min(h_new, h)
        cnt[REJECTED] = 0
        s[H] = min(h_new, s[H_MAX])
        return True
    s[H] = h / min(1.0 / FACMIN, fac_err / SAFE)   # rejected: shrink by the I part only
    cnt[NREJECT] += 1
    cnt[REJECTED] = 1
    return False


_control_inline = _jit_inline(_control_impl)


@_jit
def _control(w, h, err):
    """:func:`_control_impl` on the :class:`DP5Work` ``w``."""
    return _control_inline(w.s, w.n, h, err)


@_jit
def attempt_arithmetic(w, h, rtol, atol, P, n_attempts):
    """The vector arithmetic of ``n_attempts`` step attempts of size ``h`` (s) without their RHS calls.

    Each attempt is :func:`advance`'s attempt over the whole chain without its 6 RHS calls, from the same
    inlined source (:func:`_stage_updates` with ``rhs=False``): the five stage states, the 5th-order
    solution with the error vector's first part, the end beads' displacements at each stage
    (``w.edge``), the error norm (:func:`_error_norm_of`) and the controller (:func:`_control_impl`,
    on a copy of ``w.s`` and ``w.n``), reading the stages ``w.k1``, ``w.k`` as they are. It is what
    an attempt costs beyond its RHS calls and the loop's bookkeeping: the benchmarks time it against
    the RHS calls. ``w.y_new``, ``w.y_stage`` and ``w.edge`` are overwritten; returns the last error
    norm.
    """
    return _attempts(w, h, rtol, atol, P, n_attempts, False)


@_jit
def attempts_in_place(w, h, rtol, atol, P, n_attempts):
    """``n_attempts`` whole step attempts of size ``h`` (s) from the work's state, none of them taken.

    Each is an attempt of :func:`advance` over the whole chain, from the same inlined source (the stage
    sequence with its 6 RHS calls, the error norm, the controller on a copy of ``w.s`` and ``w.n``),
    without the loop's bookkeeping: no step is taken, no output written, the state does not move. The
    benchmarks time it beside :func:`attempt_arithmetic` and the RHS calls alone: each RHS call here
    waits for the stage state before it, and each stage state for the RHS call before it, which RHS
    calls timed back to back do not. ``w.k``, ``w.y_new``, ``w.y_stage`` and ``w.edge`` are overwritten;
    returns the last error norm.
    """
    return _attempts(w, h, rtol, atol, P, n_attempts, True)


@_jit_inline
def _attempts(w, h, rtol, atol, P, n_attempts, rhs):
    """The body of :func:`attempts_in_place` (``rhs`` True) and :func:`attempt_arithmetic` (False)."""
    w, P = borrowed(w), borrowed(P)
    atol = borrowed(atol)
    y, k1, yn, ys, kk = w.y, w.k1, w.y_new, w.y_stage, w.k
    f2, f3, f4, f5, f6, k7 = kk[0], kk[1], kk[2], kk[3], kk[4], kk[5]
    s, cnt = w.s.copy(), w.n.copy()
    M = P.inv_mass.shape[0]
    n = y.shape[0]
    err = 0.0
    for _ in range(n_attempts):
        _stage_updates(y, k1, yn, k7, ys, f2, f3, f4, f5, f6, w.edge, cnt, h, P, 0, M, 0, M - 1, 0, rhs)
        err = _error_norm_of(y, yn, k7, ys, h, rtol, atol, 0, n, 1.0, n)
        _control_inline(s, cnt, h, err)
    return err


@_jit
def advance(w, t_out, j, Yout, rtol, atol, max_num_steps, P, plan):
    """Integrate until every output from ``t_out[j]`` on is written and ``t_end`` reached,
    or until ``Yout`` is full.

    Parameters
    ----------
    w : DP5Work
        The loop's state, updated in place. A work that has made no RHS call yet (fresh from
        :func:`new_work`) is started first: ``k1 = f(y0)`` and, if ``s[H]`` is :data:`GUESS`,
        :func:`initial_step`'s guess; the step taken first is kept in ``s[H_FIRST]``. One compiled
        call instead of two: each call from Python types the work and the chain's parameters anew.
    t_out : ndarray
        Increasing output times (s), within ``[t0, t_end]``.
    j : int
        Index of the next output to write; it goes to ``Yout[0]``.
    Yout : ndarray, shape (n_buffer, n_row)
        Output buffer of compact rows (:mod:`chainode._rows`).
    rtol : float
    atol : ndarray, shape (n,)
        Per-state absolute tolerance, in the state's units.
    max_num_steps : int
        Limit of accepted steps over the whole run.
    P : KernelParams
    plan : RowPlan
        What a row holds (:class:`chainode._rows.RowPlan`; its ``scratch`` a whole state).

    Returns
    -------
    status : int
        :data:`SUCCESS`, :data:`BUFFER_FULL`, :data:`STEP_UNDERFLOW` or :data:`TOO_MANY_STEPS`.
    n_filled : int
        Rows of ``Yout`` written (outputs ``j .. j + n_filled − 1``).
    """
    t_end = w.s[T_END]
    n = w.y.shape[0]
    M = P.inv_mass.shape[0]
    # Everything the loop reads, borrowed for the call (chainode._jit.borrowed): the variables below, the
    # swaps and the compiled calls of the emit then update no reference counts.
    w, P, plan = borrowed(w), borrowed(P), borrowed(plan)
    t_out, Yout, atol = borrowed(t_out), borrowed(Yout), borrowed(atol)
    # the state and its derivative, and where the next step writes them: swapped after each
    # accepted step (FSAL by swap) and put back into w.y, w.k1 on return
    y, k1, yn, k7 = w.y, w.k1, w.y_new, w.k[5]         # (a view of a borrowed array is borrowed too)
    ys, edge, kk = w.y_stage, w.edge, w.k
    f2, f3, f4, f5, f6 = kk[0], kk[1], kk[2], kk[3], kk[4]
    s, cnt = w.s, w.n
    if cnt[NRHS] == 0:       # a fresh work (new_work): f(y0) into k1, and the first step unless one was given
        h_guess = initial_step(w, rtol, atol, P)
        if s[H] == GUESS:
            s[H] = h_guess
        s[H_FIRST] = s[H]
    swapped = False
    n_filled = 0
    j, n_filled = _emit_state(w, y, t_out, j, Yout, n_filled, P, plan)
    status = SUCCESS
    while True:
        if n_filled == Yout.shape[0] and j < t_out.shape[0]:
            status = BUFFER_FULL
            break
        if s[T] >= t_end:
            break
        if cnt[NSTEPS] >= max_num_steps:
            status = TOO_MANY_STEPS
            break
        h = min(s[H], s[H_MAX])
        if 0.1 * h <= abs(s[T]) * UROUND:
            status = STEP_UNDERFLOW
            break
        last = s[T] + 1.01 * h >= t_end
        if last:
            h = t_end - s[T]
        _stage_updates(y, k1, yn, k7, ys, f2, f3, f4, f5, f6, edge, cnt, h, P, 0, M, 0, M - 1, 0)
        err = _error_norm_of(y, yn, k7, ys, h, rtol, atol, 0, n, 1.0, n)
        if _control_inline(s, cnt, h, err):
            t_new = t_end if last else s[T] + h
            inside = _holds_output(t_out, j, t_new)  # dense output only for steps holding an output time
            # one output inside the step (the usual case), and room for its row: written from the stages;
            # several: the step's coefficients once, for all of them (and for the next call, if Yout fills)
            one = inside and n_filled < Yout.shape[0] and not _holds_output(t_out, j + 1, t_new)
            if inside and not one:
                _dense_coefficients(y, k1, yn, k7, w, h, 0, n)
            _accepted_at(s, h, t_new)
            y, yn = yn, y
            k1, k7 = k7, k1
            swapped = not swapped
            if one:                                  # (after the swap: yn, k7 hold the step's start)
                _emit_step_output(w, yn, k7, y, f3, f4, f5, f6, k1, t_out, j, Yout[n_filled], P, plan)
                j += 1
                n_filled += 1
            if j < t_out.shape[0] and t_out[j] <= t_new:   # a call (and its reference counts) only when due
                j, n_filled = _emit_state(w, y, t_out, j, Yout, n_filled, P, plan)
    if swapped:                                      # the caller finds the state in w.y, w.k1
        w.y[:] = y
        w.k1[:] = k1
    return status, n_filled
