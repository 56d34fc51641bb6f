"""The solver contract and the registry of methods.

Contract
--------
A backend is one module that registers a :class:`MethodInfo` whose ``run`` callable
takes ``(scene, rtol, atol, options)`` — a validated :class:`~chainode.Scene`, a
relative tolerance, a per-state absolute tolerance (interleaved ``[x1, v1, ...]``, SI; a
:class:`~chainode.solvers.base.StateTolerance`, compact where it can be: ``np.asarray`` of it
is the whole array) and a dict of backend options that :func:`~chainode.solve` has checked against
``MethodInfo.options`` — and returns a :class:`~chainode.Trajectory` whose values at
the scene's output times come from the method itself (its dense output or steps that
land on the output times), never from a later interpolation of stored steps.

What every backend shares lives in :mod:`chainode.solvers.base`: the shared step
options are checked by its ``parse_options`` (one set of checks, one step limit
``MAX_NUM_STEPS``), the outcome is one of its ``Result`` codes, and the
:class:`~chainode.SolverStats` come from its ``make_stats`` (RHS calls counted by
chainode, ``None`` for what the method cannot know). On failure a backend *reports*:
it returns the partial trajectory (NaN past the last time reached) with its result
code; it does not raise. :func:`~chainode.solve` raises (when asked to).
Every backend evaluates the chain only through :mod:`chainode.kernel`.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from dataclasses import dataclass

from ..errors import InputError

__all__ = ["DEFAULT_METHOD", "MethodInfo", "register", "get_method", "available_methods"]

#: The method used wherever none is named (solve, run configurations, sweeps, the command line):
#: the compiled Dormand–Prince 5(4) with PI control, the fastest to a given error on the reference
#: scene (docs/solvers.rst) and always available (numba is a dependency).
DEFAULT_METHOD = "dp5"


@dataclass(frozen=True)
class MethodInfo:
    """A registered integration method.

    Attributes
    ----------
    name : str
        The name users pass as ``method``.
    backend : str
        Which code runs it (``'scipy'``, ``'cvode'``, ``'compiled'`` ...).
    run : callable
        See the module docstring.
    options : tuple of str
        Names of the extra keyword options it accepts.
    adaptive : bool
        Whether it controls its error by ``rtol``/``atol``.
    description : str
    """

    name: str
    backend: str
    run: Callable
    options: tuple[str, ...] = ()
    adaptive: bool = True
    description: str = ""


_METHODS: dict[str, MethodInfo] = {}

#: The modules that register chainode's own methods (the reduced models' ``bca`` and ``linear``
#: too), imported on the first lookup: importing the registry (the command line's help does)
#: loads no numerical library, and every method is there whatever was imported before.
BACKENDS = ("chainode.solvers.compiled", "chainode.solvers.cvode", "chainode.solvers.scipy_backend",
            "chainode.reduced")
_loaded = False
#: Names registered by users (a method of :data:`BACKENDS` never replaces one of these).
_USER_NAMES: set[str] = set()
#: Backends that could not be imported, with the reason (named when one of their methods is asked for).
_FAILED: dict[str, str] = {}


def _load_backends() -> None:
    """Import :data:`BACKENDS` once: each registers its methods when imported.

    A backend that cannot be imported is left out and its reason kept: :func:`get_method` names it.
    """
    global _loaded
    if _loaded:
        return
    _loaded = True
    for module in BACKENDS:
        try:
            importlib.import_module(module)
        except ImportError as exc:
            _FAILED[module] = f"{type(exc).__name__}: {exc}"


def register(info: MethodInfo) -> MethodInfo:
    """Add ``info`` to the registry (names are case-insensitive).

    A user's method may take the name of one of chainode's own, and keeps it whenever
    chainode's backends are loaded.
    """
    if not isinstance(info, MethodInfo):
        raise InputError(f"register: expected a chainode.solvers.MethodInfo, got {type(info).__name__}")
    key = info.name.lower()
    builtin = str(getattr(info.run, "__module__", "")).startswith(BACKENDS)
    if not builtin:
        _USER_NAMES.add(key)
    elif key in _USER_NAMES:
        return _METHODS[key]
    _METHODS[key] = info
    return info


def get_method(name: str) -> MethodInfo:
    """The :class:`MethodInfo` of ``name``; :class:`InputError` if it is unknown."""
    _load_backends()
    if not isinstance(name, str) or name.lower() not in _METHODS:
        failed = "".join(f"; {m} could not be imported ({why})" for m, why in _FAILED.items())
        raise InputError(f"method: unknown method {name!r}; available: {available_methods()}{failed}")
    return _METHODS[name.lower()]


def available_methods() -> list[str]:
    """Names of every registered method.

    Examples
    --------
    >>> import chainode as cn
    >>> {"dp5", "verlet", "cvode-adams", "cvode-bdf", "DOP853", "RK45", "LSODA", "Radau"} <= set(cn.available_methods())
    True
    """
    _load_backends()
    return [m.name for m in _METHODS.values()]
