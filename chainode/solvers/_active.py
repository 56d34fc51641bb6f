"""Integrate only what moves: the active window of a long chain (compiled DP5 and Verlet).

A wave crossing a long chain sets only a few beads in motion at a time: ahead of it
the beads rest in their static state, behind it they fly apart or drift. These loops
integrate the beads of one window ``lo .. hi−1`` and advance the others exactly:

- **ahead** (beads ``hi ..``): at rest in the static state, ``x = 0``, ``v = 0``. The
  window keeps at least :data:`REST_BUFFER` bead exactly at rest at its front and
  grows by :data:`GROW` beads when the wave reaches it. After each attempt the contact
  ``hi−1`` is checked at every stage: its force must equal the static force exactly,
  so that bead ``hi`` would not have moved in a full integration either; otherwise
  the window grows and the step is tried again (a Verlet step is checked before it is
  taken). A DP5 step could carry a disturbance 3 beads on, but the precursor of a
  solitary wave decays super-exponentially: the force of a bead displaced by 1e-250 m
  underflows to zero, and the last moving bead advances about one bead in 15 steps.
  One bead at rest is then enough: a traverse of 10^4 or 10^5 beads repeats 2 attempts in all,
  and its window is 4 beads shorter than with a buffer of 4 (the steps' work is in proportion).
  With precompression every contact is closed and this test sees any motion of the loaded
  chain: the window then spreads as fast as the motion does.
- **behind** (beads ``.. lo−1``): frozen into ballistic motion ``x(t) = x_f + v_f (t − t_f)``
  (under background damping ``η`` the exact damped motion ``v(t) = v_f e^(−(t − t_f)/τ)``,
  ``x(t) = x_f + v_f τ (1 − e^(−(t − t_f)/τ))``, ``τ = m/η``).
  Bead ``lo`` is frozen when no wall or external force acts on it and the forces of
  its contacts are negligible (below :data:`ETA` of the local velocity tolerance per
  step: ``f ≤ η m v_tol / h``, ``v_tol`` the absolute velocity tolerance in its
  max-norm meaning, ``atol_v √(2M)``), now and, for the contact behind it, up to the
  end of the run. A frozen bead is decoupled: the contact between it and the window
  exerts no force (momentum stays exact). Before each step and at every stage the
  force that contact would carry is checked; when it is no longer negligible the
  bead is thawed (at its exact ballistic state) and the step repeated. Behind a
  solitary wave the contacts carry only tolerance-level forces (their overlaps
  scale with rtol): without this threshold they would keep the whole tail active.

Dissipative chains: the dissipated work, the state's last entry, is integrated over
the window (the power of its contacts and the background damping of its beads,
:func:`chainode.kernel.window_power`); a frozen bead's loss to background damping,
``½ m v_f² (1 − e^(−2(t − t_f)/τ))``, is exact: added to the outputs while it is frozen
and to the work when it thaws. The checks at both ends pass the overlap rates to the
contact laws, so a velocity-dependent force that would move a bead outside the
window is seen like an elastic one.

The error norm (DP5) is the RMS over the window's states with ``atol`` scaled by
``√(2M / n_window)``: an error concentrated on one state counts as in the full
chain's norm (the meaning of chainode's default ``atol``), but relative errors are
no longer diluted by the resting beads, so the accuracy per tolerance does not fall
with M. ``norm='chain'`` keeps the full chain's norm instead (the run then takes the
steps a full integration takes).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from .. import _rows, kernel
from .._jit import borrowed, njit, njit_inline
from .._rows import _decay, _drift, _tau  # the frozen beads' motion (the output rows read it too)
from . import _dopri, _verlet

__all__ = ["ActiveWork", "new_active_work", "initial_window", "window_state", "enlarge_dp5", "dp5_initial_step",
           "advance_dp5", "advance_verlet", "REST_BUFFER", "GROW", "ETA", "FREEZE_FRACTION", "APPROACH_FRACTION",
           "WORK_FULL", "BUFFER_MIN", "active_stats"]

_jit = njit
_jit_inline = njit_inline

#: Beads exactly at rest kept at the front of the window (the end check makes any number exact;
#: this one sets how often an attempt is repeated, see the module docstring).
REST_BUFFER = 1
#: Beads added to the front at a time.
GROW = 2
#: Smallest window left when beads are frozen.
KEEP = 4
#: A contact force is negligible below ``ETA · m v_tol / h`` (its impulse per step, ``ETA`` of the tolerance).
ETA = 0.01
#: A bead is frozen only if its contact forces stay below this fraction of the negligible force.
FREEZE_FRACTION = 0.1
#: Steps ahead over which the contact at the window's back is extrapolated before freezing.
FREEZE_LOOKAHEAD = 20.0
#: Two frozen neighbours may approach each other at most at this fraction of the velocity tolerance
#: (unless their contact stays negligible up to the end of the run).
APPROACH_FRACTION = 0.1
#: Steps ahead over which a frozen neighbour's contact is extrapolated before each step.
THAW_LOOKAHEAD = 2.0

# slots of ActiveWork.iw
(LO, HI, NORM_CHAIN, N_FREEZE, N_THAW, N_GROW, N_RETRY, SUM_ACTIVE, MAX_ACTIVE, N_STEPS, BEAD_RHS,
 OFF, NB, ALLOW_FREEZE, N_SHIFT, SUB_N, SUB_K) = range(17)
# slots of ActiveWork.fs: where an interrupted Verlet interval started, and its step
SUB_T, SUB_H = range(2)
# stage times of DOPRI5 (c_1 .. c_7) for the checks at the window's ends
_C = np.array([0.0, _dopri.C2, _dopri.C3, _dopri.C4, _dopri.C5, 1.0, 1.0])

#: Status of :func:`advance_dp5` and :func:`advance_verlet`: the work vectors' buffer is too short for
#: the window; enlarge it (:func:`enlarge_dp5`, :func:`enlarge_verlet`) and call again.
WORK_FULL = 2
#: Beads of the smallest work buffer of a window-relative integration.
BUFFER_MIN = 64


class ActiveWork(NamedTuple):
    """The window, the frozen beads and the work buffer.

    ``iw`` integers (window ``[lo, hi)``, the norm flag and counters: freezes, thaws,
    front extensions, repeated attempts, Σ and max of the window size over steps,
    steps, bead-derivative evaluations; then the buffer: its first bead ``off`` and its
    length ``nb`` in beads, whether freezing is allowed in the next attempt, and the moves
    of the buffer; the substeps of a Verlet output interval interrupted by :data:`WORK_FULL`, and
    the next one); ``fs`` that interval's start and step (s); ``xf`` (m), ``vf`` (m s-1), ``tf`` (s)
    the frozen beads' state and time
    of freezing (one entry per bead of the chain: a frozen bead can thaw); the rest holds
    the beads ``off .. off + nb − 1`` of the buffer only (bead ``i`` at ``i − off``):
    ``atol`` the absolute tolerances of their states (interleaved, in the state's units;
    the dissipated work's last, if it is a state), ``mvtol`` (N s) ``ETA m_i v_tol,i``
    (divided by the step it is the negligible force), ``vtol`` (m s-1) their velocity
    tolerance; ``c`` the DOPRI5 stage times.
    """

    iw: np.ndarray
    fs: np.ndarray
    xf: np.ndarray
    vf: np.ndarray
    tf: np.ndarray
    atol: np.ndarray
    mvtol: np.ndarray
    vtol: np.ndarray
    c: np.ndarray


def initial_window(y0: np.ndarray, M: int | None = None) -> tuple[int, int]:
    """The first window: bead 1 up to the last bead not at rest in ``y0``, plus :data:`GROW` beads.

    ``y0`` may hold only the first beads of a chain of ``M`` beads (the others at rest; default: it
    holds the whole chain).
    """
    n = y0.shape[0] // 2
    M = n if M is None else M
    return 0, min(M, _last_moving(np.ascontiguousarray(y0, dtype=float), min(n, M)) + 1 + GROW)


@_jit
def _last_moving(y0, M):
    """The last of the ``M`` beads not at rest in ``y0`` (0 if none), found without temporary arrays."""
    for i in range(M - 1, -1, -1):
        if y0[2 * i] != 0.0 or y0[2 * i + 1] != 0.0:
            return i
    return 0


def new_active_work(y0: np.ndarray, P: kernel.KernelParams, atol: np.ndarray, norm: str = "active",
                    buffer: int | None = None) -> ActiveWork:
    """A fresh :class:`ActiveWork` for the initial state ``y0`` and absolute tolerances ``atol``.

    ``y0`` the state of the first beads of the chain at least up to the last one not at rest (the
    others rest; the whole state will do), ``atol`` the chain's (one per state, or the compact
    ``[atol_x, atol_v(, atol_work)]`` of :class:`~chainode.solvers.base.StateTolerance`).
    ``buffer`` the beads of the work buffer (default: :data:`BUFFER_MIN`, or twice what the
    first window needs; at most the chain); the buffer starts at bead 1.
    """
    M = P.inv_mass.shape[0]
    lo, hi = initial_window(y0, M)
    need = _need(lo, hi, M)[1]
    nb = min(M, max(BUFFER_MIN, 2 * need) if buffer is None else max(int(buffer), need))
    iw = np.zeros(17, dtype=np.int64)
    iw[LO], iw[HI], iw[NORM_CHAIN] = lo, hi, 1 if norm == "chain" else 0
    iw[OFF], iw[NB], iw[ALLOW_FREEZE] = 0, nb, 1
    atol = np.ascontiguousarray(atol, dtype=float)
    aw = ActiveWork(iw=iw, fs=np.zeros(2), xf=np.zeros(M), vf=np.zeros(M), tf=np.zeros(M),
                    atol=np.zeros(2 * nb + kernel.state_size(P) - 2 * M), mvtol=np.zeros(nb), vtol=np.zeros(nb),
                    c=_C.copy())
    _fill_tolerances(aw, atol, P)
    return aw


def window_state(y: np.ndarray, aw: ActiveWork) -> np.ndarray:
    """The part of the chain's state ``y`` (interleaved, the dissipated work last if it is a state) that
    the buffer of ``aw`` holds: the beads ``off .. off + nb − 1``, then the work.

    ``y`` may hold only the first beads of the chain (as :func:`new_active_work` takes it): the beads
    past it are at rest and the work, if a state, is zero.
    """
    M = aw.xf.shape[0]
    off, nb = int(aw.iw[OFF]), int(aw.iw[NB])
    n_work = aw.atol.shape[0] - 2 * nb
    out = np.zeros(2 * nb + n_work)
    a, b = 2 * off, min(2 * (off + nb), 2 * M, y.shape[0])
    if b > a:
        out[:b - a] = y[a:b]
    if y.shape[0] > 2 * M:
        out[2 * nb:] = y[2 * M:]
    return out


def _enlarged(aw: ActiveWork, P: kernel.KernelParams, atol: np.ndarray):
    """A buffer twice as long (or twice what the window needs; at most the chain), placed as
    :func:`_recentre` would place it: ``(aw with it, moved)``, ``moved(v)`` a buffer vector in the new one."""
    M = P.inv_mass.shape[0]
    iw = aw.iw
    off, nb = int(iw[OFF]), int(iw[NB])
    lo_need, hi_need = _need(iw[LO], iw[HI], M)
    nb_new = min(M, max(2 * nb, 2 * (hi_need - lo_need)))
    off_new = _placement(off, nb, lo_need, hi_need, nb_new, M)
    a, b = max(off, off_new), min(off + nb, off_new + nb_new)   # beads in both buffers

    def moved(v):
        out = np.zeros(2 * nb_new + (v.shape[0] - 2 * nb))      # the dissipated work, if a state, last
        if b > a:
            out[2 * (a - off_new):2 * (b - off_new)] = v[2 * (a - off):2 * (b - off)]
        out[2 * nb_new:] = v[2 * nb:]
        return out

    iw[OFF], iw[NB] = off_new, nb_new
    aw2 = aw._replace(atol=moved(aw.atol), mvtol=np.zeros(nb_new), vtol=np.zeros(nb_new))
    _fill_tolerances(aw2, np.ascontiguousarray(atol, dtype=float), P)
    return aw2, moved


def enlarge_dp5(w: _dopri.DP5Work, aw: ActiveWork, P: kernel.KernelParams,
                atol: np.ndarray) -> tuple[_dopri.DP5Work, ActiveWork]:
    """After :data:`WORK_FULL` from :func:`advance_dp5`: the work in a longer buffer (:func:`_enlarged`),
    the same states (the stage and dense-output vectors are rewritten before they are read)."""
    aw2, moved = _enlarged(aw, P, atol)
    y = moved(w.y)
    vec = _dopri.work_vectors(y.shape[0])         # aligned, as a new work's (the loop's vector passes)
    for dst, src in zip(vec[:4], (y, moved(w.k1), moved(w.y_stage), moved(w.y_new))):
        dst[:] = src
    return w._replace(y=vec[0], k1=vec[1], y_stage=vec[2], y_new=vec[3], k=vec[4], rcont=vec[5]), aw2


def enlarge_verlet(w: _verlet.VerletWork, aw: ActiveWork, P: kernel.KernelParams,
                   atol: np.ndarray) -> tuple[_verlet.VerletWork, ActiveWork]:
    """:func:`enlarge_dp5` for :func:`advance_verlet`."""
    aw2, moved = _enlarged(aw, P, atol)
    nb = int(aw2.iw[NB])
    return w._replace(y=moved(w.y), dydt=moved(w.dydt), scratch=np.zeros(max(nb - 1, 1)),
                      vhalf=np.zeros(max(nb, 1))), aw2


def active_stats(aw: ActiveWork) -> dict:
    """The window statistics for :attr:`SolverStats.extra`."""
    iw = aw.iw
    n = int(iw[N_STEPS])
    return {"active": True, "active_norm": "chain" if iw[NORM_CHAIN] else "active",
            "active_mean": float(iw[SUM_ACTIVE]) / n if n else float(iw[HI] - iw[LO]),
            "active_max": int(max(iw[MAX_ACTIVE], iw[HI] - iw[LO])),
            "active_final": [int(iw[LO]), int(iw[HI])], "n_freeze": int(iw[N_FREEZE]),
            "n_thaw": int(iw[N_THAW]), "n_grow": int(iw[N_GROW]), "n_retry": int(iw[N_RETRY]),
            "bead_rhs": int(iw[BEAD_RHS]), "buffer_beads": int(iw[NB]), "buffer_moves": int(iw[N_SHIFT])}


# --------------------------------------------------------------- the buffer
@_jit_inline
def _need(lo, hi, M):
    """Beads ``[a, b)`` the buffer must hold around the window ``[lo, hi)`` of a chain of ``M`` beads
    before an attempt: the frozen neighbour and the one behind it (a thaw), the bead ahead and
    :data:`GROW` more (an extension of the front)."""
    return max(lo - 2, 0), min(hi + GROW + 1, M)


@_jit_inline
def _fits(iw, M):
    """Whether the buffer of ``iw`` (:attr:`ActiveWork.iw`) holds what the window needs (:func:`_need`)."""
    a, b = _need(iw[LO], iw[HI], M)
    return iw[OFF] <= a and b <= iw[OFF] + iw[NB]


@_jit
def _placement(off, nb, a, b, nb_new, M):
    """First bead of a buffer of ``nb_new`` beads that holds ``[a, b)``, the old one ``off .. off + nb − 1``:
    three quarters of the room left on the side the window left the old buffer (its way)."""
    room = nb_new - (b - a)
    if b > off + nb:                # out at the front: the wave runs on
        start = a - room // 4
    else:                           # out at the back: it comes back
        start = a - (room - room // 4)
    return max(0, min(start, M - nb_new))


@_jit
def _fill_tolerances(aw, atol, P):
    """The tolerances of the buffer's beads from the chain's ``atol``: one per state (interleaved, the
    work last) or compact, ``[atol_x, atol_v]`` for every bead and then the work's
    (:class:`~chainode.solvers.base.StateTolerance`)."""
    M = P.inv_mass.shape[0]
    off, nb = aw.iw[OFF], aw.iw[NB]
    n_work = aw.atol.shape[0] - 2 * nb
    per_state = atol.shape[0] == 2 * M + n_work       # (a chain of one bead: both forms are the same)
    sq = math.sqrt(2 * M)
    for b in range(nb):
        i = off + b
        s = 2 * i if per_state else 0
        aw.atol[2 * b] = atol[s]
        aw.atol[2 * b + 1] = atol[s + 1]
        v = atol[s + 1] * sq
        aw.vtol[b] = v
        aw.mvtol[b] = ETA * v / P.inv_mass[i]
    for q in range(n_work):
        aw.atol[2 * nb + q] = atol[atol.shape[0] - n_work + q]


@_jit
def _shift(v, d, nb):
    """Move the beads of the buffer vector ``v`` (``nb`` beads, interleaved) by ``d`` beads towards its
    start (``d < 0``: towards its end); what comes in is at rest. Entries past ``2 nb`` stay."""
    if d > 0:
        for b in range(nb):
            s = b + d
            v[2 * b] = v[2 * s] if s < nb else 0.0
            v[2 * b + 1] = v[2 * s + 1] if s < nb else 0.0
    elif d < 0:
        for b in range(nb - 1, -1, -1):
            s = b + d
            v[2 * b] = v[2 * s] if s >= 0 else 0.0
            v[2 * b + 1] = v[2 * s + 1] if s >= 0 else 0.0


@_jit
def _recentre(aw, atol, P):
    """Move the buffer so that it holds what the window needs (:func:`_need`); its tolerances follow.
    Returns how many beads it moved on (the caller moves its work vectors by as much, :func:`_shift`),
    or ``−M`` if it is too short for that (then it must be enlarged: :data:`WORK_FULL`)."""
    M = P.inv_mass.shape[0]
    iw = aw.iw
    off, nb = iw[OFF], iw[NB]
    a, b = _need(iw[LO], iw[HI], M)
    if nb < M and b - a > nb - nb // 4:
        return -M
    new = _placement(off, nb, a, b, nb, M)
    iw[OFF] = new
    iw[N_SHIFT] += 1
    _fill_tolerances(aw, atol, P)
    return new - off


# --------------------------------------------------------------- the window
@_jit
def _contacts(lo, hi, M):
    """Contacts of the window: the back one left out (frozen neighbour), the front one in."""
    return lo, min(hi, M - 1)


@_jit_inline
def _rate(P, i):
    """``η_i / m_i`` (s-1): the decay rate of bead ``i``'s velocity under background damping."""
    return P.drag[i] * P.inv_mass[i]


