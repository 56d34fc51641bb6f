"""SUNDIALS CVODE (Adams–Moulton and BDF) on the shared kernel.

Two ways to run CVODE, chosen automatically and named in the statistics:

``'ctypes'`` (fast path)
    The SUNDIALS libraries shipped inside the scikit-sundae wheel, driven through
    :mod:`ctypes` with compiled (numba ``cfunc``) right-hand side and Jacobian that call
    :mod:`chainode.kernel`; no Python runs per RHS evaluation. Adams uses the
    fixed-point (functional) nonlinear iteration by default, BDF uses Newton iteration
    with the band linear solver and the analytic band Jacobian (``lband = 3``,
    ``uband = 1`` on the interleaved state). See :mod:`chainode.solvers._sundials`.
``'sksundae'`` (portable fallback)
    scikit-sundae's :class:`sksundae.cvode.CVODE`, with the kernel's RHS and band
    Jacobian behind Python callbacks; always Newton iteration with the band solver.

Both give the same answer to within the tolerances (they run the same CVODE; with
Newton iteration on both paths, the same steps).
"""

from __future__ import annotations

import contextlib
import ctypes
import io
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from .. import _jit, kernel
from ..errors import InputError
from ..trajectory import Recorder
from . import _sundials
from .base import MAX_NUM_STEPS, SHARED_OPTIONS, Result, make_stats
from .base import parse_options as parse_step_options
from .registry import MethodInfo, register

__all__ = ["CVODE_METHODS", "CvodeOptions", "CvodeOutcome", "parse_options", "integrate", "fast_path_status",
           "MAX_NUM_STEPS", "IMPLEMENTATIONS", "NONLINEAR_SOLVERS"]

IMPLEMENTATIONS = ("auto", "ctypes", "sksundae")
NONLINEAR_SOLVERS = ("fixedpoint", "newton")
_LMM = {"cvode-adams": ("Adams", _sundials.CV_ADAMS, 12), "cvode-bdf": ("BDF", _sundials.CV_BDF, 5)}
_OPTIONS = (*SHARED_OPTIONS, "max_order", "nonlinear_solver", "implementation")

#: The :class:`~chainode.solvers.base.Result` of each CVODE return flag (any other failure: SOLVER_FAILED).
FLAG_RESULTS = {
    0: Result.SUCCESSFUL, 1: Result.SUCCESSFUL, -1: Result.MAX_STEPS_REACHED, -2: Result.TOO_MUCH_ACCURACY,
    -3: Result.ERROR_TEST_FAILURES, -4: Result.CONVERGENCE_FAILURES, -5: Result.LINEAR_SOLVER_FAILED,
    -6: Result.LINEAR_SOLVER_FAILED, -7: Result.LINEAR_SOLVER_FAILED, -8: Result.NOT_FINITE,
    -9: Result.NOT_FINITE, -10: Result.NOT_FINITE, -11: Result.NOT_FINITE, -13: Result.CONVERGENCE_FAILURES,
    -14: Result.CONVERGENCE_FAILURES, -16: Result.CONVERGENCE_FAILURES,
}


@dataclass(frozen=True)
class CvodeOptions:
    """Validated CVODE settings.

    Attributes
    ----------
    method : {'cvode-adams', 'cvode-bdf'}
    first_step : float
        Initial step, in s; 0 lets CVODE estimate it.
    max_step : float
        Largest step, in s; ``inf`` for no limit.
    min_step : float
        Smallest step, in s (default 0).
    max_order : int
        Highest order: 1..12 (Adams), 1..5 (BDF).
    max_num_steps : int
        Internal steps allowed for the whole solve (on the scikit-sundae path, which
        cannot change the limit during a run, for each output interval).
    nonlinear_solver : {'fixedpoint', 'newton'}
        Fixed-point (functional) iteration or Newton iteration with the band solver.
    implementation : {'auto', 'ctypes', 'sksundae'}
        Which way to run CVODE; ``'auto'`` takes ``'ctypes'`` when it is usable.
    """

    method: str
    first_step: float = 0.0
    max_step: float = math.inf
    min_step: float = 0.0
    max_order: int = 12
    max_num_steps: int = MAX_NUM_STEPS
    nonlinear_solver: str = "fixedpoint"
    implementation: str = "auto"

    @property
    def lmm(self) -> int:
        return _LMM[self.method][1]

    @property
    def family(self) -> str:
        return _LMM[self.method][0]


