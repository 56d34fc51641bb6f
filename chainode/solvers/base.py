"""The solver base: what every backend shares.

- :class:`Result`, one result code for every backend, with a message and a remedy per
  code (after diffrax's ``RESULTS``). A backend maps its own failure (a CVODE flag, a
  scipy status, a compiled loop's code) onto one of these, so that a sweep over
  ``method`` stores statuses that compare; datasets store the code's *name*
  (``result``) beside its number (``status``).
- :func:`parse_options`, one parser with one set of checks for the options several
  backends share (``first_step``, ``max_step``, ``min_step``, ``max_num_steps``), and
  :data:`MAX_NUM_STEPS`, the one default step limit.
- :func:`make_stats`, the one builder of :class:`~chainode.SolverStats`: a backend
  gives its counts and its :class:`Result`; the success flag and the message follow.

Backends *report*: a failed integration comes back as a trajectory with
``success = False`` and its result code; only :func:`chainode.solve` raises
(:class:`~chainode.SolverError`, when ``raise_on_failure``).

Examples
--------
>>> from chainode.solvers.base import Result
>>> Result.MAX_STEPS_REACHED.value, Result.MAX_STEPS_REACHED.name
(-3, 'MAX_STEPS_REACHED')
>>> Result.MAX_STEPS_REACHED.remedy
'raise max_num_steps, or loosen rtol (a fixed-step method: increase dt)'
>>> Result.from_status(-3) is Result.MAX_STEPS_REACHED
True
"""

from __future__ import annotations

import enum
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from .._validate import finite_scalar, positive_count
from ..errors import InputError
from ..trajectory import SolverStats
from .registry import DEFAULT_METHOD

__all__ = ["DEFAULT_METHOD", "MAX_NUM_STEPS", "SUCCESS_MESSAGE", "SHARED_OPTIONS", "Result", "StepOptions",
           "parse_options", "make_stats", "scalar_atol", "StateTolerance"]


#: Default limit of accepted steps of one whole solve, for every backend: far above any ordinary run.
MAX_NUM_STEPS = 10_000_000

#: The message of a successful solve.
SUCCESS_MESSAGE = "The solver successfully reached the end of the integration interval."

#: The options :func:`parse_options` checks, shared by several backends.
SHARED_OPTIONS = ("first_step", "max_step", "min_step", "max_num_steps")


class Result(enum.IntEnum):
    """The outcome of one integration, the same for every backend.

    Each member has a ``message`` (what happened) and a ``remedy`` (what to try). The
    numbers are stored as ``status``; negative is a failure.
    """

    SUCCESSFUL = 0
    STEP_UNDERFLOW = -1
    ENDED_EARLY = -2
    MAX_STEPS_REACHED = -3
    UNSTABLE_STEP = -4
    NOT_FINITE = -5
    ERROR_TEST_FAILURES = -6
    CONVERGENCE_FAILURES = -7
    LINEAR_SOLVER_FAILED = -8
    TOO_MUCH_ACCURACY = -9
    SOLVER_FAILED = -10
    POINT_RAISED = -100

    @property
    def message(self) -> str:
        """What this result means."""
        return _TEXT[self][0]

    @property
    def remedy(self) -> str:
        """What to try next ('' for success)."""
        return _TEXT[self][1]

    @property
    def success(self) -> bool:
        return self is Result.SUCCESSFUL

    @classmethod
    def from_status(cls, status: int) -> Result:
        """The member of a stored ``status`` number (an unknown number is ``SOLVER_FAILED``)."""
        try:
            return cls(int(status))
        except ValueError:
            return cls.SOLVER_FAILED

    def describe(self, detail: str = "") -> str:
        """``message`` (or ``detail`` where the backend says more), then the remedy."""
        text = detail or self.message
        return text if not self.remedy or self.remedy in text else f"{text}; {self.remedy}"


