"""Work–precision benchmarks: speed against accuracy for every integration method.

For one :class:`~chainode.Scene` the harness runs each method over a grid of settings —
relative tolerances ``rtol`` for adaptive methods, step sizes ``dt`` (s) for fixed-step
ones (:attr:`MethodInfo.adaptive <chainode.MethodInfo>` says which) — and measures, in
the manner of DiffEqDevTools' work–precision diagrams:

- one untimed solve for the errors and the solver statistics (real RHS calls, steps);
- ``warmup`` further untimed solves, then ``repeats`` timed ones: the minimum, median
  and maximum wall time of the whole :func:`~chainode.solve` call, in s. The first call
  of a method in the process also pays just-in-time compilation; that cost is reported
  apart (``compile_time``) and never mixed into the timings;
- a failed run gets NaN for its time and errors, never a point on a chart.

Errors are measured against a converged :class:`Reference` made by two independent
methods at tight tolerances; their disagreement is its uncertainty, and points whose
error is within 10× of it are flagged (``below_reference``) and greyed out on charts.

Error measures
--------------
``displacement_error``
    ``max_(t, i) |x_i(t) − x_ref,i(t)| / max_(t, i) |x_ref,i(t)|``.
``energy_error``
    the run's largest relative energy change ``max_t |E(t) − E(0)| / |E(0)|``
    (needs no reference; :func:`chainode.solve` flags a run beyond ``energy_bound``
    as suspect).
``collapse_residual``
    the self-similarity residual between the scene at ``v0`` and at ``λ v0``
    (:func:`method_collapse_residual`). It measures nothing for velocity Verlet (whose step,
    scaled with time, makes it exactly self-similar) and little for adaptive methods
    with the default λ-scaled ``atol`` (:func:`chainode.solvers.api.resolve_atol`),
    whose error control is then itself self-similar: the two runs make the same error.

``velocity_error``
    ``max_(t, i) |v_i(t) − v_ref,i(t)| / max_(t, i) |v_ref,i(t)|``: phase errors show here
    first (a wave that arrives late is far off in velocity while its displacements still
    overlap).

Classes
-------
Every run is ``ok``, ``failed`` (the solver said so: status and message kept) or
``silently wrong``: the solver reported success but the result is suspect (energy check),
or its displacement or velocity error against the reference exceeds ``error_bound``
(default :data:`ERROR_BOUND` = 1e-2, for every method, fixed-step ones included), or, for
an adaptive method, its displacement error exceeds ``wrong_factor`` (default
:data:`WRONG_FACTOR` = 1e5) times the requested tolerance — each only where the error lies
well above the reference's own uncertainty.

Time to error without luck
--------------------------
On a chaotic stretch of dynamics a run's error is not monotone in the tolerance: a one-ulp
change of ``atol`` can move it by 4x. The loosest grid point that happens to meet a target
is then partly luck. :func:`time_to_error_summary` reports, beside it, the *safe*
tolerance: the loosest grid value at which that run and every tighter one meet the target.
"""

from __future__ import annotations

import math
import os
import statistics
import time
import warnings
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from . import kernel
from ._validate import finite_array, finite_scalar
from .chain import HERTZ_EXPONENT, Chain
from .encoding import global_attrs, provenance, scene_record, write_netcdf
from .errors import InputError
from .files import file_path
from .plotting import save_figure
from .scene import Scene
from .solvers.api import SuspectResultWarning, solve
from .solvers.registry import available_methods, get_method
from .trajectory import Trajectory

if TYPE_CHECKING:
    import xarray as xr

__all__ = [
    "OK", "FAILED", "SILENTLY_WRONG", "CLASS_NAMES", "DEFAULT_RTOLS", "WRONG_FACTOR", "ERROR_BOUND",
    "velocity_error", "safe_index", "time_to_error_summary", "integrators",
    "Reference", "BenchmarkPoint", "make_reference", "displacement_error", "method_collapse_residual",
    "classify", "verlet_step_scale", "default_settings", "benchmark_point", "work_precision",
    "time_to_error", "time_to_error_table", "markdown_table", "save_benchmark",
    "plot_work_precision", "benchmark_scene", "BENCHMARK_SCENES", "STIFF_MASS_RATIO",
]

#: Codes of the run classes (:func:`classify`): a run is ok, failed, or silently wrong.
OK, FAILED, SILENTLY_WRONG = 0, 1, 2
#: Names of the run classes, indexed by their code.
CLASS_NAMES = ("ok", "failed", "silently wrong")

#: Default tolerance grid of adaptive methods.
DEFAULT_RTOLS = (1e-3, 1e-4, 1e-5, 1e-6, 1e-7, 1e-8, 1e-9, 1e-10, 1e-11)
#: Default step sizes of fixed-step methods, as fractions of :func:`verlet_step_scale`.
DEFAULT_DT_FRACTIONS = (0.5, 0.2, 0.1, 0.05, 0.02, 0.01, 0.005)
#: A successful adaptive run whose displacement error exceeds this many times its ``rtol`` is
#: silently wrong. Error control is local: on the container (T = 2) dp5's global error is
#: honestly 85–6.1e4 × rtol over rtol 1e-3 … 1e-11 (the dynamics amplify early errors after
#: t ≈ 1.5 program units; see :func:`chainode.perturbation_growth`), so the bar sits just above.
WRONG_FACTOR = 1e5
#: A successful run (any method) whose displacement or velocity error against the reference
#: exceeds this is silently wrong: it is not the scene's trajectory to 1 %.
ERROR_BOUND = 1e-2
#: Points with an error below this many times the reference's uncertainty are greyed out.
GREY_FACTOR = 10.0


