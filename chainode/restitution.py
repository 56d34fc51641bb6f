"""Closed forms of the two-body coefficient of restitution under dissipative contacts.

Two beads of reduced mass ``μ = m1 m2/(m1 + m2)`` meet at speed ``v``; their overlap obeys

    μ δ̈ = −k δ^p − c δ^q δ̇,    δ(0) = 0,  δ̇(0) = v,

and the coefficient of restitution is ``e = −δ̇_out / v``. Scaling ``δ = x0 ξ``, ``t = T s``
with ``T = (k v^(p−1)/μ)^(−1/(p+1))`` and ``x0 = v T`` leaves one number,

    ξ'' = −ξ^p − g ξ^q ξ',   g = (c/μ) (k/μ)^(−(q+1)/(p+1)) v^((2q−p+1)/(p+1))

(:func:`dimensionless_damping`), so ``e`` depends on the impact only through ``g``.

- Viscoelastic Hertz (Kuwabara & Kono 1987; Brilliantov et al. 1996): ``p = 3/2``, ``q = 1/2``,
  ``c = (3/2) A k``; then ``g = ε = (3/2) A (k/μ)^(2/5) v^(1/5)`` (:func:`viscoelastic_epsilon`) and
  ``e = 1 − C1 ε + C2 ε² ∓ …`` with ``C1 = 1.15344``, ``C2 = 0.79826`` (Schwager & Pöschel,
  PRE 57, 650 (1998); Ramírez et al., PRE 60, 4465 (1999)): :func:`restitution_series`.
- Linear dashpot on a linear spring (``p = 1``, ``q = 0``): a damped oscillator with damping
  ratio ``ζ = c / (2 √(k μ))`` (``g = 2ζ``); ``e = exp(−π ζ/√(1−ζ²))`` while the force may pull,
  and ``e = exp(−ζ (π − atan2(2ζ√(1−ζ²), 1−2ζ²))/√(1−ζ²))`` when the total force is clipped at
  zero and the contact ends as the force vanishes (:func:`dashpot_restitution`).
- Any ``p``, ``q``: :func:`dimensionless_restitution` integrates the reduced equation
  (scipy DOP853 at rtol 1e-12, contact end located as an event), a reference independent of
  chainode's solvers; :func:`damping_for_restitution` inverts it (a constant calibrated to a
  measured restitution at one impact speed).
- Clipping the total force at zero ends the contact early, at ``ξ_c = g^(1/(p−q))``, and spares
  the work the pulling force would have done there: ``e`` rises by
  ``Δe ≈ ξ_c^(p+1) (1/(q+1) − 1/(p+1))`` (:func:`clipping_gain`), ``(4/15) ε^(5/2)`` for the
  viscoelastic law (order 5/2, between the series' second and third terms) and ``2ζ²`` for the
  linear dashpot (second order).

Examples
--------
>>> import chainode as cn
>>> round(cn.restitution_series(0.1), 6)
0.892639
>>> round(cn.dimensionless_restitution(0.1, clipped=False), 4)
0.8921
>>> round(cn.dashpot_restitution(0.1), 6)
0.729248
"""

from __future__ import annotations

import math

import numpy as np

from ._validate import finite_scalar
from .errors import InputError

__all__ = [
    "RESTITUTION_C1", "RESTITUTION_C2", "viscoelastic_epsilon", "restitution_series", "dimensionless_damping",
    "damping_ratio", "dashpot_restitution", "dimensionless_restitution", "clipping_gain", "damping_for_restitution",
]

#: First coefficient of the viscoelastic restitution series (Schwager & Pöschel 1998).
RESTITUTION_C1 = 1.15344
#: Second coefficient of the viscoelastic restitution series (Ramírez et al. 1999).
RESTITUTION_C2 = 0.79826


def viscoelastic_epsilon(damping_time: float, k: float, reduced_mass: float, impact_velocity: float) -> float:
    """The small parameter ``ε = (3/2) A (k/μ)^(2/5) v^(1/5)`` of the viscoelastic Hertz law.

    Parameters
    ----------
    damping_time : float
        The material time constant ``A``, in s (>= 0): ``F = k (δ^(3/2) + (3/2) A δ^(1/2) δ̇)``.
    k : float
        Hertz contact constant, in N m-1.5 (> 0).
    reduced_mass : float
        ``μ = m1 m2/(m1 + m2)``, in kg (> 0; the bead's mass against a wall).
    impact_velocity : float
        Approach speed, in m s-1 (> 0).

    Examples
    --------
    >>> import chainode as cn
    >>> f"{cn.viscoelastic_epsilon(1e-7, 6.651e9, 2.091e-3 / 2, 0.2):.4f}"
    '0.0144'
    """
    A = finite_scalar("damping_time", damping_time, nonnegative=True, unit="s")
    k = finite_scalar("k", k, positive=True, unit="N m-1.5")
    mu = finite_scalar("reduced_mass", reduced_mass, positive=True, unit="kg")
    v = finite_scalar("impact_velocity", impact_velocity, positive=True, unit="m s-1")
    return 1.5 * A * (k / mu) ** 0.4 * v**0.2


