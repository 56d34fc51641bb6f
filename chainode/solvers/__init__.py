"""Integration methods behind :func:`chainode.solve`.

See :mod:`chainode.solvers.registry` for the contract every backend follows and
:mod:`chainode.solvers.base` for what they share (options, result codes, statistics).

The backends (:mod:`~chainode.solvers.compiled`: dp5, verlet; :mod:`~chainode.solvers.cvode`:
cvode-adams, cvode-bdf; :mod:`~chainode.solvers.scipy_backend`: DOP853, RK45, LSODA, Radau)
register their methods when imported, which the registry does on its first lookup:
importing this package (or :mod:`~chainode.solvers.base` through it) loads no
numerical library.
"""

from .registry import MethodInfo, available_methods, get_method, register

__all__ = ["solve", "resolve_atol", "MethodInfo", "available_methods", "get_method", "register", "Result"]


def __getattr__(name: str):
    """``solve``, ``resolve_atol`` (:mod:`~chainode.solvers.api`), ``Result``
    (:mod:`~chainode.solvers.base`) and the submodules (``chainode.solvers.cvode`` ...), imported on first use."""
    if name in ("solve", "resolve_atol"):
        from . import api

        return getattr(api, name)
    if name == "Result":
        from .base import Result

        return Result
    import importlib
    import importlib.util

    if not name.startswith("__") and importlib.util.find_spec(f"{__name__}.{name}") is not None:
        return importlib.import_module(f"{__name__}.{name}")     # a submodule: chainode.solvers.cvode ...
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