_TEXT: dict[Result, tuple[str, str]] = {
    Result.SUCCESSFUL: (SUCCESS_MESSAGE, ""),
    Result.STEP_UNDERFLOW: ("step size underflow: the step fell below what the solver can resolve (the roundoff "
                            "of t, or min_step)", "loosen rtol/atol or lower min_step; the problem may be singular "
                            "there"),
    Result.ENDED_EARLY: ("the solver finished before the last output time", "report this as a bug of the backend"),
    Result.MAX_STEPS_REACHED: ("too many steps: the step limit max_num_steps was reached",
                               "raise max_num_steps, or loosen rtol (a fixed-step method: increase dt)"),
    Result.UNSTABLE_STEP: ("the fixed step is beyond the method's stability limit",
                           "use a dt well below the limit (the default dt is safe) or an adaptive method"),
    Result.NOT_FINITE: ("the state or the right-hand side became inf or NaN", "reduce the step, or tighten rtol"),
    Result.ERROR_TEST_FAILURES: ("the error test failed repeatedly during one step, or with |h| = min_step",
                                 "lower min_step, loosen rtol, or use an explicit method (dp5)"),
    Result.CONVERGENCE_FAILURES: ("the nonlinear solver failed to converge repeatedly, or with |h| = min_step",
                                  "use Newton iteration (nonlinear_solver='newton'), lower min_step or loosen rtol "
                                  "(verlet on a dissipative chain: reduce dt)"),
    Result.LINEAR_SOLVER_FAILED: ("the linear solver failed", "loosen rtol/atol; check the step is not subnormal"),
    Result.TOO_MUCH_ACCURACY: ("the solver could not satisfy the accuracy demanded by rtol/atol",
                               "loosen rtol or atol"),
    Result.SOLVER_FAILED: ("the solver failed", "see the message; try another method"),
    Result.POINT_RAISED: ("the point raised before or during its solve (see the message)",
                          "fix the parameter the message names"),
}


@dataclass(frozen=True)
class StepOptions:
    """The shared step options, checked (s; ``None``: not given)."""

    first_step: float | None = None
    max_step: float | None = None
    min_step: float | None = None
    max_num_steps: int = MAX_NUM_STEPS


def parse_options(options: Mapping[str, Any], span: float) -> StepOptions:
    """Check the shared step options of one solve over a window of ``span`` seconds.

    One set of checks for every backend: steps are finite and > 0 (``min_step`` >= 0),
    ``first_step`` and ``min_step`` fit in the window, ``min_step <= max_step``, and a
    ``max_step`` that needs more than ``max_num_steps`` steps is refused up front.
    ``max_step = inf`` means no limit. Options a method does not take are refused
    earlier, by :func:`chainode.solve`.

    Raises
    ------
    InputError
        Naming the option and the fix.
    """
    max_num_steps = positive_count("max_num_steps", options.get("max_num_steps", MAX_NUM_STEPS))
    first = max_step = min_step = None
    if options.get("first_step") is not None:
        first = finite_scalar("first_step", options["first_step"], positive=True, unit="s")
        if first > span:
            raise InputError(f"first_step: {first!r} s exceeds the time window t_end - t_start = {span!r} s; "
                             "give a smaller step or None (estimated)")
    if options.get("max_step") is not None and options["max_step"] != math.inf:
        max_step = finite_scalar("max_step", options["max_step"], positive=True, unit="s")
        if span / max_step > max_num_steps:
            raise InputError(f"max_step: {max_step!r} s needs at least {span / max_step:.3g} steps over the window "
                             f"of {span!r} s, more than max_num_steps = {max_num_steps}; raise max_num_steps or "
                             "the step")
    if options.get("min_step") is not None:
        min_step = finite_scalar("min_step", options["min_step"], nonnegative=True, unit="s")
        if min_step > span:
            raise InputError(f"min_step: {min_step!r} s exceeds the time window t_end - t_start = {span!r} s; "
                             "give a smaller step (default 0)")
        if max_step is not None and min_step > max_step:
            raise InputError(f"min_step: {min_step!r} s exceeds max_step = {max_step!r} s")
    return StepOptions(first_step=first, max_step=max_step, min_step=min_step, max_num_steps=max_num_steps)


#: A :class:`StateTolerance` attribute not computed yet.
_NOT_YET = object()