def restitution_series(epsilon: float, order: int = 2) -> float:
    """The viscoelastic restitution ``e ≈ 1 − C1 ε + C2 ε²`` truncated after ``order`` (1 or 2).

    Valid for small ``ε`` (:func:`viscoelastic_epsilon`); the error of the second-order
    series is ``O(ε³)`` (about ``0.45 ε³`` without clipping, measured in the tests).

    Examples
    --------
    >>> import chainode as cn
    >>> cn.restitution_series(0.0)
    1.0
    >>> round(cn.restitution_series(0.05, order=1), 6)
    0.942328
    """
    eps = finite_scalar("epsilon", epsilon, nonnegative=True)
    if order not in (1, 2) or isinstance(order, bool):
        raise InputError(f"order: the series is known to order 1 or 2 here, got {order!r}")
    e = 1.0 - RESTITUTION_C1 * eps
    if order == 2:
        e += RESTITUTION_C2 * eps * eps
    return e


def dimensionless_damping(c: float, k: float, reduced_mass: float, impact_velocity: float, *,
                          p: float = 1.5, q: float = 0.5) -> float:
    """The one number ``g`` that sets the restitution of ``μ δ̈ = −k δ^p − c δ^q δ̇``.

    ``g = (c/μ) (k/μ)^(−(q+1)/(p+1)) v^((2q−p+1)/(p+1))``; ``g = 2ζ`` for ``p = 1, q = 0``
    and ``g = ε`` for the viscoelastic Hertz law (``c = (3/2) A k``).

    Parameters
    ----------
    c : float
        Damping constant, in N s m-(q+1) (>= 0).
    k : float
        Contact constant, in N m-p (> 0).
    reduced_mass : float
        In kg (> 0).
    impact_velocity : float
        In m s-1 (> 0).
    p, q : float
        Exponents of the elastic force (``p >= 1``) and of the overlap in the damping (``q >= 0``).

    Examples
    --------
    >>> import chainode as cn
    >>> round(cn.dimensionless_damping(0.2, 1.0, 1.0, 3.0, p=1.0, q=0.0), 12)
    0.2
    """
    c = finite_scalar("c", c, nonnegative=True)
    k = finite_scalar("k", k, positive=True)
    mu = finite_scalar("reduced_mass", reduced_mass, positive=True, unit="kg")
    v = finite_scalar("impact_velocity", impact_velocity, positive=True, unit="m s-1")
    p, q = _exponents(p, q)
    return c / mu * (k / mu) ** (-(q + 1.0) / (p + 1.0)) * v ** ((2.0 * q - p + 1.0) / (p + 1.0))


def damping_ratio(c: float, k: float, reduced_mass: float) -> float:
    """``ζ = c / (2 √(k μ))`` of a linear spring ``k`` (N m-1) with a dashpot ``c`` (N s m-1).

    Examples
    --------
    >>> import chainode as cn
    >>> cn.damping_ratio(2.0, 1.0, 1.0)
    1.0
    """
    c = finite_scalar("c", c, nonnegative=True, unit="N s m-1")
    k = finite_scalar("k", k, positive=True, unit="N m-1")
    mu = finite_scalar("reduced_mass", reduced_mass, positive=True, unit="kg")
    return c / (2.0 * math.sqrt(k * mu))