def fast_path_status() -> tuple[bool, str]:
    """Whether the direct (ctypes) CVODE path is usable here, and why not if it is not."""
    try:
        _sundials.load()
        _sundials.callbacks()
    except _sundials.SundialsUnavailable as exc:
        return False, str(exc)
    except Exception as exc:  # noqa: BLE001 - e.g. the compiled callbacks fail to build
        return False, f"{type(exc).__name__}: {exc}"
    return True, ""


def parse_options(method: str, options: dict, span: float = math.inf) -> CvodeOptions:
    """Check the CVODE ``options`` of ``method`` over a window of ``span`` s and choose the implementation.

    The shared step options go through :func:`chainode.solvers.base.parse_options`.
    Raises :class:`~chainode.InputError` naming the offending option.
    """
    method = method.lower()
    family, _, order_max = _LMM[method]
    steps = parse_step_options(options, span)
    kw: dict = {"method": method, "max_num_steps": steps.max_num_steps}
    for name in ("first_step", "max_step", "min_step"):
        if getattr(steps, name) is not None:
            kw[name] = getattr(steps, name)
    q = options.get("max_order")
    if q is None:
        kw["max_order"] = order_max
    else:
        if isinstance(q, bool) or not isinstance(q, (int, np.integer)) or not 1 <= q <= order_max:
            raise InputError(f"max_order: {family} allows a whole number from 1 to {order_max}, got {q!r}")
        kw["max_order"] = int(q)
    impl = options.get("implementation", "auto")
    if impl not in IMPLEMENTATIONS:
        raise InputError(f"implementation: expected one of {IMPLEMENTATIONS}, got {impl!r}")
    nls = options.get("nonlinear_solver")
    if nls is not None and nls not in NONLINEAR_SOLVERS:
        raise InputError(f"nonlinear_solver: expected one of {NONLINEAR_SOLVERS} (or None for the method's "
                         f"default), got {nls!r}")
    if impl != "sksundae":
        ok, why = fast_path_status()
        if not ok:
            if impl == "ctypes":
                raise InputError(f"implementation: the direct SUNDIALS path ('ctypes') is not usable here: {why}; "
                                 "use 'auto' or 'sksundae'")
            if nls == "fixedpoint":
                raise InputError(f"nonlinear_solver: 'fixedpoint' needs the direct SUNDIALS path, which is not "
                                 f"usable here ({why}); use 'newton'")
            impl = "sksundae"
        else:
            impl = "ctypes"
    if impl == "sksundae":
        if nls == "fixedpoint":
            raise InputError("nonlinear_solver: scikit-sundae offers only Newton iteration; use "
                             "implementation='ctypes' (or 'auto') for 'fixedpoint'")
        nls = "newton"
    elif nls is None:
        nls = "fixedpoint" if family == "Adams" else "newton"
    kw.update(implementation=impl, nonlinear_solver=nls)
    return CvodeOptions(**kw)


@dataclass
class CvodeOutcome:
    """What one CVODE integration did (filled by :func:`integrate`)."""

    flag: int = 0
    message: str = ""
    t_reached: float = float("nan")
    n_recorded: int = 0
    nrhs: int = 0
    njac: int = 0
    nsteps: int | None = None
    nreject: int | None = None
    wall_time: float = 0.0
    path: str = ""
    extra: dict = field(default_factory=dict)

    @property
    def success(self) -> bool:
        """CVODE returned no error (whether every output was reached: compare ``n_recorded``)."""
        return self.flag >= 0


def _flag_text(flag: int) -> str:
    name, meaning = _sundials.FLAG_NAMES.get(flag, (f"flag {flag}", "unknown CVODE return flag"))
    return f"{name}: {meaning}"


def integrate(P: kernel.KernelParams, y0: np.ndarray, t_start: float, times: np.ndarray, t_end: float,
              rtol: float, atol: np.ndarray, opts: CvodeOptions,
              record: Callable[[int, np.ndarray], None]) -> CvodeOutcome:
    """Integrate the chain ``P`` from ``y0`` (interleaved, SI) and call ``record(j, y)`` at each output.

    Parameters
    ----------
    P : KernelParams
        The chain, as the kernel sees it.
    y0 : ndarray, shape (2M,)
        State at ``t_start`` (m, m s-1).
    t_start, t_end : float
        Time window, in s.
    times : ndarray
        Increasing output times within ``[t_start, t_end]``, in s.
    rtol : float
        Relative tolerance.
    atol : ndarray, shape (2M,)
        Absolute tolerance per state (m, m s-1).
    opts : CvodeOptions
        From :func:`parse_options`.
    record : callable
        Receives each output index and the state there (a buffer reused by the solver:
        copy what you keep).

    Returns
    -------
    CvodeOutcome
        Status, message (empty on success), counts; it does not raise on a solver failure.
    """
    if opts.implementation == "ctypes":
        return _integrate_ctypes(P, y0, t_start, times, t_end, rtol, atol, opts, record)
    return _integrate_sksundae(P, y0, t_start, times, t_end, rtol, atol, opts, record)


