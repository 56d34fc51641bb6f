"""Elastic materials of beads and walls."""

from __future__ import annotations

from dataclasses import dataclass

from ._validate import finite_scalar
from .errors import InputError

__all__ = ["Material", "STEEL", "check_material"]


@dataclass(frozen=True)
class Material:
    """An isotropic linear-elastic material.

    Parameters
    ----------
    youngs_modulus : float
        Young's modulus E, in Pa. Must be > 0.
    poisson_ratio : float
        Poisson's ratio ν, dimensionless, in the open interval (-1, 0.5).
    density : float
        Mass density ρ, in kg m-3. Must be > 0.
    name : str, optional
        A label used in output metadata.

    Examples
    --------
    >>> from chainode import Material
    >>> glass = Material(youngs_modulus=63e9, poisson_ratio=0.23, density=2500.0, name="glass")
    >>> round(glass.reduced_modulus_with(glass) / 1e9, 3)
    33.259
    """

    youngs_modulus: float
    poisson_ratio: float
    density: float
    name: str = "material"

    def __post_init__(self) -> None:
        E = finite_scalar("youngs_modulus", self.youngs_modulus, positive=True, unit="Pa")
        nu = finite_scalar("poisson_ratio", self.poisson_ratio)
        if not -1.0 < nu < 0.5:
            raise InputError(f"poisson_ratio: must lie in the open interval (-1, 0.5), got {nu!r}")
        rho = finite_scalar("density", self.density, positive=True, unit="kg m-3")
        if not isinstance(self.name, str):
            raise InputError(f"name: expected a string, got {self.name!r}")
        object.__setattr__(self, "youngs_modulus", E)
        object.__setattr__(self, "poisson_ratio", nu)
        object.__setattr__(self, "density", rho)

    @property
    def compliance(self) -> float:
        """(1 - ν²)/E, in Pa-1: this material's share of 1/E*."""
        return (1.0 - self.poisson_ratio**2) / self.youngs_modulus

    def reduced_modulus_with(self, other: "Material") -> float:
        """Hertz reduced modulus E* of a contact with ``other``, in Pa.

        ``1/E* = (1 - ν1²)/E1 + (1 - ν2²)/E2``.
        """
        return 1.0 / (self.compliance + other.compliance)

    def to_dict(self) -> dict:
        """The fields as a JSON-ready dictionary."""
        return {"youngs_modulus": self.youngs_modulus, "poisson_ratio": self.poisson_ratio,
                "density": self.density, "name": self.name}


#: Stainless steel as commonly quoted for Coste, Falcon & Fauve, PRE 56, 6104 (1997).
STEEL = Material(youngs_modulus=203e9, poisson_ratio=0.30, density=7800.0, name="steel")


def check_material(name: str, value: object) -> Material:
    """``value`` if it is a :class:`Material`, else an :class:`InputError` naming ``name``."""
    if not isinstance(value, Material):
        raise InputError(f"{name}: expected a Material (for instance chainode.STEEL), got {value!r}")
    return value