# --------------------------------------------------------------------------- reference
@dataclass(frozen=True, eq=False)
class Reference:
    """A converged solution that errors are measured against.

    Attributes
    ----------
    scene : Scene
    displacement : ndarray, shape (n_times, n_beads)
        Reference displacements at the scene's output times, in m.
    energy : ndarray, shape (n_times,)
        Reference energy, in J.
    methods : tuple of str
        The two methods that made it (the first one's values are kept).
    rtol : float
        Their relative tolerance.
    uncertainty : float
        Their disagreement, in the :func:`chainode.benchmark.displacement_error` measure.
    wall_time : float
        What making it cost, in s.
    velocity : ndarray or None
        Reference velocities (m s-1), if the scene records them.
    velocity_uncertainty : float
        The two methods' disagreement in the :func:`chainode.benchmark.velocity_error` measure.
    """

    scene: Scene
    displacement: np.ndarray
    energy: np.ndarray
    methods: tuple[str, ...]
    rtol: float
    uncertainty: float
    wall_time: float
    velocity: np.ndarray | None = None
    velocity_uncertainty: float = float("nan")

    @property
    def scale(self) -> float:
        """``max |x_ref|`` over times and beads, in m."""
        return float(np.max(np.abs(self.displacement)))


def _reference_methods() -> tuple[str, str]:
    """Two methods of different families, the fastest available first."""
    have = {m.lower(): m for m in available_methods()}
    for pair in (("dp5", "DOP853"), ("cvode-adams", "DOP853"), ("DOP853", "LSODA")):
        if all(p.lower() in have for p in pair):
            return tuple(have[p.lower()] for p in pair)
    raise InputError("methods: no two reference methods are registered")  # pragma: no cover


def make_reference(scene: Scene, methods: Sequence[str] | None = None, rtol: float = 1e-13) -> Reference:
    """Solve ``scene`` with two independent methods at ``rtol`` and check they agree.

    Parameters
    ----------
    scene : Scene
        Must record displacements of every bead.
    methods : pair of str, optional
        Adaptive methods of different families. Default: the compiled DP5 and scipy's
        DOP853 if available, else DOP853 and LSODA.
    rtol : float
        Their relative tolerance (default 1e-13).

    Returns
    -------
    Reference
        The first method's solution, with the two methods' disagreement as its
        ``uncertainty``.
    """
    if not isinstance(scene, Scene):
        raise InputError(f"scene: expected a chainode Scene, got {type(scene).__name__}")
    if "displacement" not in scene.quantities:
        raise InputError("scene: a reference needs recorded displacements; add 'displacement' to quantities")
    methods = _reference_methods() if methods is None else tuple(methods)
    if len(methods) != 2 or methods[0].lower() == methods[1].lower():
        raise InputError(f"methods: give two different methods, got {methods!r}")
    for m in methods:
        if not get_method(m).adaptive:
            raise InputError(f"methods: {m!r} is a fixed-step method; a reference needs adaptive ones")
    t0 = time.perf_counter()
    a, b = (solve(scene, m, rtol=rtol, energy_bound=None) for m in methods)
    wall = time.perf_counter() - t0
    unc = float(np.max(np.abs(a.displacement - b.displacement)) / np.max(np.abs(a.displacement)))
    vel, vunc = None, float("nan")
    if a.velocity is not None:
        vel = np.array(a.velocity)
        vunc = float(np.max(np.abs(a.velocity - b.velocity)) / np.max(np.abs(a.velocity)))
    return Reference(scene=scene, displacement=np.array(a.displacement), energy=np.array(a.energy),
                     methods=tuple(get_method(m).name for m in methods), rtol=float(rtol),
                     uncertainty=unc, wall_time=wall, velocity=vel, velocity_uncertainty=vunc)


def displacement_error(traj: Trajectory, reference: Reference) -> float:
    """``max |x − x_ref| / max |x_ref|`` over times and beads (``nan`` for a failed run)."""
    if traj.displacement is None or traj.displacement.shape != reference.displacement.shape:
        raise InputError("traj: its recorded displacements do not match the reference's "
                         f"({None if traj.displacement is None else traj.displacement.shape} vs "
                         f"{reference.displacement.shape})")
    if not traj.stats.success:
        return float("nan")
    d = np.abs(traj.displacement - reference.displacement)
    if not np.all(np.isfinite(d)):
        return float("inf")
    return float(np.max(d) / reference.scale)


def velocity_error(traj: Trajectory, reference: Reference) -> float:
    """``max |v − v_ref| / max |v_ref|`` over times and beads (``nan`` if not recorded or the run failed)."""
    if reference.velocity is None or traj.velocity is None or not traj.stats.success:
        return float("nan")
    if traj.velocity.shape != reference.velocity.shape:
        raise InputError(f"traj: its recorded velocities do not match the reference's ({traj.velocity.shape} vs "
                         f"{reference.velocity.shape})")
    d = np.abs(traj.velocity - reference.velocity)
    if not np.all(np.isfinite(d)):
        return float("inf")
    return float(np.max(d) / np.max(np.abs(reference.velocity)))


# --------------------------------------------------------------------- self-similarity
def method_collapse_residual(scene: Scene, method: str, lam: float = 8.0, *, rtol: float = 1e-8,
                      dt: float | None = None, base: Trajectory | None = None) -> float:
    """Self-similarity residual of ``method`` between impact velocities ``v0`` and ``λ v0``.

    Without precompression ``X(t; λ v0) = λ^(2/(p+1)) X(λ^((p−1)/(p+1)) t; v0)``. The
    λ-run (:func:`chainode.similarity.scaled_scene`) is sampled at the times that map onto
    the scene's own output times, so no interpolation enters, and a fixed-step method
    uses the step ``dt / λ^((p−1)/(p+1))``. The residual is the largest
    :func:`chainode.similarity.collapse_residual` of the pair.

    Parameters
    ----------
    scene : Scene
        A scene without precompression, with one contact exponent.
    method : str
    lam : float
        The velocity factor λ (> 0, ≠ 1).
    rtol : float
        Relative tolerance of adaptive methods.
    dt : float, optional
        Step of fixed-step methods at λ = 1, in s.
    base : Trajectory, optional
        The λ = 1 run, if already made with the same settings.

    Returns
    -------
    float
        The residual; ``nan`` where the law does not hold (precompression, mixed
        exponents, a chain at rest) or a run failed.
    """
    from . import similarity

    lam = _collapse_lam("lam", lam)
    if scene.model_chain.static_force > 0 or scene.impact_velocity == 0:
        return float("nan")
    try:
        p = similarity.chain_exponent(scene)
    except InputError:  # mixed exponents: no law
        return float("nan")
    if not math.isfinite(p):
        return float("nan")
    scaled = similarity.scaled_scene(scene, lam)
    beta = lam ** similarity.scaling_exponents(p).time
    adaptive = get_method(method).adaptive
    kw: dict[str, Any] = {"rtol": rtol} if adaptive else {"dt": dt}
    kw_lam: dict[str, Any] = {"rtol": rtol} if adaptive else {"dt": dt / beta}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SuspectResultWarning)
        if base is None:
            base = solve(scene, method, raise_on_failure=False, **kw)
        other = solve(scaled, method, raise_on_failure=False, **kw_lam)
    if not (base.stats.success and other.stats.success):
        return float("nan")
    return float(similarity.collapse_residual([(1.0, base), (lam, other)], reference=1.0,
                                               arrivals=False).max)


