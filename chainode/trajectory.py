"""Solver results: the recorded trajectory and honest solver statistics."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, NamedTuple

import numpy as np

from . import _rows, kernel
from .scene import Scene
from .sensor import recorded_sensor_force, sensor_force

__all__ = ["SolverStats", "Trajectory", "Recorder", "RecordLayout", "record_layout", "record_block"]


@dataclass(frozen=True)
class SolverStats:
    """What a solve did and cost.

    Counts that a backend cannot report are ``None`` (never a guess).

    Attributes
    ----------
    method, backend : str
        The method name given to :func:`~chainode.solve` and the code that ran it.
    rtol : float
        Relative tolerance (``nan`` for fixed-step methods).
    atol : float or None
        Absolute tolerance if one scalar was used; ``None`` for a per-state array.
    nrhs : int
        Real right-hand-side evaluations, counted by chainode (Jacobian calls apart;
        finite-difference Jacobian columns included).
    njac : int
        Jacobian evaluations.
    nsteps, nreject : int or None
        Accepted steps and rejected step attempts.
    wall_time : float
        Wall time of the integration, in s.
    success : bool
        The solver reached ``t_end``.
    status : int
        0 success; negative: failure (backend code).
    message : str
        The solver's own words.
    t_reached : float
        Last time reached, in s.
    extra : dict
        Backend-specific counts (for instance CVODE's nonlinear iterations).
    energy_error : float
        The run's largest relative energy change (see :attr:`Trajectory.energy_error`).
    suspect : bool
        True when ``energy_error`` exceeds the bound given to :func:`~chainode.solve`
        (``energy_bound``), or when a requested global error estimate (``verify``)
        exceeds its bound: the solver may report success and still return garbage.
    """

    method: str
    backend: str
    rtol: float
    atol: float | None
    nrhs: int
    njac: int
    nsteps: int | None
    nreject: int | None
    wall_time: float
    success: bool
    status: int
    message: str
    t_reached: float
    extra: dict = field(default_factory=dict)
    energy_error: float = float("nan")
    suspect: bool = False

    def to_dict(self) -> dict:
        return {k: getattr(self, k) for k in self.__dataclass_fields__}


class Recorder:
    """Stores, at each output time, only what the scene asks to record.

    Solvers call :meth:`record` or :meth:`record_many` with full states; the compiled loops
    write compact rows instead (:meth:`row_plan`, :meth:`record_rows`). Memory grows with the
    recorded beads and quantities, not with the chain.
    """

    def __init__(self, scene: Scene, params: kernel.KernelParams | None = None) -> None:
        self.scene = scene
        self.params = scene.kernel_params() if params is None else params
        self.times = scene.times
        n = self.times.size
        lay = record_layout(scene)
        self._layout = lay
        self.idx, self._sel, self.cidx = lay.idx, lay.sel, lay.cidx
        q = set(scene.quantities)
        nb = self.idx.size
        # not filled: each solver writes the outputs in order, and trajectory() sets those past the
        # last one recorded to NaN (a failed run's unreached times)
        empty = np.empty
        self.displacement = empty((n, nb)) if "displacement" in q else None
        self.velocity = empty((n, nb)) if "velocity" in q else None
        self.force = empty((n, self.cidx.size)) if "force" in q else None
        self.overlap = empty((n, self.cidx.size)) if "overlap" in q else None
        self.sensor = empty((n, nb)) if "sensor" in q else None
        # energy is always kept: it is one number per time and it checks every solve
        self.energy = empty(n)
        # the work dissipated since t_start (J), integrated with the solution; zero for elastic chains
        self.dissipated = empty(n) if self.params.dissipative else None
        self.n_recorded = 0
        self.max_overlap = self._overlap_tracker(scene, self.params)

    @staticmethod
    def _overlap_tracker(scene: Scene, params: kernel.KernelParams):
        """Running largest overlaps (m), for the validity check; ``None`` when not needed.

        ``[contacts (M−1,), left wall, right wall]`` (a wall entry is NaN where there is
        no wall). Not needed when the scene's energy already bounds every strain below
        :data:`chainode.contact_validity.STRAIN_TRACK_FLOOR` (see :mod:`chainode.contact_validity`).
        """
        from .contact_validity import STRAIN_TRACK_FLOOR, energy_strain_max

        if not energy_strain_max(scene, params) > STRAIN_TRACK_FLOOR:
            return None
        ch = scene.model_chain
        return [np.full(ch.n_contacts, -np.inf), -np.inf if ch.left_wall is not None else np.nan,
                -np.inf if ch.right_wall is not None else np.nan]

    def _track(self, X: np.ndarray) -> None:
        """Fold the displacements ``X`` (``(M,)`` or ``(n, M)``, m) into :attr:`max_overlap` (NaN rows skipped)."""
        t = self.max_overlap
        X = np.atleast_2d(X)
        if X.shape[0] == 0:
            return
        np.fmax(t[0], kernel.overlaps(X, self.params).max(axis=0), out=t[0])
        ch = self.scene.model_chain
        if t[1] == t[1]:
            t[1] = float(np.fmax(t[1], np.max(ch.wall_delta0("left") - X[:, 0])))
        if t[2] == t[2]:
            t[2] = float(np.fmax(t[2], np.max(ch.wall_delta0("right") + X[:, -1])))

    def record(self, j: int, y: np.ndarray) -> None:
        """Store the state ``y`` (interleaved, SI; an entry past ``2M`` is the dissipated work) as output ``j``."""
        n = 2 * self.params.inv_mass.shape[0]
        if y.shape[0] > n:
            self.dissipated[j] = y[n]
            y = y[:n]
        x = y[0::2]
        if self.max_overlap is not None:
            self._track(x)
        if self.displacement is not None:
            self.displacement[j] = x[self.idx]
        if self.velocity is not None:
            self.velocity[j] = y[1::2][self.idx]
        if self.overlap is not None:
            self.overlap[j] = kernel.overlaps(x, self.params)[self.cidx]
        if self.force is not None:
            self.force[j] = kernel.forces(x, self.params, self.cidx)
        if self.sensor is not None:
            self.sensor[j] = sensor_force(y, self.params)[self.idx]
        self.energy[j] = kernel.energy(y, self.params)
        self.n_recorded = max(self.n_recorded, j + 1)

    def record_many(self, j0: int, Y: np.ndarray) -> None:
        """Store rows of ``Y`` (shape ``(n, 2M)``) as outputs ``j0, j0+1, ...``.

        The same numbers as :meth:`record` row by row, in array operations (one compiled
        call for the energies): a solve at many output times is not bound by recording them.
        """
        Y = np.asarray(Y, dtype=float)
        k = Y.shape[0]
        if k == 0:
            return
        rows = slice(j0, j0 + k)
        n = 2 * self.params.inv_mass.shape[0]
        if Y.shape[1] > n:
            self.dissipated[rows] = Y[:, n]
            Y = Y[:, :n]
        X = Y[:, 0::2]
        if self.max_overlap is not None:
            self._track(X)
        if self.displacement is not None:
            self.displacement[rows] = X[:, self._sel]
        if self.velocity is not None:
            self.velocity[rows] = Y[:, 1::2][:, self._sel]
        if self.overlap is not None:
            self.overlap[rows] = kernel.overlaps(X, self.params)[:, self.cidx]
        if self.force is not None:
            self.force[rows] = kernel.forces(X, self.params, self.cidx)
        if self.sensor is not None:
            self.sensor[rows] = sensor_force(Y, self.params)[:, self.idx]
        self.energy[rows] = kernel.energy_series(np.ascontiguousarray(Y), self.params)
        self.n_recorded = max(self.n_recorded, j0 + k)

    def row_plan(self, scratch: int = 0):
        """The compact rows a compiled loop writes for this recorder (:mod:`chainode._rows`).

        A row holds ``x, v`` of the recorded beads and of the neighbours that their recorded
        contacts and sensor forces read, the energy, the dissipated work (dissipative chains) and,
        when the sensor force is recorded, the chain's largest contact force; the loop folds the
        overlaps into :attr:`max_overlap` itself. ``scratch``: the length of a whole state, for a
        loop that integrates the whole chain with dense output (else 0). :meth:`record_rows` stores
        the rows.
        """
        q = set(self.scene.quantities)
        beads = self._layout.row_beads
        t = self.max_overlap
        plan = _rows.new_plan(beads, None if t is None else t[0], (np.nan, np.nan) if t is None else (t[1], t[2]),
                              sensor="sensor" in q, work=self.dissipated is not None, scratch=scratch)
        self._plan = plan
        self.row_width = _rows.row_width(beads.size, self.dissipated is not None, "sensor" in q)
        return plan

    def _xs(self, R: np.ndarray, beads: np.ndarray, slot: int = 0) -> np.ndarray:
        """The columns of ``beads`` (0-based) in rows ``R``: their displacements (``slot`` 0) or velocities (1).

        A run of consecutive beads (every bead of the chain, by default) is a strided view of ``R``, not a
        gathered copy."""
        return R[:, self._columns(beads, slot)]

    def _columns(self, beads: np.ndarray, slot: int):
        """The row columns of :meth:`_xs` (:func:`_row_columns` of this recorder's rows)."""
        return _row_columns(self._layout.row_beads, beads, slot)

    def _overlaps(self, R: np.ndarray, c: np.ndarray) -> np.ndarray:
        """Overlaps (m) of the bead–bead contacts ``c`` (0-based) in rows ``R``: the arithmetic of
        :func:`chainode.kernel.overlaps` on their two beads' columns."""
        return self.params.delta0[c] + self._xs(R, c) - self._xs(R, c + 1)

    def record_rows(self, j0: int, R: np.ndarray) -> None:
        """Store the compact rows ``R`` of :meth:`row_plan` as outputs ``j0, j0+1, ...``.

        The same numbers as :meth:`record_many` of the whole states. The sensor force's roundoff
        threshold is relative to the largest contact force over the rows of one call, as there.

        Rows of every output at once, holding the recorded beads only (every bead, by default), are
        kept as they are: the displacements, velocities, energies and dissipated work are then
        views of ``R``, not copies, and the caller must not write into ``R`` again.
        """
        k = R.shape[0]
        if k == 0:
            return
        rows = slice(j0, j0 + k)
        P = self.params
        M = P.inv_mass.shape[0]
        col = 2 * self._layout.row_beads.size
        if j0 == 0 and k == self.times.size and self._layout.rows_are_recorded:
            self._keep_rows(R, col)
        else:
            if self.displacement is not None:
                self.displacement[rows] = R[:, self._layout.idx_cols[0]]
            if self.velocity is not None:
                self.velocity[rows] = R[:, self._layout.idx_cols[1]]
            self.energy[rows] = R[:, col]
            if self.dissipated is not None:
                self.dissipated[rows] = R[:, col + 1]
        c = self.cidx
        d = self._overlaps(R, c) if self.overlap is not None or self.force is not None else None
        if self.overlap is not None:
            self.overlap[rows] = d
        if self.force is not None:
            self.force[rows] = kernel.forces_at(d, P, c)
        if self.sensor is not None:
            i = self.idx
            before, after = np.maximum(i - 1, 0), np.minimum(i, max(M - 2, 0))
            f = [kernel.forces_at(self._overlaps(R, b), P, b) if M > 1
                 else np.zeros((k, i.size)) for b in (before, after)]
            ends = []
            for b, off in ((0, 0), (M - 1, max(M - 2, 0))):
                a = None
                if np.any(i == b):
                    two = np.arange(off, min(off + 2, M))
                    Yb = np.ascontiguousarray(np.stack([self._xs(R, two, s)[:, n] for n in range(two.size)
                                                        for s in (0, 1)], axis=1))
                    a = np.empty(k)
                    _rows.end_accelerations(Yb, P, b, off, a)
                ends.append(a)
            f_max = float(np.max(R[:, col + 1 + (self.dissipated is not None)], initial=0.0))
            single = (R[:, 0], R[:, 1]) if M == 1 else None     # (a row then holds the one bead's x, v first)
            self.sensor[rows] = recorded_sensor_force(i, M, f[0], f[1], ends[0], ends[1], f_max, P, single)
        t = self.max_overlap
        if t is not None:
            t[1], t[2] = float(self._plan.track_wall[0]), float(self._plan.track_wall[1])
        self.n_recorded = max(self.n_recorded, j0 + k)

    def _keep_rows(self, R: np.ndarray, col: int) -> None:
        """The recorded beads' displacements and velocities, the energy and the dissipated work as views of
        the rows ``R`` of every output (:meth:`record_rows`): the rows are the trajectory's own memory."""
        if self.displacement is not None:
            self.displacement = R[:, self._layout.idx_cols[0]]
        if self.velocity is not None:
            self.velocity = R[:, self._layout.idx_cols[1]]
        self.energy = R[:, col]
        if self.dissipated is not None:
            self.dissipated = R[:, col + 1]

    def trajectory(self, stats: SolverStats) -> "Trajectory":
        """The :class:`Trajectory` of what was recorded, NaN at the output times past the last one recorded."""
        scene = self.scene
        j = self.n_recorded
        for a in (self.displacement, self.velocity, self.force, self.overlap, self.sensor, self.energy,
                  self.dissipated):
            if a is not None and j < a.shape[0]:
                a[j:] = np.nan
        return Trajectory(
            scene=scene, time=np.asarray(self.times), bead=scene.bead_labels,
            contact=self.cidx + scene.label_offset, displacement=self.displacement,
            velocity=self.velocity, force=self.force, overlap=self.overlap,
            energy=self.energy, stats=stats, sensor=self.sensor, dissipated=self.dissipated,
            max_overlap=None if self.max_overlap is None else tuple(self.max_overlap),
        )


class RecordLayout(NamedTuple):
    """Which beads and contacts a scene records, and where they sit in the compiled loops' rows.

    A function of the scene alone, computed once per scene (:func:`record_layout`) and shared by its
    solves: do not write into its arrays (they go into compiled code as they are). ``idx`` the
    recorded beads (0-based, in the scene's order); ``sel`` the same as a slice when they are
    consecutive (every bead, by default: copied without a gather), else ``idx``;
    ``cidx`` the recorded contacts (those whose left bead is recorded); ``row_beads`` the beads a
    compact row holds (:mod:`chainode._rows`: the recorded ones and the neighbours their recorded
    contacts and sensor forces read; sorted); ``idx_cols`` the row columns of the recorded beads'
    displacements and velocities (:func:`_row_columns`); ``rows_are_recorded`` whether a row holds the
    recorded beads alone, in their order, so that its columns are the recorded arrays themselves.
    """

    idx: np.ndarray
    sel: slice | np.ndarray
    cidx: np.ndarray
    row_beads: np.ndarray
    idx_cols: tuple
    rows_are_recorded: bool


def record_layout(scene: Scene) -> RecordLayout:
    """The :class:`RecordLayout` of ``scene``, computed once per scene."""
    return scene._cached("record_layout", lambda: _record_layout(scene))


def _record_layout(scene: Scene) -> RecordLayout:
    M = scene.model_chain.n_beads
    idx = np.array(scene.bead_index, dtype=int)
    n = idx.size
    run = n > 0 and np.array_equal(idx, np.arange(idx[0], idx[0] + n))
    sel = slice(int(idx[0]), int(idx[0]) + n) if run else idx
    cidx = idx[idx < scene.model_chain.n_contacts]
    q = set(scene.quantities)
    parts = [np.zeros(0, dtype=np.int64)]
    if q & {"displacement", "velocity", "sensor"}:
        parts.append(idx)
    if q & {"force", "overlap"}:
        parts += [cidx, cidx + 1]
    if "sensor" in q:
        parts += [np.maximum(idx - 1, 0), np.minimum(idx + 1, M - 1)]
    if len(parts) == 2 and (n < 2 or bool(np.all(idx[1:] > idx[:-1]))):     # parts: (none, idx)
        row_beads = idx.astype(np.int64)           # the recorded beads alone, in order: their own unique sort
    else:
        row_beads = np.unique(np.concatenate(parts).astype(np.int64))
    cols = tuple(_row_columns(row_beads, idx, slot) for slot in (0, 1))
    alone = row_beads.size == n and all(isinstance(c, slice) for c in cols)
    return RecordLayout(idx=idx, sel=sel, cidx=cidx, row_beads=row_beads, idx_cols=cols, rows_are_recorded=alone)


def _row_columns(row_beads: np.ndarray, beads: np.ndarray, slot: int):
    """The columns of a compact row holding ``row_beads`` (sorted) at which ``beads`` (0-based, all among
    them) have their displacements (``slot`` 0) or velocities (1): a slice for a run of consecutive
    beads, else their indices."""
    cols = 2 * np.searchsorted(row_beads, beads) + slot
    if cols.size == 1 or (cols.size > 1 and np.all(np.diff(cols) == 2)):
        return slice(int(cols[0]), int(cols[-1]) + 1, 2)
    return cols


def record_block(rec: Recorder, rows: np.ndarray, X: np.ndarray, V: np.ndarray) -> None:
    """Store whole blocks of states at once: displacements ``X`` and velocities ``V`` (``(n, M)``) as outputs ``rows``.

    For models that produce many output times in one array operation (the reduced
    models). Overlaps and forces come from the kernel's vectorised functions; the energy
    is left to the caller (a model records its own).
    """
    if rec.max_overlap is not None:
        rec._track(X)
    if rec.displacement is not None:
        rec.displacement[rows] = X[:, rec.idx]
    if rec.velocity is not None:
        rec.velocity[rows] = V[:, rec.idx]
    if rec.overlap is not None:
        rec.overlap[rows] = kernel.overlaps(X, rec.params)[:, rec.cidx]
    if rec.force is not None:
        rec.force[rows] = kernel.forces(X, rec.params, rec.cidx)
    rec.n_recorded = max(rec.n_recorded, int(rows[-1]) + 1 if len(rows) else 0)


@dataclass(frozen=True, eq=False)
class Trajectory:
    """The result of one solve, in SI units.

    Attributes
    ----------
    scene : Scene
        What was solved.
    time : ndarray, shape (n_times,)
        Output times, in s.
    bead : ndarray of int
        Labels of the recorded beads (1-based; 0 is a striker).
    contact : ndarray of int
        Labels of the recorded contacts (contact ``c`` joins beads ``c`` and ``c+1``).
    displacement, velocity : ndarray, shape (n_times, n_beads), or None
        In m and m s-1; ``None`` when not recorded; NaN past a failure.
    force, overlap : ndarray, shape (n_times, n_contacts), or None
        Contact forces (N) and overlaps (m).
    energy : ndarray, shape (n_times,)
        Mechanical energy above the static state, in J.
    stats : SolverStats
    sensor : ndarray, shape (n_times, n_beads), or None
        Embedded-sensor force of each recorded bead (the mean of its two contact
        forces, N; :mod:`chainode.sensor`), if the scene asked for ``'sensor'``.
    error_estimate : ErrorEstimate or None
        The estimated global error, if the solve was asked to verify itself
        (``solve(..., verify=True)``; see :func:`chainode.verify`).
    dissipated : ndarray, shape (n_times,), or None
        Work dissipated by the contact laws since the start, in J, integrated with the
        solution (one more state); ``None`` for elastic chains.
    max_overlap : tuple or None
        Largest overlap (m) of every bead–bead contact ``(M − 1,)`` and of the left and
        right wall contacts seen at the output times, kept when the scene's energy does
        not already bound the strains (:mod:`chainode.contact_validity`); else ``None``.
    validity : OverlapValidity or None
        The run's largest strain against its contact laws' validity
        (:func:`chainode.overlap_validity`), set by :func:`chainode.solve`.

    Notes
    -----
    The compiled solvers write one row per output time with what the scene records; when
    the rows hold the recorded beads alone (every bead, by default) the displacements,
    velocities, energy and dissipated work are views of those rows (strided, one buffer),
    not copies. ``np.ascontiguousarray`` gives a contiguous copy where one is needed.

    Examples
    --------
    >>> import chainode as cn
    >>> scene = cn.Scene(cn.Chain.container(), impact_velocity=0.2, t_end=1.0102e-3, n_out=201,
    ...                  beads=[1, 28, 140])
    >>> traj = cn.solve(scene, method="dp5", rtol=1e-8)
    >>> traj.bead.tolist(), traj.displacement.shape, traj.stats.method
    ([1, 28, 140], (201, 3), 'dp5')
    >>> t28 = cn.PROGRAM_UNITS.from_si(traj.arrival_time(28), "time")   # about 0.37 program time units
    >>> bool(0.3 < t28 < 0.45), bool(traj.energy_error < 1e-5)
    (True, True)
    >>> traj.success, traj.status                  # as scipy's OdeResult: success, status, message
    (True, 0)
    """

    scene: Scene
    time: np.ndarray
    bead: np.ndarray
    contact: np.ndarray
    displacement: np.ndarray | None
    velocity: np.ndarray | None
    force: np.ndarray | None
    overlap: np.ndarray | None
    energy: np.ndarray
    stats: SolverStats
    sensor: np.ndarray | None = None
    error_estimate: Any = None
    dissipated: np.ndarray | None = None
    max_overlap: tuple | None = None
    validity: Any = None

    @property
    def success(self) -> bool:
        """True when the solver reached ``t_end`` (as ``scipy.integrate.solve_ivp``'s ``success``)."""
        return self.stats.success

    @property
    def status(self) -> int:
        """The solver's status code: 0 success, negative a failure (see :attr:`message`)."""
        return self.stats.status

    @property
    def message(self) -> str:
        """The solver's own words on how the run ended (why it stopped, for a failure)."""
        return self.stats.message

    @property
    def suspect_reason(self) -> str:
        """Why :attr:`SolverStats.suspect` is set, with the remedy (``''`` when it is not).

        The run's own checks: its contact laws' range of validity (:attr:`validity`), a
        requested global error estimate (:attr:`error_estimate`), its energy balance.
        """
        if not self.stats.suspect:
            return ""
        why = []
        if self.validity is not None and self.validity.exceeds:
            why.append(f"its overlaps left the contact law's range of validity ({self.validity}): lower the "
                       "impact velocity or check k and p")
        if self.error_estimate is not None and getattr(self.error_estimate, "exceeds", False):
            why.append(f"its {self.error_estimate}: tighten rtol (or use a smaller step), or shorten the window")
        if not why:
            why.append(f"its energy balance is off by {self.energy_error:.3g} (relative), more than "
                       "energy_bound: tighten rtol (or use a smaller step)")
        return "; ".join(why)

    @property
    def energy_error(self) -> float:
        """Largest relative error of the energy balance ``max |E(t) + W(t) − E(t0)| / |E(t0)|``.

        ``W`` is the work dissipated since ``t0`` (:attr:`dissipated`, integrated with the
        solution; zero for elastic contacts, where this is the energy change). Needs no
        reference solution. ``nan`` if the run recorded no energy; for a chain with zero
        energy the error is relative to 1 J.
        """
        e = self.energy if self.dissipated is None else self.energy + self.dissipated
        return float(kernel.energy_change(np.asarray(e, dtype=float)))

    def bead_series(self, label: int, quantity: str = "displacement") -> np.ndarray:
        """The time series of ``quantity`` for bead ``label`` (1-based)."""
        from .errors import InputError

        if isinstance(label, (bool, np.bool_)) or not isinstance(label, (int, np.integer)):
            raise InputError(f"label: expected a whole-number bead label (1-based; 0 is a striker), got {label!r}")
        arr = getattr(self, quantity, None) if isinstance(quantity, str) else None
        if quantity not in ("displacement", "velocity", "sensor") or arr is None:
            raise InputError(f"quantity: {quantity!r} was not recorded; recorded: "
                             f"{[q for q in ('displacement', 'velocity', 'sensor') if getattr(self, q) is not None]}")
        hits = np.flatnonzero(self.bead == label)
        if hits.size == 0:
            raise InputError(f"label: bead {label} was not recorded; recorded beads "
                             f"{self.bead.min()}..{self.bead.max()} ({self.bead.size} of them)")
        return arr[:, hits[0]]

    def arrival_time(self, label: int, threshold: float | None = None) -> float:
        """First output time at which bead ``label`` has moved by ``threshold`` (m).

        Default threshold: 1 % of the largest displacement of that bead. ``nan`` if it
        never does.
        """
        x = np.abs(self.bead_series(label))
        if threshold is None:
            thr = 0.01 * np.nanmax(x)
        else:
            from ._validate import finite_scalar

            thr = finite_scalar("threshold", threshold, positive=True, unit="m")
        if not np.isfinite(thr) or thr <= 0:
            return float("nan")
        hit = np.flatnonzero(x >= thr)
        return float(self.time[hit[0]]) if hit.size else float("nan")

    def summary(self) -> dict[str, Any]:
        s = self.stats
        return {"method": s.method, "success": s.success, "nrhs": s.nrhs, "nsteps": s.nsteps,
                "wall_time": s.wall_time, "energy_error": self.energy_error}
