"""Small input checks shared by the model classes (internal)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from .errors import InputError


def finite_scalar(name: str, value: Any, *, positive: bool = False,
                  nonnegative: bool = False, unit: str = "") -> float:
    """Return ``value`` as a float, raising :class:`InputError` if it is unusable."""
    if isinstance(value, bool):
        raise InputError(f"{name}: expected a number{_u(unit)}, got a bool ({value!r})")
    if isinstance(value, (str, bytes)):
        raise InputError(f"{name}: expected a number{_u(unit)}, got the string {value!r}")
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise InputError(f"{name}: expected a number{_u(unit)}, got {value!r}") from None
    if not math.isfinite(x):
        raise InputError(f"{name}: must be finite{_u(unit)}, got {x!r}")
    if positive and not x > 0:
        raise InputError(f"{name}: must be > 0{_u(unit)}, got {x!r}")
    if nonnegative and x < 0:
        raise InputError(f"{name}: must be >= 0{_u(unit)}, got {x!r}")
    return x


def finite_array(name: str, value: Any, *, ndim: int = 1, positive: bool = False,
                 nonnegative: bool = False, size: int | None = None,
                 unit: str = "") -> np.ndarray:
    """Return ``value`` as a read-only float64 array after checking it."""
    try:
        raw = np.asarray(value)
        a = np.array(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise InputError(f"{name}: expected an array of numbers{_u(unit)}, got {value!r}") from None
    if raw.dtype.kind not in "iuf":
        raise InputError(f"{name}: expected an array of numbers{_u(unit)}, got {raw.dtype.name} values ({value!r})")
    if a.ndim == 0 and ndim == 1:
        raise InputError(f"{name}: expected a 1-D array{_u(unit)}, got the scalar {value!r}")
    if a.ndim != ndim:
        raise InputError(f"{name}: expected a {ndim}-D array, got shape {a.shape}")
    if size is not None and a.shape[0] != size:
        raise InputError(f"{name}: expected {size} values, got {a.shape[0]}")
    bad = ~np.isfinite(a)
    if bad.any():
        i = int(np.flatnonzero(bad.ravel())[0])
        raise InputError(f"{name}: must be finite{_u(unit)}; entry {i} is {float(a.ravel()[i])!r}")
    if positive and not (a > 0).all():
        i = int(np.flatnonzero(~(a > 0))[0])
        raise InputError(f"{name}: every entry must be > 0{_u(unit)}; entry {i} is {float(a[i])!r}")
    if nonnegative and (a < 0).any():
        i = int(np.flatnonzero(a < 0)[0])
        raise InputError(f"{name}: every entry must be >= 0{_u(unit)}; entry {i} is {float(a[i])!r}")
    a.setflags(write=False)
    return a


def index_range(start: Any, stop: Any, n: int, what: str) -> tuple[int, int]:
    """``start, stop`` checked as a range of 0-based indices ``start .. stop − 1`` of ``n`` ``what``
    (``stop`` None: up to ``n``); an :class:`InputError` naming both otherwise."""
    stop = n if stop is None else stop
    if not (isinstance(start, (int, np.integer)) and not isinstance(start, bool)
            and isinstance(stop, (int, np.integer)) and not isinstance(stop, bool) and 0 <= start <= stop <= n):
        raise InputError(f"start, stop: expected whole numbers with 0 <= start <= stop <= {n} ({what}), "
                         f"got {start!r}, {stop!r}")
    return int(start), int(stop)


def positive_count(name: str, value: Any) -> int:
    """Check a whole number >= 1 (a step or iteration limit)."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
        raise InputError(f"{name}: expected a whole number >= 1, got {value!r}")
    return int(value)


def exponent(name: str, value: Any) -> float:
    """Check a contact-law exponent (p >= 1; p = 1 is a linear spring)."""
    p = finite_scalar(name, value)
    if not p >= 1.0:
        raise InputError(f"{name}: the contact exponent must be >= 1 (Hertz: 1.5, a linear spring: 1), got {p!r}")
    return p


def _u(unit: str) -> str:
    return f" (in {unit})" if unit else ""