# ----------------------------------------------------------------------------- points
@dataclass(frozen=True)
class BenchmarkPoint:
    """One method at one setting: cost, accuracy and class.

    Times are in s; errors are relative (see the module docstring). Timings and
    errors are ``nan`` for a failed run.
    """

    method: str
    rtol: float
    dt: float
    success: bool
    status: int
    message: str
    suspect: bool
    run_class: int
    wall_time_min: float
    wall_time_median: float
    wall_time_max: float
    first_call_time: float
    nrhs: int
    nsteps: float
    nreject: float
    displacement_error: float
    energy_error: float
    collapse_residual: float
    below_reference: bool
    energy_deviation: np.ndarray
    velocity_error: float = float("nan")

    @property
    def class_name(self) -> str:
        return CLASS_NAMES[self.run_class]


def classify(success: bool, suspect: bool, error: float, rtol: float, uncertainty: float = 0.0,
             wrong_factor: float = WRONG_FACTOR, *, velocity_error: float = float("nan"),
             error_bound: float = ERROR_BOUND, velocity_uncertainty: float = 0.0) -> int:
    """Class of a run: :data:`OK`, :data:`FAILED` or :data:`SILENTLY_WRONG`.

    A run that reported success is silently wrong if it is ``suspect`` (it failed its
    own energy check), if an error is infinite (it blew up), if its displacement
    ``error`` or ``velocity_error`` against the reference exceeds ``error_bound`` (any
    method, fixed-step ones included), or, for an adaptive run (finite ``rtol``), if its
    displacement error exceeds ``wrong_factor · rtol`` — each only where the error also
    exceeds ``GREY_FACTOR`` times the reference's uncertainty. An error of ``nan`` means
    none was measured.
    """
    if not success:
        return FAILED
    if suspect or error == math.inf or velocity_error == math.inf:   # nan: not measured
        return SILENTLY_WRONG
    if error > error_bound and error > GREY_FACTOR * uncertainty:
        return SILENTLY_WRONG
    if velocity_error > error_bound and velocity_error > GREY_FACTOR * velocity_uncertainty:
        return SILENTLY_WRONG
    if math.isfinite(rtol) and error > wrong_factor * rtol and error > GREY_FACTOR * uncertainty:
        return SILENTLY_WRONG
    return OK


def verlet_step_scale(scene: Scene) -> float:
    """An estimate of velocity Verlet's stability limit ``2/ω_max`` for ``scene``, in s.

    ``ω_max`` is the kernel's Gershgorin bound (:func:`chainode.kernel.frequency_bound_sq_at`)
    with every contact at its static overlap plus the scene's characteristic
    displacement (the peak overlap of the first collision). Waves spread and
    attenuate, so the true limit is usually somewhat larger.
    """
    ch = scene.model_chain
    P = scene.kernel_params()
    xs, _ = scene.characteristic_scales()
    d = np.ascontiguousarray(P.delta0 + xs)
    w2 = kernel.frequency_bound_sq_at(d, float(P.wall_delta0[0] + xs), float(P.wall_delta0[1] + xs), P)
    if not w2 > 0:  # no contact loaded (a chain at rest, a single bead): the window itself
        return (scene.t_end - scene.t_start) / max(ch.n_beads, 1)
    return 2.0 / math.sqrt(w2)


def default_settings(method: str, scene: Scene) -> tuple[float, ...]:
    """The default grid of ``method``: :data:`DEFAULT_RTOLS` or step sizes in s."""
    if get_method(method).adaptive:
        return DEFAULT_RTOLS
    h = verlet_step_scale(scene)
    return tuple(float(f * h) for f in DEFAULT_DT_FRACTIONS)


