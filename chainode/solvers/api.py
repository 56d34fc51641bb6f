"""``solve``: one entry point for every integration method."""

from __future__ import annotations

import dataclasses
import warnings
from typing import Any

import numpy as np

from .._validate import finite_array, finite_scalar
from ..errors import InputError, SolverError, SuspectResultWarning
from ..scene import Scene
from ..trajectory import Trajectory
from .base import DEFAULT_METHOD, Result, StateTolerance
from .registry import get_method

__all__ = ["solve", "resolve_atol", "resolve_tolerance", "RTOL_MIN", "ENERGY_BOUND", "SuspectResultWarning"]

#: Default relative energy change beyond which a result is flagged as suspect.
ENERGY_BOUND = 1e-3


#: Smallest relative tolerance accepted: 100 machine epsilons.
RTOL_MIN = 100 * np.finfo(float).eps


def resolve_atol(scene: Scene, rtol: float, atol) -> np.ndarray:
    """The per-state absolute tolerance (interleaved, SI) for ``scene``.

    ``atol=None`` gives ``rtol`` times the scene's characteristic displacement and
    velocity (:meth:`Scene.characteristic_scales`), divided by ``sqrt(2M)``. The
    solvers' error norms are RMS over all ``2M`` states, so an error on the few beads
    that carry the wave would be diluted by the beads at rest; the ``sqrt(2M)`` makes
    an error concentrated on one state count as in a max norm. A scalar applies to every state
    (in SI, mixing m and m s-1: rarely what you want); an array of length ``2M`` is
    used as it is. The whole array of :func:`resolve_tolerance`.
    """
    return resolve_tolerance(scene, rtol, atol).expand()


def resolve_tolerance(scene: Scene, rtol: float, atol) -> StateTolerance:
    """:func:`resolve_atol` in its compact form (:class:`~chainode.solvers.base.StateTolerance`).

    The default and a scalar ``atol`` give one tolerance per kind of state (displacement,
    velocity, the dissipated work): three numbers whatever the chain's length. An array
    is kept whole. The values are those of :func:`resolve_atol`, entry for entry. The default
    is computed once per scene and ``rtol`` and shared by their solves (read-only, as every
    :class:`~chainode.solvers.base.StateTolerance`'s ``values``).

    Raises
    ------
    InputError
        ``atol`` not positive, not finite, or an array of the wrong length.
    """
    M = scene.model_chain.n_beads
    n = 2 * M
    P = scene.kernel_params()
    work = int(P.dissipative)                   # the dissipated work is integrated as one more state
    if isinstance(atol, StateTolerance) and (atol.n_beads, atol.work) == (M, work):
        finite_array("atol", atol.values, positive=True)    # (resolved for this scene, e.g. by a check run)
        return atol
    if atol is None:                           # a function of the scene and rtol alone: computed once per scene
        if rtol != rtol:
            return _default_tolerance(scene, rtol, work)
        return scene._cached(("default_atol", float(rtol)), lambda: _default_tolerance(scene, rtol, work))
    if isinstance(atol, StateTolerance):
        if atol.n_beads != M:
            raise InputError(f"atol: a StateTolerance of a chain of {atol.n_beads} beads, for a scene of {M}; "
                             "build it for this scene's chain (or pass a number or one value per state)")
        atol = atol.expand()
    if np.ndim(atol) == 0:
        a = finite_scalar("atol", atol, positive=True)
        return StateTolerance([a, a] + _work_atol(scene, rtol, work), M, work)
    if work and np.size(atol) == n + 1:         # already with the dissipated work's tolerance
        return StateTolerance(finite_array("atol", atol, positive=True, size=n + 1), M, 1)
    a = finite_array("atol", atol, positive=True, size=n)
    return StateTolerance(np.concatenate([a, _work_atol(scene, rtol, work)]), M, work)


