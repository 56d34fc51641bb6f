"""The one physics kernel: right-hand side, banded Jacobian, forces and energy.

Every solver in chainode evaluates the chain through the functions in this module;
none of them has its own copy of the equations, and the contact law itself lives in
:mod:`chainode.contacts`.

State layout (interleaved)::

    y = [x_1, v_1, x_2, v_2, ..., x_M, v_M]

with displacements ``x_i`` (m) from the static configuration and velocities ``v_i``
(m s-1). The equations of motion are

    dx_i/dt = v_i
    m_i dv_i/dt = f_{i-1} − f_i + [i = 1] (f_L + F_1) − [i = M] (f_R − F_M) − η_i v_i

with bead–bead forces ``f_c = F_c(δ_c, δ̇_c)``, ``δ_c = δ0_c + x_c − x_{c+1}``,
``δ̇_c = v_c − v_{c+1}``, left-wall force ``f_L = F_L(δ0_L − x_1, −v_1)``, right-wall
force ``f_R = F_R(δ0_R + x_M, v_M)``, constant external forces ``F_1``, ``F_M`` and the
background damping ``η_i`` (kg s-1) of each bead against the fixed frame; each
``F`` is the contact law of that contact (elastic: ``k max(δ, 0)^p``). In this layout the
Jacobian is banded with ``LBAND = 3`` sub-diagonals and ``UBAND = 1`` super-diagonal for
elastic laws; a velocity-dependent law adds ``dv_c/dv_(c+1)`` on a second super-diagonal
(:func:`bands`).

The compiled functions take a :class:`KernelParams` tuple, so compiled integrators
can call them from their own compiled loops.

Specialisation
--------------
The compiled code of a chain is picked by two *types* in :class:`KernelParams`: the tuple
of its contact laws' markers (``kinds``; e.g. all contacts Hertz → ``k*d*sqrt(d)`` with no
``pow``, see :mod:`chainode.contacts`) and its :func:`layout` marker (``spec``): a
:class:`PlainLayout` chain (free ends, no static overlaps, no external force, no
background damping) compiles without those terms, which are all zero there; a
:class:`GeneralLayout` chain keeps them. Both are the same source below, so the equations
are still written once; :func:`generalise` gives the general variant of any chain, which
the specialisations are tested against.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
import numpy.typing as npt
from numba.extending import overload

from . import contacts
from ._jit import njit as _jit
from ._jit import njit_inline as _jit_inline
from .errors import InputError

__all__ = [
    "KernelParams", "LBAND", "UBAND", "bands", "rhs", "rhs_window", "jacobian_banded", "banded_to_dense",
    "frequency_bound_sq", "frequency_bound_sq_at", "frequency_bound_sq_rows", "frequency_bound_sq_window",
    "contact_force", "contact_stiffness", "contact_potential", "wall_row", "layout", "PlainLayout", "GeneralLayout",
    "generalise", "overlaps", "forces", "forces_at", "net_forces",
    "energy", "energy_series", "energy_change", "contact_overlap", "wall_overlap", "kinetic_energy", "contact_energy",
    "end_energy",
    "dissipated_power", "window_power", "state_size", "work_state", "Counter",
    "scipy_functions",
]

LBAND = 3
UBAND = 1


class KernelParams(NamedTuple):
    """Arrays describing a chain for the kernel (float64 unless said, contiguous).

    ``inv_mass`` (M,) in kg-1; ``delta0`` (M−1,) the static overlaps of the bead–bead
    contacts (m); one row per contact in ``law`` (M+1,) (int64, the index of its compiled
    law in ``kinds``) and ``par`` (M+1, :data:`chainode.contacts.NPAR`) (its law's
    parameters: ``k`` in N m-p, ``p``, then the law's own; stored column by column, so that
    a loop over the contacts reads each parameter from consecutive memory and vectorises,
    as :func:`chainode.kernel.energy`'s terms do): rows ``0 .. M−2`` the bead–bead
    contacts, row ``M−1`` the left wall, row ``M`` the right wall (:func:`wall_row`);
    ``wall`` (2,) int64, 1 where the (left, right) wall exists; ``wall_delta0`` (2,) their
    static overlaps (m); ``external`` (2,) the constant forces on bead 1 and bead M, in N;
    ``drag`` (M,) the background damping ``η_i`` of each bead against the fixed frame (the
    force ``−η_i v_i``), in kg s-1; ``kinds`` a tuple of
    :class:`chainode.contacts.CompiledLaw` markers, one per compiled law present, and
    ``spec`` the :func:`layout` marker: their *types* select the compiled code (see the
    module docstring).
    """

    inv_mass: np.ndarray
    delta0: np.ndarray
    law: np.ndarray
    par: np.ndarray
    wall: np.ndarray
    wall_delta0: np.ndarray
    external: np.ndarray
    drag: np.ndarray
    kinds: tuple
    spec: tuple

    @classmethod
    def make(cls, *, kinds: tuple, spec: tuple | None = None, copy: bool = True,
             **arrays: npt.ArrayLike) -> "KernelParams":
        """Contiguous copies of ``arrays`` (``par`` in column order; ``copy=False``: the arrays themselves
        where they already are so laid out and of the kernel's type, for a caller that hands over its own);
        ``spec`` defaults to the :func:`layout` the arrays need."""
        out = {}
        for n, a in arrays.items():
            dtype = np.int64 if n in ("law", "wall") else np.float64
            c = np.asfortranarray(a, dtype=dtype) if n == "par" else np.ascontiguousarray(a, dtype=dtype)
            out[n] = c.copy(order="K") if copy else c
        if spec is None:
            loaded = np.any(out["delta0"] != 0.0) or np.any(out["external"] != 0.0) or np.any(out["drag"] != 0.0)
            spec = layout(bool(np.any(out["wall"] != 0)), bool(loaded))
        return cls(kinds=tuple(kinds), spec=spec, **out)

    @property
    def k(self) -> np.ndarray:
        """Contact constants of the bead–bead contacts (table column 0), N m-p."""
        return self.par[:-2, 0]

    @property
    def p(self) -> np.ndarray:
        """Contact exponents of the bead–bead contacts (table column 1)."""
        return self.par[:-2, 1]

    @property
    def rate_dependent(self) -> bool:
        """Whether some compiled law of the chain depends on the overlap rate."""
        return any(getattr(kd.law, "dissipative", False) for kd in self.kinds)

    @property
    def dissipative(self) -> bool:
        """Whether the chain loses energy: a rate-dependent contact law or background damping."""
        if self.rate_dependent:
            return True
        # a PlainLayout has no background damping (layout); else the largest drag, without a temporary per bead
        return bool(self.spec.general and self.drag.size and self.drag.max() > 0.0)


def bands(P: KernelParams) -> tuple[int, int]:
    """``(lband, uband)`` of the Jacobian of :func:`rhs`: ``(3, 1)``, or ``(3, 2)`` with a rate-dependent law.

    Background damping adds to the diagonal only.
    """
    return (LBAND, 2) if P.rate_dependent else (LBAND, UBAND)


class _Layout(NamedTuple):
    code: int


class PlainLayout(_Layout):
    """Free ends, no static overlaps, no external forces, no background damping: the compiled code leaves them out."""

    __slots__ = ()
    general = False


class GeneralLayout(_Layout):
    """Walls, static overlaps (precompression or gaps), external forces or background damping: kept."""

    __slots__ = ()
    general = True


def layout(walls: bool, loaded: bool) -> tuple:
    """The :attr:`KernelParams.spec` marker of a chain with walls (or none) and static overlaps,
    external forces or background damping (``loaded``; or none).

    Its type selects the compiled code: :class:`PlainLayout` (no walls, nothing loaded)
    drops the wall forces, the static overlaps, the external forces and the background
    damping, which are all zero there; :class:`GeneralLayout` keeps them. Two variants of the one source, not four:
    each variant compiles every loop once more.
    """
    return GeneralLayout(0) if (walls or loaded) else PlainLayout(0)


def _general(spec):
    raise NotImplementedError("kernel: _general runs only inside compiled code")


@overload(_general, jit_options={"nogil": True})
def _general_impl(spec):
    value = bool(spec.instance_class.general)
    return lambda spec: value


def _dissipative(kinds):
    raise NotImplementedError("kernel: _dissipative runs only inside compiled code")


@overload(_dissipative, jit_options={"nogil": True})
def _dissipative_impl(kinds):
    value = any(bool(getattr(t.instance_class.law, "dissipative", False)) for t in kinds.types)
    return lambda kinds: value


def generalise(P: KernelParams) -> KernelParams:
    """``P`` with the general compiled variants: every law's general formulas and the general layout.

    What the specialised variants are tested against: the same numbers, slower code.

    Examples
    --------
    >>> import chainode as cn
    >>> from chainode import kernel
    >>> P = cn.Chain.container(4, 6, 4).kernel_params()
    >>> type(P.spec).__name__, type(kernel.generalise(P).spec).__name__
    ('PlainLayout', 'GeneralLayout')
    """
    general = [type(kd).law.general or type(kd).law for kd in P.kinds]
    classes = list(dict.fromkeys(general))
    remap = np.array([classes.index(cl) for cl in general], dtype=np.int64)
    return P._replace(law=remap[P.law], kinds=tuple(cl.Kind(i) for i, cl in enumerate(classes)),
                      spec=GeneralLayout(0))


@_jit
def wall_row(P, s):
    """Row of the wall contact ``s`` (0 left, 1 right) in ``P.law`` and ``P.par``: ``M − 1 + s``."""
    return P.inv_mass.shape[0] - 1 + s


@_jit
def _overlap(P, c, y, off):
    """Overlap (m) of bead–bead contact ``c`` in the state ``y`` of the beads from ``off`` on (bead ``i`` at
    ``y[2 (i − off)]``); no static part in the plain layout."""
    j = 2 * (c - off)
    if _general(P.spec):
        return P.delta0[c] + y[j] - y[j + 2]
    return y[j] - y[j + 2]


@_jit
def contact_force(P, c, d, dd):
    """Force (N) of contact row ``c`` (a bead–bead contact, or :func:`wall_row`) at overlap ``d`` (m)
    and overlap rate ``dd`` (m s-1)."""
    return contacts.force(P.kinds, P.law[c], P.par, c, d, dd)


@_jit
def rhs_window(y, dydt, P, lo, hi, c_lo, c_hi, off=0):
    """``dy/dt`` of the beads ``lo .. hi−1`` under the contacts ``c_lo .. c_hi−1`` (in place).

    ``y`` and ``dydt`` hold the beads from ``off`` on: bead ``i`` at ``y[2 (i − off)]`` (``off = 0``: the
    full state; a window's integrator keeps a buffer around the window and passes its first bead).
    Only ``dydt[2 (lo − off) : 2 (hi − off)]`` is written; a contact
    reaching outside the window (``c_lo = lo − 1`` or ``c_hi = hi``) reads the
    neighbour's state from ``y`` and acts on the bead inside only. A contact
    left out (``c_lo = lo``: the window's left end free) exerts no force. The walls and
    external forces act when bead 1 or bead M is in the window. ``c_lo`` is ``lo − 1`` or
    ``lo``, ``c_hi`` is ``hi − 1`` or ``hi``. :func:`rhs` is this function over the whole
    chain (``0, M, 0, M − 1``, offset 0: a constant there): the equations are written once.

    One pass over the beads: each contact force is evaluated once, applied to the bead on
    its left and carried to the bead on its right, and the sum scaled by ``1/m`` at once.

    A state of odd length carries the dissipated work as its last entry (``2M`` for the full
    state): its rate, the power dissipated by the contacts ``c_lo .. c_hi−1`` and the background
    damping of the beads ``lo .. hi−1`` (:func:`window_power`), is written to the last entry of ``dydt``.
    """
    _rhs_window(y, dydt, P, lo, hi, c_lo, c_hi, off)


@_jit_inline
def _rhs_window(y, dydt, P, lo, hi, c_lo, c_hi, off):
    """The body of :func:`rhs_window`, inlined into it and into the compiled loops' stage sequences
    (there a call would cost reference-count updates of every array of ``P`` at each stage)."""
    M = P.inv_mass.shape[0]
    f_left = 0.0
    if c_lo < lo and c_lo < c_hi:            # contact lo−1: acts on bead lo only
        j = 2 * (c_lo - off)
        f_left = contact_force(P, c_lo, _overlap(P, c_lo, y, off), y[j + 1] - y[j + 3])
    for i in range(lo, hi):
        j = 2 * (i - off)
        f_right = 0.0
        if i < c_hi:                         # contact i: on bead i now, on bead i+1 next
            f_right = contact_force(P, i, _overlap(P, i, y, off), y[j + 1] - y[j + 3])
        acc = f_left - f_right
        if _general(P.spec):
            if i == 0 and P.wall[0] != 0:
                acc += wall_force(P, 0, y[j], y[j + 1])
            if i == M - 1 and P.wall[1] != 0:
                acc -= wall_force(P, 1, y[j], y[j + 1])
            if i == 0:
                acc += P.external[0]
            if i == M - 1:
                acc += P.external[1]
        dydt[j] = y[j + 1]
        if _general(P.spec):
            acc -= P.drag[i] * y[j + 1]
        dydt[j + 1] = acc * P.inv_mass[i]
        f_left = f_right
    if _dissipative(P.kinds) or _general(P.spec):    # (compiled out for free, undamped elastic chains)
        n = dydt.shape[0]
        if n % 2 == 1:                                # the dissipated work is a state
            dydt[n - 1] = window_power(y, P, lo, hi, c_lo, c_hi, off)


@_jit
def rhs(y, dydt, P):
    """Write ``dy/dt`` of the interleaved state ``y`` into ``dydt`` (in place).

    A state one longer than ``2M`` carries the work dissipated so far (J) as its last
    entry (:func:`work_state`): its rate, :func:`dissipated_power`, is written there.
    """
    M = P.inv_mass.shape[0]
    rhs_window(y, dydt, P, 0, M, 0, M - 1)


@_jit
def contact_stiffness(P, c, d, dd):
    """``∂f/∂δ`` (N m-1) of contact row ``c`` (a bead–bead contact, or :func:`wall_row`)."""
    return contacts.stiffness(P.kinds, P.law[c], P.par, c, d, dd)


@_jit
def _band_add(ab, ub, i, j, value):
    """``J[i, j] += value`` in band storage with ``ub`` super-diagonals (entries outside the band dropped)."""
    r = ub + i - j
    if 0 <= r < ab.shape[0]:
        ab[r, j] += value


@_jit
def jacobian_banded(y, ab, P):
    """Write the Jacobian of :func:`rhs` into ``ab`` in LAPACK band storage.

    ``ab`` has shape ``(LBAND + ub + 1, 2M)`` and ``ab[ub + i − j, j] = J[i, j]`` (the layout
    of ``scipy.linalg.solve_banded`` and LSODA), ``ub = UBAND`` for elastic laws; for a
    dissipative law pass ``ub = 2`` (:func:`bands`), else its ``dv_c/dv_(c+1)`` entries,
    which lie outside ``UBAND``, are left out.
    """
    M = P.inv_mass.shape[0]
    ub = ab.shape[0] - LBAND - 1
    ab[:, :] = 0.0
    for i in range(M):
        ab[ub - 1, 2 * i + 1] = 1.0  # dx_i/dt = v_i: J[2i, 2i+1]
    for c in range(M - 1):
        d = P.delta0[c] + y[2 * c] - y[2 * c + 2]
        dd = y[2 * c + 1] - y[2 * c + 3]
        s = contact_stiffness(P, c, d, dd)
        g = contacts.damping(P.kinds, P.law[c], P.par, c, d, dd)
        if s == 0.0 and g == 0.0:
            continue
        a, b = 2 * c + 1, 2 * c + 3          # rows: dv_c, dv_{c+1}
        xa, xb = 2 * c, 2 * c + 2            # columns: x_c, x_{c+1}
        ma, mb = P.inv_mass[c], P.inv_mass[c + 1]
        # dv_c/dt  = −f/m_c ;  df/dx_c = s, df/dx_{c+1} = −s ; df/dv_c = g, df/dv_{c+1} = −g
        if s != 0.0:
            ab[ub + a - xa, xa] -= s * ma
            ab[ub + a - xb, xb] += s * ma
            ab[ub + b - xa, xa] += s * mb
            ab[ub + b - xb, xb] -= s * mb
        if g != 0.0:
            _band_add(ab, ub, a, a, -g * ma)
            _band_add(ab, ub, a, b, g * ma)
            _band_add(ab, ub, b, a, g * mb)
            _band_add(ab, ub, b, b, -g * mb)
    for i in range(M):
        ab[ub, 2 * i + 1] -= P.drag[i] * P.inv_mass[i]   # background damping: dv_i/dv_i
    if P.wall[0] != 0:
        d, dd = P.wall_delta0[0] - y[0], -y[1]
        ab[ub + 1, 0] -= contact_stiffness(P, M - 1, d, dd) * P.inv_mass[0]
        ab[ub, 1] -= contacts.damping(P.kinds, P.law[M - 1], P.par, M - 1, d, dd) * P.inv_mass[0]
    if P.wall[1] != 0:
        d, dd = P.wall_delta0[1] + y[2 * M - 2], y[2 * M - 1]
        ab[ub + 1, 2 * M - 2] -= contact_stiffness(P, M, d, dd) * P.inv_mass[M - 1]
        ab[ub, 2 * M - 1] -= contacts.damping(P.kinds, P.law[M], P.par, M, d, dd) * P.inv_mass[M - 1]


@_jit
def frequency_bound_sq_at(d, d_left, d_right, P):
    """Upper bound on the largest squared angular frequency ω_max² (s-2) at given overlaps.

    The chain linearised about overlaps ``d`` (m, one per bead–bead contact) and wall
    overlaps ``d_left``, ``d_right`` (m; ignored where there is no wall) oscillates with
    the eigenvalues ω² of ``M^(-1/2) K M^(-1/2)``, ``K`` the tridiagonal stiffness matrix
    of the contact stiffnesses ``s_c = ∂f/∂δ`` (at zero overlap rate). Gershgorin's theorem on that symmetric
    matrix bounds them by ``max_i [(s_(i-1) + s_i)/m_i + s_(i-1)/√(m_(i-1) m_i) + s_i/√(m_i m_(i+1))]``:
    exact for two equal beads, tight for long uniform chains, high where masses differ
    (by 20 % in ω² for one contact between masses in ratio 8).
    """
    return frequency_bound_sq_rows(d, d_left, d_right, P, 0, P.inv_mass.shape[0])


@_jit
def frequency_bound_sq_rows(d, d_left, d_right, P, i0, i1, doff=0):
    """The Gershgorin bound of :func:`frequency_bound_sq_at` over the rows (beads) ``i0 .. i1−1`` (s-2).

    Reads the overlaps (m) of the contacts ``i0−1 .. i1−1`` that touch those beads, contact ``c`` at
    ``d[c − doff]`` (``doff = 0``: global contact indices).
    """
    M = P.inv_mass.shape[0]
    s_left = 0.0          # stiffness of the contact on the left of bead i
    off_left = 0.0        # its off-diagonal entry s / sqrt(m_(i-1) m_i)
    if i0 == 0:
        if P.wall[0] != 0:
            s_left = contact_stiffness(P, M - 1, d_left, 0.0)
    elif i0 < i1:
        s_left = contact_stiffness(P, i0 - 1, d[i0 - 1 - doff], 0.0)
        off_left = s_left * math.sqrt(P.inv_mass[i0 - 1] * P.inv_mass[i0])
    best = 0.0
    for i in range(i0, i1):
        if i < M - 1:
            s_right = contact_stiffness(P, i, d[i - doff], 0.0)
            off_right = s_right * math.sqrt(P.inv_mass[i] * P.inv_mass[i + 1])
        else:
            s_right = contact_stiffness(P, M, d_right, 0.0) if P.wall[1] != 0 else 0.0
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
def frequency_bound_sq_window(y, P, work, lo, hi, off=0):
    """:func:`frequency_bound_sq_rows` of the beads ``lo .. hi−1`` at the state ``y`` (s-2).

    ``y`` holds the beads from ``off`` on (:func:`rhs_window`). Fills ``work[c − off]`` (m) for the
    contacts ``c`` touching the window only.
    """
    M = P.inv_mass.shape[0]
    for c in range(max(lo - 1, 0), min(hi, M - 1)):
        j = 2 * (c - off)
        work[c - off] = P.delta0[c] + y[j] - y[j + 2]
    d_left = P.wall_delta0[0] - y[0] if lo == 0 else 0.0            # read only with bead 1 in the window
    d_right = P.wall_delta0[1] + y[2 * (M - 1 - off)] if hi == M else 0.0
    return frequency_bound_sq_rows(work, d_left, d_right, P, lo, hi, off)


def banded_to_dense(ab: np.ndarray, lband: int = LBAND, uband: int = UBAND) -> np.ndarray:
    """Expand band storage into a dense ``(n, n)`` matrix."""
    n = ab.shape[1]
    J = np.zeros((n, n))
    for j in range(n):
        for i in range(max(0, j - uband), min(n, j + lband + 1)):
            J[i, j] = ab[uband + i - j, j]
    return J


def overlaps(x: np.ndarray, P: KernelParams) -> np.ndarray:
    """Overlaps δ_c of the bead–bead contacts (m) for displacements ``x`` (m).

    ``x`` may be ``(M,)`` or ``(n_times, M)``; the result has ``M − 1`` on its last axis.
    """
    x = np.asarray(x, dtype=float)
    return P.delta0 + x[..., :-1] - x[..., 1:]


@_jit
def _forces_rows(D, DD, P, idx, out):
    for j in range(D.shape[0]):
        for q in range(idx.shape[0]):
            c = idx[q]
            out[j, q] = contact_force(P, c, D[j, q], DD[j, q])


def forces(x: np.ndarray, P: KernelParams, contacts: np.ndarray | None = None,
           v: np.ndarray | None = None) -> np.ndarray:
    """Compressive forces f_c of the bead–bead contacts (N) for displacements ``x`` (m).

    ``contacts`` (0-based indices) selects some contacts; default all. ``v`` (m s-1, the
    shape of ``x``) gives the overlap rates of velocity-dependent laws; default at rest.
    The same compiled contact law as :func:`rhs`, over arrays.
    """
    x = np.asarray(x, dtype=float)
    d = overlaps(x, P)
    if v is not None:
        v = np.asarray(v, dtype=float)
        if v.shape != x.shape:
            raise InputError(f"v: expected velocities of the shape of x {x.shape}, got {v.shape}")
    dd = np.zeros_like(d) if v is None else v[..., :-1] - v[..., 1:]
    idx = np.arange(d.shape[-1]) if contacts is None else np.asarray(contacts, dtype=np.int64).reshape(-1)
    rows = int(np.prod(d.shape[:-1], dtype=np.int64))        # explicit: a chain of one bead has no contact
    D = np.ascontiguousarray(d.reshape(rows, d.shape[-1])[:, idx])
    DD = np.ascontiguousarray(dd.reshape(rows, dd.shape[-1])[:, idx])
    out = np.empty_like(D)
    _forces_rows(D, DD, P, np.ascontiguousarray(idx, dtype=np.int64), out)
    shape = d.shape[:-1] + ((idx.shape[0],) if contacts is None or np.ndim(contacts) else ())
    return out.reshape(shape)


def forces_at(d: np.ndarray, P: KernelParams, contacts: np.ndarray) -> np.ndarray:
    """Forces (N) of the bead–bead ``contacts`` (0-based) at rest rates, at their overlaps ``d`` (m; shape
    ``(n, len(contacts))``): :func:`forces` from the overlaps."""
    D = np.ascontiguousarray(d, dtype=float)
    out = np.empty_like(D)
    _forces_rows(D, np.zeros_like(D), P, np.ascontiguousarray(contacts, dtype=np.int64), out)
    return out


def net_forces(x: np.ndarray, P: KernelParams) -> np.ndarray:
    """Net force on each bead (N) for displacements ``x`` (m) and zero velocities."""
    M = P.inv_mass.shape[0]
    y = np.zeros(2 * M)
    y[0::2] = x
    out = np.empty(2 * M)
    rhs(y, out, P)
    return out[1::2] / P.inv_mass


@_jit
def contact_potential(P, c, d):
    """Elastic energy (J) stored in contact row ``c`` (a bead–bead contact, or :func:`wall_row`) at
    overlap ``d`` (m)."""
    return contacts.potential(P.kinds, P.law[c], P.par, c, d)


@_jit_inline
def contact_overlap(P, c, x_left, x_right):
    """Overlap (m) of bead–bead contact ``c`` whose beads are displaced by ``x_left`` and ``x_right`` (m):
    ``δ_c = δ0_c + x_c − x_(c+1)`` (the arithmetic of :func:`overlaps`)."""
    return P.delta0[c] + x_left - x_right


@_jit_inline
def wall_overlap(P, s, x):
    """Overlap (m) of the wall contact ``s`` (0 left, 1 right) when its end bead is displaced by ``x`` (m)."""
    if s == 0:
        return P.wall_delta0[0] - x
    return P.wall_delta0[1] + x


@_jit_inline
def wall_force(P, s, x, v):
    """Compressive force (N) of the wall ``s`` (0 left, 1 right; it must exist) on its end bead, displaced by
    ``x`` (m) and moving at ``v`` (m s-1): its overlap :func:`wall_overlap`, its overlap rate ``−v`` on the
    left and ``v`` on the right. The wall's term of :func:`rhs`."""
    return contact_force(P, wall_row(P, s), wall_overlap(P, s, x), -v if s == 0 else v)


@_jit
def wall_forces(x, v, P, s):
    """:func:`wall_force` of the wall ``s`` over states: ``x`` (m) and ``v`` (m s-1) one value per state
    (zeros without that wall)."""
    out = np.zeros(x.shape[0])
    if P.wall[s] != 0:
        for r in range(x.shape[0]):
            out[r] = wall_force(P, s, x[r], v[r])
    return out


@_jit_inline
def kinetic_energy(P, i, v):
    """Kinetic energy (J) of bead ``i`` at velocity ``v`` (m s-1)."""
    return 0.5 * v * v / P.inv_mass[i]


@_jit_inline
def contact_energy(P, c, x_left, x_right):
    """Elastic energy (J) of bead–bead contact ``c`` above its static state (:func:`contact_overlap`)."""
    return contact_potential(P, c, contact_overlap(P, c, x_left, x_right)) - contact_potential(P, c, P.delta0[c])


@_jit_inline
def end_energy(e, P, x_first, x_last):
    """``e`` (J) plus the walls' elastic energy above their static state and the work of the external
    forces, the end beads displaced by ``x_first`` and ``x_last`` (m): the last terms of :func:`energy`."""
    M = P.inv_mass.shape[0]
    if P.wall[0] != 0:
        e += contact_potential(P, M - 1, wall_overlap(P, 0, x_first)) - contact_potential(P, M - 1, P.wall_delta0[0])
    if P.wall[1] != 0:
        e += contact_potential(P, M, wall_overlap(P, 1, x_last)) - contact_potential(P, M, P.wall_delta0[1])
    e -= P.external[0] * x_first + P.external[1] * x_last
    return e


@_jit
def energy(y, P):
    """Mechanical energy (J) above the static state.

    ``Σ ½ m v² + Σ_c [U(δ_c) − U(δ0_c)] + walls − Σ F_ext x``: zero for the chain at
    rest in its static configuration, conserved by elastic dynamics. Summed in this order
    (the beads' kinetic energies, then the contacts, then the ends) from the terms
    :func:`kinetic_energy`, :func:`contact_energy` and :func:`end_energy`, which an integration
    over a window of the chain sums in the same order to get the same number.
    """
    M = P.inv_mass.shape[0]
    # the terms first, each on its own (a loop that vectorises: the divisions and square roots of the
    # potentials several at a time), then their sum in this order, one after the other
    terms = np.empty(max(2 * M - 1, 0))
    for i in range(M):
        terms[i] = kinetic_energy(P, i, y[2 * i + 1])
    for c in range(M - 1):
        terms[M + c] = contact_energy(P, c, y[2 * c], y[2 * c + 2])
    e = 0.0
    for j in range(2 * M - 1):
        e += terms[j]
    return end_energy(e, P, y[0], y[2 * M - 2])


@_jit
def dissipated_power(y, P):
    """Power (W) the contact laws and the background damping dissipate at the state ``y``.

    Zero for elastic laws without background damping. ``dE/dt = −dissipated_power``:
    integrated along a run it closes the energy balance.
    """
    M = P.inv_mass.shape[0]
    return window_power(y, P, 0, M, 0, M - 1)


@_jit
def window_power(y, P, lo, hi, c_lo, c_hi, off=0):
    """:func:`dissipated_power` of the contacts ``c_lo .. c_hi−1`` and the beads ``lo .. hi−1`` (W).

    ``y`` holds the beads from ``off`` on (:func:`rhs_window`). The walls count when bead 1 or
    bead M is among the beads; the background damping of bead ``i`` dissipates ``η_i v_i²``.
    """
    M = P.inv_mass.shape[0]
    w = 0.0
    for c in range(c_lo, c_hi):
        j = 2 * (c - off)
        d = P.delta0[c] + y[j] - y[j + 2]
        w += contacts.power(P.kinds, P.law[c], P.par, c, d, y[j + 1] - y[j + 3])
    for i in range(lo, hi):
        v = y[2 * (i - off) + 1]
        w += P.drag[i] * v * v
    if lo == 0 and hi > 0 and P.wall[0] != 0:      # (bead 1 in the window: off = 0)
        w += contacts.power(P.kinds, P.law[M - 1], P.par, M - 1, P.wall_delta0[0] - y[0], -y[1])
    if hi == M and lo < M and P.wall[1] != 0:
        j = 2 * (M - 1 - off)
        w += contacts.power(P.kinds, P.law[M], P.par, M, P.wall_delta0[1] + y[j], y[j + 1])
    return w


@_jit
def energy_series(Y, P):
    """:func:`energy` of each row of ``Y`` (shape ``(n_times, 2M)``)."""
    out = np.empty(Y.shape[0])
    for j in range(Y.shape[0]):
        out[j] = energy(Y[j], P)
    return out


@_jit
def energy_change(e):
    """Largest relative change ``max |e_i − e_0| / |e_0|`` of the energy series ``e`` (J), over its finite
    entries (``e_0`` the first of them; relative to 1 J when it is zero); nan when none is finite.

    :attr:`chainode.Trajectory.energy_error` (every solve checks it), in one compiled pass: the same
    number as the numpy expression, without its temporary arrays.
    """
    n = e.shape[0]
    i = 0
    while i < n and not math.isfinite(e[i]):
        i += 1
    if i == n:
        return math.nan
    e0 = e[i]
    largest = 0.0
    for j in range(i, n):
        if math.isfinite(e[j]):
            d = abs(e[j] - e0)
            if d > largest:
                largest = d
    return largest / (abs(e0) if e0 != 0 else 1.0)


def state_size(P: KernelParams) -> int:
    """Length of the integrated state: ``2M``, plus one for the dissipated work if some law dissipates."""
    return 2 * P.inv_mass.shape[0] + (1 if P.dissipative else 0)


def work_state(y0: np.ndarray, P: KernelParams) -> np.ndarray:
    """The initial state ``y0`` (2M,) with the dissipated work (0 J) appended when the chain dissipates.

    Every backend integrates this state, so the work dissipated is integrated with the
    solution, to the solver's own tolerance, and the energy balance
    ``E(t) + W(t) = E(t0)`` checks each run (:attr:`chainode.Trajectory.energy_error`).
    The Jacobian leaves out the row of the work (it depends on every bead; nothing
    depends on it, so Newton iterations converge without it).
    """
    y0 = np.asarray(y0, dtype=float)
    return np.append(y0, 0.0) if P.dissipative and y0.shape[0] == 2 * P.inv_mass.shape[0] else y0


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
        Storage of the returned Jacobian (band storage with :func:`bands` ``(P)``).
    """
    n = state_size(P)
    lband, uband = bands(P)

    def f(t, y):
        counter.nrhs += 1
        out = np.empty(n)
        rhs(y, out, P)
        return out

    def jac_banded(t, y):
        counter.njac += 1
        out = np.zeros((lband + uband + 1, n))
        jacobian_banded(y, out, P)
        return out

    if jac == "banded":
        return f, jac_banded
    if jac == "dense":
        return f, lambda t, y: banded_to_dense(jac_banded(t, y), lband, uband)
    if jac == "sparse":
        from scipy.sparse import dia_matrix

        offsets = np.arange(uband, -lband - 1, -1)

        def jac_sparse(t, y):
            b = jac_banded(t, y)
            return dia_matrix((b, offsets), shape=(n, n)).tocsc()

        return f, jac_sparse
    raise ValueError(f"jac: expected 'banded', 'dense' or 'sparse', got {jac!r}")