# --------------------------------------------------------------------------------- ctypes path
def _integrate_ctypes(P, y0, t_start, times, t_end, rtol, atol, opts, record) -> CvodeOutcome:
    lib = _sundials.load()
    rhs_cb, jac_cb = _sundials.callbacks(P.kinds, P.spec)
    n = int(y0.size)
    pack = _sundials.pack_params(P)
    y = np.array(y0, dtype=np.float64)            # CVODE returns each output in this buffer
    atol_buf = np.ascontiguousarray(atol, dtype=np.float64).copy()
    errors: list[str] = []

    def on_error(line, func, file, msg, code, user_data, ctx):
        text = (msg or b"").decode(errors="replace").strip()
        errors.append(f"{(func or b'').decode(errors='replace')}: {text}" if func else text)
        return 0

    handler = _sundials.ERR_HANDLER(on_error)
    out = CvodeOutcome(path="ctypes")
    ctx, mem = ctypes.c_void_p(), ctypes.c_void_p()
    yv = av = A = LS = NLS = None
    newton = opts.nonlinear_solver == "newton"

    def check(flag: int, what: str) -> None:
        if flag < 0:
            detail = f" ({errors[-1]})" if errors else ""
            raise _SetupFailed(f"{what}: {_flag_text(flag)}{detail}", int(flag))

    try:
        check(lib.SUNContext_Create(0, ctypes.byref(ctx)), "SUNContext_Create")
        lib.SUNContext_ClearErrHandlers(ctx)
        lib.SUNContext_PushErrHandler(ctx, ctypes.cast(handler, ctypes.c_void_p), None)
        yv = lib.N_VMake_Serial(n, y.ctypes.data, ctx)
        av = lib.N_VMake_Serial(n, atol_buf.ctypes.data, ctx)
        if not yv or not av:
            raise _SetupFailed("N_VMake_Serial: could not create a SUNDIALS vector", -20)
        mem.value = lib.CVodeCreate(opts.lmm, ctx)
        if not mem.value:
            raise _SetupFailed("CVodeCreate: could not create the CVODE memory", -20)
        check(lib.CVodeInit(mem, rhs_cb.address, t_start, yv), "CVodeInit")
        check(lib.CVodeSetUserData(mem, pack.ctypes.data), "CVodeSetUserData")
        check(lib.CVodeSVtolerances(mem, rtol, av), "CVodeSVtolerances")
        if newton:
            lband, uband = kernel.bands(P)
            A = lib.SUNBandMatrix(n, uband, lband, ctx)
            LS = lib.SUNLinSol_Band(yv, A, ctx) if A else None
            if not LS:
                raise _SetupFailed("SUNLinSol_Band: could not create the band linear solver", -5)
            pack[1], pack[2] = lib.SUNBandMatrix_LDim(A), lib.SUNBandMatrix_StoredUpperBandwidth(A)
            check(lib.CVodeSetLinearSolver(mem, LS, A), "CVodeSetLinearSolver")
            check(lib.CVodeSetJacFn(mem, jac_cb.address), "CVodeSetJacFn")
        else:
            NLS = lib.SUNNonlinSol_FixedPoint(yv, 0, ctx)
            if not NLS:
                raise _SetupFailed("SUNNonlinSol_FixedPoint: could not create the solver", -13)
            check(lib.CVodeSetNonlinearSolver(mem, NLS), "CVodeSetNonlinearSolver")
        check(lib.CVodeSetMaxOrd(mem, opts.max_order), "CVodeSetMaxOrd")
        check(lib.CVodeSetMaxStep(mem, 0.0 if math.isinf(opts.max_step) else opts.max_step), "CVodeSetMaxStep")
        check(lib.CVodeSetMinStep(mem, opts.min_step), "CVodeSetMinStep")
        check(lib.CVodeSetInitStep(mem, opts.first_step), "CVodeSetInitStep")
        check(lib.CVodeSetStopTime(mem, t_end), "CVodeSetStopTime")
        check(lib.CVodeSetMaxHnilWarns(mem, -1), "CVodeSetMaxHnilWarns")  # no 't + h = t' chatter

        nst = ctypes.c_long(0)
        tret = ctypes.c_double(t_start)
        t0 = time.perf_counter()
        j = 0
        while j < times.size and times[j] <= t_start:
            record(j, y)
            j += 1
        with _jit.subnormals_flushed():   # CVODE's vector operations meet the precursor's too
            flag = 0
            while j < times.size:
                lib.CVodeGetNumSteps(mem, ctypes.byref(nst))
                remaining = opts.max_num_steps - nst.value
                if remaining <= 0:
                    flag = -1
                    break
                lib.CVodeSetMaxNumSteps(mem, remaining)
                flag = lib.CVode(mem, float(times[j]), yv, ctypes.byref(tret), _sundials.CV_NORMAL)
                if flag < 0:
                    break
                record(j, y)
                j += 1
        out.wall_time = time.perf_counter() - t0
        out.flag, out.n_recorded = int(flag), j
        out.extra.update(_ctypes_stats(lib, mem, newton))
        out.t_reached = out.extra.pop("t_current", float(tret.value))
        out.nsteps = out.extra["nsteps"]
        out.nreject = out.extra["netf"] + out.extra["ncfn"]
        if flag < 0:
            out.message = _failure_message(flag, out.t_reached, opts, errors)
            if pack[5] > 0:   # (CVODE retries with smaller steps: a run that recovers is fine)
                out.message += (f"; the right-hand side returned non-finite values {int(pack[5])} time(s), "
                                f"first at t = {pack[6]:.6g} s")
    except _SetupFailed as exc:   # reported like any failure, not raised: the backend contract
        out.flag, out.message, out.t_reached, out.n_recorded = exc.flag, f"CVODE setup failed: {exc}", t_start, 0
    finally:
        if mem.value:
            lib.CVodeFree(ctypes.byref(mem))
        if NLS:
            lib.SUNNonlinSolFree(NLS)
        if LS:
            lib.SUNLinSolFree(LS)
        if A:
            lib.SUNMatDestroy(A)
        for v in (yv, av):
            if v:
                lib.N_VDestroy(v)
        if ctx.value:
            lib.SUNContext_Free(ctypes.byref(ctx))
    out.nrhs, out.njac = int(pack[3]), int(pack[4])
    out.extra.update(path="ctypes", nonlinear_solver=opts.nonlinear_solver, linear_solver="band" if newton else None,
                     sundials_version=lib.version, nonfinite_rhs=int(pack[5]))
    return out