@_jit
def _ballistic_x(aw, P, i, t):
    """Displacement (m) of the frozen bead ``i`` at time ``t``."""
    return _drift(aw.xf[i], aw.vf[i], _rate(P, i), t - aw.tf[i])


@_jit
def _ballistic_v(aw, P, i, t):
    """Velocity (m s-1) of the frozen bead ``i`` at time ``t``."""
    return _decay(aw.vf[i], _rate(P, i), t - aw.tf[i])


@_jit
def _frozen_work(aw, P, i, t):
    """Work (J) the background damping took from the frozen bead ``i`` since it was frozen."""
    r = _rate(P, i)
    if r == 0.0:
        return 0.0
    return -0.5 * aw.vf[i] * aw.vf[i] / P.inv_mass[i] * math.expm1(-2.0 * r * (t - aw.tf[i]))


@_jit
def _refresh_work_rate(aw, y, deriv, P):
    """After a partial derivative update: the work's rate over the whole window again."""
    M = P.inv_mass.shape[0]
    n = deriv.shape[0]
    if n % 2 == 1:
        lo, hi = aw.iw[LO], aw.iw[HI]
        c_lo, c_hi = _contacts(lo, hi, M)
        deriv[n - 1] = kernel.window_power(y, P, lo, hi, c_lo, c_hi, aw.iw[OFF])


