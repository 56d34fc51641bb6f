"""Compact output rows of the compiled loops: at each output time only what the recorder needs.

A compiled loop (:mod:`chainode.solvers._dopri`, :mod:`chainode.solvers._verlet`, and both on the active
window, :mod:`chainode.solvers._active`) does not write whole states of the chain at its output times. It writes
one compact row per output time, laid out by a :class:`RowPlan`::

    [x, v of each bead of plan.beads (interleaved; m, m s-1),
     the energy (J),
     the dissipated work (J; when it is a state),
     the largest contact force of the chain at rest rates (N; when the sensor force is recorded)]

and it folds the overlaps of every contact and wall into the running maxima ``plan.track``,
``plan.track_wall`` (m) when the recorder tracks them. ``plan.beads`` holds the recorded beads and
the neighbours their recorded contact quantities and sensor forces read; its length, not the
chain's, sets the row (:meth:`chainode.trajectory.Recorder.row_plan`). The energy is
:func:`chainode.kernel.energy` term by term, in its order (:func:`chainode.kernel.kinetic_energy`,
:func:`chainode.kernel.contact_energy`, :func:`chainode.kernel.end_energy`), with each bead read where
it is: in the integrated state, in the window's dense output, or frozen into its exact ballistic
motion. The recorder fills its arrays from these rows with the numbers it would compute from the
whole states (:meth:`chainode.trajectory.Recorder.record_rows`).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from . import kernel
from ._jit import njit, njit_inline

__all__ = ["RowPlan", "new_plan", "row_width", "write_row", "full_row", "placed_row", "end_accelerations", "TRACK",
           "SENSOR", "WORK"]

_jit = njit
_jit_inline = njit_inline

# slots of RowPlan.flags
TRACK, SENSOR, WORK = range(3)


class RowPlan(NamedTuple):
    """What a compiled loop writes at each output time (module docstring).

    ``beads`` (int64, sorted) the 0-based beads whose ``x, v`` a row holds; ``flags`` int64
    (:data:`TRACK`: fold the overlaps into ``track`` and ``track_wall``; :data:`SENSOR`: write
    the largest contact force; :data:`WORK`: write the dissipated work); ``track`` the running
    largest overlap (m) of every bead–bead contact (empty when not tracked), ``track_wall``
    those of the left and right walls (NaN: no wall); ``scratch`` a whole state for the dense
    output of an integration of the whole chain (empty on the active window, which has its own).
    """

    beads: np.ndarray
    flags: np.ndarray
    track: np.ndarray
    track_wall: np.ndarray
    scratch: np.ndarray


def new_plan(beads: np.ndarray, track: np.ndarray | None, track_wall: tuple[float, float], sensor: bool,
             work: bool, scratch: int = 0) -> RowPlan:
    """A :class:`RowPlan` for the 0-based ``beads`` (sorted); ``track`` the contacts' running maxima (m),
    updated in place, or ``None``; ``track_wall`` the walls' (m; NaN: no wall); ``scratch`` the length of
    a whole state (floats) when the loop integrates the whole chain with dense output, else 0; ``sensor``
    and ``work`` whether the rows hold the largest contact force and the dissipated work."""
    flags = np.array([track is not None, bool(sensor), bool(work)], dtype=np.int64)
    return RowPlan(beads=np.ascontiguousarray(beads, dtype=np.int64), flags=flags,
                   track=np.zeros(0) if track is None else track,
                   track_wall=np.array(track_wall, dtype=float), scratch=np.zeros(scratch))


def row_width(n_beads: int, work: bool, sensor: bool) -> int:
    """Floats of a row for ``n_beads`` beads, with the dissipated work and the largest force if asked."""
    return 2 * n_beads + 1 + int(work) + int(sensor)


@_jit
def _tau(r, dt):
    """``∫_0^dt e^(−r s) ds`` (s): ``dt`` without damping."""
    if r == 0.0:
        return dt
    return -math.expm1(-r * dt) / r


@_jit
def _drift(xf, vf, r, dt):
    """Displacement (m) of a frozen bead ``dt`` (s) after it was frozen at ``xf`` (m) with ``vf`` (m s-1),
    its velocity decaying at the rate ``r`` (s-1)."""
    if r == 0.0:
        return xf + vf * dt
    return xf + vf * _tau(r, dt)


@_jit
def _decay(vf, r, dt):
    """Velocity (m s-1) of a frozen bead ``dt`` (s) after it was frozen with ``vf``, decay rate ``r`` (s-1)."""
    if r == 0.0:
        return vf
    return vf * math.exp(-r * dt)


@_jit
def _bead(i, slot, t, y, ys, s0, s1, off, nb, lo, xf, vf, tf, P):
    """Displacement (``slot`` 0, m) or velocity (``slot`` 1, m s-1) of bead ``i`` at time ``t``: frozen
    (``i < lo``) at its ballistic state, in the buffer ``y`` of the beads ``off .. off + nb − 1`` (its
    states ``s0 .. s1 − 1`` from the dense output ``ys``), at rest ahead of the buffer."""
    # every array is read on each call, at an index clamped into range, and the value chosen after
    # the reads: an array read inside a branch keeps numba from pruning the reference counts of the
    # arrays passed in (about 150 ns a call, more than the reads themselves)
    f = min(max(i, 0), max(lo - 1, 0))
    r = P.drag[f] * P.inv_mass[f]
    dt = t - tf[f]
    frozen = _drift(xf[f], vf[f], r, dt) if slot == 0 else _decay(vf[f], r, dt)
    q = 2 * (i - off) + slot
    dense = ys[min(max(q, 0), max(s1 - 1, 0))]
    held = y[min(max(q, 0), 2 * nb - 1)]
    inside = dense if s0 <= q < s1 else held
    ahead = 0.0 if q >= 2 * nb else inside
    return frozen if i < lo else ahead


@_jit_inline
def write_row(row, plan, P, t, work, y, ys, s0, s1, off, nb, lo, xf, vf, tf, whole=False, placed=False):
    """The compact row of the chain at time ``t`` (s) into ``row`` (module docstring); ``work`` the
    dissipated work (J; unused when it is not a state). The beads are read by :func:`_bead`; an
    integration of the whole chain passes ``off = 0``, ``nb = M``, ``lo = 0`` and ``whole``: ``y`` is
    then the chain's state, whose energy is :func:`chainode.kernel.energy` itself. ``placed`` (with ``whole``):
    the row already holds the state of every bead (``y`` is the row itself; :func:`placed_row`).

    The sums over the chain are compiled calls (:func:`_chain_energy`, :func:`_fold_contacts`), not
    inlined: in a function of their own the calls of the contact laws pay no reference counting of
    the chain's arrays, which numba cannot drop in the emitting loops (about 10x slower there).
    """
    beads = plan.beads
    nr = beads.shape[0]
    if whole:
        if not placed:                                         # (placed: the beads are in the row already)
            if nr > 0 and beads[nr - 1] - beads[0] == nr - 1:   # a run of beads (every bead, by default): one block
                _copy_block(row, y, 2 * beads[0], 2 * nr)
            else:
                for q in range(nr):
                    row[2 * q] = y[2 * beads[q]]
                    row[2 * q + 1] = y[2 * beads[q] + 1]
        row[2 * nr] = kernel.energy(y, P)
    else:
        for q in range(nr):
            i = beads[q]
            row[2 * q] = _bead(i, 0, t, y, ys, s0, s1, off, nb, lo, xf, vf, tf, P)
            row[2 * q + 1] = _bead(i, 1, t, y, ys, s0, s1, off, nb, lo, xf, vf, tf, P)
        row[2 * nr] = _chain_energy(P, t, y, ys, s0, s1, off, nb, lo, xf, vf, tf)
    col = 2 * nr + 1
    if plan.flags[WORK] != 0:
        row[col] = work
        col += 1
    if plan.flags[SENSOR] != 0 or plan.flags[TRACK] != 0:
        f_max = _fold_contacts(plan, P, t, y, ys, s0, s1, off, nb, lo, xf, vf, tf)
        if plan.flags[SENSOR] != 0:
            row[col] = f_max


@_jit_inline
def _copy_block(row, y, a, n):
    """``row[0 : n] = y[a : a + n]`` (``a >= 0``), in a loop that vectorises (unsigned indices)."""
    ua, un = np.uint64(a), np.uint64(n)
    for q in range(un):
        row[q] = y[ua + q]


@_jit
def _chain_energy(P, t, y, ys, s0, s1, off, nb, lo, xf, vf, tf):
    """:func:`chainode.kernel.energy` of the chain read as :func:`_bead` reads it (written out here: a call
    per bead costs more than its terms): its terms in its order; the beads at rest ahead of the buffer
    add exact zeros."""
    M = P.inv_mass.shape[0]
    drag, inv_mass = P.drag, P.inv_mass
    end = min(M, off + nb)
    e = 0.0
    for i in range(min(lo, end)):
        e += kernel.kinetic_energy(P, i, _decay(vf[i], drag[i] * inv_mass[i], t - tf[i]))
    for i in range(lo, end):
        q = 2 * (i - off) + 1
        e += kernel.kinetic_energy(P, i, ys[q] if s0 <= q < s1 else y[q])
    x_first = _bead(0, 0, t, y, ys, s0, s1, off, nb, lo, xf, vf, tf, P)
    x_left = x_first
    for c in range(min(end, M - 1)):
        i = c + 1
        if i < lo:
            x_right = _drift(xf[i], vf[i], drag[i] * inv_mass[i], t - tf[i])
        else:
            q = 2 * (i - off)
            x_right = 0.0 if q >= 2 * nb else (ys[q] if s0 <= q < s1 else y[q])
        e += kernel.contact_energy(P, c, x_left, x_right)
        x_left = x_right
    x_last = _bead(M - 1, 0, t, y, ys, s0, s1, off, nb, lo, xf, vf, tf, P)
    return kernel.end_energy(e, P, x_first, x_last)


@_jit
def _fold_contacts(plan, P, t, y, ys, s0, s1, off, nb, lo, xf, vf, tf):
    """Every contact's overlap into the running maxima (when tracked); returns the largest contact force
    at rest rates (N, as :func:`chainode.kernel.forces`; 0 when the sensor is not recorded)."""
    M = P.inv_mass.shape[0]
    track, sensor = plan.flags[TRACK] != 0, plan.flags[SENSOR] != 0
    f_max = 0.0
    x_first = _bead(0, 0, t, y, ys, s0, s1, off, nb, lo, xf, vf, tf, P)
    x_left = x_first
    for c in range(M - 1):
        x_right = _bead(c + 1, 0, t, y, ys, s0, s1, off, nb, lo, xf, vf, tf, P)
        d = kernel.contact_overlap(P, c, x_left, x_right)
        if sensor:
            f_max = max(f_max, abs(kernel.contact_force(P, c, d, 0.0)))
        if track and d > plan.track[c]:
            plan.track[c] = d
        x_left = x_right
    if track:
        x_last = _bead(M - 1, 0, t, y, ys, s0, s1, off, nb, lo, xf, vf, tf, P)
        tw = plan.track_wall
        for s in range(2):
            if tw[s] == tw[s]:                   # NaN: no wall on that side
                d = kernel.wall_overlap(P, s, x_first if s == 0 else x_last)
                if d > tw[s]:
                    tw[s] = d
    return f_max


@_jit_inline
def full_row(row, plan, P, t, y):
    """:func:`write_row` of the whole chain's state ``y`` (interleaved; the dissipated work last, if it is
    a state) at time ``t`` (s)."""
    M = P.inv_mass.shape[0]
    work = y[2 * M] if y.shape[0] > 2 * M else 0.0
    write_row(row, plan, P, t, work, y, y, 0, 0, 0, M, 0, y, y, y, True)


@_jit_inline
def placed_row(row, plan, P, t, work):
    """:func:`full_row` of a row whose first ``2M`` floats already hold the chain's state (interleaved, every
    bead, in order: a plan of every bead, ``plan.beads`` all of them) at time ``t`` (s), the dissipated work
    ``work`` (J; unused when it is no state) apart: the loop wrote its dense output there itself."""
    M = P.inv_mass.shape[0]
    write_row(row, plan, P, t, work, row, row, 0, 0, 0, M, 0, row, row, row, True, True)


@_jit
def end_accelerations(Y, P, i, off, out):
    """Acceleration (m s-2) of the end bead ``i`` (0 or M − 1) in each row of ``Y``: the states of the two
    beads ``off, off + 1`` (interleaved, 4 columns) that its equation of motion reads
    (:func:`chainode.kernel.rhs_window`, the arithmetic of :func:`chainode.kernel.rhs`)."""
    M = P.inv_mass.shape[0]
    n = Y.shape[1]
    d = np.empty(n)
    c_lo = i if i == 0 else i - 1
    c_hi = min(i + 1, M - 1) if i == 0 else i
    for r in range(Y.shape[0]):
        kernel.rhs_window(Y[r], d, P, i, i + 1, c_lo, c_hi, off)
        out[r] = d[2 * (i - off) + 1]