class StateTolerance:
    """The absolute tolerance of every state of a chain of ``n_beads`` beads (interleaved ``[x1, v1, ...]``,
    SI, the dissipated work's last if it is a state), kept compact where it can be.

    ``values`` (shared: do not write into it) is either the whole array (``2 n_beads + work`` entries) or, when every
    displacement shares one tolerance and every velocity another, just ``[atol_x, atol_v]``
    (m, m s-1) and the work's (J): a long chain's tolerance then costs three numbers, not two
    per bead. :meth:`expand` (and ``np.asarray``) gives the whole array, entry for entry the
    same values; the active window reads either form (its buffer's tolerances are refilled
    from it), the full-chain loops and the scipy and CVODE backends take the whole array.

    Parameters
    ----------
    values : array_like
        The whole per-state array, or the compact ``[atol_x, atol_v(, atol_work)]``.
    n_beads : int
        Beads of the integrated chain.
    work : int
        1 if the dissipated work is a state (its tolerance last), else 0.

    Examples
    --------
    >>> from chainode.solvers.base import StateTolerance
    >>> tol = StateTolerance([1e-12, 1e-9], n_beads=3)
    >>> tol.compact, tol.expand().tolist()
    (True, [1e-12, 1e-09, 1e-12, 1e-09, 1e-12, 1e-09])
    """

    __slots__ = ("values", "n_beads", "work", "_whole", "_scalar")

    def __init__(self, values, n_beads: int, work: int = 0) -> None:
        v = np.array(values, dtype=float)
        if v.ndim != 1 or v.shape[0] not in (2 + work, 2 * n_beads + work):
            raise InputError(f"atol: expected {2 * n_beads + work} values (one per state) or {2 + work} "
                             f"(one per kind of state), got shape {v.shape}")
        self.values, self.n_beads, self.work = v, int(n_beads), int(work)
        self._whole = None
        self._scalar = _NOT_YET

    @property
    def compact(self) -> bool:
        """Whether ``values`` holds one tolerance per kind of state (not one per state)."""
        return self.values.shape[0] != 2 * self.n_beads + self.work or self.n_beads == 1

    @property
    def size(self) -> int:
        """Number of states (``2 n_beads + work``)."""
        return 2 * self.n_beads + self.work

    def expand(self) -> np.ndarray:
        """The whole per-state array (a new array; the same values as ``values`` holds)."""
        if not self.compact:
            return self.values.copy()
        n = 2 * self.n_beads
        a = np.empty(n + self.work)
        a[0:n:2] = self.values[0]
        a[1:n:2] = self.values[1]
        a[n:] = self.values[2:]
        return a

    def whole(self) -> np.ndarray:
        """The whole per-state array of :meth:`expand`, made once and shared by its callers (do not write
        into it): what the compiled full-chain loop reads on every solve of a scene."""
        if self._whole is None:
            self._whole = self.expand()
        return self._whole

    @property
    def scalar(self) -> float | None:
        """The tolerance every state shares (``SolverStats.atol``), or None if they differ."""
        if self._scalar is _NOT_YET:           # (NaN anywhere: None, as min == max is then False)
            self._scalar = float(self.values[0]) if self.values.min() == self.values.max() else None
        return self._scalar

    def __array__(self, dtype=None, copy=None) -> np.ndarray:
        a = self.expand()
        return a if dtype is None else a.astype(dtype, copy=False)

    def __truediv__(self, factor: float) -> StateTolerance:
        """Every tolerance divided by ``factor`` (the same form)."""
        return StateTolerance(self.values / factor, self.n_beads, self.work)

    def __repr__(self) -> str:
        form = "compact" if self.compact else "per state"
        return f"StateTolerance({self.values.tolist() if self.compact else '...'}, n_beads={self.n_beads}, " \
               f"work={self.work}) ({form})"


def scalar_atol(atol: np.ndarray | StateTolerance) -> float | None:
    """The ``SolverStats.atol`` of a per-state tolerance: its value if all states share it, else None."""
    if isinstance(atol, StateTolerance):
        return atol.scalar                  # (from the compact form as it is: no array of the chain's size)
    a = np.asarray(atol)
    return float(a[0]) if a.min() == a.max() else None


def make_stats(*, method: str, backend: str, result: Result, rtol: float, atol: np.ndarray | StateTolerance | None,
               nrhs: int, njac: int | None, nsteps: int | None, nreject: int | None, wall_time: float,
               t_reached: float, detail: str = "", extra: dict | None = None) -> SolverStats:
    """The :class:`~chainode.SolverStats` of one integration, from its counts and its :class:`Result`.

    ``detail`` is the backend's own account of a failure (with numbers: the step, the
    time, the flag); the result's remedy is appended unless it is already there. The
    result's name is kept in ``extra['result']``.
    """
    result = Result(result)
    message = SUCCESS_MESSAGE if result.success else result.describe(detail)
    return SolverStats(
        method=method, backend=backend, rtol=rtol, atol=None if atol is None else scalar_atol(atol),
        nrhs=int(nrhs), njac=njac, nsteps=nsteps, nreject=nreject, wall_time=float(wall_time),
        success=result.success, status=int(result), message=message, t_reached=float(t_reached),
        extra={**(extra or {}), "result": result.name},
    )
