"""The one numba decorator of chainode, and a disk cache that knows its dependencies.

Every compiled function of the package is built with :data:`njit` (``cache=True``,
``nogil=True``, strict IEEE arithmetic), or with one of its two variants here
(:data:`njit_numpy_errors`, :data:`njit_inline`). numba's disk cache checks only the source
file of the function it caches, while a compiled function carries the code of every
function it calls: a cached DOPRI5 loop would keep an old contact law after
``contacts.py`` changed. So the functions of this package are cached under a stamp
of *all* the package's compiled sources (:data:`COMPILED_SOURCES`): changing any of
them recompiles everything that may depend on it.

The compiled integrators run with subnormal numbers flushed to zero
(:func:`subnormals_flushed`): the precursor of a solitary wave decays super-exponentially
ahead of it, so each step meets a few displacements and forces below 2.2e-308, and on
x86 every operation on such a number costs about a hundred ordinary ones (most of the
active window's time per step, before). Flushing changes only numbers below 2.2e-308
(m, N, ...), which no result can resolve.
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import platform

import numba
import numba.core.cgutils
import numba.extending
from numba.core import caching

__all__ = ["njit", "njit_numpy_errors", "njit_inline", "COMPILED_SOURCES", "subnormals_flushed", "borrowed"]

_HERE = os.path.dirname(os.path.abspath(__file__))

#: Modules (relative to the package) whose compiled functions call each other.
COMPILED_SOURCES = ("_jit.py", "contacts.py", "kernel.py", "energy_transfer.py", "dissipation.py",
                    "solvers/_dopri.py", "solvers/_active.py", "solvers/_verlet.py", "solvers/_sundials.py",
                    "_rows.py")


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
#: :data:`njit` with numpy's division semantics (x / 0 gives inf or nan, no exception): the
#: exception's branch keeps a loop that divides from vectorising.
njit_numpy_errors = numba.njit(cache=True, nogil=True, fastmath=False, error_model="numpy")
#: :data:`njit` for a body compiled into each caller (numba-level inlining, not cached on its
#: own), so that a caller's constant arguments specialise it.
njit_inline = numba.njit(nogil=True, fastmath=False, inline="always")


# ------------------------------------------------------------ subnormal numbers
def _borrow(context, builder, typ, value):
    """The LLVM value of :func:`borrowed`: arrays with a null meminfo and parent, tuples member by member."""
    if isinstance(typ, numba.types.Array):
        src = context.make_array(typ)(context, builder, value=value)
        out = context.make_array(typ)(context, builder)
        out.data, out.shape, out.strides = src.data, src.shape, src.strides
        out.itemsize, out.nitems = src.itemsize, src.nitems
        out.meminfo = numba.core.cgutils.get_null_value(out.meminfo.type)
        out.parent = numba.core.cgutils.get_null_value(out.parent.type)
        return out._getvalue()
    if isinstance(typ, numba.types.BaseTuple):
        out = value
        for i, member in enumerate(typ.types):
            out = builder.insert_value(out, _borrow(context, builder, member, builder.extract_value(value, i)), i)
        return out
    return value


@numba.extending.intrinsic
def borrowed(typingctx, value):
    """In compiled code: ``value`` (an array, or a tuple of arrays and numbers, such as
    :class:`~chainode.kernel.KernelParams`) without references of its own: the same data, shapes and strides.

    numba counts the references to every array it holds. Each new reference (a variable assigned
    from another, an inlined function's argument, a member read from a tuple, the arguments of a
    compiled call) costs an atomic increment of the array's count and a decrement later: a locked
    instruction of about 20 cycles each. A loop that reassigns its state vectors at every step (the
    DOPRI5 loop swaps its state and FSAL buffers instead of copying them), or calls a compiled
    function with a tuple of twenty arrays, spends a measurable part of its time in those updates.
    A borrowed array has no count (its meminfo is null): numba's updates of it return at once.

    It must not outlive what it borrows from, nor be returned or stored: the loops that use it
    (:func:`chainode.solvers._dopri.advance`) borrow the arrays of tuples that their caller holds
    for the whole call.
    """
    def has_array(typ):
        if isinstance(typ, numba.types.Array):
            return True
        return isinstance(typ, numba.types.BaseTuple) and any(has_array(m) for m in typ.types)

    if not has_array(value):
        return None

    def codegen(context, builder, signature, args):
        return _borrow(context, builder, value, args[0])

    return value(value), codegen


#: MXCSR bits: flush results to zero (FTZ, 0x8000) and read inputs as zero (DAZ, 0x0040).
_FTZ_DAZ = 0x8040


def _mxcsr_functions():
    """Compiled ``(get, set)`` of the x86 SSE control register, or ``None`` on other machines."""
    if platform.machine().lower() not in ("x86_64", "amd64", "i386", "i686", "x86"):
        return None
    from llvmlite import ir
    from numba import types
    from numba.extending import intrinsic

    def _call(builder, name, ptr):
        fnty = ir.FunctionType(ir.VoidType(), [ir.IntType(8).as_pointer()])
        fn = builder.module.declare_intrinsic(name, fnty=fnty)
        builder.call(fn, [builder.bitcast(ptr, ir.IntType(8).as_pointer())])

    @intrinsic
    def _stmxcsr(typingctx):
        def codegen(context, builder, signature, args):
            ptr = builder.alloca(ir.IntType(32))
            _call(builder, "llvm.x86.sse.stmxcsr", ptr)
            return builder.load(ptr)

        return types.uint32(), codegen

    @intrinsic
    def _ldmxcsr(typingctx, value):
        def codegen(context, builder, signature, args):
            ptr = builder.alloca(ir.IntType(32))
            builder.store(args[0], ptr)
            _call(builder, "llvm.x86.sse.ldmxcsr", ptr)
            return context.get_dummy_value()

        return types.void(types.uint32), codegen

    @numba.njit(nogil=True)
    def get():
        return _stmxcsr()

    @numba.njit(nogil=True)
    def put(value):
        _ldmxcsr(numba.uint32(value))       # (a Python int in: no conversion in the caller)

    return get, put


_MXCSR = None


class _Flushed:
    """The context manager of :func:`subnormals_flushed` (a class, not a generator: it is entered twice per
    solve, right after a compiled loop has pushed Python's own data out of the caches)."""

    __slots__ = ("_old",)

    def __enter__(self) -> None:
        get, put = _MXCSR
        self._old = get()
        put(self._old | _FTZ_DAZ)

    def __exit__(self, *exc) -> None:
        _MXCSR[1](self._old)


def subnormals_flushed(enabled: bool = True):
    """Run the block with subnormal floats flushed to zero in this thread (x86; elsewhere a no-op).

    The control register is per thread and restored on leaving, exceptions included.
    ``enabled=False`` leaves it alone (a run whose own parameters are subnormal, e.g. a
    step of 5e-324 s, must not see them as zero).
    """
    global _MXCSR
    if not enabled:
        return contextlib.nullcontext()
    if _MXCSR is None:
        _MXCSR = _mxcsr_functions() or ()
    return _Flushed() if _MXCSR else contextlib.nullcontext()