class _SetupFailed(Exception):
    """A SUNDIALS call that prepares the integration failed (carries the CVODE flag)."""

    def __init__(self, message: str, flag: int) -> None:
        super().__init__(message)
        self.flag = flag


def _ctypes_stats(lib, mem, newton: bool) -> dict:
    def get(fn, ctype=ctypes.c_long):
        v = ctype(0)
        return v.value if fn(mem, ctypes.byref(v)) >= 0 else None

    s = {
        "nsteps": get(lib.CVodeGetNumSteps) or 0,
        "cvode_nfe": get(lib.CVodeGetNumRhsEvals),
        "netf": get(lib.CVodeGetNumErrTestFails) or 0,
        "nni": get(lib.CVodeGetNumNonlinSolvIters),
        "nnf": get(lib.CVodeGetNumNonlinSolvConvFails),
        "ncfn": get(lib.CVodeGetNumStepSolveFails) or 0,
        "nsetups": get(lib.CVodeGetNumLinSolvSetups),
        "last_order": get(lib.CVodeGetLastOrder, ctypes.c_int),
        "last_step": get(lib.CVodeGetLastStep, ctypes.c_double),
        "t_current": get(lib.CVodeGetCurrentTime, ctypes.c_double),
    }
    if newton:
        s["cvode_njev"] = get(lib.CVodeGetNumJacEvals)
        s["cvode_nfe_ls"] = get(lib.CVodeGetNumLinRhsEvals)
    return s


def _failure_message(flag: int, t_reached: float, opts: CvodeOptions, errors: list[str]) -> str:
    msg = f"CVODE failed with {_flag_text(flag)} at t = {t_reached:.6g} s"
    if flag == -1:
        where = "in all" if opts.implementation == "ctypes" else "within one output interval"
        msg += f" (max_num_steps = {opts.max_num_steps} internal steps {where})"
    if errors:
        msg += f" [SUNDIALS: {errors[-1]}]"
    return msg


# ------------------------------------------------------------------------------ scikit-sundae path
class _NonFiniteRHS(ArithmeticError):
    """Raised inside the Python RHS to stop scikit-sundae on a NaN or inf."""


