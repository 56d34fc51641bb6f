"""Direct ctypes access to the SUNDIALS CVODE library shipped with scikit-sundae.

scikit-sundae wraps CVODE with a Python call per right-hand-side evaluation and
always uses Newton iteration. This module loads the same SUNDIALS shared libraries
(found next to the installed ``sksundae`` package at run time), drives CVODE through
``ctypes`` and hands it compiled callbacks (numba ``cfunc``) that call
:func:`chainode.kernel.rhs` and :func:`chainode.kernel.jacobian_banded`: no Python
runs between two output times. It makes the fixed-point (functional) nonlinear
iteration reachable, the natural choice for Adams on a non-stiff problem.

The build is checked before use: double-precision ``sunrealtype``, 32-bit
``sunindextype`` and the memory layout of the serial vector and band matrix that the
callbacks read (compared against the library's own accessor functions). When a check
fails, :func:`load` raises :class:`SundialsUnavailable` and the CVODE backend falls back
to plain scikit-sundae.

Parameter block ("user data") handed to the callbacks, float64::

    [0] M (beads)   [1] ldim of the band matrix   [2] stored upper bandwidth
    [3] RHS calls   [4] Jacobian calls   [5] non-finite RHS results
    [6] time of the first non-finite RHS result   [7] total length of the block
    [8] upper bandwidth the Jacobian is written with (:func:`chainode.kernel.bands`)
    [9] states beyond 2M (1: the dissipated work of a dissipative chain, :func:`chainode.kernel.state_size`)
    [HEADER:] inv_mass (M), delta0 (M-1), law (M+1, int64 bits), par ((M+1) x NPAR, column by column),
              wall (2, int64 bits), wall_delta0 (2), external (2), drag (M)

The compiled code is chosen by the *types* of ``KernelParams.kinds`` (the contact laws) and
``KernelParams.spec`` (the layout); :func:`callbacks` builds one pair of callbacks per
combination (cached).
"""

from __future__ import annotations

import ctypes
import functools
import glob
import importlib.util
import os
import sys
from pathlib import Path

import numpy as np

from .. import kernel

__all__ = ["SundialsUnavailable", "load", "library_dir", "pack_params", "callbacks", "HEADER",
           "CV_ADAMS", "CV_BDF", "CV_NORMAL", "FLAG_NAMES"]

CV_ADAMS = 1
CV_BDF = 2
CV_NORMAL = 1

#: Length of the header of the parameter block.
HEADER = 10

#: CVODE return flags: name and meaning.
FLAG_NAMES = {
    0: ("CV_SUCCESS", "successful return"),
    1: ("CV_TSTOP_RETURN", "reached the stop time"),
    2: ("CV_ROOT_RETURN", "found a root"),
    99: ("CV_WARNING", "succeeded with a warning"),
    -1: ("CV_TOO_MUCH_WORK", "took the maximum number of internal steps before reaching the next output time"),
    -2: ("CV_TOO_MUCH_ACC", "could not satisfy the accuracy demanded by rtol/atol"),
    -3: ("CV_ERR_FAILURE", "error test failed repeatedly during one step or with |h| = min_step"),
    -4: ("CV_CONV_FAILURE", "nonlinear solver failed to converge repeatedly or with |h| = min_step"),
    -5: ("CV_LINIT_FAIL", "linear solver initialisation failed"),
    -6: ("CV_LSETUP_FAIL", "linear solver setup failed unrecoverably"),
    -7: ("CV_LSOLVE_FAIL", "linear solve failed unrecoverably"),
    -8: ("CV_RHSFUNC_FAIL", "the right-hand side failed unrecoverably"),
    -9: ("CV_FIRST_RHSFUNC_ERR", "the right-hand side failed at the first call"),
    -10: ("CV_REPTD_RHSFUNC_ERR", "the right-hand side failed recoverably, repeatedly"),
    -11: ("CV_UNREC_RHSFUNC_ERR", "the right-hand side failed and could not be recovered"),
    -12: ("CV_RTFUNC_FAIL", "the root function failed"),
    -13: ("CV_NLS_INIT_FAIL", "nonlinear solver initialisation failed"),
    -14: ("CV_NLS_SETUP_FAIL", "nonlinear solver setup failed"),
    -15: ("CV_CONSTR_FAIL", "inequality constraints could not be met"),
    -16: ("CV_NLS_FAIL", "the nonlinear solver failed unrecoverably"),
    -20: ("CV_MEM_FAIL", "memory allocation failed"),
    -21: ("CV_MEM_NULL", "the CVODE memory was NULL"),
    -22: ("CV_ILL_INPUT", "an input was illegal"),
    -23: ("CV_NO_MALLOC", "CVODE memory was not allocated"),
    -25: ("CV_BAD_T", "the output time is out of range"),
    -27: ("CV_TOO_CLOSE", "the output time is too close to the initial time"),
    -28: ("CV_VECTOROP_ERR", "a vector operation failed"),
    -32: ("CV_CONTEXT_ERR", "the SUNContext is missing or corrupt"),
    -99: ("CV_UNRECOGNIZED_ERR", "an unrecognised error"),
}