@_jit
def _negligible(mvtol, c, h):
    """The negligible force (N) of contact ``c`` at step ``h`` (s), ``mvtol`` the :attr:`ActiveWork.mvtol`
    (``c`` its index there: the contact's first bead minus the buffer's offset)."""
    return min(mvtol[c], mvtol[c + 1]) / h


@_jit
def _thaw_overlap(delta0_g, xg, vg, x_lo, v_lo, h):
    """``(overlap (m), rate (m s-1))`` of the contact between the frozen bead (at ``xg``, ``vg``) and bead
    ``lo`` (at ``x_lo``, ``v_lo``), its closing extrapolated :data:`THAW_LOOKAHEAD` steps of ``h`` (s) ahead."""
    rate = vg - v_lo
    return delta0_g + xg - x_lo + max(rate, 0.0) * THAW_LOOKAHEAD * h, rate


@_jit
def _freeze_overlap(delta0_i, x, v, xn, vn, h):
    """``(overlap (m), rate (m s-1))`` of the contact in front of bead ``lo`` (at ``x``, ``v``; its neighbour
    at ``xn``, ``vn``), its closing extrapolated :data:`FREEZE_LOOKAHEAD` steps of ``h`` (s) ahead."""
    return delta0_i + x - xn + max(v - vn, 0.0) * FREEZE_LOOKAHEAD * h, v - vn


