"""The embedded-sensor force: the mean of the two contact forces on a bead.

Piezoelectric sensors embedded in a bead (Job et al. 2005; Daraio et al. 2005) measure
the mean of the compressive forces on its two faces, ``(f_{i-1} + f_i) / 2``. At the
ends of the chain a face touches a wall, a piston (the constant external force) or
nothing; its force is then whatever pushes on it there, obtained from the bead's
equation of motion so that walls, external forces and any contact law enter through
:mod:`chainode.kernel` alone:

    left face of bead 1  = m_1 a_1 + f_1
    right face of bead M = f_{M-1} − m_M a_M

(zero on a free face). A chain of one bead has both ends on that bead: its right face carries
the right wall's contact force less the external force on that end, and its left face follows from
its equation of motion, ``m a + f_right``. Every quantity here is computed from full states
``y = [x_1, v_1, ...]`` through :func:`chainode.kernel.rhs` and
:func:`chainode.kernel.forces`: there is no second copy of the force law.
"""

from __future__ import annotations

import numpy as np

from . import kernel

__all__ = ["accelerations", "face_forces", "sensor_force", "recorded_sensor_force"]


def accelerations(Y: np.ndarray, P: kernel.KernelParams) -> np.ndarray:
    """Bead accelerations (m s-2) of states ``Y`` (shape ``(n, 2M)`` or ``(2M,)``, SI)."""
    Y = np.asarray(Y, dtype=float)
    one = Y.ndim == 1
    Y2 = np.ascontiguousarray(Y.reshape(1, -1) if one else Y)
    out = np.empty_like(Y2)
    for r in range(Y2.shape[0]):
        kernel.rhs(Y2[r], out[r], P)
    a = out[:, 1::2]
    return a[0] if one else a


def face_forces(Y: np.ndarray, P: kernel.KernelParams) -> tuple[np.ndarray, np.ndarray]:
    """Compressive forces (N) on the left and right faces of every bead.

    Parameters
    ----------
    Y : ndarray, shape (n, 2M) or (2M,)
        Interleaved states, in SI units.
    P : KernelParams
        The chain (:meth:`chainode.Scene.kernel_params`).

    Returns
    -------
    left, right : ndarray, shape (n, M) or (M,)
        ``left[..., i]`` is the force on the face of bead ``i`` towards bead ``i − 1``,
        ``right[..., i]`` that towards bead ``i + 1``; see the module docs for the ends.
    """
    Y = np.asarray(Y, dtype=float)
    one = Y.ndim == 1
    Y2 = Y.reshape(1, -1) if one else Y
    X = Y2[:, 0::2]
    M = X.shape[1]
    f = kernel.forces(X, P)
    m = 1.0 / P.inv_mass
    a = accelerations(Y2, P)
    left = np.zeros_like(X)
    right = np.zeros_like(X)
    left[:, 1:] = f
    right[:, :-1] = f
    if M > 1:
        left[:, 0] = _first_face(m[0], a[:, 0], f[:, 0])
        right[:, -1] = _last_face(f[:, -1], m[-1], a[:, -1])
    else:
        right[:, 0] = _single_right_face(Y2[:, 0], Y2[:, 1], P)
        left[:, 0] = _first_face(m[0], a[:, 0], right[:, 0])
    _zero_roundoff((left, right), np.abs(f).max(initial=0.0) if M > 1 else np.abs(right).max(initial=0.0))
    return (left[0], right[0]) if one else (left, right)


def _first_face(m: float, a: np.ndarray, f: np.ndarray) -> np.ndarray:
    """Force (N) on the left face of bead 1: ``m a + f``, ``f`` the force on its right face (``f_1``; on a
    single bead, :func:`_single_right_face`)."""
    return m * a + f


def _single_right_face(x: np.ndarray, v: np.ndarray, P: kernel.KernelParams) -> np.ndarray:
    """Force (N) on the right face of the only bead of a chain, displaced by ``x`` (m) and moving at ``v``
    (m s-1): what pushes on it there, the right wall's contact force less the external force on that end
    (:func:`chainode.kernel.rhs` adds ``external[1]`` to the last bead's force). Its left face then follows
    from the equation of motion, as bead 1's of a longer chain does."""
    x = np.ascontiguousarray(x, dtype=float)
    v = np.ascontiguousarray(v, dtype=float)
    return kernel.wall_forces(x, v, P, 1) - P.external[1]