_LIB_DIR_NAMES = ("scikit_sundae.libs", "sksundae.libs")  # manylinux (auditwheel) wheels
_LIB_SUB_DIRS = (".dylibs", ".libs", "")                  # macOS (delocate) and source builds


class SundialsUnavailable(RuntimeError):
    """The SUNDIALS libraries cannot be driven directly on this installation."""


def library_dir() -> Path:
    """The folder holding the SUNDIALS shared libraries of the installed scikit-sundae."""
    spec = importlib.util.find_spec("sksundae")
    if spec is None or spec.origin is None:
        raise SundialsUnavailable("scikit-sundae (package sksundae) is not installed")
    pkg = Path(spec.origin).parent
    candidates = [pkg.parent / name for name in _LIB_DIR_NAMES] + [pkg / sub for sub in _LIB_SUB_DIRS]
    for d in candidates:
        if d.is_dir() and _find(d, "cvode", must=False):
            return d
    raise SundialsUnavailable(f"no libsundials_cvode shared library next to the sksundae package ({pkg})")


def _find(folder: Path, name: str, must: bool = True) -> str | None:
    exts = ("*.dylib",) if sys.platform == "darwin" else ("*.so*",)
    for ext in exts:
        hits = sorted(glob.glob(os.path.join(str(folder), f"libsundials_{name}{ext}"))
                      + glob.glob(os.path.join(str(folder), f"libsundials_{name}-*{ext}"))
                      + glob.glob(os.path.join(str(folder), f"libsundials_{name}.*{ext}")))
        if hits:
            return hits[0]
    if must:
        raise SundialsUnavailable(f"libsundials_{name} not found in {folder}")
    return None


_P, _I, _D, _L, _I32 = ctypes.c_void_p, ctypes.c_int, ctypes.c_double, ctypes.c_long, ctypes.c_int32

