"""A global error estimate on demand: re-solve, compare, flag.

Error control is local: a solver keeps each step's error near ``rtol`` and says nothing
about the error of the trajectory it returns. Solvers report success and return garbage
where the energy check cannot see it: a phase error of light beads whose energy is a
negligible share of the total, a heavy body that holds the energy, a run past the
predictability horizon of a chain whose contacts open and close many times.
:func:`verify` estimates the global error of a finished run the only way that needs no
exact solution: it solves the recorded part again, more accurately, and measures the
difference.

- An adaptive run is solved again with the same method at ``rtol / factor`` (default
  ``factor = 100``; the absolute tolerance shrinks by the same factor). Its own error
  is then about ``1/factor`` of the run's, so the difference estimates the run's error.
- A fixed-step run (velocity Verlet, second order) is solved again with the step divided
  by ``sqrt(factor)``.
- ``method=`` (and ``rtol=`` or ``dt=``) solves it again with a second method instead.

The estimate has three parts, each a number the run's user can hold against a bound:

``displacement``, ``velocity``
    ``max_(t, i) |y_i − y_check,i| / max_(t, i) |y_check|`` (global), and per bead divided
    by the bead's own amplitude (``*_per_bead``; beads that barely move read large there,
    so the flag uses the global measure).
``arrival``
    event times: every bead's arrival (the first time its ``|x|`` reaches 1 % of
    its largest value, interpolated between output samples) compared between the runs,
    relative to the time the wave took to get there (``arrival_relative``), and in s.
    Both runs are sampled at the same output times, so the interpolation errors of the
    two crossings largely cancel in their difference; the estimate is cheap (no further
    solve). Arrival times themselves, located on the solution independently of the
    output grid, come from :func:`chainode.arrival_times` (a few more solves per run).

A run is flagged (``exceeds``) when any of the three exceeds ``bound`` (default
``VERIFY_BOUND`` = 1e-3), or when the check itself fails. ``solve(..., verify=True)`` runs
it and attaches the estimate to the trajectory (``traj.error_estimate``); a flagged run is
marked suspect and warns.

The estimate is honest about what the run can be trusted for and no more: where the
dynamics amplify errors strongly (past the horizon of :func:`chainode.perturbation_growth`)
the check run is itself far from the truth, and a large difference then means that neither
run can be trusted, not how wrong the first one is.

Examples
--------
>>> import chainode as cn
>>> scene = cn.Scene(cn.Chain.uniform(10), impact_velocity=0.2, t_end=1e-4, n_out=51)
>>> est = cn.verify(cn.solve(scene, method="dp5", rtol=1e-8))
>>> bool(est.displacement < 1e-6), bool(est.exceeds), est.check_rtol
(True, False, 1e-10)
>>> loose = cn.solve(scene, method="dp5", rtol=1e-2, energy_bound=None)
>>> cn.verify(loose, bound=1e-4).exceeds
True
"""

from __future__ import annotations

import math
import time
import warnings
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ._validate import finite_scalar
from .errors import InputError
from .trajectory import Trajectory

__all__ = ["ErrorEstimate", "verify", "VERIFY_BOUND", "VERIFY_FACTOR", "verify_options"]

#: Default bound on the estimated global error (relative) beyond which a run is flagged.
VERIFY_BOUND = 1e-3
#: Default tightening of the check run (its error is about 1/factor of the run's).
VERIFY_FACTOR = 100.0


@dataclass(frozen=True, eq=False)
class ErrorEstimate:
    """The estimated global error of one run (see :func:`verify`).

    Attributes
    ----------
    displacement, velocity : float
        ``max |y − y_check| / max |y_check|`` over times and recorded beads (NaN if the
        quantity was not recorded or a run failed).
    displacement_per_bead, velocity_per_bead : ndarray
        ``max_t |y_i − y_check,i| / max_t |y_check,i|`` per recorded bead.
    arrival : ndarray
        Arrival-time difference per recorded bead, s (NaN where a bead is not reached).
    arrival_max : float
        Largest ``|arrival|``, s.
    arrival_relative : float
        Largest ``|arrival_i| / (t_arrival,i − t0)``: the relative error of the time the
        wave takes to reach a bead.
    bead : ndarray of int
        Labels of the recorded beads.
    bound : float
        The bound the estimate was held against.
    exceeds : bool
        True if any of ``displacement``, ``velocity``, ``arrival_relative`` exceeds
        ``bound`` or a run failed: the run should not be trusted to ``bound``.
    reasons : tuple of str
        What exceeded (or failed), in words.
    check_method : str
    check_rtol, check_dt : float
        Tolerance (NaN for fixed step) or step (s; NaN for adaptive) of the check run.
    check_wall_time : float
        What the check cost, s.
    check_success : bool
    """

    displacement: float
    velocity: float
    displacement_per_bead: np.ndarray
    velocity_per_bead: np.ndarray
    arrival: np.ndarray
    arrival_max: float
    arrival_relative: float
    bead: np.ndarray
    bound: float
    exceeds: bool
    reasons: tuple[str, ...]
    check_method: str
    check_rtol: float
    check_dt: float
    check_wall_time: float
    check_success: bool
    extra: dict = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        """The scalar fields (for a table or netCDF attributes)."""
        return {
            k: getattr(self, k)
            for k in (
                "displacement",
                "velocity",
                "arrival_max",
                "arrival_relative",
                "bound",
                "exceeds",
                "check_method",
                "check_rtol",
                "check_dt",
                "check_wall_time",
                "check_success",
            )
        }

    def __str__(self) -> str:
        what = f"rtol {self.check_rtol:.1e}" if math.isfinite(self.check_rtol) else f"dt {self.check_dt:.3g} s"
        verdict = ("exceeds the bound: " + "; ".join(self.reasons)) if self.exceeds else "within the bound"
        return (
            f"estimated global error (against {self.check_method} at {what}): displacement "
            f"{self.displacement:.2e}, velocity {self.velocity:.2e}, arrival times {self.arrival_relative:.2e} "
            f"(relative; {self.arrival_max:.2e} s); bound {self.bound:.1e}: {verdict}"
        )


