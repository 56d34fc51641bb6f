"""The one numba decorator of chainode, and a disk cache that knows its dependencies.

Every compiled function of the package is built with :data:`njit` (``cache=True``,
``nogil=True``, strict IEEE arithmetic). numba's disk cache checks only the source
file of the function it caches, while a compiled function carries the code of every
function it calls: a cached DOPRI5 loop would keep an old contact law after
``contacts.py`` changed. So the functions of this package are cached under a stamp
of *all* the package's compiled sources (:data:`COMPILED_SOURCES`): changing any of
them recompiles everything that may depend on it.
"""

from __future__ import annotations

import hashlib
import os

import numba
from numba.core import caching

__all__ = ["njit", "COMPILED_SOURCES"]

_HERE = os.path.dirname(os.path.abspath(__file__))

#: Modules (relative to the package) whose compiled functions call each other.
COMPILED_SOURCES = ("_jit.py", "contacts.py", "kernel.py", "energy_transfer.py", "dissipation.py",
                    "solvers/_dopri.py", "solvers/_active.py", "solvers/_verlet.py", "solvers/_sundials.py")


def _package_stamp() -> str:
    h = hashlib.sha256()
    for rel in COMPILED_SOURCES:
        path = os.path.join(_HERE, rel)
        try:
            with open(path, "rb") as f:
                h.update(f.read())
        except OSError:
            h.update(rel.encode())
    return h.hexdigest()


_STAMP = _package_stamp()


def _stamped(base):
    """``base`` (a numba cache locator) for this package's files, stamped with :data:`COMPILED_SOURCES`."""

    class Locator(base):
        def get_source_stamp(self):
            return _STAMP

        @classmethod
        def from_function(cls, py_func, py_file):
            if not os.path.abspath(py_file).startswith(_HERE + os.sep):
                return None
            return super().from_function(py_func, py_file)

    Locator.__name__ = Locator.__qualname__ = "Chainode" + base.__name__
    return Locator


_locators = caching.CacheImpl._locator_classes
if not any(c.__name__.startswith("Chainode") for c in _locators):
    # numba's order (a user-given NUMBA_CACHE_DIR first, then in-tree, then user-wide), stamped
    for _base in reversed((caching.UserProvidedCacheLocator, caching.InTreeCacheLocator,
                           caching.UserWideCacheLocator)):
        _locators.insert(0, _stamped(_base))

#: ``numba.njit`` with the package's options: cached on disk, GIL released, no fast-math.
njit = numba.njit(cache=True, nogil=True, fastmath=False)