# name: (restype, argtypes); sunindextype = int32, sunrealtype = double, long int = c_long
_SIGNATURES = {
    "SUNContext_Create": (_I, [_I, ctypes.POINTER(_P)]),
    "SUNContext_Free": (_I, [ctypes.POINTER(_P)]),
    "SUNContext_ClearErrHandlers": (_I, [_P]),
    "SUNContext_PushErrHandler": (_I, [_P, _P, _P]),
    "N_VMake_Serial": (_P, [_I32, _P, _P]),
    "N_VGetArrayPointer": (_P, [_P]),
    "N_VConst": (None, [_D, _P]),
    "N_VDestroy": (None, [_P]),
    "SUNBandMatrix": (_P, [_I32, _I32, _I32, _P]),
    "SUNBandMatrix_Data": (_P, [_P]),
    "SUNBandMatrix_LDim": (_I32, [_P]),
    "SUNBandMatrix_StoredUpperBandwidth": (_I32, [_P]),
    "SUNBandMatrix_Columns": (_I32, [_P]),
    "SUNMatDestroy": (None, [_P]),
    "SUNLinSol_Band": (_P, [_P, _P, _P]),
    "SUNLinSolFree": (_I, [_P]),
    "SUNNonlinSol_FixedPoint": (_P, [_P, _I, _P]),
    "SUNNonlinSolFree": (_I, [_P]),
    "CVodeCreate": (_P, [_I, _P]),
    "CVodeInit": (_I, [_P, _P, _D, _P]),
    "CVodeSVtolerances": (_I, [_P, _D, _P]),
    "CVodeSetUserData": (_I, [_P, _P]),
    "CVodeSetNonlinearSolver": (_I, [_P, _P]),
    "CVodeSetLinearSolver": (_I, [_P, _P, _P]),
    "CVodeSetJacFn": (_I, [_P, _P]),
    "CVodeSetMaxOrd": (_I, [_P, _I]),
    "CVodeSetMaxNumSteps": (_I, [_P, _L]),
    "CVodeSetMaxStep": (_I, [_P, _D]),
    "CVodeSetMinStep": (_I, [_P, _D]),
    "CVodeSetInitStep": (_I, [_P, _D]),
    "CVodeSetStopTime": (_I, [_P, _D]),
    "CVodeSetMaxHnilWarns": (_I, [_P, _I]),
    "CVode": (_I, [_P, _D, _P, ctypes.POINTER(_D), _I]),
    "CVodeGetNumSteps": (_I, [_P, ctypes.POINTER(_L)]),
    "CVodeGetNumRhsEvals": (_I, [_P, ctypes.POINTER(_L)]),
    "CVodeGetNumErrTestFails": (_I, [_P, ctypes.POINTER(_L)]),
    "CVodeGetNumNonlinSolvIters": (_I, [_P, ctypes.POINTER(_L)]),
    "CVodeGetNumNonlinSolvConvFails": (_I, [_P, ctypes.POINTER(_L)]),
    "CVodeGetNumStepSolveFails": (_I, [_P, ctypes.POINTER(_L)]),
    "CVodeGetNumLinSolvSetups": (_I, [_P, ctypes.POINTER(_L)]),
    "CVodeGetNumJacEvals": (_I, [_P, ctypes.POINTER(_L)]),
    "CVodeGetNumLinRhsEvals": (_I, [_P, ctypes.POINTER(_L)]),
    "CVodeGetLastOrder": (_I, [_P, ctypes.POINTER(_I)]),
    "CVodeGetLastStep": (_I, [_P, ctypes.POINTER(_D)]),
    "CVodeGetCurrentTime": (_I, [_P, ctypes.POINTER(_D)]),
    "CVodeFree": (None, [ctypes.POINTER(_P)]),
}

#: SUNErrHandlerFn: (line, func, file, msg, err_code, err_user_data, sunctx)
ERR_HANDLER = ctypes.CFUNCTYPE(_I, _I, ctypes.c_char_p, ctypes.c_char_p, ctypes.c_char_p, _I, _P, _P)

# Byte offsets read by the callbacks (checked in _check_layout):
_CONTENT = 0          # N_Vector / SUNMatrix: the content pointer is the first member
_NV_DATA = 8          # N_VectorContent_Serial: {int32 length; sunbooleantype own_data; double* data}
_BAND_LDIM = 8        # SUNMatrixContent_Band: {int32 M, N, ldim, mu, ml, s_mu; double* data; ...}
_BAND_SMU = 20
_BAND_DATA = 24
_EXPONENT = 0x7FF0000000000000   # the exponent bits of a float64: all set in inf and NaN only