@_jit
def _front_rests(y, lo, hi, off):
    """Whether the :data:`REST_BUFFER` beads at the window's front (not behind ``lo``) are exactly at rest
    (``y`` holds the beads from ``off`` on)."""
    q = 0
    while q < REST_BUFFER and hi - 1 - q >= lo:
        i = hi - 1 - q - off
        if y[2 * i] != 0.0 or y[2 * i + 1] != 0.0:
            return False
        q += 1
    return q >= REST_BUFFER


@_jit
def _grow_front(aw, y, deriv, P):
    """Add :data:`GROW` beads (at rest) to the front; their derivatives into ``deriv``."""
    M = P.inv_mass.shape[0]
    hi = aw.iw[HI]
    if hi >= M:
        return False
    new_hi = min(M, hi + GROW)
    kernel.rhs_window(y, deriv, P, hi, new_hi, hi - 1, min(new_hi, M - 1), aw.iw[OFF])
    aw.iw[BEAD_RHS] += new_hi - hi
    aw.iw[HI] = new_hi
    aw.iw[N_GROW] += 1
    _refresh_work_rate(aw, y, deriv, P)
    return True


@_jit
def _thaw(aw, y, deriv, P, t):
    """Bring the frozen bead ``lo − 1`` back into the window at its exact ballistic state."""
    M = P.inv_mass.shape[0]
    off = aw.iw[OFF]
    g = aw.iw[LO] - 1
    y[2 * (g - off)] = _ballistic_x(aw, P, g, t)
    y[2 * (g - off) + 1] = _ballistic_v(aw, P, g, t)
    n = y.shape[0]
    if n % 2 == 1:                   # its loss while frozen joins the integrated work
        y[n - 1] += _frozen_work(aw, P, g, t)
    aw.iw[LO] = g
    hi2 = min(g + 2, aw.iw[HI])
    c_lo = g if g > 0 else 0
    kernel.rhs_window(y, deriv, P, g, hi2, c_lo, min(hi2, M - 1), off)
    aw.iw[BEAD_RHS] += hi2 - g
    aw.iw[N_THAW] += 1
    _refresh_work_rate(aw, y, deriv, P)


@_jit
def _freeze(aw, y, deriv, P, t):
    """Freeze bead ``lo`` into ballistic motion; bead ``lo + 1`` loses that contact."""
    M = P.inv_mass.shape[0]
    off = aw.iw[OFF]
    i = aw.iw[LO]
    aw.xf[i] = y[2 * (i - off)]
    aw.vf[i] = y[2 * (i - off) + 1]
    aw.tf[i] = t
    lo = i + 1
    aw.iw[LO] = lo
    kernel.rhs_window(y, deriv, P, lo, lo + 1, lo, min(lo + 1, M - 1), off)
    aw.iw[BEAD_RHS] += 1
    aw.iw[N_FREEZE] += 1
    _refresh_work_rate(aw, y, deriv, P)


@_jit
def _can_freeze(aw, y, P, t, h, t_end):
    """Whether bead ``lo`` may be frozen now (see the module docstring)."""
    M = P.inv_mass.shape[0]
    off = aw.iw[OFF]
    i = aw.iw[LO]
    if i + KEEP >= aw.iw[HI] or i + 1 >= M:
        return False
    b = i - off
    x, v = y[2 * b], y[2 * b + 1]
    # the contact in front of it becomes the window's back: negligible for a while (tested first: it
    # is what fails while the wave is near)
    d, rate = _freeze_overlap(P.delta0[i], x, v, y[2 * b + 2], y[2 * b + 3], h)
    if not kernel.contact_force(P, i, d, rate) <= FREEZE_FRACTION * _negligible(aw.mvtol, b, h):
        return False
    if i == 0:
        if P.external[0] != 0.0:
            return False
        if P.wall[0] != 0 and not (P.wall_delta0[0] - x < 0.0 and v >= 0.0):
            return False
        return True
    # the contact behind it joins two frozen beads: negligible now, and they approach each
    # other at a tolerance-level speed at most, or it stays negligible up to the end of the run
    g = i - 1
    xg = _ballistic_x(aw, P, g, t)
    vg = _ballistic_v(aw, P, g, t)
    f_neg = FREEZE_FRACTION * _negligible(aw.mvtol, b - 1, h)
    d = P.delta0[g] + xg - x
    if kernel.contact_force(P, g, d, vg - v) > f_neg:
        return False
    u = max(vg - v, 0.0)
    span = t_end - t
    closing = _closing(vg, _rate(P, g), v, _rate(P, i), span)
    return not (closing > APPROACH_FRACTION * min(aw.vtol[b - 1], aw.vtol[b]) * span
                and kernel.contact_force(P, g, d + closing, u) > f_neg)