def _default_tolerance(scene: Scene, rtol: float, work: int) -> StateTolerance:
    """The default of :func:`resolve_tolerance` (``atol=None``): ``rtol`` times the scene's scales over ``sqrt(2M)``."""
    n = 2 * scene.model_chain.n_beads
    xs, vs = scene.characteristic_scales()
    values = [rtol * xs / np.sqrt(n), rtol * vs / np.sqrt(n)] + _work_atol(scene, rtol, work)
    return StateTolerance(values, n // 2, work)


def _work_atol(scene: Scene, rtol: float, work: int) -> list[float]:
    """The dissipated work's absolute tolerance (J), as a list of one (``[]`` when the work is no state):
    ``rtol`` (1e-8 for a fixed-step method, whose rtol is NaN) times the scene's energy scale, over
    ``sqrt(2M)`` as the states' defaults are."""
    if not work:
        return []
    r = rtol if rtol == rtol else 1e-8
    return [r * _energy_scale(scene) / np.sqrt(2 * scene.model_chain.n_beads)]


def _energy_scale(scene: Scene) -> float:
    """The scene's energy scale (J): its initial energy above the static state, or 1 J if zero."""
    e = abs(scene.initial_energy())
    return e if e > 0 else 1.0


def solve(scene: Scene, method: str = DEFAULT_METHOD, *, rtol: float = 1e-8, atol: float | np.ndarray | None = None,
          raise_on_failure: bool = True, energy_bound: float | None = ENERGY_BOUND,
          verify: Any = None, strain_bound: Any = "law", **options: Any) -> Trajectory:
    """Integrate ``scene`` with ``method`` and return the recorded :class:`Trajectory`.

    Parameters
    ----------
    scene : Scene
        The chain, its initial condition and what to record (SI units).
    method : str
        An integration method; see :func:`chainode.available_methods`. Default
        ``'dp5'`` (compiled Dormand–Prince 5(4) with PI control: the fastest to a given
        error on the reference scene), the default of configurations, sweeps and the
        command line too. scipy's ``'DOP853'``, ``'RK45'``, ``'LSODA'``, ``'Radau'`` are
        always available as well.
    rtol : float
        Relative tolerance, in (0, 1). Default 1e-8.
    atol : None, float or array_like
        Absolute tolerance; ``None`` scales it to the scene (see :func:`resolve_atol`).
    raise_on_failure : bool
        If True (default) a failed solve raises :class:`~chainode.SolverError`, which
        carries the partial trajectory; if False the trajectory comes back with
        ``stats.success`` False and NaN past the time reached.
    energy_bound : float or None
        Every solve checks its own energy: if the relative energy change over the run
        exceeds ``energy_bound`` (default 1e-3), ``stats.suspect`` is set and a
        :class:`SuspectResultWarning` is issued, whatever the solver said. Solvers
        report success at loose tolerances while returning garbage; this check needs no
        reference solution. ``None`` switches it off.
    verify : bool, float or dict, optional
        Also estimate the run's global error by solving it again more accurately
        (:func:`chainode.verify`): ``True`` with the defaults (``rtol / 100``, bound
        1e-3), a number as the bound, a dict of :func:`chainode.verify` options. The
        estimate is ``traj.error_estimate``; a run beyond the bound is marked suspect
        and warns (:class:`SuspectResultWarning`). Default: no check.
    strain_bound : 'law', float or None
        Every solve also checks that its overlaps stayed small against the beads, where
        the contact law is a model of the contact: the largest strain ``δ / R*``
        (overlap over the contact's reduced radius, :mod:`chainode.contact_validity`) against
        each law's :attr:`~chainode.ContactLaw.max_strain` (``'law'``, default;
        0.1 for the shipped laws) or this number. A run beyond it is marked suspect and
        warns (:class:`~chainode.ContactValidityWarning`); the check is
        ``traj.validity``. ``None`` switches it off.
    **options
        Method-specific options (for instance ``first_step``, ``max_step`` in s).
        An unknown option raises :class:`~chainode.InputError` naming it.

    Returns
    -------
    Trajectory

    Examples
    --------
    >>> import chainode as cn
    >>> chain = cn.Chain.uniform(2, radius=4e-3)
    >>> scene = cn.Scene(chain, impact_velocity=0.1, t_end=5e-5, n_out=11)
    >>> traj = cn.solve(scene, method="DOP853", rtol=1e-10)
    >>> bool(traj.stats.success), traj.displacement.shape
    (True, (11, 2))
    >>> bool(traj.energy_error < 1e-7)
    True
    """
    if not isinstance(scene, Scene):
        raise InputError(f"scene: expected a chainode Scene, got {type(scene).__name__}")
    info = get_method(method)
    rtol = finite_scalar("rtol", rtol)            # checked for every method: a fixed-step one ignores a valid one
    if not 0.0 < rtol < 1.0:
        raise InputError(f"rtol: must lie in (0, 1), got {rtol!r}")
    if info.adaptive:
        if rtol < RTOL_MIN:
            raise InputError(f"rtol: {rtol!r} is below 100 machine epsilons ({RTOL_MIN:.3g}), which no "
                             "method in double precision can honour; use rtol >= 2.3e-14")
    else:
        rtol = float("nan")
    atol_arr = resolve_tolerance(scene, rtol if info.adaptive else 1e-8, atol)
    for name in options:
        if name not in info.options:
            raise InputError(f"{name}: not an option of method {info.name!r}; its options are "
                             f"{list(info.options) or 'none'}")
    if not isinstance(raise_on_failure, (bool, np.bool_)):
        raise InputError(f"raise_on_failure: expected True or False, got {raise_on_failure!r}")
    if energy_bound is not None:
        energy_bound = finite_scalar("energy_bound", energy_bound, positive=True)
    from ..verify import VERIFY_FACTOR, verify_options

    check = verify_options(verify)
    from ..contact_validity import _check_bound, overlap_validity, warn_if_outside

    if strain_bound is not None:
        _check_bound(strain_bound)                          # a bad value fails before the run
    scene.chain.check_static_equilibrium()
    traj = info.run(scene, rtol, atol_arr, dict(options))
    e_err = traj.energy_error
    suspect = bool(energy_bound is not None and traj.stats.success and not e_err <= energy_bound)
    if suspect:
        warnings.warn(f"{info.name}: the solver reported success but the energy changed by {e_err:.3g} "
                      f"(relative) > energy_bound = {energy_bound:g}: the result is suspect; tighten rtol "
                      "(or use a smaller step)", SuspectResultWarning, stacklevel=2)
    validity = overlap_validity(traj, strain_bound)       # reads the scene and the overlaps, not the stats
    traj = dataclasses.replace(traj, validity=validity, stats=dataclasses.replace(
        traj.stats, energy_error=e_err, suspect=bool(suspect or (traj.stats.success and validity.exceeds)),
        extra={**traj.stats.extra, **validity.to_dict()} if validity.basis != "not checked" else traj.stats.extra))
    if traj.stats.success:
        warn_if_outside(info.name, validity)
    if check is not None:
        from ..verify import verify as _verify

        if "atol" not in check and "method" not in check and "rtol" not in check and info.adaptive:
            check["atol"] = atol_arr / check.get("factor", VERIFY_FACTOR)
        est = _verify(traj, **check)
        traj = dataclasses.replace(traj, error_estimate=est, stats=dataclasses.replace(
            traj.stats, suspect=bool(traj.stats.suspect or (traj.stats.success and est.exceeds))))
        if traj.stats.success and est.exceeds:
            warnings.warn(f"{info.name}: the solver reported success but its {est}; tighten rtol (or use a "
                          "smaller step), or shorten the window", SuspectResultWarning, stacklevel=2)
    if raise_on_failure and not traj.stats.success:
        s = traj.stats
        raise SolverError(f"{info.name}: {s.message} (status {s.status} {Result.from_status(s.status).name}, "
                          f"reached t = {s.t_reached:.6g} s "
                          f"of {scene.t_end:.6g} s); pass raise_on_failure=False to get the partial "
                          "trajectory back", status=s.status, t_reached=s.t_reached, trajectory=traj)
    return traj
