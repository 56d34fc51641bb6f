"""Event-located times: arrivals, peaks, contact closing and opening, from the solution itself.

Times read off the output grid are only as good as its spacing. The functions here
locate events on the solution the method computed, to the solution's own accuracy,
whatever the output grid:

1. **Detection.** The scene is solved again with the same method, tolerances and
   options, recording the few beads the events need on a grid of the module's own
   choosing (:func:`detection_spacing`: a fraction of the fastest contact time of the
   scene), never the scene's output times. Each event gets a bracket between two
   samples where its event function changes sign.
2. **Root finding.** Inside every bracket a safeguarded Illinois (regula falsi)
   iteration runs on the event function evaluated from the method's own output at
   the trial times: every iteration is one more solve whose output times are the
   trial times of all events at once. Methods with dense output (``dp5``, scipy's
   methods, CVODE) take the same steps whatever the output times, so the trial
   states are points of one fixed solution and the located time does not depend on
   ``n_out`` at all. Velocity Verlet places its steps on the output times (it has no
   dense output): each trial solve is a slightly different solution, by the order of
   its own error ``O(dt²)``, and its events are located to that accuracy; the trial
   times are this module's own, so they do not depend on ``n_out`` either.

Event functions (``g``, a root where it changes sign) are computed from full states
through :mod:`chainode.kernel`: a velocity threshold ``v_i − v*``; a peak of the
velocity ``a_i`` (the acceleration from :func:`chainode.kernel.rhs`); a peak of the
displacement ``v_i``; a contact's closing ``δ_c − δ_tol`` (:data:`CONTACT_TOL`) and
opening ``δ_c``; a peak of the contact
force ``dδ_c/dt`` (an elastic force ``F(δ)`` peaks with the overlap).

Peaks are the largest value over the window; a peak on the window's edge (bead 1's
velocity at the impact, a displacement still growing at ``t_end``) is reported at
that edge. The times are in s, the values in SI.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import xarray as xr

from . import kernel
from ._validate import finite_scalar, positive_count
from .errors import InputError
from .scene import Scene
from .sensor import accelerations, sensor_force
from .trajectory import Trajectory

__all__ = ["SolveSpec", "solve_spec", "solve_specs", "detection_spacing", "states_at", "locate_events",
           "arrival_times", "BEAD_EVENTS", "CONTACT_EVENTS", "DEFAULT_RESOLUTION", "ARRIVAL_FRACTION",
           "CONTACT_TOL", "TIME_RTOL"]

#: Events located per bead.
BEAD_EVENTS = ("arrival", "peak_velocity", "peak_displacement")
#: Events located per contact.
CONTACT_EVENTS = ("closing", "opening", "peak_force")

#: Detection samples per fastest contact time of the scene.
DEFAULT_RESOLUTION = 16

#: Default arrival threshold: this fraction of the bead's own (located) peak.
ARRIVAL_FRACTION = 0.01

#: A contact counts as closed once its overlap exceeds this fraction of the scene's
#: displacement scale (:meth:`chainode.Scene.characteristic_scales`): ahead of a wave the
#: overlaps decay super-exponentially to subnormal numbers (1e-300 m), whose sign is noise.
#: It opens when the overlap falls back to zero.
CONTACT_TOL = 1e-9

#: Located times are converged to this fraction of the time window (or 4 ulp of t): far
#: below the accuracy of any solution in double precision.
TIME_RTOL = 1e-14

#: Peak values closer than this (relative) count as one: the earliest is reported.
PEAK_TIE = 1e-9

_MAX_DETECTION_SAMPLES = 2_000_000
_MAX_ITER = 80
_KSECT = 16
_ARRIVAL_QUANTITIES = ("velocity", "displacement", "sensor")


# ----------------------------------------------------------------- re-solving
@dataclass(frozen=True)
class SolveSpec:
    """Everything needed to reproduce one solution: a scene and how it was solved.

    Attributes
    ----------
    scene : Scene
    method : str
    rtol : float
        ``nan`` for fixed-step methods.
    atol : None, float or ndarray
        ``None``: the scene-scaled default of :func:`chainode.solvers.api.resolve_atol`.
    options : dict
        Method options (for instance Verlet's ``dt``).
    """

    scene: Scene
    method: str
    rtol: float
    atol: Any = None
    options: dict = field(default_factory=dict)

    def sample(self, times: np.ndarray, labels: np.ndarray) -> np.ndarray:
        """States at ``times`` (increasing, s) from a new solve recording ``labels``.

        Returns an ``(n, 2M)`` array of the integrated chain (striker included), with
        the state of beads not in ``labels`` left at zero.
        """
        from .solvers import solve
        from .solvers.api import SuspectResultWarning

        sc = self.scene
        times = np.asarray(times, dtype=float)
        scene = sc.with_(t_out=times, n_out=max(int(times.size), 2), beads=[int(b) for b in labels],
                         quantities=("displacement", "velocity"))
        kw: dict[str, Any] = {"raise_on_failure": False, "energy_bound": None}
        if not math.isnan(self.rtol):
            kw.update(rtol=self.rtol, atol=self.atol)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", SuspectResultWarning)
            traj = solve(scene, method=self.method, **kw, **self.options)
        M = sc.model_chain.n_beads
        Y = np.zeros((times.size, 2 * M))
        idx = scene.bead_index
        Y[:, 2 * idx] = np.nan_to_num(traj.displacement)
        Y[:, 2 * idx + 1] = np.nan_to_num(traj.velocity)
        if not traj.stats.success:
            bad = times > traj.stats.t_reached
            Y[bad] = np.nan
        return Y


def solve_spec(source: Trajectory | SolveSpec, *, method: str | None = None, rtol: float | None = None,
               atol: Any = None, options: dict | None = None) -> SolveSpec:
    """How ``source`` was solved, to solve it again.

    Parameters
    ----------
    source : Trajectory or SolveSpec
    method, rtol : optional
        Override the trajectory's method and relative tolerance.
    atol : None, float or array_like
        The absolute tolerance; ``None`` takes the trajectory's scalar ``atol`` or, if it
        had none, the scene-scaled default. A per-state ``atol`` is not kept in a
        trajectory: pass it again.
    options : dict, optional
        Method options. Default: those a trajectory records (Verlet's ``dt``, dp5's
        ``active`` and ``active_norm``); options it does not record (``max_step``) must
        be passed again.

    Returns
    -------
    SolveSpec
    """
    if isinstance(source, SolveSpec):
        return source
    if not isinstance(source, Trajectory):
        raise InputError(f"source: expected a Trajectory (or SolveSpec), got {type(source).__name__}")
    s = source.stats
    if options is None:
        options = {}
        extra = s.extra or {}
        if s.method == "verlet" and "dt" in extra:
            options["dt"] = float(extra["dt"])
        if s.method in ("dp5", "verlet") and "active" in extra:
            options["active"] = bool(extra["active"])
            if s.method == "dp5" and extra.get("active") and "active_norm" in extra:
                options["active_norm"] = str(extra["active_norm"])
    elif not isinstance(options, dict):
        raise InputError(f"options: expected a dict of method options, got {type(options).__name__}")
    if atol is None and s.atol is not None and method is None:
        atol = s.atol
    return SolveSpec(scene=source.scene, method=s.method if method is None else method,
                     rtol=float(s.rtol if rtol is None else finite_scalar("rtol", rtol, positive=True)),
                     atol=atol, options=dict(options))


def solve_specs(ds: xr.Dataset) -> list[tuple[float, SolveSpec]]:
    """``(lam, SolveSpec)`` of every run of a dataset written by :func:`chainode.to_dataset`."""
    import json

    from .dataset import scene_from_dataset

    if not isinstance(ds, xr.Dataset):
        raise InputError(f"ds: expected an xarray.Dataset, got {type(ds).__name__}")
    method = ds.attrs.get("solver_method")
    if not isinstance(method, str):
        raise InputError("ds: the dataset has no solver_method attribute; it was not written by chainode.to_dataset")
    rtol = float(ds.attrs.get("rtol", float("nan")))
    atol = float(ds.attrs.get("atol", float("nan")))
    out = []
    for j, lam in enumerate(np.atleast_1d(ds["lam"].values)):
        options: dict[str, Any] = {}
        if "solver_extra" in ds:
            extra = json.loads(str(np.atleast_1d(ds["solver_extra"].values)[j]))
            if method == "verlet" and "dt" in extra:
                options["dt"] = float(extra["dt"])
            if method in ("dp5", "verlet") and "active" in extra:
                options["active"] = bool(extra["active"])
                if method == "dp5" and extra.get("active") and "active_norm" in extra:
                    options["active_norm"] = str(extra["active_norm"])
        out.append((float(lam), SolveSpec(scene=scene_from_dataset(ds, float(lam)), method=method, rtol=rtol,
                                          atol=None if math.isnan(atol) else atol, options=options)))
    return out


def detection_spacing(scene: Scene, resolution: int = DEFAULT_RESOLUTION) -> float:
    """The spacing (s) of the detection samples: the fastest contact time / ``resolution``.

    The fastest time of the dynamics is bounded by the two-body contact time of every
    contact at the scene's largest initial speed (:func:`chainode.two_body_collision`)
    and, with precompression, by the linear period ``2π / ω0`` of each contact
    (``ω0² = p k δ0^(p−1) (1/m_i + 1/m_j)``). Waves in the chain are slower than the
    impact and so longer; ``resolution`` samples per fastest time resolve them.
    """
    from .chain import two_body_collision

    resolution = positive_count("resolution", resolution)
    ch = scene.model_chain
    span = scene.t_end - scene.t_start
    v = float(np.max(np.abs(scene.initial_state()[1::2])))
    tmin = span
    m = np.asarray(ch.mass, dtype=float)
    k, p, d0 = np.asarray(ch.k, dtype=float), np.asarray(ch.p, dtype=float), np.asarray(ch.delta0, dtype=float)
    for c in range(ch.n_contacts):
        if v > 0:
            tmin = min(tmin, two_body_collision(m[c], m[c + 1], k[c], p[c], v)["contact_time"])
        if d0[c] > 0:
            w2 = p[c] * k[c] * d0[c] ** (p[c] - 1.0) * (1.0 / m[c] + 1.0 / m[c + 1])
            tmin = min(tmin, 2.0 * math.pi / math.sqrt(w2))
    return min(tmin / resolution, span / 64.0)


# ----------------------------------------------------------- event functions
def _needed(beads: np.ndarray, contacts: np.ndarray, M: int, arrival_on: str) -> np.ndarray:
    """0-based beads whose states the event functions read."""
    need = set()
    for i in beads:
        need.update(range(max(i - 1, 0), min(i + 2, M)))
        if arrival_on == "sensor":
            need.update(range(max(i - 2, 0), min(i + 3, M)))
    for c in contacts:
        need.update(range(max(c - 1, 0), min(c + 3, M)))
    return np.array(sorted(need), dtype=int)


def _quantity(kind: str, Y: np.ndarray, P: kernel.KernelParams, ids: np.ndarray,
              arrival_on: str = "velocity") -> np.ndarray:
    """The quantity ``kind`` of the events ``ids`` (bead or contact indices) at each row of ``Y``."""
    if kind in ("arrival",):
        if arrival_on == "velocity":
            return Y[:, 2 * ids + 1]
        if arrival_on == "displacement":
            return Y[:, 2 * ids]
        return sensor_force(Y, P)[:, ids]
    if kind == "peak_velocity":
        return Y[:, 2 * ids + 1]
    if kind == "peak_displacement":
        return Y[:, 2 * ids]
    if kind in ("closing", "opening"):
        return kernel.overlaps(Y[:, 0::2], P)[:, ids]
    if kind == "peak_force":
        return kernel.forces(Y[:, 0::2], P, ids)
    raise AssertionError(kind)


def _slope(kind: str, Y: np.ndarray, P: kernel.KernelParams, ids: np.ndarray) -> np.ndarray:
    """The sign-carrying time derivative whose zero is the peak of ``kind``."""
    if kind == "peak_velocity":
        return accelerations(Y, P)[:, ids]
    if kind == "peak_displacement":
        return Y[:, 2 * ids + 1]
    if kind == "peak_force":
        return Y[:, 2 * ids + 1] - Y[:, 2 * ids + 3]
    raise AssertionError(kind)


# ------------------------------------------------------------ root finding
def _refine(spec: SolveSpec, labels: np.ndarray, a: np.ndarray, b: np.ndarray, ga: np.ndarray,
            gb: np.ndarray, gfun, counter: list) -> np.ndarray:
    """First rising zeros of event functions in brackets ``[a, b]`` with ``ga < 0 <= gb``.

    ``gfun(t, Y, sel)`` gives the event function of the events ``sel`` at the trial
    times ``t`` from the states ``Y`` (one row per trial). All brackets advance
    together, one solve per iteration. Each bracket takes an Illinois (modified regula
    falsi) step; one that has not halved in three iterations, or whose function is
    flat at zero on one side (a plateau), is cut into :data:`_KSECT` equal parts by as
    many trials in the same solve instead. ``g == 0`` counts as the far side, so the
    root is where ``g`` first reaches zero. Converged when the bracket is below
    :data:`TIME_RTOL` of the window (or 4 ulp).
    """
    a, b, ga, gb = (np.array(v, dtype=float) for v in (a, b, ga, gb))
    n = a.size
    sc = spec.scene
    xtol = TIME_RTOL * (sc.t_end - sc.t_start)
    root = np.full(n, np.nan)
    done = ga == 0
    root[done] = a[done]
    done |= ~(np.isfinite(ga) & np.isfinite(gb) & (ga <= 0) & (gb >= 0))
    side = np.zeros(n, dtype=int)                # the end the last trial replaced (-1 a, +1 b)
    hist = np.full((3, n), np.inf)               # widths of the last three iterations
    for _ in range(_MAX_ITER):
        w = b - a
        tol = np.maximum(4.0 * np.finfo(float).eps * np.maximum(np.abs(a), np.abs(b)), xtol)
        conv = ~done & (w <= tol)
        root[conv] = b[conv]
        done |= conv
        act = np.flatnonzero(~done)
        if act.size == 0:
            break
        aa, bb = a[act], b[act]
        s = bb - gb[act] * (bb - aa) / (gb[act] - ga[act])
        ksect = (w[act] > 0.5 * hist[0, act]) | (gb[act] == 0) | ~np.isfinite(s) | (s <= aa) | (s >= bb)
        # trials: one per Illinois bracket, _KSECT - 1 interior points per cut bracket
        frac = np.arange(1, _KSECT) / _KSECT
        t_k = aa[ksect, None] + (bb - aa)[ksect, None] * frac[None, :]
        trials = np.concatenate([s[~ksect], t_k.ravel()])
        owner = np.concatenate([act[~ksect], np.repeat(act[ksect], _KSECT - 1)])
        inside = (trials > a[owner]) & (trials < b[owner])
        trials, owner = trials[inside], owner[inside]
        if trials.size == 0:      # no float strictly inside any bracket: converged
            root[act] = b[act]
            done[act] = True
            break
        tu, inv = np.unique(trials, return_inverse=True)
        Y = spec.sample(tu, labels)
        counter[0] += 1
        gs = gfun(trials, Y[inv], owner)
        # Illinois updates
        single = ~np.isin(owner, act[ksect])
        for e, t, g in zip(owner[single], trials[single], gs[single]):
            if not np.isfinite(g):
                done[e] = True
                continue
            if g < 0:
                if side[e] == -1:
                    gb[e] *= 0.5
                a[e], ga[e], side[e] = t, g, -1
            else:
                if side[e] == 1:
                    ga[e] *= 0.5
                b[e], gb[e], side[e] = t, g, 1
        # k-section updates: the first trial with g >= 0 closes the bracket
        for e in act[ksect]:
            m = owner == e
            te, ge = trials[m], gs[m]
            if not np.all(np.isfinite(ge)):
                done[e] = True
                continue
            up = np.flatnonzero(ge >= 0)
            k = int(up[0]) if up.size else te.size
            if k > 0:
                a[e], ga[e] = te[k - 1], ge[k - 1]
            if k < te.size:
                b[e], gb[e] = te[k], ge[k]
            side[e] = 0
        hist = np.roll(hist, -1, axis=0)
        hist[-1] = b - a
        hist[:, act[ksect]] = np.where(np.arange(3)[:, None] < 2, np.inf, hist[:, act[ksect]])
    left = ~done
    root[left] = b[left]
    return root


# ------------------------------------------------------------------ the API
def _labels(scene: Scene, beads, what: str) -> np.ndarray:
    lo = scene.label_offset
    hi = lo + scene.model_chain.n_beads - 1
    if beads is None:
        return np.arange(lo, hi + 1) if what == "beads" else np.arange(lo, hi)
    if isinstance(beads, (int, np.integer)) and not isinstance(beads, (bool, np.bool_)):
        beads = [beads]
    if isinstance(beads, (str, bytes)) or np.ndim(beads) != 1:
        raise InputError(f"{what}: expected a sequence of labels (whole numbers), got {beads!r}")
    out = []
    top = hi if what == "beads" else hi - 1
    for b in beads:
        if isinstance(b, (bool, np.bool_)) or not isinstance(b, (int, np.integer)):
            raise InputError(f"{what}: labels must be whole numbers, got {b!r}")
        if not lo <= int(b) <= top:
            kind = "beads" if what == "beads" else "contacts (contact c joins beads c and c+1)"
            raise InputError(f"{what}: label {b} is out of range; {kind} are numbered {lo}..{top}")
        out.append(int(b))
    if len(set(out)) != len(out):
        raise InputError(f"{what}: a label is repeated in {list(beads)!r}")
    return np.array(out, dtype=int)


class _Locator:
    """Detection samples of one solution and the batched refinement of its events.

    Brackets of every kind are collected first (:meth:`crossing_brackets`,
    :meth:`peak_brackets`) and refined together by :meth:`run`, so that a solve serves
    every event at once.
    """

    def __init__(self, spec: SolveSpec, beads: np.ndarray, contacts: np.ndarray, resolution: int,
                 arrival_on: str) -> None:
        sc = spec.scene
        self.spec, self.P = spec, sc.kernel_params()
        self.off = sc.label_offset
        self.bi, self.ci = beads - self.off, contacts - self.off
        M = sc.model_chain.n_beads
        self.labels = _needed(self.bi, self.ci, M, arrival_on) + self.off
        self.arrival_on = arrival_on
        h = detection_spacing(sc, resolution)
        n = int(math.ceil((sc.t_end - sc.t_start) / h)) + 1
        if n > _MAX_DETECTION_SAMPLES:
            raise InputError(f"resolution: {resolution} samples per contact time need {n} detection samples over "
                             f"the window, more than {_MAX_DETECTION_SAMPLES}; lower resolution or shorten t_end")
        self.t = np.linspace(sc.t_start, sc.t_end, n)
        self.counter = [0]
        self.Y = spec.sample(self.t, self.labels)
        self.counter[0] += 1
        self.spacing = float(self.t[1] - self.t[0])
        self.delta_tol = CONTACT_TOL * sc.characteristic_scales()[0]
        self._jobs: list[dict] = []

    # g = event function, oriented so that the root is where it rises through zero
    def _g(self, kind: str, Y: np.ndarray, ids: np.ndarray) -> np.ndarray:
        if kind == "arrival":
            return _quantity(kind, Y, self.P, ids, self.arrival_on)
        if kind == "fall":   # the arrival quantity falling back through a threshold (give -thr)
            return -_quantity("arrival", Y, self.P, ids, self.arrival_on)
        if kind == "closing":
            return _quantity(kind, Y, self.P, ids)
        if kind == "opening":
            return -_quantity(kind, Y, self.P, ids)
        return -_slope(kind, Y, self.P, ids)

    def _add(self, kind, ids, a, b, ga, gb, thr, tag):
        self._jobs.append({"kind": kind, "ids": np.asarray(ids, dtype=int), "a": np.asarray(a, dtype=float),
                           "b": np.asarray(b, dtype=float), "ga": np.asarray(ga, dtype=float),
                           "gb": np.asarray(gb, dtype=float), "thr": np.asarray(thr, dtype=float), "tag": tag})

    def crossing_brackets(self, kind: str, ids: np.ndarray, tag: str, thr: np.ndarray | None = None,
                          after: np.ndarray | None = None) -> np.ndarray:
        """Bracket the first rising zero of ``g − thr`` (from sample ``after`` on) of each event.

        Returns the times already known (``t_start`` when the event holds from the start),
        NaN elsewhere; the brackets are queued for :meth:`run` under ``tag``.
        """
        thr = np.zeros(ids.size) if thr is None else np.asarray(thr, dtype=float)
        G = self._g(kind, self.Y, ids) - thr[None, :]
        out = np.full(ids.size, np.nan)
        a, b, ga, gb, which = [], [], [], [], []
        for e in range(ids.size):
            start = 0 if after is None else int(after[e])
            if start < 0 or not np.isfinite(thr[e]):
                continue
            g = G[start:, e]
            hit = np.flatnonzero(g > 0) if kind == "closing" else np.flatnonzero(g >= 0)
            if hit.size == 0:
                continue
            j = start + int(hit[0])
            if j == 0:
                out[e] = self.t[0]
                continue
            a.append(self.t[j - 1])
            b.append(self.t[j])
            ga.append(G[j - 1, e])
            gb.append(G[j, e])
            which.append(e)
        self._add(kind, ids[which], a, b, ga, gb, thr[which], (tag, np.array(which, dtype=int)))
        return out

    def first_index(self, ids: np.ndarray) -> np.ndarray:
        """First detection sample with each contact closed (``δ > δ_tol``); −1 if never."""
        G = _quantity("closing", self.Y, self.P, ids) - self.delta_tol
        out = np.full(ids.size, -1)
        for e in range(ids.size):
            hit = np.flatnonzero(G[:, e] > 0)
            if hit.size:
                out[e] = int(hit[0])
        return out

    def peak_brackets(self, kind: str, ids: np.ndarray, tag: str,
                      n_candidates: int = 6) -> tuple[np.ndarray, np.ndarray]:
        """The window-edge maximum of each event, and brackets of its largest local maxima.

        Every local maximum whose sampled value is within 10 % of the sampled range of
        the largest is bracketed (at most ``n_candidates``); :meth:`peak_result` keeps
        the largest located one.
        """
        Q = _quantity(kind, self.Y, self.P, ids)
        G = -_slope(kind, self.Y, self.P, ids)
        n = Q.shape[0]
        t_edge = np.full(ids.size, np.nan)
        q_edge = np.full(ids.size, np.nan)
        a, b, ga, gb, owner = [], [], [], [], []
        for e in range(ids.size):
            q, g = Q[:, e], G[:, e]
            if not np.all(np.isfinite(q)):
                continue
            edge = 0 if q[0] >= q[-1] else n - 1
            t_edge[e], q_edge[e] = self.t[edge], q[edge]
            js = np.flatnonzero((g[:-1] < 0) & (g[1:] >= 0)) + 1
            if js.size == 0:
                continue
            est = np.maximum(q[js - 1], q[js])
            span = max(q.max() - q.min(), 1e-300)
            keep = js[est >= q.max() - 0.1 * span]
            keep = keep[np.argsort(-np.maximum(q[keep - 1], q[keep]), kind="stable")][:n_candidates]
            for j in keep:
                a.append(self.t[j - 1])
                b.append(self.t[j])
                ga.append(g[j - 1])
                gb.append(g[j])
                owner.append(e)
        self._add(kind, ids[owner], a, b, ga, gb, np.zeros(len(owner)), (tag, np.array(owner, dtype=int)))
        return t_edge, q_edge

    def run(self) -> dict:
        """Refine every queued bracket together; ``{tag: (owner, roots)}``."""
        jobs, self._jobs = self._jobs, []
        if not jobs or sum(j["a"].size for j in jobs) == 0:
            return {j["tag"][0]: (j["tag"][1], np.zeros(0)) for j in jobs}
        cat = {k: np.concatenate([j[k] for j in jobs]) for k in ("a", "b", "ga", "gb", "thr", "ids")}
        kinds = np.concatenate([np.full(j["a"].size, i) for i, j in enumerate(jobs)])

        def gfun(t, Y, sel):
            out = np.empty(sel.size)
            for i, job in enumerate(jobs):
                rows = np.flatnonzero(kinds[sel] == i)
                if rows.size == 0:
                    continue
                u, back = np.unique(cat["ids"][sel[rows]], return_inverse=True)
                out[rows] = self._g(job["kind"], Y[rows], u)[np.arange(rows.size), back] - cat["thr"][sel[rows]]
            return out

        roots = _refine(self.spec, self.labels, cat["a"], cat["b"], cat["ga"], cat["gb"], gfun, self.counter)
        res, k = {}, 0
        for job in jobs:
            n = job["a"].size
            res[job["tag"][0]] = (job["tag"][1], roots[k:k + n])
            k += n
        return res

    def values(self, requests: list[tuple[str, np.ndarray, np.ndarray]]) -> list[np.ndarray]:
        """The quantity of each event at its own time, for several kinds in one solve."""
        times = np.concatenate([t for _, _, t in requests]) if requests else np.zeros(0)
        outs = [np.full(t.size, np.nan) for _, _, t in requests]
        ok_all = np.isfinite(times)
        if not ok_all.any():
            return outs
        tu, inv = np.unique(times[ok_all], return_inverse=True)
        Yu = self.spec.sample(tu, self.labels)
        self.counter[0] += 1
        pos = np.full(times.size, -1)
        pos[ok_all] = inv
        k = 0
        for r, (kind, ids, t) in enumerate(requests):
            p = pos[k:k + t.size]
            ok = np.flatnonzero(p >= 0)
            if ok.size:
                u, back = np.unique(ids[ok], return_inverse=True)
                Q = _quantity(kind, Yu[p[ok]], self.P, u, self.arrival_on)
                outs[r][ok] = Q[np.arange(ok.size), back]
            k += t.size
        return outs

    @staticmethod
    def peak_result(n: int, t_edge: np.ndarray, q_edge: np.ndarray, owner: np.ndarray, roots: np.ndarray,
                    vals: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The largest of the edge value and the located maxima; the earliest of equal ones.

        Values within :data:`PEAK_TIE` (relative) are equal: a velocity kept after its
        contact opened is one plateau, whose start is the peak time.
        """
        t_best, q_best = t_edge.copy(), q_edge.copy()
        for k, e in enumerate(owner):
            if not np.isfinite(vals[k]):
                continue
            tie = PEAK_TIE * max(abs(vals[k]), abs(q_best[e]))
            if vals[k] > q_best[e] + tie or (vals[k] >= q_best[e] - tie and roots[k] < t_best[e]):
                t_best[e], q_best[e] = roots[k], vals[k]
        return t_best, q_best


def _check_common(resolution, arrival_on, fraction, threshold):
    resolution = positive_count("resolution", resolution)
    if arrival_on not in _ARRIVAL_QUANTITIES:
        raise InputError(f"arrival_on: expected one of {_ARRIVAL_QUANTITIES}, got {arrival_on!r}")
    fraction = finite_scalar("fraction", fraction, positive=True)
    if not fraction < 1:
        raise InputError(f"fraction: the arrival threshold as a fraction of the peak must lie in (0, 1), "
                         f"got {fraction!r}")
    if threshold is not None:
        unit = {"velocity": "m s-1", "displacement": "m", "sensor": "N"}[arrival_on]
        threshold = finite_scalar("threshold", threshold, positive=True, unit=unit)
    return resolution, fraction, threshold


_ARRIVAL_UNITS = {"velocity": "m s-1", "displacement": "m", "sensor": "N"}
_PEAK_OF = {"velocity": "peak_velocity", "displacement": "peak_displacement"}


def _locate(loc: _Locator, threshold, fraction, *, peaks: bool, contacts: bool) -> dict:
    """Every event of ``loc`` in at most two batched refinements (plus two value solves)."""
    out: dict[str, np.ndarray] = {}
    bi, ci = loc.bi, loc.ci
    edges = {}
    if peaks or (threshold is None and loc.arrival_on in _PEAK_OF):
        kinds = ["peak_velocity", "peak_displacement"] if peaks else [_PEAK_OF[loc.arrival_on]]
        for kind in kinds:
            edges[kind] = (bi,) + loc.peak_brackets(kind, bi, kind)
    if contacts and ci.size:
        first = loc.first_index(ci)
        known_close = loc.crossing_brackets("closing", ci, "closing", thr=np.full(ci.size, loc.delta_tol))
        known_close[first == 0] = loc.t[0]
        out["closing_time"] = known_close
        known_open = loc.crossing_brackets("opening", ci, "opening", after=np.where(first >= 0, first, -1))
        out["opening_time"] = known_open
        edges["peak_force"] = (ci,) + loc.peak_brackets("peak_force", ci, "peak_force")
    if threshold is not None:
        out["arrival_threshold"] = np.full(bi.size, threshold)
        out["arrival_time"] = loc.crossing_brackets("arrival", bi, "arrival", thr=out["arrival_threshold"])
    res = loc.run()
    for name in ("closing", "opening"):
        if name in res:
            owner, r = res[name]
            out[f"{name}_time"][owner] = r
    if "arrival" in res:
        owner, r = res["arrival"]
        out["arrival_time"][owner] = r
    # the peaks' values at their located times, one solve for all
    reqs = [(kind, ids[res[kind][0]], res[kind][1]) for kind, (ids, _, _) in edges.items()]
    vals = loc.values(reqs)
    for (kind, (ids, t_edge, q_edge)), v in zip(edges.items(), vals):
        owner, r = res[kind]
        out[f"{kind}_time"], out[kind] = _Locator.peak_result(ids.size, t_edge, q_edge, owner, r, v)
    if threshold is None:
        if loc.arrival_on in _PEAK_OF:
            thr = fraction * out[_PEAK_OF[loc.arrival_on]]
        else:  # sensor: the largest sampled sensor force
            q = _quantity("arrival", loc.Y, loc.P, bi, "sensor")
            thr = fraction * np.nanmax(q, axis=0)
        thr = np.where(thr > 0, thr, np.nan)
        out["arrival_threshold"] = thr
        out["arrival_time"] = loc.crossing_brackets("arrival", bi, "arrival", thr=thr)
        owner, r = loc.run()["arrival"]
        out["arrival_time"][owner] = r
    if contacts and ci.size:
        out["peak_overlap"] = loc.values([("closing", ci, out["peak_force_time"])])[0]
    return out


def _sources(source) -> list[tuple[float | None, SolveSpec]]:
    if isinstance(source, xr.Dataset):
        return [(lam, s) for lam, s in solve_specs(source)]
    return [(None, solve_spec(source))]


def arrival_times(source: Trajectory | SolveSpec | xr.Dataset, beads: Sequence[int] | None = None, *,
                  threshold: float | None = None, fraction: float = ARRIVAL_FRACTION,
                  arrival_on: str = "velocity", resolution: int = DEFAULT_RESOLUTION) -> xr.DataArray:
    """Event-located arrival time of the wave at each bead, in s.

    The arrival is the first time the bead's velocity (or displacement, or embedded
    sensor force: ``arrival_on``) reaches ``threshold``; by default ``fraction`` of its
    own peak over the window, a threshold that scales with the wave (so arrival times
    of a self-similar sweep collapse exactly). Located on the method's own solution,
    independent of the scene's output times (see the module docs).

    Parameters
    ----------
    source : Trajectory, SolveSpec or xarray.Dataset
        A solved run (solved again with its method, tolerances and recorded options),
        or a dataset of runs along ``lam`` (:func:`chainode.to_dataset`).
    beads : sequence of int, optional
        Bead labels (1-based); default every bead.
    threshold : float, optional
        Absolute threshold, in m s-1 (velocity), m (displacement) or N (sensor).
    fraction : float
        Threshold as a fraction of each bead's peak when ``threshold`` is None (0.01).
    arrival_on : {'velocity', 'displacement', 'sensor'}
    resolution : int
        Detection samples per fastest contact time (:func:`detection_spacing`).

    Returns
    -------
    xarray.DataArray
        ``arrival_time`` on ``bead`` (and ``lam`` for a dataset), NaN where the
        threshold is never reached; the threshold used in ``arrival_threshold`` (a
        coordinate).

    Examples
    --------
    >>> import chainode as cn
    >>> scene = cn.Scene(cn.Chain.uniform(20, radius=4e-3), impact_velocity=0.2, t_end=2e-4, n_out=11)
    >>> traj = cn.solve(scene, method="dp5", rtol=1e-9)
    >>> t = cn.arrival_times(traj, beads=[5, 15])
    >>> fine = cn.arrival_times(cn.solve(scene.with_(n_out=3001), method="dp5", rtol=1e-9), beads=[5, 15])
    >>> bool(abs(t - fine).max() < 1e-15)                       # no dependence on the output grid
    True
    """
    resolution, fraction, threshold = _check_common(resolution, arrival_on, fraction, threshold)
    runs = []
    for lam, spec in _sources(source):
        bl = _labels(spec.scene, beads, "beads")
        loc = _Locator(spec, bl, np.zeros(0, dtype=int), resolution, arrival_on)
        r = _locate(loc, threshold, fraction, peaks=False, contacts=False)
        t, thr = r["arrival_time"], r["arrival_threshold"]
        da = xr.DataArray(t, dims=("bead",), coords={"bead": bl}, name="arrival_time",
                          attrs={"long_name": f"event-located arrival time ({arrival_on} threshold)", "units": "s",
                                 "arrival_on": arrival_on})
        da = da.assign_coords(arrival_threshold=("bead", thr, {"long_name": "arrival threshold",
                                                               "units": _ARRIVAL_UNITS[arrival_on]}))
        runs.append((lam, da))
    if runs[0][0] is None:
        return runs[0][1]
    return xr.concat([d.expand_dims(lam=[lam]) for lam, d in runs], dim="lam")


def locate_events(source: Trajectory | SolveSpec | xr.Dataset, beads: Sequence[int] | None = None,
                  contacts: Sequence[int] | None = None, *, threshold: float | None = None,
                  fraction: float = ARRIVAL_FRACTION, arrival_on: str = "velocity",
                  resolution: int = DEFAULT_RESOLUTION) -> xr.Dataset:
    """Every event of the catalogue, located on the solution: arrivals, peaks, contacts.

    Parameters
    ----------
    source : Trajectory, SolveSpec or xarray.Dataset
        See :func:`arrival_times`.
    beads : sequence of int, optional
        Bead labels for the bead events (default all).
    contacts : sequence of int, optional
        Contact labels (contact ``c`` joins beads ``c`` and ``c + 1``) for the contact
        events; default: the contacts between the chosen beads, all if ``beads`` is None.
    threshold, fraction, arrival_on, resolution
        See :func:`arrival_times`.

    Returns
    -------
    xarray.Dataset
        On ``bead``: ``arrival_time``, ``arrival_threshold``, ``peak_velocity_time``,
        ``peak_velocity``, ``peak_displacement_time``, ``peak_displacement``; on
        ``contact``: ``closing_time`` (the first time its overlap exceeds
        :data:`CONTACT_TOL` times the scene's displacement scale; ``t_start`` if closed
        from the start), ``opening_time`` (the first time after that its overlap
        falls back to zero),
        ``peak_force_time``, ``peak_force``, ``peak_overlap``. NaN where an event does
        not happen in the window. Attributes: the method, ``detection_spacing`` (s)
        and ``n_solves``. A dataset source gives every variable a ``lam`` dimension.

    Examples
    --------
    >>> import chainode as cn
    >>> chain = cn.Chain.uniform(2, radius=4e-3)
    >>> c = cn.two_body_collision(chain.mass[0], chain.mass[1], chain.k[0], 1.5, 0.2)
    >>> scene = cn.Scene(chain, impact_velocity=0.2, t_end=1.5 * c["contact_time"])
    >>> ev = cn.locate_events(cn.solve(scene, method="dp5", rtol=1e-12))
    >>> bool(abs(ev.opening_time.sel(contact=1) / c["contact_time"] - 1) < 1e-9)
    True
    >>> bool(abs(ev.peak_overlap.sel(contact=1) / c["delta_max"] - 1) < 1e-9)
    True
    """
    resolution, fraction, threshold = _check_common(resolution, arrival_on, fraction, threshold)
    out = []
    for lam, spec in _sources(source):
        bl = _labels(spec.scene, beads, "beads")
        if contacts is None:
            cl = bl[:-1][np.diff(bl) == 1] if beads is not None else _labels(spec.scene, None, "contacts")
        else:
            cl = _labels(spec.scene, contacts, "contacts")
        loc = _Locator(spec, bl, cl, resolution, arrival_on)
        r = _locate(loc, threshold, fraction, peaks=True, contacts=True)
        t_arr, thr = r["arrival_time"], r["arrival_threshold"]
        t_pv, pv, t_px, px = (r[k] for k in ("peak_velocity_time", "peak_velocity", "peak_displacement_time",
                                              "peak_displacement"))
        if loc.ci.size:
            t_close, t_open, t_pf, pf, povl = (r[k] for k in ("closing_time", "opening_time", "peak_force_time",
                                                               "peak_force", "peak_overlap"))
        else:
            t_close = t_open = t_pf = pf = povl = np.zeros(0)
        ub = _ARRIVAL_UNITS[arrival_on]
        ds = xr.Dataset(
            {
                "arrival_time": ("bead", t_arr, {"long_name": f"arrival time ({arrival_on} threshold)", "units": "s"}),
                "arrival_threshold": ("bead", thr, {"long_name": "arrival threshold", "units": ub}),
                "peak_velocity_time": ("bead", t_pv, {"long_name": "time of the peak velocity", "units": "s"}),
                "peak_velocity": ("bead", pv, {"long_name": "peak velocity", "units": "m s-1"}),
                "peak_displacement_time": ("bead", t_px, {"long_name": "time of the peak displacement",
                                                          "units": "s"}),
                "peak_displacement": ("bead", px, {"long_name": "peak displacement", "units": "m"}),
                "closing_time": ("contact", t_close, {"long_name": "first closing of the contact", "units": "s"}),
                "opening_time": ("contact", t_open, {"long_name": "first opening after it closed", "units": "s"}),
                "peak_force_time": ("contact", t_pf, {"long_name": "time of the peak contact force", "units": "s"}),
                "peak_force": ("contact", pf, {"long_name": "peak contact force", "units": "N"}),
                "peak_overlap": ("contact", povl, {"long_name": "overlap at the peak force", "units": "m"}),
            },
            coords={"bead": ("bead", bl, {"long_name": "bead label (1-based)"}),
                    "contact": ("contact", cl, {"long_name": "contact label (joins beads c and c+1)"})},
        )
        ds.attrs = {"solver_method": spec.method, "rtol": float(spec.rtol), "arrival_on": arrival_on,
                    "detection_spacing": loc.spacing, "n_solves": int(loc.counter[0]),
                    "comment": "event-located on the method's own solution, independent of the output grid"}
        out.append((lam, ds))
    if out[0][0] is None:
        return out[0][1]
    res = xr.concat([d.expand_dims(lam=[lam]) for lam, d in out], dim="lam", combine_attrs="drop_conflicts")
    res.attrs["n_solves"] = int(sum(d.attrs["n_solves"] for _, d in out))
    return res


def states_at(source: Trajectory | SolveSpec, times: Any, beads: Sequence[int] | None = None) -> np.ndarray:
    """The method's own states at any ``times`` (s) in the window, by solving again.

    Parameters
    ----------
    source : Trajectory or SolveSpec
    times : array_like
        Times in ``[t_start, t_end]``, in any order (repeats allowed).
    beads : sequence of int, optional
        Bead labels to fill (default all); the other beads' states are zero.

    Returns
    -------
    ndarray, shape (n_times, 2M)
        Interleaved states ``[x, v, ...]`` of the integrated chain (striker included), SI.
    """
    spec = solve_spec(source)
    sc = spec.scene
    t = np.atleast_1d(np.asarray(times, dtype=float))
    if t.ndim != 1 or t.size == 0 or not np.all(np.isfinite(t)):
        raise InputError(f"times: expected finite times in s, got {times!r}")
    if t.min() < sc.t_start or t.max() > sc.t_end:
        raise InputError(f"times: must lie in the window [{sc.t_start!r}, {sc.t_end!r}] s; got "
                         f"{t.min()!r} .. {t.max()!r}")
    tu, inv = np.unique(t, return_inverse=True)
    labels = _labels(sc, beads, "beads")
    return spec.sample(tu, labels)[inv]
