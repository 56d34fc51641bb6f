"""Integration methods behind :func:`chainode.solve`.

See :mod:`chainode.solvers.registry` for the contract every backend follows and
:mod:`chainode.solvers.base` for what they share (options, result codes, statistics).
"""

from . import (
    compiled,  # noqa: F401  (registers dp5, verlet)
    cvode,  # noqa: F401  (registers cvode-adams, cvode-bdf)
    scipy_backend,  # noqa: F401  (registers DOP853, RK45, LSODA, Radau)
)
from .api import resolve_atol, solve
from .base import Result
from .registry import MethodInfo, available_methods, get_method, register

__all__ = ["solve", "resolve_atol", "MethodInfo", "available_methods", "get_method", "register", "Result"]
