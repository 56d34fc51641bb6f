"""The binary-collision approximation (BCA): a struck chain as a sequence of exact two-body collisions.

Method ``'bca'`` of :func:`chainode.solve`. Between collisions every bead flies freely.
A collision starts when two neighbouring free beads (or a bead and a wall) touch while
approaching; while it lasts, that pair moves exactly as an isolated two-body collision
(:mod:`chainode.reduced.twobody`): its centre of mass drifts, its overlap follows the
universal curve for the contact's ``p``, and it ends after the exact contact time with the
elastic outgoing velocities. Only one contact acts at a time: a pair that is already
touching when the previous collision ends (the next bead along a chain at rest) collides
at once, its overlap at that moment kept as an offset. That is the approximation of
Lindenberg, Harbola, Romero and coworkers for tapered and decorated chains (e.g. Harbola
et al., PRE 80, 031303 (2009)): it is exact for two beads and becomes good when each
collision hands almost all its momentum on before the next one starts (strongly tapered
chains), poor for uniform chains, whose solitary wave spans about five beads.

The trajectory has the usual layout. ``displacement`` and ``velocity`` are the model's;
``force`` is the model's contact force (only the acting contact carries one) and
``energy`` the model's energy (kinetic plus that contact's potential), which the model
conserves to ~1e-12; ``overlap`` is geometric, ``δ0 + x_c − x_{c+1}``. Statistics:
``nsteps`` is the number of collisions, ``nrhs`` 0. Options: ``max_collisions``
(default 1 000 000). Only unloaded chains (``static_force = 0``).

:func:`chainode.reduced.validity.bca_validity` measures where the model may stand in for
the full solve.

Examples
--------
>>> import chainode as cn
>>> scene = cn.Scene(cn.Chain.uniform(2, radius=4e-3), impact_velocity=0.1, t_end=4e-5, n_out=5)
>>> traj = cn.solve(scene, method="bca")
>>> [round(float(v), 12) for v in traj.velocity[-1]]       # two equal beads exchange velocities
[0.0, 0.1]
"""

from __future__ import annotations

import math
import time

import numpy as np

from ..errors import InputError
from ..scene import Scene
from ..solvers.base import Result, make_stats
from ..solvers.registry import MethodInfo, register
from ..trajectory import Recorder, Trajectory, record_block
from .twobody import collision_curve

__all__ = ["run_bca", "BCA_OPTIONS", "MAX_COLLISIONS"]

BCA_OPTIONS = ("max_collisions",)

#: Default limit of collisions of one run.
MAX_COLLISIONS = 1_000_000


class _Collision:
    """One two-body collision: contact ``c`` (0-based; ``-1`` the left wall, ``M-1`` the right wall)."""

    __slots__ = ("c", "i", "j", "t0", "tc", "w", "dmax", "tau", "curve", "offset", "k", "p", "mi", "mj",
                 "X0", "V", "sign")

    def __init__(self, c, i, j, t0, w, k, p, mi, mj, offset, X0, V, sign):
        self.c, self.i, self.j, self.t0, self.w, self.k, self.p = c, i, j, t0, w, k, p
        self.mi, self.mj, self.offset, self.X0, self.V, self.sign = mi, mj, offset, X0, V, sign
        mu = mi if mj == math.inf else mi * mj / (mi + mj)
        self.dmax = ((p + 1.0) * mu * w * w / (2.0 * k)) ** (1.0 / (p + 1.0))
        self.tau = self.dmax / w
        self.curve = collision_curve(p)
        self.tc = self.curve.duration * self.tau

    def states(self, t):
        """Positions and velocities of the pair at the times ``t``, the contact force (N) and ``u``."""
        u, du = self.curve((np.asarray(t, dtype=float) - self.t0) / self.tau)
        d, dd = self.offset + self.dmax * u, self.w * du
        f = self.k * (self.dmax * u) ** self.p
        if self.j < 0:                        # a wall: the bead alone moves
            return self.sign * (d - self.offset) + self.X0, self.sign * dd, None, None, f, u
        Mt = self.mi + self.mj
        X = self.X0 + self.V * (t - self.t0)
        xi, xj = X + self.mj / Mt * d, X - self.mi / Mt * d
        vi, vj = self.V + self.mj / Mt * dd, self.V - self.mi / Mt * dd
        return xi, vi, xj, vj, f, u


def _start(c, t, x, v, chain, mass):
    """The collision of contact ``c`` starting at ``t`` from the free state ``x``, ``v``."""
    M = mass.size
    if c == -1:
        w = chain.left_wall
        return _Collision(c, 0, -1, t, -v[0], w.k, w.p, mass[0], math.inf, -x[0], x[0], 0.0, -1.0)
    if c == M - 1:
        w = chain.right_wall
        return _Collision(c, M - 1, -1, t, v[M - 1], w.k, w.p, mass[M - 1], math.inf, x[M - 1], x[M - 1], 0.0, 1.0)
    i, j = c, c + 1
    mi, mj = mass[i], mass[j]
    X0 = (mi * x[i] + mj * x[j]) / (mi + mj)
    V = (mi * v[i] + mj * v[j]) / (mi + mj)
    return _Collision(c, i, j, t, v[i] - v[j], chain.k[c], chain.p[c], mi, mj, x[i] - x[j], X0, V, 1.0)


