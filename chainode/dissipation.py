"""Dissipative contact laws: viscoelastic Hertz, linear dashpot, Hunt–Crossley.

Each law is one :class:`~chainode.contacts.ContactLaw` (its constants, units, name in
datasets and configs) and one :class:`~chainode.contacts.CompiledLaw` (its formulas),
registered through the contact-law seam: the kernel, the Jacobian (with its velocity
columns), the energy and the dissipated power take them from there. Every law adds a
rate-dependent term ``D(δ, δ̇)`` to the elastic power law and clips the total at zero:

    F = max(k δ^p + D(δ, δ̇), 0)  for δ > 0,   F = 0  for δ <= 0.

- :class:`ViscoelasticHertz`: ``D = A k p δ^(p−1) δ̇`` (``A`` in s; Hertz: ``(3/2) A k δ^(1/2) δ̇``,
  Kuwabara & Kono 1987, Brilliantov et al. 1996); :meth:`ViscoelasticHertz.from_material`
  gives ``A`` from the material's viscosities.
- :class:`Dashpot`: ``D = c δ̇`` (``c`` in N s m-1).
- :class:`HuntCrossley`: ``D = χ k δ^p δ̇`` (``χ`` in s m-1).

Each has ``from_restitution``: the constant that gives a coefficient of restitution at one
impact speed for a pair of beads (:func:`chainode.damping_for_restitution`); a chain takes
one law per contact where contact types need their own constants.

The dissipated power is ``(F − k δ^p) δ̇ >= 0``: the rate term while the force is not
clipped, ``k δ^p |δ̇|`` while it is.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from ._jit import njit
from ._validate import finite_scalar
from .contacts import (
    CompiledLaw,
    ContactLaw,
    K,
    P,
    Parameter,
    power_law_force,
    power_law_potential,
    power_law_stiffness,
)
from .errors import InputError

__all__ = ["ViscoelasticHertz", "Dashpot", "HuntCrossley", "DISSIPATIVE_LAWS", "RateLaw", "RateCompiled"]


# ------------------------------------------------------------------ compiled formulas
@njit
def _rate_coefficient(law, k, p, a, d):
    """The factor ``g(δ)`` of the rate term ``g(δ) δ̇`` of law ``law`` (0 viscoelastic, 1 dashpot, 2 HC)."""
    if law == 0:
        if p == 1.5:
            return 1.5 * a * k * math.sqrt(d)
        return a * k * p * d ** (p - 1.0)
    if law == 1:
        return a
    return a * power_law_force(k, p, d)


@njit
def _rate_coefficient_slope(law, k, p, a, d):
    """``dg/dδ`` (for the Jacobian)."""
    if law == 0:
        if p == 1.5:
            return 0.75 * a * k / math.sqrt(d)
        return a * k * p * (p - 1.0) * d ** (p - 2.0)
    if law == 1:
        return 0.0
    return a * power_law_stiffness(k, p, d)


@njit
def _force(law, k, p, a, d, dd):
    if d < 0.0:
        return 0.0
    f = power_law_force(k, p, d) + _rate_coefficient(law, k, p, a, d) * dd
    return f if f > 0.0 else 0.0


@njit
def _stiffness(law, k, p, a, d, dd):
    if d <= 0.0 or _force(law, k, p, a, d, dd) == 0.0:
        return 0.0
    return power_law_stiffness(k, p, d) + _rate_coefficient_slope(law, k, p, a, d) * dd


@njit
def _damping(law, k, p, a, d, dd):
    if d < 0.0 or _force(law, k, p, a, d, dd) == 0.0:
        return 0.0
    return _rate_coefficient(law, k, p, a, d)


@njit
def _power(law, k, p, a, d, dd):
    if d < 0.0:
        return 0.0
    return (_force(law, k, p, a, d, dd) - power_law_force(k, p, d)) * dd


class RateCompiled(CompiledLaw):
    """The three rate laws, clipped at zero (table columns k, p, the law's constant, the law's code).

    Column 3 holds the law's code (0 viscoelastic ``A``, 1 dashpot
    ``c``, 2 Hunt–Crossley ``χ``), so one compiled class serves every dissipative law and
    a chain mixing them still has a single law type in the kernel.
    """

    dissipative = True

    @staticmethod
    @njit
    def force(par, c, d, dd):
        return _force(int(par[c, 3]), par[c, 0], par[c, 1], par[c, 2], d, dd)

    @staticmethod
    @njit
    def stiffness(par, c, d, dd):
        return _stiffness(int(par[c, 3]), par[c, 0], par[c, 1], par[c, 2], d, dd)

    @staticmethod
    @njit
    def damping(par, c, d, dd):
        return _damping(int(par[c, 3]), par[c, 0], par[c, 1], par[c, 2], d, dd)

    @staticmethod
    @njit
    def potential(par, c, d):
        return power_law_potential(par[c, 0], par[c, 1], d)

    @staticmethod
    @njit
    def power(par, c, d, dd):
        return _power(int(par[c, 3]), par[c, 0], par[c, 1], par[c, 2], d, dd)


# ------------------------------------------------------------------------ user layer
def _constant(name: str, value: Any, unit: str) -> float:
    x = finite_scalar(name, value, unit=unit)
    if x < 0:
        raise InputError(f"{name}: a damping constant must be >= 0 (a negative one feeds energy in), "
                         f"got {x!r} {unit}")
    return x


@dataclass(frozen=True)
class RateLaw(ContactLaw):
    """The common part of the dissipative laws: one damping constant, a rate term ``c δ^q δ̇``.

    Not a law of its own (it has no name and is not registered); subclass it for a new rate
    law and give its constant, ``overlap_power`` and the map to the effective constant ``c``.
    """

    dissipative: ClassVar[bool] = True
    #: The law's code in :class:`RateCompiled` (table column 3).
    _code: ClassVar[int]
    #: Name of the damping constant (the dataclass field).
    constant: ClassVar[str] = ""

    def __post_init__(self) -> None:
        par = next(x for x in self.parameters if x.name == self.constant)
        object.__setattr__(self, self.constant, _constant(self.constant, getattr(self, self.constant), par.unit))

    def compiled(self, p: np.ndarray) -> type[CompiledLaw]:
        return RateCompiled

    def extra_columns(self) -> tuple[float, ...]:
        return (getattr(self, self.constant), float(self._code))

    @classmethod
    def overlap_power(cls, p: float) -> float:
        """The power ``q`` of the overlap in the rate term ``c δ^q δ̇`` (for exponents and calibration)."""
        raise NotImplementedError

    def _effective(self, k: float, p: float) -> float:
        """The constant ``c`` of the rate term ``c δ^q δ̇`` for a contact of constant ``k``."""
        raise NotImplementedError

    @classmethod
    def _from_effective(cls, c: float, k: float, p: float) -> "RateLaw":
        raise NotImplementedError

    def scaling_exponent(self, p: float) -> float:
        """``σ``: the constant must scale as ``λ^σ`` to keep ``X(t; λ v0) = λ^(2/(p+1)) X(λ^((p−1)/(p+1)) t; v0)``."""
        from .similarity import scaling_exponents

        return scaling_exponents(p).damping(self.overlap_power(p))

    def scaled(self, lam: float, p: float) -> "RateLaw":
        """This law with its constant multiplied by ``λ^σ`` (:meth:`scaling_exponent`)."""
        lam = finite_scalar("lam", lam, positive=True)
        return type(self)(**{self.constant: getattr(self, self.constant) * lam ** self.scaling_exponent(p)})

    @classmethod
    def from_restitution(cls, restitution: float, impact_velocity: float, k: float, reduced_mass: float,
                         p: float = 1.5) -> "RateLaw":
        """The law whose two-body collision at ``impact_velocity`` (m s-1) has ``restitution``.

        ``k`` (N m-p), ``p`` and ``reduced_mass`` (kg) are those of the pair (the bead's mass
        against a wall). The force is clipped at zero, as in the chain.
        """
        from .restitution import damping_for_restitution

        q = cls.overlap_power(p)
        c = damping_for_restitution(restitution, k, reduced_mass, impact_velocity, p=p, q=q, clipped=True)
        return cls._from_effective(c, k, p)


@dataclass(frozen=True)
class ViscoelasticHertz(RateLaw):
    """Viscoelastic Hertz contact (Kuwabara & Kono 1987; Brilliantov et al. 1996).

    ``F = max(k δ^p + A k p δ^(p−1) δ̇, 0)`` for ``δ > 0``; for Hertz (p = 1.5)
    ``F = k δ^(3/2) + (3/2) A k δ^(1/2) δ̇``, i.e. ``γ = (3/2) A k``.

    Parameters
    ----------
    damping_time : float
        The material time constant ``A``, in s (>= 0).

    Examples
    --------
    >>> import chainode as cn
    >>> law = cn.ViscoelasticHertz(damping_time=1e-7)
    >>> law.name, law.scaling_exponent(1.5)
    ('viscoelastic', -0.2)
    """

    name: ClassVar[str] = "viscoelastic"
    damping_time: float = 0.0
    constant: ClassVar[str] = "damping_time"
    parameters: ClassVar[tuple[Parameter, ...]] = (K, P, Parameter("damping_time", "s", "viscoelastic time A"))
    _code: ClassVar[int] = 0

    @classmethod
    def overlap_power(cls, p: float) -> float:
        return p - 1.0

    def _effective(self, k: float, p: float) -> float:
        return self.damping_time * k * p

    @classmethod
    def _from_effective(cls, c: float, k: float, p: float) -> "ViscoelasticHertz":
        return cls(damping_time=c / (k * p))

    @classmethod
    def from_material(cls, youngs_modulus: float, poisson_ratio: float, bulk_viscosity: float,
                      shear_viscosity: float) -> "ViscoelasticHertz":
        """``A`` from the material (Brilliantov et al., PRE 53, 5382 (1996)).

        ``A = (1/3) (3η2 − η1)² / (3η2 + 2η1) · (1−ν²)(1−2ν) / (E ν²)``, ``E`` in Pa,
        ``η1`` (bulk) and ``η2`` (shear) viscosities in Pa s.

        Examples
        --------
        >>> import chainode as cn
        >>> law = cn.ViscoelasticHertz.from_material(203e9, 0.3, 1.0, 1.0)
        >>> f"{law.damping_time:.4g}"
        '5.313e-12'
        """
        E = finite_scalar("youngs_modulus", youngs_modulus, positive=True, unit="Pa")
        nu = finite_scalar("poisson_ratio", poisson_ratio)
        if not 0.0 < nu < 0.5:
            raise InputError(f"poisson_ratio: the formula needs 0 < ν < 0.5, got {nu!r}")
        e1 = finite_scalar("bulk_viscosity", bulk_viscosity, nonnegative=True, unit="Pa s")
        e2 = finite_scalar("shear_viscosity", shear_viscosity, nonnegative=True, unit="Pa s")
        if e1 == e2 == 0.0:
            return cls(damping_time=0.0)
        A = (3 * e2 - e1) ** 2 / (3 * (3 * e2 + 2 * e1)) * (1 - nu * nu) * (1 - 2 * nu) / (E * nu * nu)
        return cls(damping_time=A)


@dataclass(frozen=True)
class Dashpot(RateLaw):
    """Power law with a linear dashpot: ``F = max(k δ^p + c δ̇, 0)`` for ``δ > 0``.

    Parameters
    ----------
    c : float
        Dashpot constant, in N s m-1 (>= 0).

    Examples
    --------
    >>> import chainode as cn
    >>> cn.Dashpot(c=2.0).scaling_exponent(1.0), round(cn.Dashpot(c=2.0).scaling_exponent(1.5), 12)
    (0.0, 0.2)
    """

    name: ClassVar[str] = "dashpot"
    c: float = 0.0
    constant: ClassVar[str] = "c"
    parameters: ClassVar[tuple[Parameter, ...]] = (K, P, Parameter("c", "N s m-1", "dashpot constant"))
    _code: ClassVar[int] = 1

    @classmethod
    def overlap_power(cls, p: float) -> float:
        return 0.0

    def _effective(self, k: float, p: float) -> float:
        return self.c

    @classmethod
    def _from_effective(cls, c: float, k: float, p: float) -> "Dashpot":
        return cls(c=c)


@dataclass(frozen=True)
class HuntCrossley(RateLaw):
    """Hunt–Crossley contact: ``F = max(k δ^p (1 + χ δ̇), 0)`` for ``δ > 0``.

    Parameters
    ----------
    chi : float
        Damping factor ``χ``, in s m-1 (>= 0); Lankarani & Nikravesh estimate
        ``χ ≈ 3 (1 − e²)/(4 v)`` for restitution ``e`` at speed ``v``.

    Examples
    --------
    >>> import chainode as cn
    >>> cn.HuntCrossley(chi=0.1).scaling_exponent(1.5)
    -1.0
    """

    name: ClassVar[str] = "hunt_crossley"
    chi: float = 0.0
    constant: ClassVar[str] = "chi"
    parameters: ClassVar[tuple[Parameter, ...]] = (K, P, Parameter("chi", "s m-1", "Hunt-Crossley damping factor"))
    _code: ClassVar[int] = 2

    @classmethod
    def overlap_power(cls, p: float) -> float:
        return p

    def _effective(self, k: float, p: float) -> float:
        return self.chi * k

    @classmethod
    def _from_effective(cls, c: float, k: float, p: float) -> "HuntCrossley":
        return cls(chi=c / k)


#: The dissipative laws by name.
DISSIPATIVE_LAWS: dict[str, type[RateLaw]] = {c.name: c for c in (ViscoelasticHertz, Dashpot, HuntCrossley)}