class Library:
    """The loaded SUNDIALS functions, with ctypes signatures declared."""

    def __init__(self, folder: Path) -> None:
        self.folder = folder
        mode = getattr(ctypes, "RTLD_GLOBAL", 0)
        self._dlls = []
        # dependencies first, so that the CVODE library resolves against them
        for name in ("core", "nvecserial", "sunmatrixband", "sunlinsolband", "sunnonlinsolfixedpoint", "cvode"):
            path = _find(folder, name, must=name == "cvode")
            if path is not None:
                try:
                    self._dlls.append(ctypes.CDLL(path, mode=mode))
                except OSError as exc:
                    raise SundialsUnavailable(f"cannot load {Path(path).name}: {exc}") from None
        self.cvode_path = _find(folder, "cvode")
        for name, (res, args) in _SIGNATURES.items():
            fn = self._symbol(name)
            fn.restype, fn.argtypes = res, args
            setattr(self, name, fn)

    def _symbol(self, name: str):
        for dll in reversed(self._dlls):   # the CVODE library carries most modules itself
            try:
                return getattr(dll, name)
            except AttributeError:
                continue
        raise SundialsUnavailable(f"symbol {name} not found in the SUNDIALS libraries")

    @property
    def version(self) -> str:
        """SUNDIALS library version, from the file name (``7.9.0``)."""
        name = Path(self.cvode_path).name
        tail = name.split(".so.")[-1] if ".so." in name else ""
        return tail or "unknown"


def _check_build() -> None:
    try:
        from sksundae._cy_common import config
    except ImportError as exc:  # pragma: no cover - broken installation
        raise SundialsUnavailable(f"cannot read scikit-sundae's SUNDIALS configuration: {exc}") from None
    if config.get("SUNDIALS_FLOAT_TYPE") != "double":
        raise SundialsUnavailable(f"sunrealtype is {config.get('SUNDIALS_FLOAT_TYPE')!r}, not double")
    if config.get("SUNDIALS_INT_TYPE") != "int":
        raise SundialsUnavailable(f"sunindextype is {config.get('SUNDIALS_INT_TYPE')!r}, not a 32-bit int")
    if not str(config.get("SUNDIALS_VERSION", "")).startswith("7."):
        raise SundialsUnavailable(f"SUNDIALS {config.get('SUNDIALS_VERSION')} is not a 7.x release")


def _read_ptr(addr: int) -> int:
    return ctypes.c_void_p.from_address(addr).value or 0


def _check_layout(lib: Library) -> None:
    """Check sizeof(sunrealtype) = 8, int32 indices and the struct offsets the callbacks use."""
    ctx = ctypes.c_void_p()
    if lib.SUNContext_Create(0, ctypes.byref(ctx)) != 0:
        raise SundialsUnavailable("SUNContext_Create failed")
    v = A = None
    try:
        n = 37
        buf = np.zeros(n)
        v = lib.N_VMake_Serial(n, buf.ctypes.data, ctx)
        if not v or lib.N_VGetArrayPointer(v) != buf.ctypes.data:
            raise SundialsUnavailable("N_VMake_Serial/N_VGetArrayPointer do not round-trip a data pointer")
        lib.N_VConst(2.5, v)
        if not np.all(buf == 2.5):
            raise SundialsUnavailable("N_VConst did not write doubles: sunrealtype is not an 8-byte double")
        content = _read_ptr(v + _CONTENT)
        if ctypes.c_int32.from_address(content).value != n or _read_ptr(content + _NV_DATA) != buf.ctypes.data:
            raise SundialsUnavailable("the serial N_Vector content layout is not {int32, bool, double*}")
        A = lib.SUNBandMatrix(n, kernel.UBAND, kernel.LBAND, ctx)
        if not A or lib.SUNBandMatrix_Columns(A) != n:
            raise SundialsUnavailable("SUNBandMatrix does not take 32-bit indices")
        bc = _read_ptr(A + _CONTENT)
        ldim, smu = lib.SUNBandMatrix_LDim(A), lib.SUNBandMatrix_StoredUpperBandwidth(A)
        if (ctypes.c_int32.from_address(bc + _BAND_LDIM).value != ldim
                or ctypes.c_int32.from_address(bc + _BAND_SMU).value != smu
                or _read_ptr(bc + _BAND_DATA) != lib.SUNBandMatrix_Data(A)
                or ldim != smu + kernel.LBAND + 1 or smu < kernel.UBAND):
            raise SundialsUnavailable("the band SUNMatrix content layout is not the documented one")
    finally:
        if A:
            lib.SUNMatDestroy(A)
        if v:
            lib.N_VDestroy(v)
        lib.SUNContext_Free(ctypes.byref(ctx))