@_jit
def _closing(vg, rg, vi, ri, span):
    """Largest approach (m) of two frozen beads over ``span`` (s): ``max_s ∫_0^s (v_g(u) − v_i(u)) du``.

    Velocities ``vg``, ``vi`` now (m s-1), decaying at the rates ``rg``, ``ri`` (s-1) of
    their background damping; without damping ``max(vg − vi, 0) span``.
    """
    if rg == 0.0 and ri == 0.0:
        return max(vg - vi, 0.0) * span
    best = max(vg * _tau(rg, span) - vi * _tau(ri, span), 0.0)
    if rg != ri and vg != 0.0 and vi != 0.0 and vg / vi > 0.0:
        s = math.log(vg / vi) / (rg - ri)         # where the velocities cross
        if 0.0 < s < span:
            best = max(best, vg * _tau(rg, s) - vi * _tau(ri, s))
    return best


@_jit
def _adjust(aw, y, deriv, P, t, h, t_end, allow_freeze=True):
    """Before a step of size ``h`` at time ``t``: grow the front, thaw, freeze (unless ``allow_freeze`` is False).

    False if it stopped before a thaw for want of buffer (the bead behind the one to thaw must be
    in it): then nothing else was done, and the caller moves the buffer and calls again (the
    same thaws follow, then the freezes, as in one call).
    """
    M = P.inv_mass.shape[0]
    # front: keep REST_BUFFER beads exactly at rest
    while aw.iw[HI] < M and not _front_rests(y, aw.iw[LO], aw.iw[HI], aw.iw[OFF]):
        _grow_front(aw, y, deriv, P)
    # back: thaw a frozen neighbour about to touch
    while aw.iw[LO] > 0:
        lo = aw.iw[LO]
        g = lo - 1
        b = lo - aw.iw[OFF]
        d, rate = _thaw_overlap(P.delta0[g], _ballistic_x(aw, P, g, t), _ballistic_v(aw, P, g, t), y[2 * b],
                                y[2 * b + 1], h)
        if kernel.contact_force(P, g, d, rate) <= _negligible(aw.mvtol, b - 1, h):
            break
        if g > 0 and g - 1 < aw.iw[OFF]:
            return False
        _thaw(aw, y, deriv, P, t)
    # back: freeze what no longer moves
    while allow_freeze and _can_freeze(aw, y, P, t, h, t_end):
        _freeze(aw, y, deriv, P, t)
    lo = aw.iw[LO]
    if lo > 0:                       # the frozen neighbour at its exact state (read by checks)
        b = lo - aw.iw[OFF]
        y[2 * b - 2] = _ballistic_x(aw, P, lo - 1, t)
        y[2 * b - 1] = _ballistic_v(aw, P, lo - 1, t)
    return True


@_jit
def _record_step(iw):
    """Count an accepted step and its window size in ``iw`` (:attr:`ActiveWork.iw`)."""
    n = iw[HI] - iw[LO]
    iw[SUM_ACTIVE] += n
    iw[N_STEPS] += 1
    if n > iw[MAX_ACTIVE]:
        iw[MAX_ACTIVE] = n


@_jit_inline
def _frozen_losses(aw, P, work, t):
    """``work`` (J) plus every frozen bead's loss to background damping up to time ``t`` (s)."""
    for i in range(aw.iw[LO]):
        work += _frozen_work(aw, P, i, t)
    return work


# --------------------------------------------------------------------- DP5
@_jit
def _atol_scale(iw, M):
    """``(atol factor, count)`` of the error norm on the window of ``iw`` (:attr:`ActiveWork.iw`), ``M`` beads."""
    n_w = 2 * (iw[HI] - iw[LO])
    if iw[NORM_CHAIN] == 1:
        return 1.0, 2 * M
    return math.sqrt(2.0 * M / n_w), n_w


@_jit
def dp5_initial_step(w, aw, rtol, atol, P):
    """Hairer's starting step on the first window (:func:`chainode.solvers._dopri.initial_step_window`),
    ``w`` the buffer's work (``atol`` the chain's; the buffer's own are in ``aw``)."""
    M = P.inv_mass.shape[0]
    lo, hi = aw.iw[LO], aw.iw[HI]
    scale, _ = _atol_scale(aw.iw, M)
    c_lo, c_hi = _contacts(lo, hi, M)
    aw.iw[BEAD_RHS] += 2 * (hi - lo)
    return _dopri.initial_step_window(w, rtol, aw.atol, P, lo, hi, c_lo, c_hi, scale, aw.iw[OFF])


@_jit
def _emit_dp5(w, aw, P, t_out, j, Yout, n_filled, plan):
    """:func:`chainode.solvers._dopri._emit` with the window's dense output and exact values outside it.

    The dense output of the window goes through ``w.y_stage`` (scratch between attempts); each row
    (:func:`chainode._rows.write_row`) reads every bead where it is.
    """
    t = w.s[_dopri.T]
    off, nb, lo = aw.iw[OFF], aw.iw[NB], aw.iw[LO]
    s0, s1 = 2 * (lo - off), 2 * (aw.iw[HI] - off)
    nw = w.y.shape[0]
    work = nw % 2 == 1
    ys = w.y_stage
    while j < t_out.shape[0] and n_filled < Yout.shape[0] and t_out[j] <= t:
        tj = t_out[j]
        dense = tj != t and w.n[_dopri.STARTED] != 0
        a, b, wk = 0, 0, 0.0
        if dense:
            _dopri._dense_range(w, tj, ys, s0, s1)
            a, b = s0, s1
        if work:
            if dense:
                _dopri._dense_range(w, tj, ys, nw - 1, nw)
            wk = _frozen_losses(aw, P, ys[nw - 1] if dense else w.y[nw - 1], tj)
        _rows.write_row(Yout[n_filled], plan, P, tj, wk, w.y, ys, a, b, off, nb, lo, aw.xf, aw.vf, aw.tf)
        j += 1
        n_filled += 1
    return j, n_filled