def _solve_quiet(scene: Scene, method: str, kw: Mapping[str, Any]) -> tuple[Trajectory | None, str]:
    """One solve that never raises for a solver failure; returns (trajectory or None, error text)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SuspectResultWarning)
        warnings.simplefilter("ignore", RuntimeWarning)
        try:
            return solve(scene, method, raise_on_failure=False, **kw), ""
        except InputError:
            raise
        except Exception as exc:  # a backend that raised instead of reporting: still a failed run
            return None, f"{type(exc).__name__}: {exc}"


def _collapse_lam(name: str, lam: Any) -> float:
    lam = finite_scalar(name, lam, positive=True)
    if lam == 1.0:
        raise InputError(f"{name}: expected a positive velocity factor other than 1, got {lam!r}")
    return lam


def benchmark_point(scene: Scene, method: str, reference: Reference, setting: float, *,
                    repeats: int = 3, warmup: int = 1, collapse_lam: float | None = 8.0,
                    wrong_factor: float = WRONG_FACTOR, options: Mapping[str, Any] | None = None,
                    error_bound: float = ERROR_BOUND) -> BenchmarkPoint:
    """Measure ``method`` at one ``setting`` (``rtol``, or ``dt`` in s for a fixed-step method).

    See the module docstring for the protocol. ``options`` are passed on to
    :func:`~chainode.solve` (for instance ``max_num_steps``).
    """
    if not isinstance(repeats, int) or repeats < 1:
        raise InputError(f"repeats: expected a whole number >= 1, got {repeats!r}")
    if not isinstance(warmup, int) or warmup < 0:
        raise InputError(f"warmup: expected a whole number >= 0, got {warmup!r}")
    info = get_method(method)
    if not isinstance(reference, Reference):
        raise InputError(f"reference: expected a chainode Reference (see make_reference), "
                         f"got {type(reference).__name__}")
    setting = finite_scalar("setting", setting, positive=True)
    if collapse_lam is not None:
        collapse_lam = _collapse_lam("collapse_lam", collapse_lam)
    kw = dict(options or {})
    if info.adaptive:
        kw["rtol"] = setting
        rtol, dt = setting, float("nan")
    else:
        kw["dt"] = setting
        rtol, dt = float("nan"), setting
    t0 = time.perf_counter()
    traj, err_text = _solve_quiet(scene, method, kw)
    first = time.perf_counter() - t0
    n_t = scene.times.size
    nan = float("nan")
    if traj is None:
        return BenchmarkPoint(info.name, rtol, dt, False, -99, err_text, False, FAILED, nan, nan, nan, first,
                              0, nan, nan, nan, nan, nan, False, np.full(n_t, nan))
    s = traj.stats
    e = traj.energy
    e0 = abs(e[0]) if e[0] != 0 else 1.0
    deviation = (e - e[0]) / e0
    err = displacement_error(traj, reference)
    verr = velocity_error(traj, reference)
    run_class = classify(s.success, s.suspect, err, rtol, reference.uncertainty, wrong_factor, velocity_error=verr,
                         error_bound=error_bound, velocity_uncertainty=reference.velocity_uncertainty)
    nsteps = nan if s.nsteps is None else float(s.nsteps)
    nreject = nan if s.nreject is None else float(s.nreject)
    if not s.success:
        return BenchmarkPoint(info.name, rtol, dt, False, int(s.status), s.message, bool(s.suspect), FAILED,
                              nan, nan, nan, first, int(s.nrhs), nsteps, nreject, nan, nan, nan, False,
                              deviation)
    cres = nan
    if collapse_lam is not None:
        cres = method_collapse_residual(scene, method, collapse_lam, rtol=rtol, dt=dt, base=traj)
    for _ in range(warmup):
        _solve_quiet(scene, method, kw)
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        _solve_quiet(scene, method, kw)
        times.append(time.perf_counter() - t0)
    below = bool(err < GREY_FACTOR * reference.uncertainty)
    return BenchmarkPoint(info.name, rtol, dt, True, int(s.status), s.message, bool(s.suspect), run_class,
                          min(times), statistics.median(times), max(times), first, int(s.nrhs), nsteps,
                          nreject, err, float(s.energy_error), cres, below, deviation, velocity_error=verr)


# --------------------------------------------------------------------------- sweeps
def work_precision(scene: Scene, methods: Iterable[str] | None = None,
                   settings: Mapping[str, Sequence[float]] | None = None, *, repeats: int = 3,
                   warmup: int = 1, reference: Reference | None = None, collapse_lam: float | None = 8.0,
                   wrong_factor: float = WRONG_FACTOR, options: Mapping[str, Mapping[str, Any]] | None = None,
                   name: str = "", progress: Callable[[str], None] | None = None,
                   error_bound: float = ERROR_BOUND) -> xr.Dataset:
    """Run every method over its grid on ``scene`` and collect a dataset.

    Parameters
    ----------
    scene : Scene
    methods : iterable of str, optional
        Default: :func:`integrators` (every method that integrates the chain's equations;
        the reduced models are not benchmarked against them).
    settings : mapping of method name to sequence of float, optional
        Per-method grids (``rtol``, or ``dt`` in s for fixed-step methods); methods
        not in it get :func:`default_settings`.
    repeats, warmup : int
        Timed runs per point (min, median and max are kept) and untimed warm-ups.
    reference : Reference, optional
        Default: :func:`make_reference` at rtol 1e-13.
    collapse_lam : float or None
        λ of the collapse residual; ``None`` skips it (halves the untimed work).
    wrong_factor, error_bound : float
        See :func:`classify`.
    options : mapping of method name to dict, optional
        Extra :func:`~chainode.solve` options per method (``max_num_steps`` ...).
    name : str
        The scene's name, stored in the attributes.
    progress : callable, optional
        Called with a line of text after each point.

    Returns
    -------
    xarray.Dataset
        Dims ``method``, ``tolerance`` (the index into each method's grid; grids of
        different lengths are NaN-padded) and ``time``. Variables: ``rtol``, ``dt``,
        ``wall_time_min``/``median``/``max``, ``compile_time`` (per method),
        ``nrhs``, ``nsteps``, ``nreject``, ``displacement_error``, ``energy_error``,
        ``collapse_residual``, ``run_class`` (0 ok, 1 failed, 2 silently wrong),
        ``status``, ``message``, ``suspect``, ``below_reference``, ``energy_deviation``.
    """
    import xarray as xr

    if not isinstance(scene, Scene):
        raise InputError(f"scene: expected a chainode Scene, got {type(scene).__name__}")
    if isinstance(methods, (str, bytes)):
        raise InputError(f"methods: expected a sequence of method names, e.g. [{methods!r}]")
    methods = list(integrators() if methods is None else methods)
    if not methods:
        raise InputError("methods: give at least one method")
    infos = [get_method(m) for m in methods]
    if settings is not None and not isinstance(settings, Mapping):
        raise InputError(f"settings: expected a mapping of method name to a sequence of settings, got {settings!r}")
    settings = dict(settings or {})
    names = {i.name.lower() for i in infos}
    for key in settings:
        if not isinstance(key, str) or key.lower() not in names:
            raise InputError(f"settings: {key!r} is not one of the methods benchmarked ({[i.name for i in infos]})")
    lower = {k.lower(): v for k, v in settings.items()}
    grids = []
    for i in infos:
        g = lower.get(i.name.lower())
        if g is None:
            grids.append(tuple(default_settings(i.name, scene)))
            continue
        arr = finite_array(f"settings[{i.name!r}]", g, positive=True)
        if arr.size == 0:
            raise InputError(f"settings[{i.name!r}]: give at least one rtol (or dt in s)")
        grids.append(tuple(float(v) for v in arr))
    if reference is not None and not isinstance(reference, Reference):
        raise InputError(f"reference: expected a chainode Reference (see make_reference) or None, "
                         f"got {type(reference).__name__}")
    wrong_factor = finite_scalar("wrong_factor", wrong_factor, positive=True)
    error_bound = finite_scalar("error_bound", error_bound, positive=True)
    if collapse_lam is not None:
        collapse_lam = _collapse_lam("collapse_lam", collapse_lam)
    if reference is None:
        reference = make_reference(scene)
    n_tol = max(len(g) for g in grids)
    n_m, n_t = len(infos), scene.times.size
    f = np.full((n_m, n_tol), np.nan)
    arrays = {k: f.copy() for k in ("rtol", "dt", "wall_time_min", "wall_time_median", "wall_time_max",
                                    "first_call_time", "nrhs", "nsteps", "nreject", "displacement_error",
                                    "energy_error", "collapse_residual", "velocity_error")}
    run_class = np.full((n_m, n_tol), -1, dtype=np.int8)
    status = np.zeros((n_m, n_tol), dtype=np.int32)
    suspect = np.zeros((n_m, n_tol), dtype=np.int8)
    below = np.zeros((n_m, n_tol), dtype=np.int8)
    message = np.full((n_m, n_tol), "", dtype=object)
    dev = np.full((n_m, n_tol, n_t), np.nan)
    compile_time = np.full(n_m, np.nan)
    options = {k.lower(): v for k, v in (options or {}).items()}
    for a, (info, grid) in enumerate(zip(infos, grids)):
        for b, setting in enumerate(grid):
            pt = benchmark_point(scene, info.name, reference, setting, repeats=repeats, warmup=warmup,
                                 collapse_lam=collapse_lam, wrong_factor=wrong_factor,
                                 options=options.get(info.name.lower()), error_bound=error_bound)
            for k in arrays:
                arrays[k][a, b] = getattr(pt, k)
            run_class[a, b], status[a, b], message[a, b] = pt.run_class, pt.status, pt.message
            suspect[a, b], below[a, b], dev[a, b] = pt.suspect, pt.below_reference, pt.energy_deviation
            if b == 0 or not math.isfinite(compile_time[a]):
                # first call of the method in this process (or the first that succeeded)
                if math.isfinite(pt.wall_time_median):
                    compile_time[a] = max(0.0, pt.first_call_time - pt.wall_time_median)
            if progress is not None:
                what = f"rtol={setting:.0e}" if info.adaptive else f"dt={setting:.3g} s"
                progress(f"{info.name:>12} {what:>16}  {pt.class_name:<14} t={pt.wall_time_median:.3g} s  "
                         f"err={pt.displacement_error:.2e}  dE={pt.energy_error:.2e}  nrhs={pt.nrhs}")
    dims = ("method", "tolerance")
    meta = {
        "rtol": ("requested relative tolerance (NaN for fixed-step methods)", "1"),
        "dt": ("requested step size (NaN for adaptive methods)", "s"),
        "wall_time_min": ("minimum wall time of the timed solves", "s"),
        "wall_time_median": ("median wall time of the timed solves", "s"),
        "wall_time_max": ("maximum wall time of the timed solves", "s"),
        "first_call_time": ("wall time of the untimed first solve (compilation included on a method's "
                            "first call)", "s"),
        "nrhs": ("right-hand-side evaluations counted by chainode", "1"),
        "nsteps": ("accepted steps", "1"),
        "nreject": ("rejected step attempts", "1"),
        "displacement_error": ("max over times and beads of |x - x_ref| / max |x_ref|", "1"),
        "velocity_error": ("max over times and beads of |v - v_ref| / max |v_ref|", "1"),
        "energy_error": ("largest relative energy change over the run", "1"),
        "collapse_residual": ("self-similarity residual between v0 and lam*v0 runs", "1"),
    }
    data = {k: (dims, arrays[k], {"long_name": ln, "units": u}) for k, (ln, u) in meta.items()}
    data["run_class"] = (dims, run_class, {"long_name": "class of the run", "flag_values": np.array([0, 1, 2],
                         dtype=np.int8), "flag_meanings": "ok failed silently_wrong", "units": "1"})
    data["status"] = (dims, status, {"long_name": "solver status code (0 success, negative failure)", "units": "1"})
    data["suspect"] = (dims, suspect, {"long_name": "energy check failed though the solver reported success",
                                       "units": "1"})
    data["below_reference"] = (dims, below, {"long_name": "error within 10x of the reference uncertainty",
                                             "units": "1"})
    data["message"] = (dims, message.astype(str), {"long_name": "solver message"})
    data["energy_deviation"] = (dims + ("time",), dev, {"long_name": "relative energy change (E(t) - E(0)) / |E(0)|",
                                                        "units": "1"})
    data["compile_time"] = (("method",), compile_time, {"long_name": "first-call (compilation) overhead",
                                                        "units": "s"})
    data["adaptive"] = (("method",), np.array([i.adaptive for i in infos], dtype=np.int8),
                        {"long_name": "method controls its error by rtol", "units": "1"})
    data["backend"] = (("method",), np.array([i.backend for i in infos], dtype=str), {"long_name": "backend"})
    coords = {"method": ("method", np.array([i.name for i in infos], dtype=str)),
              "tolerance": ("tolerance", np.arange(n_tol), {"long_name": "index into the method's setting grid"}),
              "time": ("time", np.asarray(scene.times), {"long_name": "output time", "units": "s"})}
    attrs = {
        **global_attrs(
            title=f"chainode work-precision benchmark{': ' + name if name else ''}",
            source=f"chainode {provenance()['chainode_version']} chainode.benchmark.work_precision",
            history="created by chainode.benchmark.work_precision",
            comment="timings exclude compilation; failed runs carry NaN timings and errors"),
        "scene_name": name, "n_beads": int(scene.model_chain.n_beads),
        "reference_methods": " ".join(reference.methods), "reference_rtol": reference.rtol,
        "reference_uncertainty": reference.uncertainty, "reference_wall_time": reference.wall_time,
        "repeats": int(repeats), "warmup": int(warmup), "wrong_factor": float(wrong_factor),
        "error_bound": float(error_bound),
        "grey_factor": GREY_FACTOR, **({} if collapse_lam is None else {"collapse_lam": float(collapse_lam)}),
    }
    record_vars, record_attrs = scene_record([scene], lam=[1.0])
    attrs.update(record_attrs)
    return xr.Dataset({**data, **record_vars}, coords=coords, attrs=attrs)


# ------------------------------------------------------------------------- analysis
def _numbers(name: str, value: Any) -> np.ndarray:
    """A 1-D float array of ``value`` (NaN allowed: a failed point)."""
    try:
        raw = np.asarray(value)
        a = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise InputError(f"{name}: expected a sequence of numbers, got {value!r}") from None
    if a.ndim != 1 or (raw.size and raw.dtype.kind not in "iuf"):
        raise InputError(f"{name}: expected a 1-D sequence of numbers, got {value!r}")
    return a


def integrators() -> list[str]:
    """The registered methods that integrate the chain's equations of motion (the work–precision set).

    :func:`chainode.available_methods` without the reduced models (backend
    ``'reduced'``: ``bca``, ``linear`` …), which replace the equations by a model and
    take neither a tolerance nor a step.

    Examples
    --------
    >>> from chainode.benchmark import integrators
    >>> "dp5" in integrators(), "bca" in integrators()
    (True, False)
    """
    return [m for m in available_methods() if get_method(m).backend != "reduced"]


def time_to_error(errors: Sequence[float], times: Sequence[float], target: float = 1e-4) -> float:
    """The cost of reaching ``target`` error along one work–precision curve.

    ``errors`` and ``times`` are given in the order of the setting grid (loosest
    first). Points with an error at or below ``target`` count as they are; between two
    neighbours on either side of ``target`` the time is interpolated in log–log. The
    result is the smallest such time, ``nan`` if the curve never gets there.
    """
    e, t = _numbers("errors", errors), _numbers("times", times)
    target = finite_scalar("target", target, positive=True)
    if e.shape != t.shape:
        raise InputError(f"times: expected as many values as errors ({e.size}), got {t.size}")
    good = np.isfinite(e) & np.isfinite(t) & (e > 0) & (t > 0)
    best = math.inf
    for i in np.flatnonzero(good & (e <= target)):
        best = min(best, float(t[i]))
    idx = np.flatnonzero(good)
    for i, j in zip(idx[:-1], idx[1:]):
        if (e[i] - target) * (e[j] - target) < 0:
            le, lt = np.log(e[[i, j]]), np.log(t[[i, j]])
            w = (math.log(target) - le[0]) / (le[1] - le[0])
            best = min(best, float(np.exp(lt[0] + w * (lt[1] - lt[0]))))
    return best if math.isfinite(best) else float("nan")


def time_to_error_table(ds, target: float = 1e-4, *, include_wrong: bool = True) -> dict[str, float]:
    """:func:`time_to_error` of every method of a :func:`work_precision` dataset, in s.

    Every run that reported success counts (its error is measured, not assumed);
    ``include_wrong=False`` keeps only ``ok`` runs. Failed runs never count.
    """
    out = {}
    for a, m in enumerate(ds["method"].values):
        rc = ds["run_class"].values[a]
        keep = rc == OK if not include_wrong else (rc != FAILED) & (rc >= 0)
        err = np.where(keep, ds["displacement_error"].values[a], np.nan)
        out[str(m)] = time_to_error(err, ds["wall_time_median"].values[a], target)
    return out


def safe_index(errors: Sequence[float], target: float = 1e-4) -> int | None:
    """Index of the *safe* setting: the loosest at which that run and every tighter one meet ``target``.

    ``errors`` are in the order of the setting grid, loosest first; a failed run (NaN)
    counts as missing the target. ``None`` if even the tightest misses it.

    Examples
    --------
    >>> from chainode.benchmark import safe_index
    >>> safe_index([1e-3, 5e-5, 2e-4, 3e-5, 1e-5], target=1e-4)    # index 1 passes by luck
    3
    """
    e = _numbers("errors", errors)
    target = finite_scalar("target", target, positive=True)
    ok = np.isfinite(e) & (e <= target)
    if e.size == 0 or not ok[-1]:
        return None
    i = e.size - 1
    while i > 0 and ok[i - 1]:
        i -= 1
    return int(i)


def time_to_error_summary(ds, target: float = 1e-4, *, include_wrong: bool = True) -> dict[str, dict[str, float]]:
    """Time to ``target`` error of every method at the best and at the *safe* setting.

    For each method of a :func:`work_precision` dataset: ``best_time`` (s,
    :func:`time_to_error`: the cheapest point or log–log interpolation between grid
    neighbours), ``best_setting`` (the cheapest grid point meeting the target), and
    ``safe_setting``/``safe_time``: the loosest grid setting at which that run and every
    tighter one meet it (:func:`safe_index`), and its median wall time. The two differ
    where the achieved error is not monotone in the tolerance; NaN where the target is
    never met safely. Failed runs never count; ``include_wrong=False`` also drops
    silently wrong ones.
    """
    _check_benchmark_dataset(ds)
    out = {}
    for a, m in enumerate(ds["method"].values):
        rc = ds["run_class"].values[a]
        valid = rc >= 0
        keep = rc == OK if not include_wrong else (rc != FAILED) & valid
        err = np.where(keep, ds["displacement_error"].values[a], np.nan)[valid]
        times = ds["wall_time_median"].values[a][valid]
        setting = np.where(np.isfinite(ds["rtol"].values[a]), ds["rtol"].values[a], ds["dt"].values[a])[valid]
        best_t = time_to_error(err, times, target)
        meets = np.flatnonzero(np.isfinite(err) & (err <= target) & np.isfinite(times))
        best_s = float(setting[meets[np.argmin(times[meets])]]) if meets.size else float("nan")
        i = safe_index(err, target) if err.size else None
        out[str(m)] = {"best_time": best_t, "best_setting": best_s,
                       "safe_setting": float("nan") if i is None else float(setting[i]),
                       "safe_time": float("nan") if i is None else float(times[i])}
    return out


def markdown_table(ds) -> str:
    """A markdown table of every point of a :func:`work_precision` dataset."""
    lines = ["| method | setting | class | median time (s) | spread (s) | RHS calls | steps | "
             "max displacement error | max velocity error | energy error | collapse residual |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]

    def g(x, fmt=".3g"):
        return "—" if not np.isfinite(x) else format(float(x), fmt)

    for a, m in enumerate(ds["method"].values):
        for b in ds["tolerance"].values:
            rc = int(ds["run_class"].values[a, b])
            if rc < 0:
                continue
            rt, dt = ds["rtol"].values[a, b], ds["dt"].values[a, b]
            setting = f"rtol {rt:.0e}" if np.isfinite(rt) else f"dt {dt:.3g} s"
            lo, hi = ds["wall_time_min"].values[a, b], ds["wall_time_max"].values[a, b]
            cls = CLASS_NAMES[rc]
            if ds["below_reference"].values[a, b]:
                cls += " (below ref.)"
            if rc == FAILED:
                cls += f": {ds['message'].values[a, b][:60]}"
            v = {k: ds[k].values[a, b] for k in ("wall_time_median", "nrhs", "nsteps", "displacement_error",
                                                 "energy_error", "collapse_residual")}
            v["velocity_error"] = ds["velocity_error"].values[a, b] if "velocity_error" in ds else np.nan
            lines.append(f"| {m} | {setting} | {cls} | {g(v['wall_time_median'])} | {g(lo)}–{g(hi)} | "
                         f"{g(v['nrhs'], '.0f')} | {g(v['nsteps'], '.0f')} | {g(v['displacement_error'], '.2e')} | "
                         f"{g(v['velocity_error'], '.2e')} | "
                         f"{g(v['energy_error'], '.2e')} | {g(v['collapse_residual'], '.2e')} |")
    return "\n".join(lines) + "\n"


def save_benchmark(ds: xr.Dataset, path: str | os.PathLike) -> str:
    """Write a :func:`work_precision` dataset to netCDF atomically, with the package's encoding.

    The folder is created if needed; an existing file is replaced. Returns ``path`` as a str.
    """
    _check_benchmark_dataset(ds)
    write_netcdf(ds, file_path(path), make_folder=True)
    return os.fspath(path)


def _check_benchmark_dataset(ds) -> None:
    import xarray as xr

    if not isinstance(ds, xr.Dataset) or "method" not in ds.dims:
        raise InputError(f"ds: expected the xarray.Dataset of work_precision (dim 'method'), got {type(ds).__name__}")


# ---------------------------------------------------------------------------- charts
def _markers(ax, x, y, rc, below, color, label):
    """Plot one curve with its classes: ok filled, silently wrong red-edged open, greyed below the reference."""
    ok = np.isfinite(x) & np.isfinite(y) & (x > 0) & (y > 0)
    (line,) = ax.plot(np.where(ok, x, np.nan), np.where(ok, y, np.nan), "-", color=color, lw=1, alpha=0.6)
    good = ok & (rc == OK) & ~below
    grey = ok & (rc == OK) & below
    wrong = ok & (rc == SILENTLY_WRONG)
    ax.plot(x[good], y[good], "o", color=color, ms=5, label=label)
    ax.plot(x[grey], y[grey], "o", color="0.75", ms=5, mec=color)
    ax.plot(x[wrong], y[wrong], "X", color="none", mec="red", mew=1.5, ms=7)
    return line


def plot_work_precision(ds: xr.Dataset, prefix: str | os.PathLike, *, energy_setting: int | None = None) -> list[str]:
    """Write the four charts of a :func:`work_precision` dataset as PNG files.

    ``<prefix>_time.png`` (error against median wall time), ``<prefix>_nrhs.png``
    (error against RHS calls), ``<prefix>_tolerance.png`` (achieved against requested
    tolerance, adaptive methods; failed runs as triangles on the top edge) and
    ``<prefix>_energy.png`` (relative energy change over time at one setting per
    method: index ``energy_setting``, default the middle of each grid).
    Filled circles: ok; grey: within 10× of the reference's uncertainty; red crosses:
    silently wrong. Returns the paths written.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    _check_benchmark_dataset(ds)
    if not isinstance(prefix, (str, os.PathLike)):
        raise InputError(f"prefix: expected a file name prefix (str or path-like), got {prefix!r}")
    prefix = os.fspath(prefix)
    os.makedirs(os.path.dirname(os.path.abspath(prefix)), exist_ok=True)
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    methods = [str(m) for m in ds["method"].values]
    unc = float(ds.attrs.get("reference_uncertainty", np.nan))
    title = ds.attrs.get("scene_name", "")
    paths = []

    for xvar, suffix, xlabel in (("wall_time_median", "time", "median wall time (s)"),
                                 ("nrhs", "nrhs", "right-hand-side calls")):
        fig, ax = plt.subplots(figsize=(6.4, 4.6))
        for a, m in enumerate(methods):
            x = ds[xvar].values[a].astype(float)
            if xvar == "nrhs":
                x = np.where(ds["run_class"].values[a] == FAILED, np.nan, x)
            _markers(ax, x, ds["displacement_error"].values[a], ds["run_class"].values[a],
                     ds["below_reference"].values[a].astype(bool), colors[a % len(colors)], m)
        if np.isfinite(unc) and unc > 0:
            ax.axhline(unc, color="0.5", ls=":", lw=1, label="reference uncertainty")
        ax.set(xscale="log", yscale="log", xlabel=xlabel, ylabel="max displacement error",
               title=f"{title}: work–precision")
        ax.plot([], [], "X", color="none", mec="red", mew=1.5, label="silently wrong")
        ax.legend(fontsize=7, ncol=2)
        fig.tight_layout()
        path = f"{prefix}_{suffix}.png"
        save_figure(fig, path)
        paths.append(path)

    fig, ax = plt.subplots(figsize=(6.4, 4.6))
    for a, m in enumerate(methods):
        if not ds["adaptive"].values[a]:
            continue
        rt = ds["rtol"].values[a]
        rc = ds["run_class"].values[a]
        c = colors[a % len(colors)]
        _markers(ax, rt, ds["displacement_error"].values[a], rc, ds["below_reference"].values[a].astype(bool), c, m)
        failed = (rc == FAILED) & np.isfinite(rt)
        if failed.any():
            ax.plot(rt[failed], np.ones(failed.sum()), "v", color=c, ms=7, mec="k",
                    transform=ax.get_xaxis_transform(), clip_on=False)
    lim = np.array([np.nanmin(ds["rtol"].values), np.nanmax(ds["rtol"].values)]) if np.isfinite(
        ds["rtol"].values).any() else np.array([1e-10, 1e-3])
    ax.plot(lim, lim, "k--", lw=0.8, label="error = rtol")
    ax.plot([], [], "v", color="0.5", mec="k", label="failed")
    ax.set(xscale="log", yscale="log", xlabel="requested rtol", ylabel="achieved max displacement error",
           title=f"{title}: achieved against requested")
    ax.legend(fontsize=7, ncol=2)
    fig.tight_layout()
    path = f"{prefix}_tolerance.png"
    save_figure(fig, path)
    paths.append(path)

    fig, ax = plt.subplots(figsize=(6.4, 4.6))
    t = ds["time"].values
    for a, m in enumerate(methods):
        valid = np.flatnonzero(ds["run_class"].values[a] >= 0)
        if valid.size == 0:
            continue
        b = int(valid[valid.size // 2] if energy_setting is None else min(energy_setting, valid[-1]))
        rt, dt = ds["rtol"].values[a, b], ds["dt"].values[a, b]
        lab = f"{m} (rtol {rt:.0e})" if np.isfinite(rt) else f"{m} (dt {dt:.2g} s)"
        y = np.abs(ds["energy_deviation"].values[a, b])
        ax.plot(t, np.where(y > 0, y, np.nan), color=colors[a % len(colors)], lw=1, label=lab)
    ax.set(yscale="log", xlabel="time (s)", ylabel="|E(t) − E(0)| / E(0)", title=f"{title}: energy error over time")
    ax.legend(fontsize=7)
    fig.tight_layout()
    path = f"{prefix}_energy.png"
    save_figure(fig, path)
    paths.append(path)
    return paths


# ---------------------------------------------------------------------------- scenes
#: Heavy-to-light mass ratio of the ``"stiff"`` benchmark scene.
STIFF_MASS_RATIO = 1e4
#: Names of the built-in benchmark scenes.
BENCHMARK_SCENES = ("container", "precompressed", "stiff", "long")


def benchmark_scene(name: str, *, quick: bool = False) -> Scene:
    """One of the benchmark scenes, in SI units.

    ``"container"``
        the paper's granular container (140 beads), 0.2 m s-1, T = 2 program time
        units (2.0204e-3 s), 201 outputs.
    ``"precompressed"``
        60 steel beads of radius 4 mm against a same-material right wall under a
        static force F0 = 10 N (static overlap ~0.6 of the impact's peak overlap),
        struck at 0.2 m s-1: the wave reaches the wall and comes back.
    ``"stiff"``
        21 heavy steel beads (radius 4 mm) alternating with 20 light ones (radius
        0.4 mm, given a mass :data:`STIFF_MASS_RATIO` = 1e4 times smaller than the
        heavy ones), precompressed by F0 = 10 N: the light beads oscillate ~100×
        faster than the heavy ones, which carry the wave.
    ``"long"``
        1000 steel beads of radius 4 mm, 0.2 m s-1, long enough for the wave to cross
        about half the chain: a narrow wave among many beads at rest.

    ``quick=True`` gives smaller versions (fewer beads, shorter windows) for tests.
    """
    from .units import PROGRAM_UNITS

    if name == "container":
        chain = Chain.container(5, 20, 5) if quick else Chain.container()
        t_end = PROGRAM_UNITS.to_si(0.5 if quick else 2.0, "time")
        return Scene(chain, impact_velocity=0.2, t_end=t_end, n_out=51 if quick else 201)
    if name == "precompressed":
        n = 15 if quick else 60
        chain = Chain.uniform(n, 4e-3, right_wall="same", static_force=10.0)
        # the linear sound speed bounds the wave speed from below; there and back
        c0 = _sound_speed(chain)
        t_end = 2.0 * n * 8e-3 / c0 * (0.8 if quick else 1.0)
        return Scene(chain, impact_velocity=0.2, t_end=t_end, n_out=51 if quick else 201)
    if name == "stiff":
        n_heavy = 6 if quick else 21
        radii = [0.4e-3 if i % 2 else 4e-3 for i in range(2 * n_heavy - 1)]
        hertz = Chain.from_beads(radii)   # Hertz constants of the radii
        heavy = hertz.mass[0]
        mass = np.where(hertz.radius < 1e-3, heavy / STIFF_MASS_RATIO, heavy)
        chain = Chain(radius=hertz.radius, mass=mass, k=hertz.k, p=hertz.p, static_force=10.0,
                      materials=hertz.materials)
        t_end = (0.15e-3 if quick else 0.45e-3)
        return Scene(chain, impact_velocity=0.2, t_end=t_end, n_out=51 if quick else 201)
    if name == "long":
        n = 200 if quick else 1000
        chain = Chain.uniform(n, 4e-3)
        t_end = 0.5 * n * 8e-3 / _nesterenko_speed(chain, 0.2)
        return Scene(chain, impact_velocity=0.2, t_end=t_end, n_out=51 if quick else 201)
    raise InputError(f"name: unknown benchmark scene {name!r}; choose from {BENCHMARK_SCENES}")


def _sound_speed(chain: Chain) -> float:
    """Linear sound speed ``d √(p k δ0^(p−1)/m)`` of a uniform precompressed chain, in m s-1."""
    d = 2 * chain.radius[0]
    return float(d * math.sqrt(chain.p[0] * chain.k[0] * chain.delta0[0] ** (chain.p[0] - 1) / chain.mass[0]))


def _nesterenko_speed(chain: Chain, v: float) -> float:
    """Nesterenko's solitary-wave speed in a uniform Hertz chain for bead speed ``v`` (m s-1)."""
    d = 2 * chain.radius[0]
    c = math.sqrt(chain.k[0] * d ** (HERTZ_EXPONENT + 1) / chain.mass[0])
    return (16.0 / 25.0) ** 0.2 * c**0.8 * v**0.2