def _integrate_sksundae(P, y0, t_start, times, t_end, rtol, atol, opts, record) -> CvodeOutcome:
    from sksundae.cvode import CVODE

    n = int(y0.size)
    counter = kernel.Counter()
    lb, ub = kernel.bands(P)
    cols = np.concatenate([np.arange(max(0, i - lb), min(n, i + ub + 1)) for i in range(n)])
    rows = np.concatenate([np.full(min(n, i + ub + 1) - max(0, i - lb), i) for i in range(n)])
    ab = np.zeros((lb + ub + 1, n))
    abi = ub + rows - cols
    nonfinite = []

    def rhsfn(t, yy, yp):
        counter.nrhs += 1
        kernel.rhs(yy, yp, P)
        if not math.isfinite(yp.sum()):
            nonfinite.append(t)
            raise _NonFiniteRHS(t)

    def jacfn(t, yy, yp, JJ):
        counter.njac += 1
        kernel.jacobian_banded(yy, ab, P)
        JJ[rows, cols] = ab[abi, cols]

    solver = CVODE(rhsfn, method=opts.family, rtol=rtol, atol=np.asarray(atol, dtype=float), linsolver="band",
                   lband=lb, uband=ub, jacfn=jacfn, max_order=opts.max_order,
                   max_step=(t_end - t_start) if math.isinf(opts.max_step) else opts.max_step,
                   min_step=opts.min_step,
                   first_step=opts.first_step, max_num_steps=opts.max_num_steps)
    out = CvodeOutcome(path="sksundae")
    printed = io.StringIO()
    t0 = time.perf_counter()
    y = np.array(y0, dtype=float)
    j = 0
    while j < times.size and times[j] <= t_start:
        record(j, y)
        j += 1
    res = None
    flag, t_reached = 0, t_start
    with contextlib.redirect_stdout(printed):   # scikit-sundae prints SUNDIALS errors
        try:
            res = solver.init_step(t_start, y)
            while j < times.size:
                res = solver.step(float(times[j]), "normal", tstop=t_end)
                flag, t_reached = int(res.status), float(res.t)
                if flag < 0:
                    break
                record(j, res.y)
                j += 1
        except _NonFiniteRHS:
            flag = -8
            t_reached = nonfinite[-1] if nonfinite else t_reached
    out.wall_time = time.perf_counter() - t0
    out.flag, out.n_recorded, out.t_reached = flag, j, t_reached
    errors = [line.strip() for line in printed.getvalue().splitlines() if line.strip()]
    if flag < 0:
        out.message = _failure_message(flag, t_reached, opts, errors)
    if nonfinite:
        out.message = (out.message + "; " if out.message else "") + (
            f"the right-hand side returned non-finite values, first at t = {nonfinite[0]:.6g} s")
    out.nrhs, out.njac = counter.nrhs, counter.njac
    out.extra.update(path="sksundae", nonlinear_solver="newton", linear_solver="band",
                     sksundae_nfev=None if res is None else int(res.nfev),
                     sksundae_njev=None if res is None else int(res.njev), nonfinite_rhs=len(nonfinite))
    return out


# ------------------------------------------------------------------------------------ backend
def _make_run(name: str):
    def run(scene, rtol, atol, options):
        opts = parse_options(name, options, scene.t_end - scene.t_start)
        P = scene.kernel_params()
        rec = Recorder(scene, P)
        y0 = kernel.work_state(scene.initial_state(), P)
        out = integrate(P, y0, scene.t_start, scene.times, scene.t_end, rtol, atol, opts, rec.record)
        if out.success:
            result = Result.SUCCESSFUL if out.n_recorded == scene.times.size else Result.ENDED_EARLY
        else:
            result = FLAG_RESULTS.get(out.flag, Result.SOLVER_FAILED)
        extra = dict(out.extra)
        extra["flag"] = _sundials.FLAG_NAMES.get(out.flag, (str(out.flag),))[0]
        stats = make_stats(
            method=name, backend="sundials-ctypes" if out.path == "ctypes" else "scikit-sundae", result=result,
            rtol=rtol, atol=atol, nrhs=out.nrhs, njac=out.njac, nsteps=out.nsteps, nreject=out.nreject,
            wall_time=out.wall_time, t_reached=out.t_reached, detail=out.message, extra=extra,
        )
        return rec.trajectory(stats)

    return run


CVODE_METHODS = {
    name: register(MethodInfo(name=name, backend="cvode", run=_make_run(name), options=_OPTIONS,
                              description=desc))
    for name, desc in [
        ("cvode-adams", "SUNDIALS CVODE Adams–Moulton (orders 1–12), fixed-point iteration, compiled callbacks"),
        ("cvode-bdf", "SUNDIALS CVODE BDF (orders 1–5), Newton iteration with the analytic band Jacobian"),
    ]
}
