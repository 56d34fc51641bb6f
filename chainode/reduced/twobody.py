"""The exact head-on collision of two bodies under ``f = k δ^p``, as one universal curve per ``p``.

With ``δ = δ_max u`` and ``t = (δ_max / w) s`` (``w`` the approach speed,
``δ_max = ((p+1) μ w² / (2k))^(1/(p+1))``) the relative motion ``μ δ̈ = −k δ^p`` becomes

    u'' = −((p+1)/2) u^p,   u(0) = 0,   u'(0) = 1,

the same for every mass, constant and speed. ``u`` rises to 1 at
``s_h = √π Γ(1+a) / Γ(1/2+a)`` (``a = 1/(p+1)``) and falls back symmetrically; the
contact lasts ``2 s_h``. :func:`collision_curve` integrates it once per ``p`` (DOP853,
rtol 1e-13), tabulates ``u`` and ``u'`` with their exact slopes for cubic Hermite
interpolation and caches it; the error of the curve is ~1e-13.
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np

__all__ = ["CollisionCurve", "collision_curve", "half_contact_time"]

#: Samples of the tabulated half collision (cubic Hermite between them: interpolation error ~1e-15).
GRID = 4097


def half_contact_time(p: float) -> float:
    """``s_h = √π Γ(1+a)/Γ(1/2+a)``, ``a = 1/(p+1)``: half the contact time in units of ``δ_max/w``."""
    a = 1.0 / (p + 1.0)
    return math.sqrt(math.pi) * math.gamma(1.0 + a) / math.gamma(0.5 + a)


class CollisionCurve:
    """``u(s)`` and ``u'(s)`` of the universal collision for one exponent ``p``, on ``[0, 2 s_h]``."""

    def __init__(self, p: float) -> None:
        from scipy.integrate import solve_ivp

        self.p = float(p)
        self.s_half = half_contact_time(self.p)
        c = 0.5 * (self.p + 1.0)

        def rhs(_s, y):
            return [y[1], -c * max(y[0], 0.0) ** self.p]

        from scipy.interpolate import CubicHermiteSpline

        grid = np.linspace(0.0, self.s_half, GRID)
        sol = solve_ivp(rhs, (0.0, self.s_half), [0.0, 1.0], method="DOP853", rtol=1e-13, atol=1e-15,
                        t_eval=grid)
        u, du = sol.y
        ddu = -c * np.maximum(u, 0.0) ** self.p
        # cubic Hermite tables of u (slopes u') and of u' (slopes u'' from the equation itself)
        self._u = CubicHermiteSpline(grid, u, du)
        self._du = CubicHermiteSpline(grid, du, ddu)
        self.peak_error = abs(float(u[-1]) - 1.0)     # u(s_h) = 1 exactly

    @property
    def duration(self) -> float:
        """The contact time ``2 s_h`` in units of ``δ_max/w``."""
        return 2.0 * self.s_half

    def __call__(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(u(s), u'(s))`` for ``s`` in ``[0, 2 s_h]`` (clipped to it)."""
        s = np.clip(np.asarray(s, dtype=float), 0.0, self.duration)
        back = s > self.s_half
        q = np.where(back, self.duration - s, s)
        u = self._u(q)
        du = np.where(back, -1.0, 1.0) * self._du(q)
        return u, du


@lru_cache(maxsize=32)
def collision_curve(p: float) -> CollisionCurve:
    """The cached :class:`CollisionCurve` of exponent ``p``."""
    return CollisionCurve(float(p))