@_jit
def _work_attempt(w, h, n):
    """The 5th-order update of the dissipated work (state ``n``) over a window (its error is
    measured with the states', :func:`chainode.solvers._dopri._error_norm`).

    Its stage rates are the window's dissipated power (:func:`chainode.kernel.rhs_window`).
    """
    k1, k = w.k1, w.k
    w.y_new[n] = w.y[n] + h * (_dopri.B1 * k1[n] + _dopri.B3 * k[1][n] + _dopri.B4 * k[2][n]
                               + _dopri.B5 * k[3][n] + _dopri.B6 * k[4][n])
    w.y_stage[n] = _dopri._error_partial(k1, k[1], k[2], k[3], k[4], n)


@_jit
def advance_dp5(w, aw, t_out, j, Yout, rtol, atol, max_num_steps, P, plan):
    """:func:`chainode.solvers._dopri.advance` on the active window (same arguments, plus ``aw``).

    ``w`` holds the buffer's beads ``off .. off + nb − 1`` only (:class:`ActiveWork`); ``atol`` is
    the chain's (the buffer's tolerances are refilled from it when the buffer moves). Before each
    attempt the buffer must hold the window, the frozen neighbour and the bead behind it, and
    the beads ahead that an extension of the front reads; else it moves (the states with it),
    or, too short, the loop returns :data:`WORK_FULL` and is called again with a longer one
    (:func:`enlarge_dp5`): nothing of the attempt has been done then.

    The checks of every attempt are written into this loop (not called): a compiled call that
    takes :class:`DP5Work`, :class:`ActiveWork` or :class:`~chainode.kernel.KernelParams` pays a
    reference-count update of each of their arrays, which on a window of ~20 beads cost more than
    the step itself. Per attempt the loop tests whether the window must change (front beads at
    rest, the frozen neighbour's contact, the contact that would become the back): only then does
    it call :func:`_adjust`, which re-does those tests and acts. After the stages it checks both
    ends at every stage (the back contact negligible, the front contact exactly static) and
    widens the window and repeats the attempt if one failed.

    Everything it reads is borrowed for the call (:func:`chainode._jit.borrowed`): its calls (the
    stages, the window's changes, the emit) then update no reference counts. The buffer's arrays stay
    the same objects for the whole call (a move shifts them in place; a longer buffer is made between
    calls).
    """
    w, aw, P, plan = borrowed(w), borrowed(aw), borrowed(P), borrowed(plan)
    t_out, Yout, atol = borrowed(t_out), borrowed(Yout), borrowed(atol)
    s, cnt = w.s, w.n
    y, k1, kk, yn, edge, ys = w.y, w.k1, w.k, w.y_new, w.edge, w.y_stage
    k7 = kk[5]
    iw, xf, vf, tf, c = aw.iw, aw.xf, aw.vf, aw.tf, aw.c
    mvtol, at = aw.mvtol, aw.atol    # the same arrays while the buffer moves (refilled in place)
    delta0, drag, inv_mass = P.delta0, P.drag, P.inv_mass
    M = P.inv_mass.shape[0]
    t_end = s[_dopri.T_END]
    n_out, n_rows = t_out.shape[0], Yout.shape[0]
    n_filled = 0
    n = y.shape[0] - 1           # the dissipated work's entry, if it is a state
    work = y.shape[0] % 2 == 1
    j, n_filled = _emit_dp5(w, aw, P, t_out, j, Yout, n_filled, plan)
    allow_freeze = iw[ALLOW_FREEZE] != 0   # off after a thaw forced by the back check, until the next accepted step
    while True:
        if n_filled == n_rows and j < n_out:
            iw[ALLOW_FREEZE] = allow_freeze
            return _dopri.BUFFER_FULL, n_filled
        t = s[_dopri.T]
        if t >= t_end:
            return _dopri.SUCCESS, n_filled
        if cnt[_dopri.NSTEPS] >= max_num_steps:
            return _dopri.TOO_MANY_STEPS, n_filled
        h = min(s[_dopri.H], s[_dopri.H_MAX])
        if 0.1 * h <= abs(t) * _dopri.UROUND:
            return _dopri.STEP_UNDERFLOW, n_filled
        last = t + 1.01 * h >= t_end
        if last:
            h = t_end - t
        # ---- the buffer: holds what this attempt may touch, else it moves (or must grow)
        if not _fits(iw, M):
            d = _recentre(aw, atol, P)
            if d == -M:
                iw[ALLOW_FREEZE] = allow_freeze
                return WORK_FULL, n_filled
            # the state and its derivative move; so do the stage vectors (where beads ahead of the
            # window rest too); the other work vectors are rewritten before they are read
            nb = iw[NB]
            _shift(y, d, nb)
            _shift(k1, d, nb)
            _shift(ys, d, nb)
            _shift(yn, d, nb)
        off = iw[OFF]
        # ---- the window for this attempt: does it change? (the first test of each loop of _adjust)
        # The same test stands in advance_verlet. Written out in both loops on purpose: the one
        # helper for both (numba-inlined, the chain's arrays passed unpacked) made both loops
        # 25-30 % slower (thread time of a traverse, same steps and the same numbers).
        lo, hi = iw[LO], iw[HI]
        change = hi < M and not _front_rests(y, lo, hi, off)
        xg = vg = 0.0
        bl = lo - off                # bead lo in the buffer
        if lo > 0:
            g = lo - 1
            rg = drag[g] * inv_mass[g]          # (_rate, written out: a call taking P costs more here)
            xg = _drift(xf[g], vf[g], rg, t - tf[g])
            vg = _decay(vf[g], rg, t - tf[g])
            if not change:
                d, dd = _thaw_overlap(delta0[g], xg, vg, y[2 * bl], y[2 * bl + 1], h)
                change = not kernel.contact_force(P, g, d, dd) <= _negligible(mvtol, bl - 1, h)
        if not change and allow_freeze and lo + KEEP < hi and lo + 1 < M:
            d, dd = _freeze_overlap(delta0[lo], y[2 * bl], y[2 * bl + 1], y[2 * bl + 2], y[2 * bl + 3], h)
            change = kernel.contact_force(P, lo, d, dd) <= FREEZE_FRACTION * _negligible(mvtol, bl, h)
        if change:
            done = _adjust(aw, y, k1, P, t, h, t_end, allow_freeze)
            if not done or not _fits(iw, M):     # the buffer first (then _adjust again: the same result)
                continue
            lo, hi = iw[LO], iw[HI]
            bl = lo - off
        elif lo > 0:                 # the frozen neighbour at its exact state (as _adjust leaves it)
            y[2 * bl - 2] = xg
            y[2 * bl - 1] = vg
        c_lo, c_hi = _contacts(lo, hi, M)
        _dopri._stages(y, k1, yn, k7, w, h, P, lo, hi, c_lo, c_hi, off)
        whole = lo == 0 and hi == M            # the attempt then advanced the work itself
        if work and not whole:
            _work_attempt(w, h, n)
        iw[BEAD_RHS] += 6 * (hi - lo)
        # ---- both ends at every stage
        bad = 0
        if lo > 0:                      # the contact with the frozen bead g stays negligible
            g = lo - 1
            f_neg = _negligible(mvtol, bl - 1, h)
            rg = drag[g] * inv_mass[g]
            base = delta0[g] + _drift(xf[g], vf[g], rg, t - tf[g])
            vf_g = vf[g]
            for st in range(7):
                v_lo = k1[2 * bl] if st == 0 else kk[st - 1, 2 * bl]   # the stage derivative of x: its velocity
                if rg == 0.0:
                    d, dd = base + vf_g * (c[st] * h) - edge[st, 0], vf_g - v_lo
                else:
                    ts = t + c[st] * h
                    d = delta0[g] + _drift(xf[g], vf_g, rg, ts - tf[g]) - edge[st, 0]
                    dd = _decay(vf_g, rg, ts - tf[g]) - v_lo
                if kernel.contact_force(P, g, d, dd) > f_neg:
                    bad = 1
                    break
        if bad == 0 and hi < M:         # the front contact carries exactly its static force
            b = hi - 1
            bb = b - off
            d_static = delta0[b] - y[2 * bb + 2]
            v_next = y[2 * bb + 3]
            for st in range(7):
                x = edge[st, 1]
                v = (k1[2 * bb] if st == 0 else kk[st - 1, 2 * bb]) - v_next
                if ((x != 0.0 or v != 0.0)
                        and kernel.contact_force(P, b, d_static + x, v) != kernel.contact_force(P, b, d_static, 0.0)):
                    bad = 2
                    break
        if bad != 0:                    # the window was too small: widen it, same step again
            iw[N_RETRY] += 1
            if bad == 1:
                _thaw(aw, y, k1, P, t)
                allow_freeze = False    # else the bead may be frozen again and the step never taken
            else:
                _grow_front(aw, y, k1, P)
            continue
        # ---- error, step control
        scale, count = _atol_scale(iw, M)
        s0, s1 = 2 * bl, 2 * (hi - off)
        if work:                        # the work counts in the norm as in a full integration
            e_states = _dopri._error_norm(y, k1, yn, k7, w, h, rtol, at, s0, s1, scale, count + 1)
            e_work = _dopri._error_norm(y, k1, yn, k7, w, h, rtol, at, n, n + 1, scale, count + 1)
            err = math.sqrt(e_states * e_states + e_work * e_work)
        else:
            err = _dopri._error_norm(y, k1, yn, k7, w, h, rtol, at, s0, s1, scale, count)
        if _dopri._control(w, h, err):
            allow_freeze = True
            t_new = t_end if last else t + h
            if _dopri._holds_output(t_out, j, t_new):   # dense output only for steps holding an output time
                _dopri._dense_coefficients(y, k1, yn, k7, w, h, s0, s1)
                if work:
                    _dopri._dense_coefficients(y, k1, yn, k7, w, h, n, n + 1)
            for i in range(s0, s1):    # y <- y_new, k1 <- k7 (FSAL) on the window only
                y[i] = yn[i]
                k1[i] = k7[i]
            if work:
                y[n] = yn[n]
                k1[n] = k7[n]
            _dopri._accepted(w, h, t_new)
            _record_step(iw)
            if j < n_out and t_out[j] <= t_new:
                j, n_filled = _emit_dp5(w, aw, P, t_out, j, Yout, n_filled, plan)


