"""Unit systems: SI in the API, the paper's "program units" for output and plots."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

from ._validate import finite_scalar
from .errors import InputError

if TYPE_CHECKING:
    import numpy as np
    import xarray as xr

__all__ = ["UnitSystem", "SI", "PROGRAM_UNITS"]

#: The physical dimensions a quantity may have, as exponents of (length, mass, time).
DIMENSIONS: dict[str, tuple[int, int, int]] = {
    "length": (1, 0, 0),
    "mass": (0, 1, 0),
    "time": (0, 0, 1),
    "velocity": (1, 0, -1),
    "acceleration": (1, 0, -2),
    "force": (1, 1, -2),
    "energy": (2, 1, -2),
    "momentum": (1, 1, -1),
}


@dataclass(frozen=True)
class UnitSystem:
    """A system of units given by its base units of length, mass and time in SI.

    Parameters
    ----------
    length : float
        The unit of length, in m.
    mass : float
        The unit of mass, in kg.
    time : float
        The unit of time, in s.
    name : str
        Label for plots and metadata.

    Examples
    --------
    >>> from chainode import PROGRAM_UNITS
    >>> round(PROGRAM_UNITS.from_si(0.2, "velocity"), 3)   # 0.2 m/s in program units
    20.204
    >>> PROGRAM_UNITS.to_si(2.0, "time")                   # 2 program time units in s
    0.0020204
    """

    length: float
    mass: float
    time: float
    name: str = "units"

    def __post_init__(self) -> None:
        for f in ("length", "mass", "time"):
            object.__setattr__(self, f, finite_scalar(f, getattr(self, f), positive=True))

    def scale(self, kind: str) -> float:
        """The size of one unit of ``kind`` (``"velocity"``, ``"force"``, ...) in SI."""
        try:
            a, b, c = DIMENSIONS[kind]
        except KeyError:
            raise InputError(f"kind: unknown quantity {kind!r}; use one of {sorted(DIMENSIONS)}") from None
        return self.length**a * self.mass**b * self.time**c

    def from_si(self, value: float | np.ndarray | xr.DataArray, kind: str) -> float | np.ndarray | xr.DataArray:
        """Convert ``value`` given in SI into this system."""
        return value / self.scale(kind)

    def to_si(self, value: float | np.ndarray | xr.DataArray, kind: str) -> float | np.ndarray | xr.DataArray:
        """Convert ``value`` given in this system into SI."""
        return value * self.scale(kind)

    def label(self, kind: str) -> str:
        """A unit label for axis titles, e.g. ``"program units"`` or ``"m s-1"``."""
        if self.name == "SI":
            return {"length": "m", "mass": "kg", "time": "s", "velocity": "m s-1",
                    "acceleration": "m s-2", "force": "N", "energy": "J",
                    "momentum": "kg m s-1"}[kind]
        return self.name


#: The International System: every scale is 1.
SI = UnitSystem(1.0, 1.0, 1.0, name="SI")

#: The Sen-group "program units" of the granular-container paper:
#: 10 µm, 2.36e-5 kg and 1.0102e-3 s (velocity 9.899e-3 m/s, force 2.3126e-4 N).
PROGRAM_UNITS = UnitSystem(length=1e-5, mass=2.36e-5, time=1.0102e-3, name="program units")
