"""The linearised chain: small motions about the static state of a precompressed chain, by normal modes.

Method ``'linear'`` of :func:`chainode.solve`. Under precompression ``F0`` every contact
sits at ``δ0_c = (F0/k_c)^(1/p_c)`` with the stiffness ``κ_c = p_c k_c δ0_c^(p_c−1)``
(walls too). For motions small against ``δ0`` the chain is the spring chain
``M ẍ = −K x`` with ``K`` tridiagonal. With ``A = M^(−1/2) K M^(−1/2) = Q Ω² Qᵀ``
(:func:`scipy.linalg.eigh_tridiagonal`) the solution is exact at any time:

    x(t) = M^(−1/2) Q [cos(Ω t) a + Ω^(−1) sin(Ω t) b],  a = Qᵀ M^(1/2) x(0),  b = Qᵀ M^(1/2) v(0)

(a rigid-body mode of a chain without walls, ``Ω = 0``, moves as ``a + b t``). No time
stepping: the cost is one eigendecomposition plus a matrix product per output time.

The trajectory has the usual layout; ``force`` is the linearised contact force
``F0 + κ_c (x_c − x_{c+1})``, which turns negative (tension) where the real contact would
open: there the model has left its validity. ``energy`` is the model's quadratic energy,
conserved to roundoff; ``overlap`` is geometric. Statistics: ``nsteps`` 0,
``extra['modes']`` the number of modes, ``extra['omega_max']`` the highest angular frequency (rad s-1).

:func:`chainode.reduced.validity.linear_validity` measures where the model may stand in for the
full solve (it is controlled by ``δ0/δ_dyn``, :func:`chainode.loading_ratio`).

Examples
--------
>>> import chainode as cn
>>> chain = cn.Chain.uniform(30, right_wall="same", static_force=50.0)
>>> scene = cn.Scene(chain, impact_velocity=1e-4, t_end=1e-4, n_out=51)
>>> lin = cn.solve(scene, method="linear")
>>> full = cn.solve(scene, method="DOP853", rtol=1e-10)
>>> err = abs(lin.displacement - full.displacement).max() / abs(full.displacement).max()
>>> bool(err < 1e-2), bool(lin.energy_error < 1e-10)
(True, True)
"""

from __future__ import annotations

import time

import numpy as np

from ..errors import InputError
from ..scene import Scene
from ..solvers.base import Result, make_stats
from ..solvers.registry import MethodInfo, register
from ..trajectory import Recorder, Trajectory, record_block

__all__ = ["run_linear", "stiffness", "normal_modes"]

#: Modes with ``Ω² <= ZERO_MODE * max Ω²`` are treated as rigid-body modes.
ZERO_MODE = 1e-11


def stiffness(chain) -> tuple[np.ndarray, float, float]:
    """Linear contact stiffnesses ``κ_c = p k δ0^(p−1)`` (N m-1) of the bead contacts and the two walls."""
    if not chain.static_force > 0:
        raise InputError("method: the linearised chain needs a precompressed chain (static_force > 0); its "
                         "stiffness p k δ0^(p-1) vanishes at δ0 = 0. Use method='bca' or a full solver")
    kap = chain.p * chain.k * chain.delta0 ** (chain.p - 1.0)
    walls = []
    for side, w in (("left", chain.left_wall), ("right", chain.right_wall)):
        walls.append(0.0 if w is None else w.p * w.k * chain.wall_delta0(side) ** (w.p - 1.0))
    return kap, walls[0], walls[1]


def normal_modes(chain) -> tuple[np.ndarray, np.ndarray]:
    """``(Ω², Q)`` of ``M^(−1/2) K M^(−1/2)``: squared angular frequencies (s-2) and orthonormal modes (columns)."""
    from scipy.linalg import eigh_tridiagonal

    kap, kl, kr = stiffness(chain)
    m = chain.mass
    diag = np.zeros(m.size)
    diag[:-1] += kap
    diag[1:] += kap
    diag[0] += kl
    diag[-1] += kr
    off = -kap / np.sqrt(m[:-1] * m[1:])
    if m.size == 1:
        return np.array([diag[0] / m[0]]), np.ones((1, 1))
    w2, Q = eigh_tridiagonal(diag / m, off)
    return w2, Q


def run_linear(scene: Scene, rtol: float, atol: np.ndarray, options: dict) -> Trajectory:
    """Solve the linearised ``scene`` by its normal modes (see the module docstring)."""
    wall0 = time.perf_counter()
    chain = scene.model_chain
    kap, kl, kr = stiffness(chain)
    w2, Q = normal_modes(chain)
    m = chain.mass
    sm = np.sqrt(m)
    y0 = scene.initial_state()
    a = np.einsum("bm,b->m", Q, sm * y0[0::2])
    b = np.einsum("bm,b->m", Q, sm * y0[1::2])
    zero = w2 <= ZERO_MODE * max(float(w2.max()), 0.0)
    om = np.sqrt(np.where(zero, 1.0, np.maximum(w2, 0.0)))
    t = np.asarray(scene.times) - scene.t_start
    ct, st = np.cos(np.outer(t, om)), np.sin(np.outer(t, om))
    Z = np.where(zero, a + np.outer(t, b), ct * a + st * (b / om))             # (time, mode)
    Zd = np.where(zero, b + 0.0 * t[:, None], -st * (a * om) + ct * b)
    # einsum's own loops: on small chains BLAS threads cost more than the product (and contend on busy cores)
    X = np.einsum("tm,bm->tb", Z, Q) / sm                                     # (time, bead)
    V = np.einsum("tm,bm->tb", Zd, Q) / sm
    rec = Recorder(scene)
    record_block(rec, np.arange(t.size), X, V)
    d = X[:, :-1] - X[:, 1:]
    pe = 0.5 * np.einsum("tc,c->t", d * d, kap) + 0.5 * kl * X[:, 0] ** 2 + 0.5 * kr * X[:, -1] ** 2
    rec.energy = 0.5 * np.einsum("tb,b->t", V * V, m) + pe
    if rec.force is not None:
        rec.force[:] = chain.static_force + kap[rec.cidx] * d[:, rec.cidx]
    stats = make_stats(method="linear", backend="reduced", result=Result.SUCCESSFUL, rtol=float("nan"), atol=None,
                       nrhs=0, njac=0, nsteps=0, nreject=None, wall_time=time.perf_counter() - wall0,
                       t_reached=float(scene.t_end),
                       extra={"model": "linearised chain (normal modes)", "modes": int(w2.size),
                              "omega_max": float(np.sqrt(max(float(w2.max()), 0.0)))})
    return rec.trajectory(stats)


register(MethodInfo(name="linear", backend="reduced", run=run_linear, options=(), adaptive=False,
                    description="linearised precompressed chain, solved exactly through its normal modes"))