# ------------------------------------------------------------------ Verlet
@_jit
def _emit_verlet(w, aw, P, t_out, j, Yout, n_filled, plan):
    """The rows (:func:`chainode._rows.write_row`) of the outputs at the state's time."""
    t = w.s[_verlet.T]
    off, nb, lo = aw.iw[OFF], aw.iw[NB], aw.iw[LO]
    nw = w.y.shape[0]
    while j < t_out.shape[0] and n_filled < Yout.shape[0] and t_out[j] <= t:
        wk = _frozen_losses(aw, P, w.y[nw - 1], t) if nw % 2 == 1 else 0.0
        _rows.write_row(Yout[n_filled], plan, P, t, wk, w.y, w.y, 0, 0, off, nb, lo, aw.xf, aw.vf, aw.tf)
        j += 1
        n_filled += 1
    return j, n_filled


@_jit
def _verlet_room(aw, y, a, atol, P):
    """Before a Verlet step or a widening of its window: the buffer moved if it does not hold what the
    window needs (the state ``y`` and its derivative ``a`` with it). False if it is too short."""
    M = P.inv_mass.shape[0]
    if _fits(aw.iw, M):
        return True
    d = _recentre(aw, atol, P)
    if d == -M:
        return False
    _shift(y, d, aw.iw[NB])
    _shift(a, d, aw.iw[NB])
    return True


