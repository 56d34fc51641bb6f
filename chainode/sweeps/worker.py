"""What a worker process runs: build and solve the points of one block.

A block is one task. The worker builds each point's :class:`~chainode.Scene` with the
sweep's builder (:func:`chainode.params.scene_from_params` by default), solves it with
``chainode.solve(..., raise_on_failure=False)`` and sends back what the parent needs to
write (:func:`run_block`). A point whose scene cannot be built, or whose solve raises,
is recorded as failed (status :data:`STATUS_EXCEPTION`, its message, NaN data); the
block goes on. A worker's solve writes no file (the workers of a local pool may be handed
block files to write, :mod:`chainode.sweeps.writer`).
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, replace

import numpy as np

from ..encoding import json_text
from ..errors import ChainodeError, InputError
from ..params import BUILDER_PARAMETERS, resolve_params, scene_from_params, solver_settings, time_scale
from ..solvers.base import Result

#: The arrays of a point's record with one row per output time (the rest are per point or per bead).
TIME_ARRAYS = ("displacement", "velocity", "force", "overlap", "energy", "dissipated", "time_phys")

__all__ = ["STATUS_EXCEPTION", "SOLVED", "Layout", "BEAD_KEYS", "warm_up", "warm_up_all", "load_builder", "scale_of",
           "reference_times", "run_block", "run_group", "SPLIT_METHODS", "SPLIT_MIN_TIMES", "record_parts",
           "join_parts"]

#: Status code of a point whose scene could not be built or whose solve raised.
STATUS_EXCEPTION = int(Result.POINT_RAISED)

#: The provenance of a point solved directly: not rescaled (``rescaled_from = -1``), not verified.
SOLVED = {"rescaled_from": -1, "rescale_factor": 1.0, "verify_residual": float("nan")}

_WARM: set[str] = set()


def warm_up(method: str) -> None:
    """Solve a two-bead scene once per process and method (loads the compiled code)."""
    if method.lower() in _WARM:
        return
    from ..chain import Chain
    from ..scene import Scene
    from ..solvers import solve

    scene = Scene(Chain.uniform(2, radius=1e-3), impact_velocity=0.1, t_end=2e-6, n_out=3)
    try:
        solve(scene, method=method, rtol=1e-6, raise_on_failure=False, energy_bound=None)
    except ChainodeError:
        pass  # an unknown method fails again, and is recorded, at the point itself
    _WARM.add(method.lower())


def warm_up_all(methods: Sequence[str]) -> None:
    for method in methods:
        warm_up(method)


@dataclass(frozen=True)
class Layout:
    """What every point of a sweep records.

    ``times`` are the output times of the λ = 1 clock (``time_mapping = 'scaled'``)
    or the common physical output times (``'physical'``), in s.
    """

    times: np.ndarray
    t_start: float
    bead: np.ndarray
    contact: np.ndarray
    quantities: tuple[str, ...]
    mapping: str
    #: Radii and masses of the recorded beads when every point has the same beads (then they
    #: are coordinates on ``bead`` alone, which ``open_mfdataset`` does not repeat along ``point``).
    radius: np.ndarray | None = None
    mass: np.ndarray | None = None


#: Sweep parameters that change the beads (their number, radii or masses).
BEAD_KEYS = frozenset({"chain", "n_left", "n_middle", "n_right", "r_large", "r_small", "radius_ratio", "n_beads",
                       "radius", "material"}) | frozenset(BUILDER_PARAMETERS)


def load_builder(ref: str | None) -> Callable:
    """The builder function a sweep names (:func:`chainode.params.scene_from_params` for None)."""
    from ..builders import load_builder as load_named

    return scene_from_params if ref is None else load_named(ref)


def scale_of(builder: str | None, params: Mapping) -> float:
    return time_scale(resolve_params(params)) if builder is None else 1.0


def reference_times(scene, scale: float) -> np.ndarray:
    """The scene's output times on the λ = 1 clock: ``t0 + (t − t0) / scale``."""
    t0 = scene.t_start
    return t0 + (np.asarray(scene.times) - t0) / scale


def _check_layout(scene, layout: Layout, scale: float) -> None:
    tau = reference_times(scene, scale)
    span = float(np.max(np.abs(layout.times))) or 1.0
    if tau.size != layout.times.size or not np.allclose(tau, layout.times, rtol=1e-12, atol=1e-12 * span):
        raise InputError("t_end: this point's output times differ from the sweep's; every point records the "
                         "same window (shrunk by lam^(-(p-1)/(p+1)) with scale_time)")
    if not np.array_equal(scene.bead_labels, layout.bead):
        raise InputError("beads: this point records other beads than the sweep's first point")
    if tuple(scene.quantities) != layout.quantities:
        raise InputError("quantities: this point records other quantities than the sweep's first point")