#: Arrival level of the estimate, as a fraction of a bead's largest |displacement|.
ARRIVAL_FRACTION = 0.01


def _crossing_times(t: np.ndarray, X: np.ndarray, level: np.ndarray) -> np.ndarray:
    """First time each column of ``|X|`` reaches its ``level``, linearly interpolated; NaN if never.

    NaN rows (past a failure) never cross; a column whose level is not positive and
    finite gets NaN.
    """
    A = np.abs(np.asarray(X, dtype=float))
    lev = np.broadcast_to(np.asarray(level, dtype=float), (A.shape[1],))
    out = np.full(A.shape[1], np.nan)
    with np.errstate(invalid="ignore"):
        hit = A >= lev[None, :]
    for c in range(A.shape[1]):
        idx = np.flatnonzero(hit[:, c])
        if not (np.isfinite(lev[c]) and lev[c] > 0) or idx.size == 0:
            continue
        j = int(idx[0])
        if j == 0:
            out[c] = t[0]
            continue
        a0, a1 = A[j - 1, c], A[j, c]
        w = (lev[c] - a0) / (a1 - a0) if a1 > a0 else 1.0
        out[c] = t[j - 1] + w * (t[j] - t[j - 1])
    return out


def _nanmax(a: np.ndarray) -> float:
    a = np.asarray(a, dtype=float)
    return float(np.nanmax(a)) if a.size and np.isfinite(a).any() else float("nan")


