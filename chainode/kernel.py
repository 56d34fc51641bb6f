"""The one physics kernel: right-hand side, banded Jacobian, forces and energy.

Every solver in chainode evaluates the chain through the functions in this module;
none of them has its own copy of the equations.

State layout (interleaved)::

    y = [x_1, v_1, x_2, v_2, ..., x_M, v_M]

with displacements ``x_i`` (m) from the static configuration and velocities ``v_i``
(m s-1). The equations of motion are

    dx_i/dt = v_i
    m_i dv_i/dt = f_{i-1} − f_i + [i = 1] (f_L + F_1) − [i = M] (f_R − F_M)

with bead–bead forces ``f_c = k_c max(δ_c, 0)^p_c``, ``δ_c = δ0_c + x_c − x_{c+1}``,
left-wall force ``f_L = k_L max(δ0_L − x_1, 0)^p_L``, right-wall force
``f_R = k_R max(δ0_R + x_M, 0)^p_R`` and constant external forces ``F_1``, ``F_M``.
In this layout the Jacobian is banded with ``LBAND = 3`` sub-diagonals and
``UBAND = 1`` super-diagonal.

The compiled functions take a :class:`KernelParams` tuple, so compiled integrators
can call them from their own compiled loops.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numba
import numpy as np
import numpy.typing as npt

__all__ = [
    "KernelParams", "LBAND", "UBAND", "rhs", "rhs_window", "jacobian_banded", "banded_to_dense",
    "frequency_bound_sq", "frequency_bound_sq_at", "frequency_bound_sq_rows", "frequency_bound_sq_window",
    "contact_force", "overlaps", "forces", "net_forces", "energy", "energy_series",
    "Counter", "scipy_functions",
]

LBAND = 3
UBAND = 1


class KernelParams(NamedTuple):
    """Arrays describing a chain for the kernel (all float64, 1-D, contiguous).

    ``inv_mass`` (M,) in kg-1; ``k``, ``p``, ``delta0`` (m), ``f0`` (N) per bead–bead
    contact (M−1,); ``wall_k``, ``wall_p``, ``wall_delta0``, ``wall_f0`` for the
    (left, right) walls, ``wall_k = 0`` meaning no wall; ``external`` (2,) the constant
    forces on bead 1 and bead M, in N.
    """

    inv_mass: np.ndarray
    k: np.ndarray
    p: np.ndarray
    delta0: np.ndarray
    f0: np.ndarray
    wall_k: np.ndarray
    wall_p: np.ndarray
    wall_delta0: np.ndarray
    wall_f0: np.ndarray
    external: np.ndarray

    @classmethod
    def make(cls, **arrays: npt.ArrayLike) -> "KernelParams":
        return cls(**{n: np.ascontiguousarray(a, dtype=np.float64).copy() for n, a in arrays.items()})


_jit = numba.njit(cache=True, fastmath=False, nogil=True)


@_jit
def contact_force(k, p, d):
    """``k max(d, 0)^p`` (N), with a fast path for Hertz (p = 1.5)."""
    if d <= 0.0:
        return 0.0
    if p == 1.5:
        return k * d * math.sqrt(d)
    return k * d**p


@_jit
def contact_stiffness(k, p, d):
    """``d f / d δ = k p max(d, 0)^(p-1)`` (N m-1)."""
    if d <= 0.0:
        return 0.0
    if p == 1.5:
        return 1.5 * k * math.sqrt(d)
    return k * p * d ** (p - 1.0)


@_jit
def contact_potential(k, p, d):
    """``k max(d, 0)^(p+1) / (p+1)`` (J)."""
    if d <= 0.0:
        return 0.0
    return k * d ** (p + 1.0) / (p + 1.0)


@_jit
def rhs_window(y, dydt, P, lo, hi, c_lo, c_hi):
    """``dy/dt`` of the beads ``lo .. hi−1`` under the contacts ``c_lo .. c_hi−1`` (in place).

    Only ``dydt[2 lo : 2 hi]`` is written; ``y`` is the full state, and a contact
    reaching outside the window (``c_lo = lo − 1`` or ``c_hi = hi``) reads the
    neighbour's displacement from ``y`` and acts on the bead inside only. A contact
    left out (``c_lo = lo``: the window's left end free) exerts no force. The walls and
    external forces act when bead 1 or bead M is in the window. :func:`rhs` is this
    function over the whole chain (``0, M, 0, M − 1``): the equations are written once.
    """
    M = P.inv_mass.shape[0]
    for i in range(lo, hi):
        dydt[2 * i] = y[2 * i + 1]
        dydt[2 * i + 1] = 0.0
    # bead–bead contacts: +f on the left bead is −x direction
    c0, c1 = c_lo, c_hi
    if c0 < c1 and c0 < lo:                  # contact lo−1: acts on bead lo only
        d = P.delta0[c0] + y[2 * c0] - y[2 * c0 + 2]
        dydt[2 * c0 + 3] += contact_force(P.k[c0], P.p[c0], d)
        c0 += 1
    right_edge = c0 < c1 and c1 >= hi       # contact hi−1: acts on bead hi−1 only
    if right_edge:
        c1 -= 1
    for c in range(c0, c1):
        d = P.delta0[c] + y[2 * c] - y[2 * c + 2]
        f = contact_force(P.k[c], P.p[c], d)
        dydt[2 * c + 1] -= f
        dydt[2 * c + 3] += f
    if right_edge:
        d = P.delta0[c1] + y[2 * c1] - y[2 * c1 + 2]
        dydt[2 * c1 + 1] -= contact_force(P.k[c1], P.p[c1], d)
    if lo == 0 and hi > 0:
        if P.wall_k[0] > 0.0:
            dydt[1] += contact_force(P.wall_k[0], P.wall_p[0], P.wall_delta0[0] - y[0])
    if hi == M and lo < M:
        if P.wall_k[1] > 0.0:
            dydt[2 * M - 1] -= contact_force(P.wall_k[1], P.wall_p[1], P.wall_delta0[1] + y[2 * M - 2])
    if lo == 0 and hi > 0:
        dydt[1] += P.external[0]
    if hi == M and lo < M:
        dydt[2 * M - 1] += P.external[1]
    for i in range(lo, hi):
        dydt[2 * i + 1] *= P.inv_mass[i]


@_jit
def rhs(y, dydt, P):
    """Write ``dy/dt`` of the interleaved state ``y`` into ``dydt`` (in place)."""
    M = P.inv_mass.shape[0]
    rhs_window(y, dydt, P, 0, M, 0, M - 1)


@_jit
def jacobian_banded(y, ab, P):
    """Write the Jacobian of :func:`rhs` into ``ab`` in LAPACK band storage.

    ``ab`` has shape ``(LBAND + UBAND + 1, 2M)`` and ``ab[UBAND + i − j, j] = J[i, j]``
    (the layout of ``scipy.linalg.solve_banded`` and LSODA).
    """
    M = P.inv_mass.shape[0]
    ab[:, :] = 0.0
    for i in range(M):
        ab[UBAND + (2 * i) - (2 * i + 1), 2 * i + 1] = 1.0  # dx_i/dt = v_i
    for c in range(M - 1):
        d = P.delta0[c] + y[2 * c] - y[2 * c + 2]
        s = contact_stiffness(P.k[c], P.p[c], d)
        if s == 0.0:
            continue
        a, b = 2 * c + 1, 2 * c + 3          # rows: dv_c, dv_{c+1}
        xa, xb = 2 * c, 2 * c + 2            # columns: x_c, x_{c+1}
        ma, mb = P.inv_mass[c], P.inv_mass[c + 1]
        # dv_c/dt  = −f/m_c ;  df/dx_c = s, df/dx_{c+1} = −s
        ab[UBAND + a - xa, xa] -= s * ma
        ab[UBAND + a - xb, xb] += s * ma
        ab[UBAND + b - xa, xa] += s * mb
        ab[UBAND + b - xb, xb] -= s * mb
    if P.wall_k[0] > 0.0:
        s = contact_stiffness(P.wall_k[0], P.wall_p[0], P.wall_delta0[0] - y[0])
        ab[UBAND + 1 - 0, 0] -= s * P.inv_mass[0]
    if P.wall_k[1] > 0.0:
        s = contact_stiffness(P.wall_k[1], P.wall_p[1], P.wall_delta0[1] + y[2 * M - 2])
        ab[UBAND + 1, 2 * M - 2] -= s * P.inv_mass[M - 1]


@_jit
def frequency_bound_sq_at(d, d_left, d_right, P):
    """Upper bound on the largest squared angular frequency ω_max² (s-2) at given overlaps.

    The chain linearised about overlaps ``d`` (m, one per bead–bead contact) and wall
    overlaps ``d_left``, ``d_right`` (m; ignored where there is no wall) oscillates with
    the eigenvalues ω² of ``M^(-1/2) K M^(-1/2)``, ``K`` the tridiagonal stiffness matrix
    of the contact stiffnesses ``s_c = df/dδ``. Gershgorin's theorem on that symmetric
    matrix bounds them by ``max_i [(s_(i-1) + s_i)/m_i + s_(i-1)/√(m_(i-1) m_i) + s_i/√(m_i m_(i+1))]``:
    exact for two equal beads, tight for long uniform chains, high where masses differ
    (by 20 % in ω² for one contact between masses in ratio 8).
    """
    return frequency_bound_sq_rows(d, d_left, d_right, P, 0, P.inv_mass.shape[0])


@_jit
def frequency_bound_sq_rows(d, d_left, d_right, P, i0, i1):
    """The Gershgorin bound of :func:`frequency_bound_sq_at` over the rows (beads) ``i0 .. i1−1`` (s-2).

    Reads the overlaps ``d[i0−1 .. i1−1]`` (m; global contact indices) that touch those beads.
    """
    M = P.inv_mass.shape[0]
    s_left = 0.0          # stiffness of the contact on the left of bead i
    off_left = 0.0        # its off-diagonal entry s / sqrt(m_(i-1) m_i)
    if i0 == 0:
        if P.wall_k[0] > 0.0:
            s_left = contact_stiffness(P.wall_k[0], P.wall_p[0], d_left)
    elif i0 < i1:
        s_left = contact_stiffness(P.k[i0 - 1], P.p[i0 - 1], d[i0 - 1])
        off_left = s_left * math.sqrt(P.inv_mass[i0 - 1] * P.inv_mass[i0])
    best = 0.0
    for i in range(i0, i1):
        if i < M - 1:
            s_right = contact_stiffness(P.k[i], P.p[i], d[i])
            off_right = s_right * math.sqrt(P.inv_mass[i] * P.inv_mass[i + 1])
        else:
            s_right = contact_stiffness(P.wall_k[1], P.wall_p[1], d_right) if P.wall_k[1] > 0.0 else 0.0
            off_right = 0.0
        row = (s_left + s_right) * P.inv_mass[i] + off_left + off_right
        if row > best:
            best = row
        s_left, off_left = s_right, off_right
    return best


@_jit
def frequency_bound_sq(y, P, work):
    """:func:`frequency_bound_sq_at` for the overlaps of the state ``y``.

    ``work`` is scratch space of at least ``M − 1`` floats (no allocation, so a compiled
    integrator can call this every step).
    """
    return frequency_bound_sq_window(y, P, work, 0, P.inv_mass.shape[0])


@_jit
def frequency_bound_sq_window(y, P, work, lo, hi):
    """:func:`frequency_bound_sq_rows` of the beads ``lo .. hi−1`` at the state ``y`` (s-2).

    Fills ``work[c]`` (m) for the contacts touching the window only.
    """
    M = P.inv_mass.shape[0]
    for c in range(max(lo - 1, 0), min(hi, M - 1)):
        work[c] = P.delta0[c] + y[2 * c] - y[2 * c + 2]
    return frequency_bound_sq_rows(work, P.wall_delta0[0] - y[0], P.wall_delta0[1] + y[2 * M - 2], P, lo, hi)


def banded_to_dense(ab: np.ndarray, lband: int = LBAND, uband: int = UBAND) -> np.ndarray:
    """Expand band storage into a dense ``(n, n)`` matrix."""
    n = ab.shape[1]
    J = np.zeros((n, n))
    for j in range(n):
        for i in range(max(0, j - uband), min(n, j + lband + 1)):
            J[i, j] = ab[uband + i - j, j]
    return J


@_jit
def _overlaps(x, P, out):
    M = P.inv_mass.shape[0]
    for c in range(M - 1):
        out[c] = P.delta0[c] + x[c] - x[c + 1]


def overlaps(x: np.ndarray, P: KernelParams) -> np.ndarray:
    """Overlaps δ_c of the bead–bead contacts (m) for displacements ``x`` (m).

    ``x`` may be ``(M,)`` or ``(n_times, M)``; the result has ``M − 1`` on its last axis.
    """
    x = np.asarray(x, dtype=float)
    return P.delta0 + x[..., :-1] - x[..., 1:]


def forces(x: np.ndarray, P: KernelParams, contacts: np.ndarray | None = None) -> np.ndarray:
    """Compressive forces f_c of the bead–bead contacts (N) for displacements ``x`` (m).

    ``contacts`` (0-based indices) selects some contacts; default all. The vectorised form
    of :func:`contact_force`.
    """
    d = overlaps(x, P)
    k, p = P.k, P.p
    if contacts is not None:
        d, k, p = d[..., contacts], k[contacts], p[contacts]
    return k * np.maximum(d, 0.0) ** p


def net_forces(x: np.ndarray, P: KernelParams) -> np.ndarray:
    """Net force on each bead (N) for displacements ``x`` (m) and zero velocities."""
    M = P.inv_mass.shape[0]
    y = np.zeros(2 * M)
    y[0::2] = x
    out = np.empty(2 * M)
    rhs(y, out, P)
    return out[1::2] / P.inv_mass


@_jit
def energy(y, P):
    """Mechanical energy (J) above the static state.

    ``Σ ½ m v² + Σ_c [U(δ_c) − U(δ0_c)] + walls − Σ F_ext x``: zero for the chain at
    rest in its static configuration, conserved by the dynamics.
    """
    M = P.inv_mass.shape[0]
    e = 0.0
    for i in range(M):
        v = y[2 * i + 1]
        e += 0.5 * v * v / P.inv_mass[i]
    for c in range(M - 1):
        d = P.delta0[c] + y[2 * c] - y[2 * c + 2]
        e += contact_potential(P.k[c], P.p[c], d) - contact_potential(P.k[c], P.p[c], P.delta0[c])
    if P.wall_k[0] > 0.0:
        e += (contact_potential(P.wall_k[0], P.wall_p[0], P.wall_delta0[0] - y[0])
              - contact_potential(P.wall_k[0], P.wall_p[0], P.wall_delta0[0]))
    if P.wall_k[1] > 0.0:
        e += (contact_potential(P.wall_k[1], P.wall_p[1], P.wall_delta0[1] + y[2 * M - 2])
              - contact_potential(P.wall_k[1], P.wall_p[1], P.wall_delta0[1]))
    e -= P.external[0] * y[0] + P.external[1] * y[2 * M - 2]
    return e


@_jit
def energy_series(Y, P):
    """:func:`energy` of each row of ``Y`` (shape ``(n_times, 2M)``)."""
    out = np.empty(Y.shape[0])
    for j in range(Y.shape[0]):
        out[j] = energy(Y[j], P)
    return out


class Counter:
    """Counts real right-hand-side and Jacobian evaluations."""

    __slots__ = ("nrhs", "njac")

    def __init__(self) -> None:
        self.nrhs = 0
        self.njac = 0


def scipy_functions(P: KernelParams, counter: Counter, *, jac: str = "banded"):
    """Python callables ``f(t, y)`` and ``jac(t, y)`` around the kernel, counting calls.

    Parameters
    ----------
    P : KernelParams
    counter : Counter
        Incremented on every call.
    jac : {'banded', 'dense', 'sparse'}
        Storage of the returned Jacobian.
    """
    n = 2 * P.inv_mass.shape[0]

    def f(t, y):
        counter.nrhs += 1
        out = np.empty(n)
        rhs(y, out, P)
        return out

    def jac_banded(t, y):
        counter.njac += 1
        out = np.zeros((LBAND + UBAND + 1, n))
        jacobian_banded(y, out, P)
        return out

    if jac == "banded":
        return f, jac_banded
    if jac == "dense":
        return f, lambda t, y: banded_to_dense(jac_banded(t, y))
    if jac == "sparse":
        from scipy.sparse import dia_matrix

        offsets = np.arange(UBAND, -LBAND - 1, -1)

        def jac_sparse(t, y):
            b = jac_banded(t, y)
            return dia_matrix((b, offsets), shape=(n, n)).tocsc()

        return f, jac_sparse
    raise ValueError(f"jac: expected 'banded', 'dense' or 'sparse', got {jac!r}")