def _record(traj, scene) -> dict:
    """What the parent needs of one solved point (the recorded arrays and the statistics)."""
    s = traj.stats
    idx = scene.bead_index
    ch = scene.model_chain
    return {
        "displacement": traj.displacement, "velocity": traj.velocity, "force": traj.force,
        "overlap": traj.overlap, "energy": traj.energy, "time_phys": np.asarray(traj.time, dtype=float),
        "dissipated": np.zeros(len(traj.time)) if traj.dissipated is None else traj.dissipated,   # 0: elastic
        "radius": ch.radius[idx], "mass": ch.mass[idx], "impact_velocity": float(scene.impact_velocity),
        "stats": {"method": s.method, "backend": s.backend, "nrhs": s.nrhs, "njac": s.njac, "nsteps": s.nsteps,
                  "nreject": s.nreject, "wall_time": s.wall_time, "success": bool(s.success),
                  "suspect": bool(getattr(s, "suspect", False)), "status": int(s.status),
                  "t_reached": float(s.t_reached), "message": str(s.message),
                  "energy_error": float(traj.energy_error),
                  "solver_extra": json_text(s.extra), **SOLVED},
    }


def _failed_point(layout: Layout, method: str, error: BaseException, n_times: int | None = None) -> dict:
    """The record of a point whose scene could not be built or whose solve raised."""
    nt, nb, nc = layout.times.size if n_times is None else n_times, layout.bead.size, layout.contact.size
    q = set(layout.quantities)
    shape = {"displacement": (nt, nb), "velocity": (nt, nb), "force": (nt, nc), "overlap": (nt, nc)}
    out = {name: (np.full(sh, np.nan) if name in q else None) for name, sh in shape.items()}
    out.update(energy=np.full(nt, np.nan), dissipated=np.full(nt, np.nan), time_phys=np.full(nt, np.nan),
               radius=np.full(nb, np.nan),
               mass=np.full(nb, np.nan), impact_velocity=float("nan"))
    out["stats"] = {"method": method, "backend": "none", "nrhs": 0, "njac": 0, "nsteps": None, "nreject": None,
                    "wall_time": 0.0, "success": False, "suspect": False, "status": STATUS_EXCEPTION,
                    "t_reached": float("nan"), "message": f"{type(error).__name__}: {error}",
                    "energy_error": float("nan"), "solver_extra": "{}", **SOLVED}
    return out


def _solve_point(builder: str | None, params: Mapping, layout: Layout) -> dict:
    """Build and solve one point; never raises for a bad point (it is recorded)."""
    from ..solvers import solve
    from ..solvers.api import SuspectResultWarning

    settings = solver_settings(params)
    try:
        scene = load_builder(builder)(params)
        _check_layout(scene, layout, scale_of(builder, params))
        with warnings.catch_warnings():  # recorded as the point's 'suspect' flag instead
            warnings.simplefilter("ignore", SuspectResultWarning)
            traj = solve(scene, raise_on_failure=False, **settings)
    except Exception as e:  # noqa: BLE001 - any failure of one point is recorded, not raised
        return _failed_point(layout, str(settings["method"]), e)
    return _record(traj, scene)


def run_block(builder: str | None, items: list[tuple[int, dict]], layout: Layout) -> list[dict]:
    """The task a worker runs: solve the points of one block, in order."""
    for method in dict.fromkeys(str(solver_settings(p)["method"]) for _, p in items):
        warm_up(method)
    return [_solve_point(builder, params, layout) for _, params in items]


def run_group(builder: str | None, params: dict, union: np.ndarray, layout: Layout,
              part: tuple[int, int] | None = None) -> dict:
    """The task of a group of images: solve its representative at the ``union`` of the mapped output times.

    Returns the representative's record at every time of ``union`` (the parent rescales it
    for each member, :func:`chainode.sweeps.symmetry.member_record`); a failure is recorded.
    With ``part = (start, stop)`` the whole window is integrated the same (to the end of the
    union) but only ``union[0]`` and ``union[start:stop]`` are recorded (:func:`join_parts`).
    """
    from ..solvers import solve
    from ..solvers.api import SuspectResultWarning

    settings = solver_settings(params)
    warm_up(str(settings["method"]))
    union = np.asarray(union, dtype=float)
    times = union if part is None else np.concatenate([union[:1], union[max(1, part[0]):part[1]]])
    try:
        scene = load_builder(builder)(params)
        _check_layout(scene, layout, scale_of(builder, params))
        scene = replace(scene, t_end=max(float(scene.t_end), float(union[-1])), t_out=tuple(times.tolist()))
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", SuspectResultWarning)
            traj = solve(scene, raise_on_failure=False, **settings)
    except Exception as e:  # noqa: BLE001 - recorded for every member of the group
        return _failed_point(layout, str(settings["method"]), e, n_times=times.size)
    return _record(traj, scene)


