"""Trajectories as labelled datasets with dims ``(lam, time, bead)``.

:func:`to_dataset` turns one :class:`~chainode.Trajectory`, or a sweep of them over
the impact-velocity factor λ (``lam``), into an :class:`xarray.Dataset` that follows
the project's data conventions (see ``docs/data.rst``): SI units and long names on
every variable, per-run solver statistics along ``lam``, CF-1.11 global attributes,
flat provenance and the scenes (per-bead and per-contact data as variables on
``chain_bead``/``chain_contact``, the rest in the small ``scenes_json`` attribute), from which
:func:`scene_from_dataset` rebuilds any run's :class:`~chainode.Scene`.

Time
----
Every run of a dataset has the same number of output times; runs share the ``time``
dimension by output index. The physical output times of each run are always kept
in the 2-D coordinate ``time_phys(lam, time)`` (in s). The 1-D coordinate ``time``
is chosen by ``time_coordinate`` (the global attribute ``time_mapping`` says which):

``"physical"``
    every run has the same output times: ``time`` is that time, in s.
``"scaled"``
    the runs sample times that map onto one scaled grid, as a self-similarity sweep
    needs: ``time`` is the time of the λ = 1 clock, ``τ = t0 + (t − t0) λ^β`` with
    ``β = (p − 1)/(p + 1)`` (``t0`` the common start time), in s. Build such a sweep's
    output times with :func:`scaled_output_times`.
``"index"``
    neither: ``time`` is the output index ``0 .. n_time − 1``.

``"auto"`` (the default) takes the first of these that the runs satisfy.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
import xarray as xr

from .encoding import (
    REFERENCES,
    SCENE_RECORD_ATTR,
    check_attribute_value,
    global_attrs,
    json_text,
    provenance,
    read_scene_record,
    scene_record,
)
from .errors import DataError, InputError
from .scene import Scene
from .solvers.base import Result
from .trajectory import Trajectory

__all__ = [
    "SCHEMA_VERSION", "TIME_MAPPINGS", "to_dataset", "scene_from_dataset", "scaled_output_times",
    "time_scaling_exponent", "provenance", "describe_dataset", "label_ranges",
]

#: Version of the dataset layout written by :func:`to_dataset` (global attribute
#: ``chainode_schema_version``). Bump it when a reader must change.
SCHEMA_VERSION = "2"

#: Schema versions :func:`chainode.load_dataset` reads: 1 kept every scene as one JSON
#: attribute (``params_json``); 2 stores per-bead and per-contact data as variables.
READABLE_SCHEMA_VERSIONS = ("1", "2")

#: The values of the ``time_mapping`` global attribute.
TIME_MAPPINGS = ("physical", "scaled", "index")

#: Relative agreement of output times that counts as "the same grid".
_TIME_MATCH_RTOL = 1e-12

# Attributes of the variables: long name and units (None: no units, e.g. flags, text).
VARIABLE_ATTRS: dict[str, dict[str, str]] = {
    "lam": {"long_name": "impact velocity factor lambda (impact velocity = lam times the reference velocity)",
            "units": "1"},
    "time": {"long_name": "time", "units": "s"},
    "bead": {"long_name": "bead label (1-based; 0 is a striker)", "units": "1"},
    "contact": {"long_name": "contact label (contact c joins beads c and c+1)", "units": "1"},
    "time_phys": {"long_name": "physical output time of each run", "units": "s"},
    "displacement": {"long_name": "bead displacement from the static configuration", "units": "m"},
    "velocity": {"long_name": "bead velocity", "units": "m s-1"},
    "force": {"long_name": "contact force (compressive, >= 0)", "units": "N"},
    "sensor": {"long_name": "embedded-sensor force: mean of the bead's two contact forces", "units": "N"},
    "overlap": {"long_name": "contact overlap delta0 + x_c - x_(c+1) (> 0: in contact)", "units": "m"},
    "energy": {"long_name": "mechanical energy above the static state", "units": "J"},
    "dissipated": {"long_name": "work dissipated by the contact laws and the background damping since the start, "
                                "integrated with the solution (0 for an elastic chain)",
                   "units": "J"},
    "radius": {"long_name": "bead radius", "units": "m"},
    "mass": {"long_name": "bead mass", "units": "kg"},
    "impact_velocity": {"long_name": "impact velocity of the run (bead 1, or the striker if any)",
                        "units": "m s-1"},
    "nrhs": {"long_name": "right-hand-side evaluations counted by chainode", "units": "1"},
    "njac": {"long_name": "Jacobian evaluations", "units": "1"},
    "nsteps": {"long_name": "accepted steps (-1: not reported by the method)", "units": "1"},
    "nreject": {"long_name": "rejected step attempts (-1: not reported by the method)", "units": "1"},
    "wall_time": {"long_name": "wall time of the integration", "units": "s"},
    "success": {"long_name": "the solver reached the end of the time window"},
    "suspect": {"long_name": "a self-check failed though the solver reported success (energy balance, "
                            "error estimate or contact-law validity)"},
    "status": {"long_name": "solver result code (0: success, negative: failure; the same for every method, "
                            "named in result)", "units": "1"},
    "result": {"long_name": "name of the solver result code (chainode.solvers.Result), the same for every method"},
    "message": {"long_name": "the solver's message"},
    "t_reached": {"long_name": "last time the solver reached", "units": "s"},
    "energy_error": {"long_name": "largest relative energy change max|E(t) - E(t0)| / |E(t0)|", "units": "1"},
    "solver_extra": {"long_name": "method-specific solver counts as JSON text"},
}

#: Quantities recorded per bead, per contact, per time.
BEAD_QUANTITIES = ("displacement", "velocity", "sensor")
CONTACT_QUANTITIES = ("force", "overlap")


# ----------------------------------------------------------------------------- helpers
def time_scaling_exponent(p: float) -> float:
    """The exponent β = (p − 1)/(p + 1) of the time scaling ``t_λ = t / λ^β``.

    Parameters
    ----------
    p : float
        Contact exponent (> 1; Hertz: 1.5, for which β = 1/5).
    """
    p = float(p)
    if not (math.isfinite(p) and p > 1.0):
        raise InputError(f"p: the contact exponent must be a finite number > 1, got {p!r}")
    return (p - 1.0) / (p + 1.0)


def scaled_output_times(t_ref: Any, lam: float, p: float = 1.5, t_start: float = 0.0) -> np.ndarray:
    """Output times (s) of a run at factor ``lam`` that map onto the grid ``t_ref``.

    Without precompression ``X(t; λ v0) = λ^(2/(p+1)) X(λ^β t; v0)`` with
    ``β = (p − 1)/(p + 1)``: the run at ``λ`` sampled at ``t0 + (t_ref − t0) / λ^β``
    sees the same instants of the motion as the λ = 1 run sampled at ``t_ref``. Give
    the result as ``Scene(t_out=..., t_end=...)`` and :func:`to_dataset` puts the runs
    on one ``time`` coordinate (``time_mapping = "scaled"``).

    Parameters
    ----------
    t_ref : array_like
        Output times of the λ = 1 clock, in s.
    lam : float
        Impact-velocity factor λ (> 0).
    p : float
        Contact exponent (> 1). Default 1.5 (Hertz).
    t_start : float
        Start of the time window (the impact), in s.

    Examples
    --------
    >>> from chainode.dataset import scaled_output_times
    >>> scaled_output_times([0.0, 1.0, 2.0], lam=32.0).tolist()
    [0.0, 0.5, 1.0]
    """
    lam = float(lam)
    if not (math.isfinite(lam) and lam > 0):
        raise InputError(f"lam: must be a finite number > 0, got {lam!r}")
    t = np.asarray(t_ref, dtype=float)
    return t_start + (t - t_start) / lam ** time_scaling_exponent(p)


def _impact_speed(scene: Scene) -> float:
    """The impact velocity of a scene: the striker's if there is one, else bead 1's (m s-1)."""
    return float(scene.striker.velocity if scene.striker is not None else scene.impact_velocity)


def _uniform_exponent(scene: Scene) -> float | None:
    """The contact exponent p if every contact of the scene (walls included) has the same one."""
    ch = scene.model_chain
    ps = ch.p.tolist() + [float(w.p) for w in (ch.left_wall, ch.right_wall) if w is not None]
    if not ps or any(x != ps[0] for x in ps):
        return None
    return float(ps[0])


def _as_list(trajectories: Any) -> list[Trajectory]:
    if isinstance(trajectories, Trajectory):
        return [trajectories]
    if isinstance(getattr(trajectories, "runs", None), tuple):     # a LambdaSweep: its runs, in order of lam
        trajectories = trajectories.runs
    if isinstance(trajectories, (str, bytes)) or not isinstance(trajectories, Sequence):
        raise InputError("trajectories: expected a Trajectory or a sequence of them, got "
                         f"{type(trajectories).__name__}")
    out = list(trajectories)
    if not out:
        raise InputError("trajectories: give at least one Trajectory")
    for i, t in enumerate(out):
        if not isinstance(t, Trajectory):
            raise InputError(f"trajectories: item {i} is a {type(t).__name__}, not a Trajectory")
    return out


def _lam_values(trajs: list[Trajectory], lam: Any) -> np.ndarray:
    n = len(trajs)
    if lam is None:
        if n == 1:
            return np.array([1.0])
        v = np.array([_impact_speed(t.scene) for t in trajs])
        if v[0] == 0.0 or not np.all(np.isfinite(v)):
            raise InputError("lam: cannot infer the factors from the impact velocities (the first run has "
                             "none); give lam, one positive number per trajectory")
        # ratios of decimal inputs carry round-off (0.3/0.1 = 3.0000000000000004): keep 12 digits
        lams = np.array([float(f"{r:.12g}") for r in v / v[0]])
    else:
        lams = np.atleast_1d(np.asarray(lam, dtype=float)) if not isinstance(lam, str) else None
        if lams is None or lams.ndim != 1 or lams.size != n:
            raise InputError(f"lam: expected {n} number(s), one per trajectory, got {lam!r}")
    if not np.all(np.isfinite(lams)) or np.any(lams <= 0):
        raise InputError(f"lam: every factor must be finite and > 0, got {lams.tolist()}")
    if np.unique(lams).size != n:
        raise InputError(f"lam: factors must be distinct (one run per lam), got {lams.tolist()}")
    return lams


def _padded(arr: np.ndarray, n_time: int) -> np.ndarray:
    """``arr`` as float64 with rows past its end filled with NaN up to ``n_time`` rows."""
    a = np.asarray(arr, dtype=np.float64)
    if a.shape[0] == n_time:
        return a
    out = np.full((n_time,) + a.shape[1:], np.nan)
    out[: a.shape[0]] = a
    return out


def _same_all(trajs: list[Trajectory], what: str, get) -> Any:
    """The common value of ``get(traj)`` over the runs; InputError naming ``what`` if they differ."""
    first = get(trajs[0])
    for i, t in enumerate(trajs[1:], start=1):
        other = get(t)
        same = (np.array_equal(first, other, equal_nan=True) if isinstance(first, np.ndarray)
                else (first == other or (first != first and other != other)))
        if not same:
            raise InputError(f"trajectories: every run of one dataset must share its {what}; run 0 has "
                             f"{first!r}, run {i} has {other!r}")
    return first


def _time_coordinate(trajs: list[Trajectory], lams: np.ndarray, mode: str) -> tuple[np.ndarray, str, dict]:
    """The 1-D ``time`` coordinate, the mapping used and its extra attributes."""
    if mode not in ("auto",) + TIME_MAPPINGS:
        raise InputError(f"time_coordinate: expected one of {('auto',) + TIME_MAPPINGS}, got {mode!r}")
    T = np.stack([np.asarray(t.time, dtype=float) for t in trajs])
    span = float(np.max(np.abs(T))) or 1.0
    same = bool(np.all(T == T[0]))
    if mode == "physical" or (mode == "auto" and same):
        if not same:
            raise InputError("time_coordinate: 'physical' needs every run to have the same output times; "
                             "use 'scaled' (self-similarity sweep) or 'index'")
        return T[0].copy(), "physical", {}
    scaled_problem = None
    ps = {_uniform_exponent(t.scene) for t in trajs}
    t0s = {float(t.scene.t_start) for t in trajs}
    if len(ps) != 1 or None in ps:
        scaled_problem = "the runs do not share one contact exponent p"
    elif len(t0s) != 1:
        scaled_problem = "the runs do not share one t_start"
    else:
        p = ps.pop()
        t0 = t0s.pop()
        beta = time_scaling_exponent(p)
        tau = t0 + (T - t0) * lams[:, None] ** beta
        ref = int(np.argmin(np.abs(np.log(lams))))  # the run nearest lam = 1 gives the values
        if np.allclose(tau, tau[ref], rtol=_TIME_MATCH_RTOL, atol=_TIME_MATCH_RTOL * span):
            attrs = {"long_name": "time of the lam = 1 clock: t0 + (t - t0) lam^((p-1)/(p+1))",
                     "units": "s", "contact_exponent": p, "time_scaling_exponent": beta,
                     "t_start": t0}
            if mode in ("scaled", "auto"):
                return tau[ref].copy(), "scaled", attrs
        else:
            scaled_problem = ("the output times do not map onto one scaled grid t0 + (t - t0) lam^beta "
                              "(build them with chainode.dataset.scaled_output_times)")
    if mode == "scaled":
        raise InputError(f"time_coordinate: 'scaled' is not possible: {scaled_problem}")
    return np.arange(T.shape[1]), "index", {"long_name": "output time index (see time_phys for times)",
                                             "units": "1"}


# ----------------------------------------------------------------------------- main API
def to_dataset(trajectories: Trajectory | Sequence[Trajectory], lam: Any = None, *,
               time_coordinate: str = "auto", attrs: dict[str, Any] | None = None) -> xr.Dataset:
    """Trajectories as an :class:`xarray.Dataset` with dims ``(lam, time, bead)``.

    Parameters
    ----------
    trajectories : Trajectory or sequence of Trajectory
        One solve, or a sweep over the impact-velocity factor λ. Every run must record
        the same beads and quantities, the same number of output times, and come from
        one method at one tolerance. Runs are sorted by λ.
    lam : float or sequence of float, optional
        The factor λ of each run (dimensionless, > 0, distinct). Default: 1 for a
        single run; for several, each run's impact velocity (m s-1; the striker's if
        any) divided by that of the first run, rounded to 12 significant digits.
    time_coordinate : {'auto', 'physical', 'scaled', 'index'}
        What the 1-D ``time`` coordinate holds (see the module docs); the physical
        times of every run are always in ``time_phys(lam, time)``.
    attrs : dict, optional
        Global attributes to add or replace (``title``, ``institution``,
        ``references``, ``comment`` ...); values must be str, int or float.

    Returns
    -------
    xarray.Dataset
        Only the recorded beads (``bead``) and quantities: ``displacement`` and
        ``velocity`` on ``(lam, time, bead)``, ``force`` and ``overlap`` on
        ``(lam, time, contact)``, ``energy`` on ``(lam, time)`` if the scene asked
        for them; ``radius``, ``mass`` per bead; per-run statistics on ``lam``.
        A failed run keeps its partial trajectory, NaN past the time reached, with
        ``success = 0``.

    Examples
    --------
    >>> import chainode as cn
    >>> scene = cn.Scene(cn.Chain.uniform(5), impact_velocity=0.1, t_end=2e-5, n_out=11, beads=[1, 5])
    >>> ds = cn.to_dataset([cn.solve(scene), cn.solve(scene.with_(impact_velocity=0.2))])
    >>> dict(ds.sizes), ds.lam.values.tolist(), ds.attrs["time_mapping"]
    ({'lam': 2, 'time': 11, 'bead': 2, 'chain_bead': 5, 'chain_contact': 4, 'material': 1}, [1.0, 2.0], 'physical')
    """
    trajs = _as_list(trajectories)
    lams = _lam_values(trajs, lam)
    order = np.argsort(lams, kind="stable")
    trajs = [trajs[i] for i in order]
    lams = lams[order]
    n_lam = len(trajs)

    # --- what every run must share
    quantities = _same_all(trajs, "recorded quantities", lambda t: tuple(t.scene.quantities))
    bead = _same_all(trajs, "recorded beads", lambda t: np.asarray(t.bead, dtype=np.int64))
    contact = _same_all(trajs, "recorded contacts", lambda t: np.asarray(t.contact, dtype=np.int64))
    n_time = _same_all(trajs, "number of output times", lambda t: int(np.asarray(t.time).size))
    method = _same_all(trajs, "method", lambda t: t.stats.method)
    backend = _same_all(trajs, "solver backend", lambda t: t.stats.backend)
    rtol = _same_all(trajs, "rtol", lambda t: float(t.stats.rtol))
    atol = _same_all(trajs, "atol", lambda t: float("nan") if t.stats.atol is None else float(t.stats.atol))

    def bead_values(t: Trajectory, name: str) -> np.ndarray:
        ch = t.scene.model_chain
        return np.asarray(getattr(ch, name))[t.bead - t.scene.label_offset]

    radius = _same_all(trajs, "bead radii", lambda t: bead_values(t, "radius"))
    mass = _same_all(trajs, "bead masses", lambda t: bead_values(t, "mass"))
    time, mapping, time_attrs = _time_coordinate(trajs, lams, time_coordinate)

    # --- coordinates (no _FillValue on coordinates: CF forbids missing values there)
    coords = {
        "lam": ("lam", lams, VARIABLE_ATTRS["lam"]),
        "time": ("time", time, time_attrs or VARIABLE_ATTRS["time"]),
        "bead": ("bead", bead, VARIABLE_ATTRS["bead"]),
        "time_phys": (("lam", "time"), np.stack([np.asarray(t.time, dtype=float) for t in trajs]),
                      VARIABLE_ATTRS["time_phys"]),
    }
    if any(q in quantities for q in CONTACT_QUANTITIES):
        coords["contact"] = ("contact", contact, VARIABLE_ATTRS["contact"])

    data: dict[str, tuple] = {}
    for q in BEAD_QUANTITIES + CONTACT_QUANTITIES:
        if q in quantities:
            dim = "bead" if q in BEAD_QUANTITIES else "contact"
            arr = np.stack([_padded(getattr(t, q), n_time) for t in trajs])
            data[q] = (("lam", "time", dim), arr, VARIABLE_ATTRS[q])
    if "energy" in quantities:
        data["energy"] = (("lam", "time"), np.stack([_padded(t.energy, n_time) for t in trajs]),
                          VARIABLE_ATTRS["energy"])
    if any(t.dissipated is not None for t in trajs):
        zero = np.zeros(n_time)
        data["dissipated"] = (("lam", "time"), np.stack([_padded(zero if t.dissipated is None else t.dissipated,
                                                                 n_time) for t in trajs]),
                              VARIABLE_ATTRS["dissipated"])
    data["radius"] = ("bead", np.asarray(radius, dtype=float), VARIABLE_ATTRS["radius"])
    data["mass"] = ("bead", np.asarray(mass, dtype=float), VARIABLE_ATTRS["mass"])

    # --- per-run statistics; integers never carry a fill value (-1 means "not reported")
    def ints(get) -> np.ndarray:
        return np.array([-1 if get(t.stats) is None else int(get(t.stats)) for t in trajs], dtype=np.int64)

    data["impact_velocity"] = ("lam", np.array([_impact_speed(t.scene) for t in trajs]),
                               VARIABLE_ATTRS["impact_velocity"])
    for name in ("nrhs", "njac", "nsteps", "nreject"):
        data[name] = ("lam", ints(lambda s, n=name: getattr(s, n)), VARIABLE_ATTRS[name])
    data["wall_time"] = ("lam", np.array([float(t.stats.wall_time) for t in trajs]), VARIABLE_ATTRS["wall_time"])
    data["success"] = ("lam", np.array([1 if t.stats.success else 0 for t in trajs], dtype=np.int8),
                       {**VARIABLE_ATTRS["success"], "flag_values": np.array([0, 1], dtype=np.int8),
                        "flag_meanings": "failed succeeded"})
    data["suspect"] = ("lam", np.array([1 if getattr(t.stats, "suspect", False) else 0 for t in trajs],
                                       dtype=np.int8),
                       {**VARIABLE_ATTRS["suspect"], "flag_values": np.array([0, 1], dtype=np.int8),
                        "flag_meanings": "plausible suspect"})
    data["status"] = ("lam", np.array([int(t.stats.status) for t in trajs], dtype=np.int32),
                      VARIABLE_ATTRS["status"])
    data["result"] = ("lam", np.array([Result.from_status(t.stats.status).name for t in trajs], dtype=object),
                      VARIABLE_ATTRS["result"])
    data["message"] = ("lam", np.array([str(t.stats.message) for t in trajs], dtype=object),
                       VARIABLE_ATTRS["message"])
    data["t_reached"] = ("lam", np.array([float(t.stats.t_reached) for t in trajs]), VARIABLE_ATTRS["t_reached"])
    data["energy_error"] = ("lam", np.array([t.energy_error for t in trajs]), VARIABLE_ATTRS["energy_error"])
    data["solver_extra"] = ("lam", np.array([json_text(t.stats.extra) for t in trajs], dtype=object),
                            VARIABLE_ATTRS["solver_extra"])
    record_vars, record_attrs = scene_record([t.scene for t in trajs], lam=lams)
    data.update(record_vars)

    ds = xr.Dataset(data_vars=data, coords=coords)
    n_ok = int(sum(t.stats.success for t in trajs))
    first_scene = trajs[0].scene
    ds.attrs = {
        **global_attrs(
            title=(f"chainode trajectories of a chain of {first_scene.chain.n_beads} beads, "
                   f"{n_lam} run(s) over lam"),
            source=f"chainode {provenance()['chainode_version']}, method {method} ({backend})",
            history=f"created by chainode.to_dataset from {n_lam} trajectories ({n_ok} succeeded)",
            references=REFERENCES,
            comment=("Simulated 1-D granular chain, contact laws of chainode.contacts (power: F = k delta^p); "
                     f"SI units; time is simulation time, not calendar time. time_mapping = {mapping}: see "
                     "time_phys for the physical output times of each run. Failed runs are NaN past t_reached, "
                     "success = 0.")),
        "chainode_schema_version": SCHEMA_VERSION,
        "solver_method": method, "solver_backend": backend, "rtol": rtol,
        **({} if math.isnan(atol) else {"atol": atol}),
        "atol_kind": "per-state, scaled to each scene" if math.isnan(atol) else "scalar",
        "time_mapping": mapping,
        "contact_law": " ".join(dict.fromkeys(n for t in trajs for n in t.scene.model_chain.law_names)),
        "quantities": " ".join(q for q in ("displacement", "velocity", "force", "overlap", "energy", "sensor")
                               if q in quantities),
        **record_attrs,
    }
    ps = {_uniform_exponent(t.scene) for t in trajs}
    if len(ps) == 1 and None not in ps:  # one exponent p for every contact of every run
        p = ps.pop()
        ds.attrs["contact_exponent"] = p
        ds.attrs["time_scaling_exponent"] = time_scaling_exponent(p)
    if attrs is not None and not isinstance(attrs, dict):
        raise InputError(f"attrs: expected a dict of extra global attributes, got {type(attrs).__name__}")
    for k, v in (attrs or {}).items():
        check_attribute_value(k, v)
        ds.attrs[str(k)] = v
    return ds


def scene_from_dataset(ds: xr.Dataset, lam: float | None = None) -> Scene:
    """Rebuild the :class:`~chainode.Scene` of one run of a dataset.

    Parameters
    ----------
    ds : xarray.Dataset
        A dataset made by :func:`to_dataset` (or loaded by :func:`chainode.load_dataset`).
    lam : float, optional
        Which run (its factor λ); may be omitted when the dataset holds one run.

    Returns
    -------
    Scene
        Solving it with the dataset's ``solver_method`` and ``rtol`` reproduces the
        stored numbers.

    Examples
    --------
    >>> import numpy as np
    >>> import chainode as cn
    >>> scene = cn.Scene(cn.Chain.uniform(5), impact_velocity=0.1, t_end=5e-5, n_out=11)
    >>> ds = cn.to_dataset(cn.solve(scene, method="DOP853", rtol=1e-8))
    >>> again = cn.solve(cn.scene_from_dataset(ds), method=ds.attrs["solver_method"], rtol=ds.attrs["rtol"])
    >>> bool(np.array_equal(again.displacement, ds.displacement.isel(lam=0).values))
    True
    """
    if not isinstance(ds, xr.Dataset):
        raise InputError(f"ds: expected an xarray.Dataset, got {type(ds).__name__}")
    d = read_scene_record(ds)
    lams = np.asarray(d["lam"], dtype=float)
    if lam is None:
        if lams.size != 1:
            raise InputError(f"lam: the dataset holds {lams.size} runs; choose one of {lams.tolist()}")
        i = 0
    else:
        hits = np.flatnonzero(np.isclose(lams, float(lam), rtol=1e-12, atol=0.0))
        if hits.size == 0:
            raise InputError(f"lam: no run at lam = {lam!r}; the dataset has {lams.tolist()}")
        i = int(hits[0])
    try:
        return Scene.from_dict(d["scenes"][i])
    except (KeyError, TypeError) as e:
        raise DataError(f"{SCENE_RECORD_ATTR}: scene {i} cannot be rebuilt ({type(e).__name__}: {e})") from None


def label_ranges(labels: np.ndarray) -> str:
    """``[1, 2, 3, 7, 9, 10]`` as ``'1-3, 7, 9-10'``."""
    out, labels = [], [int(v) for v in labels]
    i = 0
    while i < len(labels):
        j = i
        while j + 1 < len(labels) and labels[j + 1] == labels[j] + 1:
            j += 1
        out.append(str(labels[i]) if i == j else f"{labels[i]}-{labels[j]}")
        i = j + 1
    return ", ".join(out)


def describe_dataset(ds: xr.Dataset, name: str = "dataset") -> str:
    """A readable multi-line summary of a chainode dataset (what ``chainode info`` prints).

    Parameters
    ----------
    ds : xarray.Dataset
        A dataset made by :func:`to_dataset` or loaded by :func:`chainode.load_dataset`.
    name : str
        What to call it in the first line (a file name).
    """
    a = ds.attrs
    try:
        n_chain = {len(s["chain"]["radius"]) for s in read_scene_record(ds)["scenes"]}
        n_chain_text = " / ".join(str(n) for n in sorted(n_chain))
    except DataError:
        n_chain_text = "?"
    t = ds["time_phys"].values
    mapping = a.get("time_mapping", "?")
    lines = [
        f"{name}: chainode dataset (schema {a.get('chainode_schema_version')}, {a.get('Conventions')})",
        f"  title       {a.get('title', '')}",
        f"  history     {a.get('history', '')}",
        f"  made with   chainode {a.get('chainode_version')}, numpy {a.get('numpy_version')}, "
        f"scipy {a.get('scipy_version')}, SUNDIALS {a.get('sundials_version')}, xarray {a.get('xarray_version')}",
        f"  method      {a.get('solver_method')} ({a.get('solver_backend')}), rtol {a.get('rtol'):.3g}, "
        + (f"atol {a['atol']:.3g}" if "atol" in a else "atol") + f" ({a.get('atol_kind', 'per-state')})",
        "  dims        " + ", ".join(f"{d} {n}" for d, n in ds.sizes.items()),
        f"  time        {mapping}; physical times {np.nanmin(t):.6g} .. {np.nanmax(t):.6g} s",
        f"  beads       {label_ranges(ds['bead'].values)} ({ds.sizes['bead']} recorded of {n_chain_text})",
        "  variables   " + ", ".join(f"{v} [{ds[v].attrs.get('units', '-')}]" for v in
                                     ("displacement", "velocity", "sensor", "force", "overlap", "energy")
                                     if v in ds),
        "  runs",
        f"    {'lam':>10} {'success':>7} {'status':>6} {'nsteps':>8} {'nrhs':>9} {'wall_time/s':>11} "
        f"{'energy_err':>10}  message",
    ]
    for i in range(ds.sizes["lam"]):
        r = ds.isel(lam=i)
        lines.append(f"    {float(r['lam']):>10.6g} {int(r['success']):>7d} {int(r['status']):>6d} "
                     f"{int(r['nsteps']):>8d} {int(r['nrhs']):>9d} {float(r['wall_time']):>11.4g} "
                     f"{float(r['energy_error']):>10.3g}  {str(r['message'].values)[:60]}")
    return "\n".join(lines)
