"""The embedded-sensor force: the mean of the two contact forces on a bead.

Piezoelectric sensors embedded in a bead (Job et al. 2005; Daraio et al. 2005) measure
the mean of the compressive forces on its two faces, ``(f_{i-1} + f_i) / 2``. At the
ends of the chain a face touches a wall, a piston (the constant external force) or
nothing; its force is then whatever pushes on it there, obtained from the bead's
equation of motion so that walls, external forces and any contact law enter through
:mod:`chainode.kernel` alone:

    left face of bead 1  = m_1 a_1 + f_1
    right face of bead M = f_{M-1} − m_M a_M

(zero on a free face). Every quantity here is computed from full states
``y = [x_1, v_1, ...]`` through :func:`chainode.kernel.rhs` and
:func:`chainode.kernel.forces`: there is no second copy of the force law.
"""

from __future__ import annotations

import numpy as np

from . import kernel

__all__ = ["accelerations", "face_forces", "sensor_force"]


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
    if M == 1:
        left[:, 0] = m[0] * a[:, 0]
    else:
        left[:, 0] = m[0] * a[:, 0] + f[:, 0]
        right[:, -1] = f[:, -1] - m[-1] * a[:, -1]
    for arr in (left, right):  # roundoff of m a + f on a free face is not a force
        arr[np.abs(arr) < 1e-13 * (np.abs(f).max(initial=0.0) + 1e-300)] = 0.0
    return (left[0], right[0]) if one else (left, right)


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