def _last_face(f: np.ndarray, m: float, a: np.ndarray) -> np.ndarray:
    """Force (N) on the right face of bead M: ``f_(M−1) − m a``."""
    return f - m * a


def _zero_roundoff(faces: tuple, f_max: float) -> None:
    """Set to zero (in place) the face forces below ``1e-13`` of the largest contact force ``f_max`` (N):
    the roundoff of ``m a + f`` on a free face is not a force."""
    for arr in faces:
        arr[np.abs(arr) < 1e-13 * (f_max + 1e-300)] = 0.0


def recorded_sensor_force(beads: np.ndarray, n_beads: int, f_before: np.ndarray, f_after: np.ndarray,
                          a_first: np.ndarray | None, a_last: np.ndarray | None, f_max: float,
                          P: kernel.KernelParams, single: tuple[np.ndarray, np.ndarray] | None = None) -> np.ndarray:
    """:func:`sensor_force` of some beads only, from the forces of their own contacts.

    Parameters
    ----------
    beads : ndarray of int
        0-based beads of a chain of ``n_beads`` beads.
    f_before, f_after : ndarray, shape (n, len(beads))
        Forces (N) of the contacts before and after each bead (any value where there is none).
    a_first, a_last : ndarray, shape (n,), or None
        Accelerations (m s-2) of bead 1 and bead M, where they are among ``beads``.
    f_max : float
        The largest contact force of the chain over these states (N), the scale of the roundoff.
    P : KernelParams
    single : (ndarray, ndarray), optional
        For a chain of one bead: its displacements (m) and velocities (m s-1) in these states, from
        which the force on its right face is found (:func:`_single_right_face`).

    Returns
    -------
    ndarray, shape (n, len(beads))
        The same numbers as :func:`sensor_force` of the whole states at these beads.
    """
    M = n_beads
    left = np.where(beads >= 1, f_before, 0.0)
    right = np.where(beads <= M - 2, f_after, 0.0)
    m = 1.0 / P.inv_mass
    if M > 1:
        for q in np.flatnonzero(beads == 0):
            left[:, q] = _first_face(m[0], a_first, f_after[:, q])
        for q in np.flatnonzero(beads == M - 1):
            right[:, q] = _last_face(f_before[:, q], m[-1], a_last)
    elif beads.size:
        if single is None:
            raise ValueError("recorded_sensor_force: a chain of one bead needs single=(x, v), its states")
        right[:, 0] = _single_right_face(single[0], single[1], P)
        left[:, 0] = _first_face(m[0], a_first, right[:, 0])
        f_max = float(np.abs(right).max(initial=0.0))     # a single bead: the force on its right face
    _zero_roundoff((left, right), f_max)
    return 0.5 * (left + right)


def sensor_force(Y: np.ndarray, P: kernel.KernelParams) -> np.ndarray:
    """The embedded-sensor force (N) of every bead: the mean of its two face forces.

    Parameters
    ----------
    Y : ndarray, shape (n, 2M) or (2M,)
        Interleaved states, in SI units.
    P : KernelParams

    Returns
    -------
    ndarray, shape (n, M) or (M,)

    Examples
    --------
    >>> import numpy as np
    >>> import chainode as cn
    >>> from chainode.sensor import sensor_force
    >>> chain = cn.Chain.uniform(3, radius=4e-3)
    >>> P = chain.kernel_params()
    >>> y = np.zeros(6); y[0] = 1e-6                      # bead 1 pressed 1 µm into bead 2
    >>> F = sensor_force(y, P)
    >>> f = P.k[0] * 1e-6 ** 1.5
    >>> np.allclose(F, [f / 2, f / 2, 0.0])
    True
    """
    left, right = face_forces(Y, P)
    return 0.5 * (left + right)