@functools.lru_cache(maxsize=1)
def _load_cached() -> Library | str:
    try:
        _check_build()
        lib = Library(library_dir())
        _check_layout(lib)
        return lib
    except SundialsUnavailable as exc:
        return str(exc)


def load() -> Library:
    """The checked SUNDIALS library; :class:`SundialsUnavailable` says why not."""
    lib = _load_cached()
    if isinstance(lib, str):
        raise SundialsUnavailable(lib)
    return lib


# ----------------------------------------------------------------------------- parameter block
def pack_params(P: kernel.KernelParams) -> np.ndarray:
    """The float64 parameter block the compiled callbacks read (see the module docstring)."""
    M = P.inv_mass.shape[0]

    def bits(a):
        return np.ascontiguousarray(a, dtype=np.int64).view(np.float64)

    parts = [P.inv_mass, P.delta0, bits(P.law), P.par.T, bits(P.wall), P.wall_delta0, P.external, P.drag]
    body = np.concatenate([np.asarray(a, dtype=np.float64).ravel() for a in parts])   # (par column by column)
    pack = np.zeros(HEADER + body.size)
    pack[0] = M
    pack[7] = pack.size
    pack[8] = kernel.bands(P)[1]
    pack[9] = kernel.state_size(P) - 2 * M
    pack[HEADER:] = body
    return pack


# ----------------------------------------------------------------------------- compiled callbacks
def _tags_maker(classes: tuple, S: type):
    """A compiled function returning ``(kinds, spec)``: the law markers (1 to 4 laws) and the layout."""
    import numba

    if len(classes) == 1:
        (K0,) = classes
        return numba.njit(lambda: ((K0(0),), S(0)))
    if len(classes) == 2:
        K0, K1 = classes
        return numba.njit(lambda: ((K0(0), K1(1)), S(0)))
    if len(classes) == 3:
        K0, K1, K2 = classes
        return numba.njit(lambda: ((K0(0), K1(1), K2(2)), S(0)))
    if len(classes) == 4:
        K0, K1, K2, K3 = classes
        return numba.njit(lambda: ((K0(0), K1(1), K2(2), K3(3)), S(0)))
    raise SundialsUnavailable(f"the direct CVODE path supports chains of up to 4 compiled contact laws, "
                              f"this one has {len(classes)}")


def callbacks(kinds: tuple | None = None, spec: tuple | None = None):
    """``(rhs, jac)``: numba ``cfunc`` objects with CVODE's CVRhsFn and CVLsJacFn signatures.

    ``kinds`` and ``spec`` are those of the chain's :class:`chainode.kernel.KernelParams`
    (default: the Hertz law, free ends, nothing loaded); compiled on first use for each
    combination (and cached on disk by numba).
    """
    from .. import contacts

    if kinds is None:
        kinds = (contacts.HertzCompiled.Kind(0),)
    if spec is None:
        spec = kernel.layout(False, False)
    # keyed by the marker *classes*: the markers themselves compare equal as tuples
    return _callbacks(tuple(type(kd) for kd in kinds), type(spec))