def _next(x, v, has_left, has_right):
    """``(dt, c)`` of the next contact to close between free beads (``inf`` if none approaches)."""
    d = x[:-1] - x[1:]                        # overlaps of the bead-bead contacts (unloaded)
    w = v[:-1] - v[1:]
    gaps = np.concatenate([[-x[0] if has_left else -np.inf], d, [x[-1] if has_right else -np.inf]])
    rates = np.concatenate([[-v[0] if has_left else 0.0], w, [v[-1] if has_right else 0.0]])
    approach = rates > 0
    if not approach.any():
        return math.inf, None
    with np.errstate(divide="ignore"):
        dt = np.where(approach, np.where(gaps >= 0, 0.0, -gaps / np.where(approach, rates, 1.0)), np.inf)
    k = int(np.argmin(dt))
    return float(dt[k]), k - 1


def run_bca(scene: Scene, rtol: float, atol: np.ndarray, options: dict) -> Trajectory:
    """Run the binary-collision approximation on ``scene`` (see the module docstring)."""
    wall0 = time.perf_counter()
    chain = scene.model_chain
    if chain.static_force > 0:
        raise InputError("method: the binary-collision approximation needs an unloaded chain (static_force = 0); "
                         "for a precompressed chain use method='linear' or a full solver")
    max_coll = options.get("max_collisions", MAX_COLLISIONS)
    if isinstance(max_coll, bool) or not isinstance(max_coll, (int, np.integer)) or max_coll < 1:
        raise InputError(f"max_collisions: expected a whole number >= 1, got {max_coll!r}")
    mass = chain.mass
    M = mass.size
    y0 = scene.initial_state()
    x, v = y0[0::2].copy(), y0[1::2].copy()
    t, t_end = scene.t_start, scene.t_end
    has_left, has_right = chain.left_wall is not None, chain.right_wall is not None
    segments = []                             # (t_a, t_b, x_a, v_a, collision or None)
    n_coll = 0
    result, detail = Result.SUCCESSFUL, ""
    while t < t_end:
        dt, c = _next(x, v, has_left, has_right) if M > 1 or has_left or has_right else (math.inf, None)
        t_hit = t + dt
        if t_hit >= t_end:
            segments.append((t, t_end, x.copy(), v.copy(), None))
            t = t_end
            break
        if dt > 0:
            segments.append((t, t_hit, x.copy(), v.copy(), None))
            x = x + v * dt
            t = t_hit
        if n_coll >= max_coll:
            result, detail = Result.MAX_STEPS_REACHED, (f"max_collisions = {max_coll} collisions done before t_end; "
                                                        "raise max_collisions (or shorten the window)")
            break
        col = _start(c, t, x, v, chain, mass)
        n_coll += 1
        t_b = t + col.tc
        segments.append((t, min(t_b, t_end), x.copy(), v.copy(), col))
        if t_b >= t_end:
            t = t_end
            break
        xi, vi, xj, vj, _, _ = col.states(t_b)
        x = x + v * col.tc
        x[col.i], v[col.i] = float(xi), float(vi)
        if col.j >= 0:
            x[col.j], v[col.j] = float(xj), float(vj)
        # the pair leaves with the exact elastic velocities (the curve ends at u' = -1)
        t = t_b
    rec = Recorder(scene)
    times = scene.times
    t_reached = t if result.success else (segments[-1][1] if segments else scene.t_start)
    model_energy = np.full(times.size, np.nan)
    if rec.force is not None:
        rec.force[:] = np.nan
    n_rec = int(np.searchsorted(times, t_reached * (1 + 1e-15) + 1e-300, side="right"))
    starts = np.array([seg[0] for seg in segments])
    bounds = np.searchsorted(times[:n_rec], starts[1:], side="left")   # first row of each later segment
    edges = np.concatenate([[0], bounds, [n_rec]])
    for s_idx in range(len(segments)):
        if edges[s_idx + 1] <= edges[s_idx]:
            continue
        rows = np.arange(edges[s_idx], edges[s_idx + 1])
        ta, _tb, xa, va, col = segments[s_idx]
        tt = times[rows]
        X = xa[None, :] + np.outer(tt - ta, va)
        V = np.broadcast_to(va, X.shape).copy()
        f_act = np.zeros(rows.size)
        pe = np.zeros(rows.size)
        if col is not None:
            xi, vi, xj, vj, f_act, u = col.states(tt)
            X[:, col.i], V[:, col.i] = xi, vi
            if col.j >= 0:
                X[:, col.j], V[:, col.j] = xj, vj
            pe = f_act * col.dmax * u / (col.p + 1.0)
        record_block(rec, rows, X, V)
        model_energy[rows] = 0.5 * (V * V) @ mass + pe
        if rec.force is not None:
            rec.force[rows] = 0.0
            if col is not None and 0 <= col.c < M - 1:
                hit = np.flatnonzero(rec.cidx == col.c)
                if hit.size:
                    rec.force[rows, hit[0]] = f_act
    rec.energy = model_energy
    stats = make_stats(method="bca", backend="reduced", result=result, rtol=float("nan"), atol=None, nrhs=0,
                       njac=0, nsteps=n_coll, nreject=None, wall_time=time.perf_counter() - wall0,
                       t_reached=float(t_reached), detail=detail,
                       extra={"model": "binary-collision approximation", "collisions": n_coll})
    return rec.trajectory(stats)


register(MethodInfo(name="bca", backend="reduced", run=run_bca, options=BCA_OPTIONS, adaptive=False,
                    description="binary-collision approximation: exact two-body collisions, one contact at a time"))