def _compare(a: np.ndarray | None, b: np.ndarray | None) -> tuple[float, np.ndarray]:
    """Global and per-column relative differences of ``a`` against ``b``."""
    if a is None or b is None:
        return float("nan"), np.zeros(0)
    d = np.abs(a - b)
    with np.errstate(invalid="ignore", divide="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        amp = np.nanmax(np.abs(b), axis=0)
        scale = np.nanmax(amp)
        per = np.nanmax(d, axis=0) / np.where(amp > 0, amp, np.nan)
        g = float(np.nanmax(d) / scale) if scale > 0 else float("nan")
    if not np.all(np.isfinite(a)):
        g = float("inf")
    return g, per


def verify_options(verify: Any) -> dict[str, Any] | None:
    """The keyword arguments of :func:`verify` meant by ``solve(..., verify=value)``.

    ``None`` or ``False``: no check; ``True``: the defaults; a number: the ``bound``; a
    mapping: the keyword arguments themselves.
    """
    if verify is None or verify is False or isinstance(verify, np.bool_) and not verify:
        return None
    if verify is True or isinstance(verify, np.bool_):
        return {}
    if isinstance(verify, Mapping):
        allowed = {"bound", "factor", "method", "rtol", "atol", "dt", "options"}
        for k in verify:
            if k not in allowed:
                raise InputError(f"verify: {k!r} is not an option of chainode.verify; use {sorted(allowed)}")
        return dict(verify)
    if isinstance(verify, (int, float, np.floating, np.integer)) and not isinstance(verify, bool):
        return {"bound": finite_scalar("verify", verify, positive=True)}
    raise InputError(
        f"verify: expected True, False, a bound (a number > 0) or a dict of chainode.verify options, got {verify!r}"
    )


def verify(
    traj: Trajectory,
    *,
    bound: float = VERIFY_BOUND,
    factor: float = VERIFY_FACTOR,
    method: str | None = None,
    rtol: float | None = None,
    atol: Any = None,
    dt: float | None = None,
    options: Mapping[str, Any] | None = None,
) -> ErrorEstimate:
    """Estimate the global error of ``traj`` by solving its scene again, more accurately.

    Parameters
    ----------
    traj : Trajectory
        A finished run (from :func:`chainode.solve`).
    bound : float
        Relative error beyond which the run is flagged (default 1e-3, ``VERIFY_BOUND``).
    factor : float
        How much more accurate the check run is (> 1; default 100): ``rtol / factor``
        for an adaptive method, ``dt / sqrt(factor)`` for a fixed-step (second-order) one.
    method : str, optional
        Check with this method instead of the run's own.
    rtol : float, optional
        Relative tolerance of the check run (default ``traj``'s ``rtol / factor``, or
        1e-10 for an adaptive ``method`` checking a fixed-step run), at least 1e-13.
    atol : float or array_like, optional
        Absolute tolerance of the check run (default: the scene's default at its rtol).
    dt : float, optional
        Step of a fixed-step check run, s (default the run's ``dt / sqrt(factor)``).
    options : mapping, optional
        Further :func:`chainode.solve` options of the check run.

    Returns
    -------
    ErrorEstimate

    Raises
    ------
    InputError
        If an argument is unusable (naming it).
    """
    from .solvers.api import RTOL_MIN, SuspectResultWarning, solve
    from .solvers.registry import get_method

    if not isinstance(traj, Trajectory):
        raise InputError(f"traj: expected a chainode Trajectory (from solve), got {type(traj).__name__}")
    bound = finite_scalar("bound", bound, positive=True)
    factor = finite_scalar("factor", factor, positive=True)
    if not factor > 1:
        raise InputError(f"factor: the check run must be more accurate than the run (factor > 1), got {factor!r}")
    if options is not None and not isinstance(options, Mapping):
        raise InputError(f"options: expected a dict of solve options, got {options!r}")
    s = traj.stats
    own = get_method(s.method)
    check = get_method(method) if method is not None else own
    kw: dict[str, Any] = dict(options or {})
    if check.adaptive:
        if rtol is None:
            rtol = s.rtol / factor if (check is own and math.isfinite(s.rtol)) else 1e-10
            rtol = max(rtol, 1e-13, 10 * RTOL_MIN)
        rtol = finite_scalar("rtol", rtol, positive=True)
        if check is own and math.isfinite(s.rtol) and not rtol < s.rtol:
            raise InputError(
                f"rtol: the check must be tighter than the run (rtol {s.rtol:g}), got {rtol:g}; at the "
                "tightest tolerance chainode allows (1e-13) check with a second method instead, "
                "e.g. verify(traj, method='DOP853', rtol=1e-13)"
            )
        kw["rtol"], kw["atol"] = rtol, atol
        c_rtol, c_dt = rtol, float("nan")
    else:
        if dt is None:
            run_dt = s.extra.get("dt") if check is own else None
            if run_dt is None:
                raise InputError(f"dt: give the step (s) of the {check.name!r} check run; the run has none to refine")
            dt = float(run_dt) / math.sqrt(factor)
        dt = finite_scalar("dt", dt, positive=True, unit="s")
        kw["dt"] = dt
        c_rtol, c_dt = float("nan"), dt
    t0 = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SuspectResultWarning)
        ref = solve(traj.scene, check.name, raise_on_failure=False, energy_bound=None, **kw)
    wall = time.perf_counter() - t0
    n = traj.bead.size
    nan = float("nan")
    reasons = []
    if not s.success:
        reasons.append(f"the run failed ({s.message})")
    if not ref.stats.success:
        reasons.append(f"the check run ({check.name}) failed: {ref.stats.message}")
    if reasons:
        return ErrorEstimate(
            nan,
            nan,
            np.full(n, nan),
            np.full(n, nan),
            np.full(n, nan),
            nan,
            nan,
            np.asarray(traj.bead),
            bound,
            True,
            tuple(reasons),
            check.name,
            c_rtol,
            c_dt,
            wall,
            bool(ref.stats.success),
        )
    gx, px = _compare(traj.displacement, ref.displacement)
    gv, pv = _compare(traj.velocity, ref.velocity)
    arrival = np.full(n, nan)
    rel = nan
    if traj.displacement is not None:
        with np.errstate(invalid="ignore"), warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            level = ARRIVAL_FRACTION * np.nanmax(np.abs(ref.displacement), axis=0)
        ta_ref = _crossing_times(ref.time, ref.displacement, level)
        arrival = _crossing_times(traj.time, traj.displacement, level) - ta_ref
        span = ta_ref - traj.scene.t_start
        with np.errstate(invalid="ignore", divide="ignore"):
            r = np.abs(arrival) / np.where(span > 0, span, np.nan)
        # a bead reached by one run and not by the other is an arrival error of the whole window
        missed = np.isfinite(ta_ref) != np.isfinite(_crossing_times(traj.time, traj.displacement, level))
        if missed.any():
            r = np.where(missed, 1.0, r)
        rel = _nanmax(r)
    amax = _nanmax(np.abs(arrival))
    for name, v in (("displacement", gx), ("velocity", gv), ("arrival times", rel)):
        if not v <= bound and not math.isnan(v):
            reasons.append(f"{name} {v:.2e} > {bound:.1e}")
    return ErrorEstimate(
        gx,
        gv,
        px if px.size else np.full(n, nan),
        pv if pv.size else np.full(n, nan),
        arrival,
        amax,
        rel,
        np.asarray(traj.bead),
        bound,
        bool(reasons),
        tuple(reasons),
        check.name,
        c_rtol,
        c_dt,
        wall,
        True,
    )