#: Methods whose steps depend on the window's end alone, never on the output times (their dense
#: output is evaluated on the steps as taken): recording a union in parts gives the same numbers.
SPLIT_METHODS = frozenset({"dp5"})

#: Output times of a representative's recording from which it is recorded in parts, one per worker
#: (each part integrates the whole window again, and the parts travel through the parent to be joined:
#: worth it where evaluating and recording the outputs costs more than both). Set from the crossover
#: ``studies/symmetric_sweeps.py`` measures on 2 workers (docs/sweep.rst): there the parts saved little wall
#: time, for much more CPU, at the unions :data:`~chainode.sweeps.symmetry.MAX_UNION_BYTES` lets a group of
#: the container's sweeps hold, so with that cap and rows of that size no union is recorded in parts; a
#: larger cap, or narrower rows, reach it.
SPLIT_MIN_TIMES = 1_000_000

#: What two parts of one recording must agree on: they are the same integration.
_SAME_RUN = ("method", "backend", "nrhs", "njac", "nsteps", "nreject", "status", "t_reached", "success")
_VALIDITY = ("max_strain", "strain_limit", "strain_contact", "strain_basis")


def record_parts(params: Mapping, union: np.ndarray, n_workers: int) -> list[tuple[int, int]] | None:
    """The parts ``(start, stop)`` of ``union`` to record on separate workers, or None to record it in one."""
    method = str(solver_settings(params).get("method", "")).lower()
    n = min(int(n_workers), union.size // max(1, SPLIT_MIN_TIMES // 2))
    if method not in SPLIT_METHODS or n < 2 or union.size < SPLIT_MIN_TIMES:
        return None
    edges = np.linspace(0, union.size, n + 1).round().astype(int)
    return [(int(a), int(b)) for a, b in zip(edges[:-1], edges[1:])]


def _same(a, b) -> bool:
    """Whether two statistics of parts agree (NaN agrees with NaN: a failed part's ``t_reached``)."""
    return a == b or (isinstance(a, float) and isinstance(b, float) and a != a and b != b)


def _severity(extra: Mapping) -> float:
    """How close a part's worst contact is to its bound: strain over limit, as
    :func:`chainode.contact_validity.overlap_validity` ranks contacts (the raw strain without a limit)."""
    strain, limit = float(extra.get("max_strain", float("nan"))), float(extra.get("strain_limit", float("nan")))
    if not math.isfinite(strain):
        return -math.inf
    return strain / limit if math.isfinite(limit) and limit > 0 else strain


def join_parts(parts: Sequence[dict]) -> dict | None:
    """The record of one recording made in parts (:func:`run_group` with ``part``), or None if the parts
    are not the same integration (then the caller records the union in one solve).

    Each part holds ``union[0]`` first (dropped from all but the first): the energy error, relative
    to the energy there, is the largest of the parts'; a part flagged suspect flags the whole;
    the worst contact is the part's whose strain is largest against its bound (strain over limit,
    as the validity check ranks contacts); ``wall_time`` is the parts' sum, and ``solver_extra``
    says ``record_parts``.
    """
    from .symmetry import _parse_extra

    first = parts[0]["stats"]
    extras = [_parse_extra(p["stats"].get("solver_extra") or "") for p in parts]
    plain = [{k: v for k, v in e.items() if k not in _VALIDITY} for e in extras]
    if any(not _same(p["stats"].get(k), first.get(k)) for p in parts[1:] for k in _SAME_RUN) or any(
            e != plain[0] for e in plain[1:]):
        return None
    out: dict = {}
    for name in TIME_ARRAYS:
        arrays = [p[name] for p in parts]
        out[name] = None if arrays[0] is None else np.concatenate(
            [np.asarray(arrays[0])] + [np.asarray(a)[1:] for a in arrays[1:]])
    for name in ("radius", "mass", "impact_velocity"):
        out[name] = parts[0][name]
    errors = [float(p["stats"]["energy_error"]) for p in parts]
    severity = [_severity(e) for e in extras]
    widest = int(np.argmax(severity))
    extra = {**plain[0], **{k: extras[widest][k] for k in _VALIDITY if k in extras[widest]},
             "record_parts": len(parts)}
    out["stats"] = {**first, "wall_time": float(sum(p["stats"]["wall_time"] for p in parts)),
                    "suspect": any(bool(p["stats"]["suspect"]) for p in parts),
                    "energy_error": max(finite) if (finite := [e for e in errors if e == e]) else float("nan"),
                    "solver_extra": json_text(extra)}
    return out