@_jit
def advance_verlet(w, aw, t_out, j, Yout, t_end, dt, max_num_steps, P, atol, plan):
    """:func:`chainode.solvers._verlet.advance` on the active window (same arguments, plus ``aw`` and the
    chain's ``atol``, from which the buffer's tolerances are refilled when it moves).

    As in :func:`advance_dp5`, ``w`` holds the buffer's beads only, and the checks of every step are
    written into the loop: whether the window must change (then :func:`_adjust`), and both ends at
    the positions the step will reach, predicted with the very operations of the step (the back
    contact negligible, the front contact exactly static; else the window widens first). The
    buffer is checked before each of those: it moves, or the loop returns :data:`WORK_FULL` and
    resumes where it stopped (the output interval's substeps and the widening in ``aw``). Its
    arguments are borrowed for the call, as in :func:`advance_dp5`.
    """
    w, aw, P, plan = borrowed(w), borrowed(aw), borrowed(P), borrowed(plan)
    t_out, Yout, atol = borrowed(t_out), borrowed(Yout), borrowed(atol)
    s, cnt = w.s, w.n
    y, a = w.y, w.dydt
    iw, fs, xf, vf, tf = aw.iw, aw.fs, aw.xf, aw.vf, aw.tf
    mvtol = aw.mvtol                 # the same array while the buffer moves (refilled in place)
    delta0, drag, inv_mass = P.delta0, P.drag, P.inv_mass
    M = P.inv_mass.shape[0]
    n_filled = 0
    if cnt[_verlet.NRHS] == 0:
        lo, hi = iw[LO], iw[HI]
        c_lo, c_hi = _contacts(lo, hi, M)
        kernel.rhs_window(y, a, P, lo, hi, c_lo, c_hi, iw[OFF])
        iw[BEAD_RHS] += hi - lo
        cnt[_verlet.NRHS] = 1
    work = y.shape[0] % 2 == 1
    while True:
        j, n_filled = _emit_verlet(w, aw, P, t_out, j, Yout, n_filled, plan)
        if n_filled == Yout.shape[0] and j < t_out.shape[0]:
            return _verlet.BUFFER_FULL, n_filled
        if s[_verlet.T] >= t_end:
            return _verlet.SUCCESS, n_filled
        target = t_out[j] if j < t_out.shape[0] else t_end
        if iw[SUB_N] != 0:           # resumed after WORK_FULL: the interval's own substeps
            n_sub, k0, t_from, h = abs(iw[SUB_N]), iw[SUB_K], fs[SUB_T], fs[SUB_H]
        else:
            t_from = s[_verlet.T]
            n_sub, h = _verlet.substeps(t_from, target, dt, max_num_steps - cnt[_verlet.NSTEPS])
            k0 = 0
        for k in range(k0, n_sub):
            if cnt[_verlet.NSTEPS] >= max_num_steps:
                return _verlet.TOO_MANY_STEPS, n_filled
            t = s[_verlet.T]
            widening = iw[SUB_N] < 0     # resumed inside the widening
            iw[SUB_N] = 0
            while not widening:
                if not _fits(iw, M) and not _verlet_room(aw, y, a, atol, P):
                    iw[SUB_N], iw[SUB_K], fs[SUB_T], fs[SUB_H] = n_sub, k, t_from, h
                    return WORK_FULL, n_filled
                off = iw[OFF]
                # ---- does the window change? (the first test of each loop of _adjust; the same test as
                # in advance_dp5, written out in both loops for speed: see there)
                lo, hi = iw[LO], iw[HI]
                change = hi < M and not _front_rests(y, lo, hi, off)
                xg = vg = 0.0
                bl = lo - off
                if lo > 0:
                    g = lo - 1
                    rg = drag[g] * inv_mass[g]      # (_rate, written out: a call taking P costs more here)
                    xg = _drift(xf[g], vf[g], rg, t - tf[g])
                    vg = _decay(vf[g], rg, t - tf[g])
                    if not change:
                        d, dd = _thaw_overlap(delta0[g], xg, vg, y[2 * bl], y[2 * bl + 1], h)
                        change = not kernel.contact_force(P, g, d, dd) <= _negligible(mvtol, bl - 1, h)
                if not change and lo + KEEP < hi and lo + 1 < M:
                    d, dd = _freeze_overlap(delta0[lo], y[2 * bl], y[2 * bl + 1], y[2 * bl + 2], y[2 * bl + 3], h)
                    change = kernel.contact_force(P, lo, d, dd) <= FREEZE_FRACTION * _negligible(mvtol, bl, h)
                if change:
                    if not _adjust(aw, y, a, P, t, h, t_end):
                        continue         # the buffer first (then _adjust again: the same result)
                elif lo > 0:             # the frozen neighbour at its exact state (as _adjust leaves it)
                    y[2 * bl - 2] = xg
                    y[2 * bl - 1] = vg
                break
            # ---- both ends at the positions the step will reach: else widen first
            while True:
                if not _fits(iw, M) and not _verlet_room(aw, y, a, atol, P):
                    iw[SUB_N], iw[SUB_K], fs[SUB_T], fs[SUB_H] = -n_sub, k, t_from, h
                    return WORK_FULL, n_filled
                off = iw[OFF]
                lo, hi = iw[LO], iw[HI]
                bad = 0
                bl = lo - off
                if lo > 0:               # the contact with the frozen neighbour stays negligible
                    g = lo - 1
                    vh = y[2 * bl + 1] + 0.5 * h * a[2 * bl + 1]
                    xn = y[2 * bl] + h * vh
                    dts = t + h - tf[g]
                    rg = drag[g] * inv_mass[g]
                    d = delta0[g] + _drift(xf[g], vf[g], rg, dts) - xn
                    if not kernel.contact_force(P, g, d, _decay(vf[g], rg, dts) - vh) <= _negligible(mvtol, bl - 1, h):
                        bad = 1
                if bad == 0 and hi < M:  # the front contact carries exactly its static force
                    b = hi - 1
                    bb = b - off
                    vh = y[2 * bb + 1] + 0.5 * h * a[2 * bb + 1]
                    xn = y[2 * bb] + h * vh
                    f = kernel.contact_force(P, b, delta0[b] + xn - y[2 * bb + 2], vh - y[2 * bb + 3])
                    if f != kernel.contact_force(P, b, delta0[b] - y[2 * bb + 2], 0.0):
                        bad = 2
                if bad == 0:
                    break
                iw[N_RETRY] += 1
                if bad == 1:
                    _thaw(aw, y, a, P, t)
                    g = iw[LO] - 1       # its frozen neighbour at its exact state (read by the step bound)
                    if g >= 0:
                        y[2 * (g - off)] = _ballistic_x(aw, P, g, t)
                        y[2 * (g - off) + 1] = _ballistic_v(aw, P, g, t)
                elif not _grow_front(aw, y, a, P):
                    break
            if not _verlet._stable_window(w, h, P, lo, hi, off):
                return _verlet.UNSTABLE, n_filled
            c_lo, c_hi = _contacts(lo, hi, M)
            if work:
                n0 = cnt[_verlet.NRHS]
                ok = _verlet._step_dissipative_window(w, h, P, lo, hi, c_lo, c_hi, off)
                iw[BEAD_RHS] += (cnt[_verlet.NRHS] - n0) * (hi - lo)
                if not ok:
                    return _verlet.NOT_CONVERGED, n_filled
            else:
                _verlet._step_window(w, h, P, lo, hi, c_lo, c_hi, off)
                iw[BEAD_RHS] += hi - lo
            s[_verlet.T] = target if k == n_sub - 1 else t_from + (k + 1) * h
            _record_step(iw)
        if not _verlet._finite_range(y, 2 * (iw[LO] - iw[OFF]), 2 * (iw[HI] - iw[OFF])):
            return _verlet.NOT_FINITE, n_filled