def dashpot_restitution(zeta: float, *, clipped: bool = False) -> float:
    """Exact restitution of a linear spring with a linear dashpot (``p = 1``), damping ratio ``ζ``.

    Parameters
    ----------
    zeta : float
        ``ζ = c / (2 √(k μ))`` (>= 0; :func:`damping_ratio`).
    clipped : bool
        False: the force ``k δ + c δ̇`` may pull and the contact ends at ``δ = 0``:
        ``e = exp(−π ζ/√(1−ζ²))``, and 0 for ``ζ >= 1`` (the overdamped overlap never
        returns to zero). True: the force is clipped at zero and the contact ends when it
        vanishes, while ``δ > 0``: ``e = exp(−ζ θ/√(1−ζ²))`` with
        ``θ = π − atan2(2ζ√(1−ζ²), 1−2ζ²)``, continued through ``ζ = 1`` (``e = e^−2``) into
        the overdamped range as ``exp(−ζ atanh(2ζ√(ζ²−1)/(2ζ²−1))/√(ζ²−1))``. The two agree
        to first order in ``ζ``; clipping raises ``e`` by about ``2ζ² e``.

    Examples
    --------
    >>> import chainode as cn
    >>> round(cn.dashpot_restitution(0.5), 6)
    0.163034
    >>> round(cn.dashpot_restitution(1.0, clipped=True), 6) == round(__import__("math").exp(-2), 6)
    True
    """
    z = finite_scalar("zeta", zeta, nonnegative=True)
    if not isinstance(clipped, (bool, np.bool_)):
        raise InputError(f"clipped: expected True or False, got {clipped!r}")
    if z == 0.0:
        return 1.0
    if not clipped:
        return math.exp(-math.pi * z / math.sqrt(1.0 - z * z)) if z < 1.0 else 0.0
    if z < 1.0:
        s = math.sqrt(1.0 - z * z)
        theta = math.pi - math.atan2(2.0 * z * s, 1.0 - 2.0 * z * z)
        return math.exp(-z * theta / s)
    if z == 1.0:
        return math.exp(-2.0)
    r = math.sqrt(z * z - 1.0)
    return math.exp(-z * math.atanh(2.0 * z * r / (2.0 * z * z - 1.0)) / r)


def dimensionless_restitution(g: float, *, p: float = 1.5, q: float = 0.5, clipped: bool = True,
                              rtol: float = 1e-12) -> float:
    """Restitution of ``ξ'' = −ξ^p − g ξ^q ξ'`` (``ξ(0) = 0``, ``ξ'(0) = 1``), integrated.

    The reference for every damping law of the form ``c δ^q δ̇``; with the defaults, the
    viscoelastic Hertz law at ``g = ε``. Computed with scipy's DOP853 at ``rtol`` (absolute
    tolerance ``rtol`` too: ξ and ξ' are of order one), the end of contact located as an event.

    Parameters
    ----------
    g : float
        Dimensionless damping (>= 0; :func:`dimensionless_damping`).
    p, q : float
        Exponents (``p >= 1``, ``q >= 0``).
    clipped : bool
        True: the contact ends when the total force ``ξ^p + g ξ^q ξ'`` vanishes (it never
        pulls) or ``ξ`` returns to zero, whichever comes first. False: it ends when ``ξ``
        returns to zero; 0 if it does not within a hundred elastic contact times (an
        overdamped contact that sticks).
    rtol : float
        Tolerance of the integration (in (1e-14, 1e-3]).

    Examples
    --------
    >>> import chainode as cn
    >>> round(cn.dimensionless_restitution(0.0), 8)
    1.0
    >>> import math
    >>> abs(cn.dimensionless_restitution(0.4, p=1.0, q=0.0, clipped=False) - cn.dashpot_restitution(0.2)) < 1e-9
    True
    """
    from scipy.integrate import solve_ivp

    g = finite_scalar("g", g, nonnegative=True)
    p, q = _exponents(p, q)
    if not isinstance(clipped, (bool, np.bool_)):
        raise InputError(f"clipped: expected True or False, got {clipped!r}")
    rtol = finite_scalar("rtol", rtol, positive=True)
    if not 1e-14 <= rtol <= 1e-3:
        raise InputError(f"rtol: expected a tolerance in [1e-14, 1e-3], got {rtol!r}")

    def f(s, y):
        xi = max(y[0], 0.0)
        return [y[1], -(xi**p) - g * xi**q * y[1]]

    def apart(s, y):
        return y[0]

    def unloaded(s, y):                     # the force divided by ξ^q: smooth at ξ → 0
        return max(y[0], 0.0) ** (p - q) + g * y[1]

    events = [apart, unloaded] if clipped else [apart]
    for ev in events:
        ev.terminal = True
        ev.direction = -1
    # one elastic contact time in reduced units is below 4 for p in [1, 3]: start the event
    # search after a small fraction of it (the event function starts at its zero when g = 0)
    s0 = 1e-6
    y0 = [s0, 1.0 - g * (s0 ** (q + 1.0)) / (q + 1.0)]     # the exact start to O(s0^(p+1))
    sol = solve_ivp(f, (s0, 400.0), y0, method="DOP853", rtol=rtol, atol=rtol, events=events,
                    dense_output=False)
    if not sol.success:  # pragma: no cover - DOP853 does not fail on this smooth problem
        raise RuntimeError(f"dimensionless_restitution: the integration failed: {sol.message}")
    ends = [(t[0], y[0][1]) for t, y in zip(sol.t_events, sol.y_events) if t.size]
    if not ends:
        return 0.0
    return float(max(-min(ends)[1], 0.0))