@functools.lru_cache(maxsize=16)
def _callbacks(kind_classes: tuple, spec_class: type):
    import numba
    from llvmlite import ir
    from numba import types
    from numba.extending import intrinsic

    from .. import contacts

    make_tags = _tags_maker(kind_classes, spec_class)

    @intrinsic
    def load_pointer(typingctx, base, offset):
        """The pointer stored at byte ``offset`` from ``base``."""
        sig = types.voidptr(types.voidptr, types.intp)

        def codegen(context, builder, signature, args):
            b, off = args
            addr = builder.gep(builder.bitcast(b, ir.IntType(8).as_pointer()), [off])
            slot = builder.bitcast(addr, ir.IntType(8).as_pointer().as_pointer())
            return builder.load(slot)

        return sig, codegen

    f8 = numba.float64
    i8 = numba.int64
    lband = kernel.LBAND
    npar = contacts.NPAR
    KP = kernel.KernelParams
    rhs, jacobian_banded = kernel.rhs, kernel.jacobian_banded

    @numba.njit(cache=True)
    def params(pack):
        M = int(pack[0])
        o = HEADER
        inv_mass = pack[o:o + M]
        o += M
        c = M - 1
        delta0 = pack[o:o + c]
        o += c
        law = pack[o:o + M + 1].view(i8)
        o += M + 1
        par = pack[o:o + (M + 1) * npar].reshape((npar, M + 1)).T     # column by column, as KernelParams.par
        o += (M + 1) * npar
        wall = pack[o:o + 2].view(i8)
        kinds, spec = make_tags()
        return KP(inv_mass, delta0, law, par, wall, pack[o + 2:o + 4], pack[o + 4:o + 6], pack[o + 6:o + 6 + M],
                  kinds, spec)

    @numba.njit(cache=True)
    def vector(v, n):
        return numba.carray(load_pointer(load_pointer(v, 0), _NV_DATA), (n,), f8)

    @numba.njit(cache=True)
    def block(ud):
        head = numba.carray(ud, (HEADER,), f8)
        return numba.carray(ud, (int(head[7]),), f8)

    @numba.njit(cache=True)
    def _finite(a, n):
        """Whether ``a[:n]`` is finite (no inf, no NaN): whether any value has its exponent bits all set,
        an integer OR over the bits, which the compiler vectorises (a float sum is a serial chain of
        additions, or a few: they cost about half as much as the right-hand side itself)."""
        bits = a[:n].view(i8)
        bad = 0
        for i in range(n):
            bad |= (bits[i] & _EXPONENT) == _EXPONENT
        return bad == 0

    @numba.cfunc(types.int32(types.float64, types.voidptr, types.voidptr, types.voidptr), cache=True)
    def rhs_cb(t, y, ydot, ud):
        pack = block(ud)
        n = 2 * int(pack[0]) + int(pack[9])
        ya = vector(y, n)
        da = vector(ydot, n)
        rhs(ya, da, params(pack))
        pack[3] += 1.0
        if not _finite(da, n):
            if pack[5] == 0.0:
                pack[6] = t
            pack[5] += 1.0
            return 1      # recoverable: CVODE retries with a smaller step, then gives up
        return 0

    @numba.cfunc(types.int32(types.float64, types.voidptr, types.voidptr, types.voidptr, types.voidptr,
                             types.voidptr, types.voidptr, types.voidptr), cache=True)
    def jac_cb(t, y, fy, J, ud, tmp1, tmp2, tmp3):
        pack = block(ud)
        n = 2 * int(pack[0]) + int(pack[9])
        ldim, smu, uband = int(pack[1]), int(pack[2]), int(pack[8])
        ya = vector(y, n)
        data = numba.carray(load_pointer(load_pointer(J, 0), _BAND_DATA), (n, ldim), f8)
        # column j of the band matrix holds J[i, j] at data[j, smu + i - j]; the kernel
        # writes ab[uband + i - j, j]: the same numbers in a (lband + uband + 1, n) view
        data[:, :] = 0.0
        ab = data[:, smu - uband:smu + lband + 1].T
        jacobian_banded(ya, ab, params(pack))
        pack[4] += 1.0
        return 0

    return rhs_cb, jac_cb