def clipping_gain(g: float, *, p: float = 1.5, q: float = 0.5) -> float:
    """Leading rise of the restitution when the total force is clipped at zero (``p > q``).

    ``Δe ≈ ξ_c^(p+1) (1/(q+1) − 1/(p+1))`` with ``ξ_c = g^(1/(p−q))``: the energy the pulling
    part of the force would have taken out between the clipping point and ``ξ = 0`` (velocity
    ≈ 1 there). Viscoelastic Hertz: ``(4/15) ε^(5/2)``; linear dashpot: ``2ζ²``.

    Examples
    --------
    >>> import chainode as cn
    >>> round(cn.clipping_gain(0.01) / 0.01**2.5, 6)
    0.266667
    """
    g = finite_scalar("g", g, nonnegative=True)
    p, q = _exponents(p, q)
    if not p > q:
        raise InputError(f"q: the clipping point exists only for q < p, got q = {q!r} and p = {p!r}")
    xc = g ** (1.0 / (p - q))
    return xc ** (p + 1.0) * (1.0 / (q + 1.0) - 1.0 / (p + 1.0))


def damping_for_restitution(restitution: float, k: float, reduced_mass: float, impact_velocity: float, *,
                            p: float = 1.5, q: float = 0.5, clipped: bool = True) -> float:
    """The damping constant ``c`` of ``c δ^q δ̇`` that gives ``restitution`` at ``impact_velocity``.

    Inverts :func:`dimensionless_restitution` (Brent's method on ``g``; ``e`` falls
    monotonically with ``g``) and converts ``g`` back with :func:`dimensionless_damping`.

    Parameters
    ----------
    restitution : float
        Target coefficient of restitution, in (0, 1].
    k : float
        Contact constant, in N m-p.
    reduced_mass : float
        In kg.
    impact_velocity : float
        The speed at which ``restitution`` was measured, in m s-1.
    p, q : float
        Exponents of the law; ``p = 1.5, q = 0.5`` is the viscoelastic Hertz law
        (``c = (3/2) A k``), ``q = 0`` a linear dashpot, ``q = p`` Hunt–Crossley.
    clipped : bool
        Whether the force is clipped at zero (chainode's contacts never pull: True).

    Returns
    -------
    float
        ``c`` in N s m-(q+1).

    Examples
    --------
    >>> import chainode as cn
    >>> c = cn.damping_for_restitution(0.9, 1.0, 1.0, 1.0, p=1.0, q=0.0, clipped=False)
    >>> round(cn.dashpot_restitution(cn.damping_ratio(c, 1.0, 1.0)), 10)
    0.9
    """
    from scipy.optimize import brentq

    e = finite_scalar("restitution", restitution)
    if not 0.0 < e <= 1.0:
        raise InputError(f"restitution: expected a coefficient of restitution in (0, 1], got {e!r}")
    k = finite_scalar("k", k, positive=True)
    mu = finite_scalar("reduced_mass", reduced_mass, positive=True, unit="kg")
    v = finite_scalar("impact_velocity", impact_velocity, positive=True, unit="m s-1")
    p, q = _exponents(p, q)
    if e == 1.0:
        return 0.0
    hi = 1.0
    while dimensionless_restitution(hi, p=p, q=q, clipped=clipped) > e:
        hi *= 4.0
        if hi > 1e6:
            raise InputError(f"restitution: {e!r} is below what this law reaches (p = {p}, q = {q}, "
                             f"clipped = {clipped}); give a larger value")
    g = brentq(lambda x: dimensionless_restitution(x, p=p, q=q, clipped=clipped) - e, 0.0, hi, xtol=1e-14,
               rtol=1e-12)
    unit_c = dimensionless_damping(1.0, k, mu, v, p=p, q=q)
    return g / unit_c


def _exponents(p, q) -> tuple[float, float]:
    p = finite_scalar("p", p)
    if p < 1.0:
        raise InputError(f"p: the elastic exponent must be >= 1 here (Hertz: 1.5), got {p!r}")
    q = finite_scalar("q", q, nonnegative=True)
    return p, q
