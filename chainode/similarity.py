"""Self-similarity of struck granular chains: exponents, rescaling, collapse, fits.

Without precompression the equations of motion ``m ẍ = k δ^p − …`` have no scale of
their own, so a chain struck at ``λ v0`` does what it does at ``v0``, only larger and
faster:

    X(t; λ v0) = λ^(2/(p+1)) X(λ^((p−1)/(p+1)) t; v0).

(Put ``X = α Y(β t)``: the equation keeps its form if ``α β² = α^p``, and the initial
velocity ``α β`` is ``λ``.) Velocities scale as ``λ``, contact forces as
``λ^(2p/(p+1))``, energies as ``λ²``, times as ``λ^(−(p−1)/(p+1))``. A static overlap
``δ0`` is a length scale of its own: the law then holds only if ``δ0`` is scaled by
``λ^(2/(p+1))`` too (the static force by ``λ^(2p/(p+1))``).

The functions here measure that law on computed trajectories:

- :func:`scaling_exponents` and :func:`chain_exponent` give the exponents;
- :func:`scaled_scene` builds the ``λ``-run of a scene, sampled at the times that map
  onto the scene's own output times, and :func:`lambda_sweep` solves a set of them;
- :func:`rescale` predicts the run at ``λ`` from a solved run (or dataset) by exact
  rescaling; :meth:`LambdaSweep.rescaled` and :func:`rescale_dataset` map runs back onto the
  reference (``λ = 1``) frame;
- :func:`collapse_residual` compares the rescaled runs sample by sample (no
  interpolation enters, so the residual measures the solver);
- :func:`fit_exponents` finds both exponents from a sweep by minimising the collapse
  residual.

Solver tolerances and the collapse
----------------------------------
chainode's default absolute tolerance is ``rtol`` times the scene's displacement and
velocity scales (:func:`chainode.solvers.resolve_atol`), and both scales grow exactly
like the solution does with ``λ``. With it an adaptive solver's error control, and so
its step sequence, is itself almost self-similar, and the collapse residual then
under-reports the solver error. :func:`lambda_sweep` therefore uses by default one
fixed absolute tolerance for every run (``atol="fixed"``: the reference scene's
default), with which the residual follows the true error. A fixed-step method run
with its step scaled by ``λ^(−(p−1)/(p+1))`` (velocity Verlet) is exactly
self-similar: its residual is at roundoff whatever the step, and measures nothing.

Examples
--------
>>> import chainode as cn
>>> e = cn.scaling_exponents(1.5)
>>> e.amplitude, e.time, round(e.force, 6)
(0.8, 0.2, 1.2)
>>> f = e.factors(8.0)
>>> round(f["amplitude"], 5), round(f["time"], 5)
(5.27803, 1.51572)
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Sequence
from concurrent.futures import Executor
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING, Any

import numpy as np

from ._validate import exponent, finite_array, finite_scalar
from .chain import Chain
from .errors import InputError
from .scene import Scene
from .solvers import resolve_atol, solve
from .trajectory import Trajectory

if TYPE_CHECKING:
    import xarray as xr

__all__ = [
    "ScalingExponents",
    "scaling_exponents",
    "chain_exponent",
    "scaled_scene",
    "ScaledRun",
    "rescale",
    "rescale_dataset",
    "LambdaSweep",
    "lambda_sweep",
    "CollapseResidual",
    "collapse_residual",
    "COLLAPSE_QUANTITIES",
    "COLLAPSE_NORMS",
    "COLLAPSE_WINDOWS",
    "ExponentFit",
    "fit_exponents",
    "loading_ratio",
]

#: Relative agreement required between the rescaled sample times of two runs.
TIME_MATCH_RTOL = 1e-9


# --------------------------------------------------------------------------- exponents
@dataclass(frozen=True)
class ScalingExponents:
    """The exponents of the self-similarity law for the contact exponent ``p``.

    ``X(t; λ v0) = λ^amplitude X(λ^time t; v0)``.

    Attributes
    ----------
    p : float
        Contact exponent (> 1).
    amplitude : float
        ``2/(p+1)``: displacements and overlaps scale as ``λ^amplitude``.
    time : float
        ``(p−1)/(p+1)``: the ``λ``-run at time ``t`` is the reference run at ``λ^time t``
        (durations scale as ``λ^−time``).
    """

    p: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "p", exponent("p", self.p))

    @property
    def amplitude(self) -> float:
        return 2.0 / (self.p + 1.0)

    @property
    def time(self) -> float:
        return (self.p - 1.0) / (self.p + 1.0)

    @property
    def velocity(self) -> float:
        """Velocities scale as ``λ^1`` (amplitude + time = 1)."""
        return self.amplitude + self.time

    @property
    def force(self) -> float:
        """Contact forces scale as ``λ^(2p/(p+1))``."""
        return self.p * self.amplitude

    @property
    def energy(self) -> float:
        """Energies scale as ``λ²``."""
        return 2.0 * self.velocity

    def damping(self, q: float, r: float = 1.0) -> float:
        """Exponent ``σ`` with which a damping constant must scale, ``c → λ^σ c``, to keep the law.

        For a damping force ``c δ^q |δ̇|^(r−1) δ̇`` (``q`` the power of the overlap, ``r`` of
        the rate; background damping on a bead: ``q = 0``),
        ``σ = (2p − 2q − r(p+1))/(p+1)``: put ``X = α Y(β t)`` with ``α = λ^(2/(p+1))``,
        ``β = λ^((p−1)/(p+1))``; the damping force grows by ``c_λ/c · α^(q+r) β^r`` and must
        grow as the elastic force does, by ``α^p``. Viscoelastic Hertz (``q = 1/2``, ``r = 1``):
        ``−1/5``, a damping time scaling like every other time; a linear dashpot or background
        damping (``q = 0``): ``(p−1)/(p+1)``; Hunt–Crossley (``q = p``): ``−1``.

        Examples
        --------
        >>> import chainode as cn
        >>> e = cn.scaling_exponents(1.5)
        >>> round(e.damping(0.5), 12), round(e.damping(0.0), 12), round(e.damping(1.5), 12)
        (-0.2, 0.2, -1.0)
        """
        q = finite_scalar("q", q, nonnegative=True)
        r = finite_scalar("r", r, positive=True)
        return (2.0 * self.p - 2.0 * q - r * (self.p + 1.0)) / (self.p + 1.0)

    def factors(self, lam: float) -> dict[str, float]:
        """The factors ``λ^exponent`` for ``amplitude``, ``time``, ``velocity``, ``force``, ``energy``."""
        lam = finite_scalar("lam", lam, positive=True)
        return {name: lam ** getattr(self, name) for name in ("amplitude", "time", "velocity", "force", "energy")}


def scaling_exponents(p: float) -> ScalingExponents:
    """The self-similarity exponents for the contact exponent ``p`` (> 1).

    Examples
    --------
    >>> import chainode as cn
    >>> e = cn.scaling_exponents(3.0)
    >>> e.amplitude, e.time
    (0.5, 0.5)
    """
    return ScalingExponents(p)


def chain_exponent(chain: Chain | Scene) -> float:
    """The one contact exponent ``p`` of a chain (or of a scene's integrated chain).

    Raises
    ------
    InputError
        If the contacts (walls and striker included) do not all share one ``p``: the law
        ``X(t; λ v0) = λ^(2/(p+1)) X(λ^((p−1)/(p+1)) t; v0)`` then does not exist.

    Examples
    --------
    >>> import chainode as cn
    >>> cn.chain_exponent(cn.Chain.container())
    1.5
    >>> cn.chain_exponent(cn.Chain.from_beads([2e-3] * 3, p=[1.5, 2.0], k=1e10))  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    chainode.errors.InputError: chain: self-similarity needs one contact exponent p for every contact ...
    """
    if isinstance(chain, Scene):
        chain = chain.model_chain
    if not isinstance(chain, Chain):
        raise InputError(f"chain: expected a chainode Chain or Scene, got {type(chain).__name__}")
    ps = list(np.unique(chain.p))
    for w in (chain.left_wall, chain.right_wall):
        if w is not None and w.p not in ps:
            ps.append(w.p)
    if not ps:
        raise InputError("chain: a single bead has no contact exponent; self-similarity needs contacts")
    if len(ps) > 1:
        raise InputError(
            f"chain: self-similarity needs one contact exponent p for every contact "
            f"(walls included); this chain has p in {sorted(float(x) for x in ps)}"
        )
    return float(ps[0])


def loading_ratio(chain: Chain, impact_velocity: float, contact: int = 1) -> float:
    """``δ0/δ_dyn`` of ``contact``: its static overlap over the dynamic overlap of an impact.

    ``δ_dyn`` is the largest overlap of a head-on collision of the contact's two beads at
    ``impact_velocity`` (m s-1) without precompression,
    ``((p+1) μ v²/(2k))^(1/(p+1))``: the overlap scale the impact brings.

    Examples
    --------
    >>> import chainode as cn
    >>> loaded = cn.Chain.container(right_wall="same", static_force=1.0)     # 1 N
    >>> round(cn.loading_ratio(loaded, impact_velocity=0.2), 3)
    0.124
    """
    from .chain import two_body_collision

    if not isinstance(chain, Chain):
        raise InputError(f"chain: expected a chainode Chain, got {type(chain).__name__}")
    v = finite_scalar("impact_velocity", impact_velocity, positive=True, unit="m s-1")
    if (
        isinstance(contact, (bool, np.bool_))
        or not isinstance(contact, (int, np.integer))
        or not 1 <= contact <= chain.n_contacts
    ):
        raise InputError(f"contact: expected a contact label in 1..{chain.n_contacts}, got {contact!r}")
    c = int(contact) - 1
    d = two_body_collision(chain.mass[c], chain.mass[c + 1], chain.k[c], chain.p[c], v)["delta_max"]
    return float(chain.delta0[c] / d)


# --------------------------------------------------------------------------- λ-runs
def _lam(name: str, lam: Any) -> float:
    return finite_scalar(name, lam, positive=True)


def _scaled_chain_laws(chain: Chain, lam: float, p: float) -> Chain:
    """``chain`` with the constant of every dissipative contact law (walls too) scaled by ``λ^σ``.

    The background damping of the beads (a force ``−η v``: ``q = 0``, ``r = 1``) scales by
    ``λ^((p−1)/(p+1))``.
    """

    def sc(law):
        return law.scaled(lam, p) if getattr(law, "dissipative", False) and hasattr(law, "scaled") else law

    laws = chain.law if not isinstance(chain.law, tuple) else tuple(sc(x) for x in chain.law)
    if not isinstance(laws, tuple):
        laws = sc(laws)
    walls = {}
    for side in ("left_wall", "right_wall"):
        w = getattr(chain, side)
        if w is not None:
            walls[side] = replace(w, law=sc(w.law))
    eta = chain.background_damping
    if np.any(eta > 0):
        walls["background_damping"] = eta * lam ** scaling_exponents(p).damping(0.0, 1.0)
    return replace(chain, law=laws, **walls)


def scaled_scene(
    scene: Scene,
    lam: float,
    *,
    scale_precompression: bool = False,
    scale_damping: bool = False,
    scale_gaps: bool = False,
) -> Scene:
    """The scene struck at ``λ`` times its velocity, sampled where the law maps its times.

    The ``λ``-scene has impact (and striker) velocity ``λ v0``, the same start time
    ``t0`` (the impact) and the output times ``t0 + (t − t0)/λ^((p−1)/(p+1))`` for the
    output times ``t`` of ``scene``, so that its sample ``j`` maps exactly onto sample
    ``j`` of ``scene``. No interpolation is then needed to compare them.

    Parameters
    ----------
    scene : Scene
        The reference scene (``λ = 1``).
    lam : float
        The velocity factor λ (> 0).
    scale_precompression : bool
        Also multiply the static force by ``λ^(2p/(p+1))`` (static overlaps by
        ``λ^(2/(p+1))``): the only way a precompressed chain can keep the law.
        Default False: the static force is kept, which breaks the law.
    scale_damping : bool
        Also multiply the constant of every dissipative contact law by ``λ^σ``
        (:meth:`ScalingExponents.damping`: viscoelastic time ``λ^(−(p−1)/(p+1))``, dashpot
        ``λ^((p−1)/(p+1))``, Hunt–Crossley ``λ^−1``) and the chain's background damping by
        ``λ^((p−1)/(p+1))``: a damping law brings its own time
        scale, and only so does the law survive it. Default False (the constants kept).
    scale_gaps : bool
        Also multiply the gaps of a loose chain by ``λ^(2/(p+1))`` (a gap is a length).

    Returns
    -------
    Scene

    Examples
    --------
    >>> import chainode as cn
    >>> scene = cn.Scene(cn.Chain.container(), impact_velocity=0.2, t_end=2.0204e-3)
    >>> fast = cn.scaled_scene(scene, 8.0)
    >>> fast.impact_velocity, round(scene.t_end / fast.t_end, 5)     # velocity x 8, clock x 8^(1/5)
    (1.6, 1.51572)
    """
    if not isinstance(scene, Scene):
        raise InputError(f"scene: expected a chainode Scene, got {type(scene).__name__}")
    lam = _lam("lam", lam)
    e = ScalingExponents(chain_exponent(scene))
    tf = lam**e.time
    chain = scene.chain
    if scale_precompression and chain.static_force > 0:
        chain = chain.with_static_force(chain.static_force * lam**e.force)
    if scale_damping:
        chain = _scaled_chain_laws(chain, lam, e.p)
    if scale_gaps and np.any(chain.gap > 0):
        chain = replace(chain, gap=chain.gap * lam**e.amplitude)
    striker = scene.striker
    if striker is not None:
        striker = replace(striker, velocity=striker.velocity * lam)
    t0 = scene.t_start
    times = t0 + (np.asarray(scene.times) - t0) / tf
    return replace(
        scene,
        chain=chain,
        impact_velocity=scene.impact_velocity * lam,
        t_end=t0 + (scene.t_end - t0) / tf,
        t_out=times,
        striker=striker,
    )


@dataclass(frozen=True, eq=False)
class ScaledRun:
    """A ``λ``-run mapped onto the reference frame (see :meth:`LambdaSweep.rescaled`).

    Attributes
    ----------
    lam : float
        The run's velocity factor.
    time : ndarray
        Scaled times ``t0 + λ^((p−1)/(p+1)) (t − t0)``, in s (``t0`` the impact).
    bead, contact : ndarray of int
        Labels.
    displacement, velocity, force, overlap : ndarray or None
        Divided by ``λ^(2/(p+1))``, ``λ``, ``λ^(2p/(p+1))``, ``λ^(2/(p+1))``; SI units.
    energy : ndarray
        Divided by ``λ²``, in J.
    t0 : float
        The impact time ``t0`` (s), the fixed point of the time mapping.
    """

    lam: float
    time: np.ndarray
    bead: np.ndarray
    contact: np.ndarray
    displacement: np.ndarray | None
    velocity: np.ndarray | None
    force: np.ndarray | None
    overlap: np.ndarray | None
    energy: np.ndarray
    t0: float = 0.0


def rescale(run: Trajectory | xr.Dataset, lam: float, p: float | None = None) -> Trajectory | xr.Dataset:
    """Predict the run at ``λ`` times its impact velocity from a run: exact rescaling, no solve.

    ``X(t; λ v0) = λ^(2/(p+1)) X(t0 + λ^((p−1)/(p+1)) (t − t0); v0)``: displacements and
    overlaps are multiplied by ``λ^(2/(p+1))``, velocities by ``λ``, forces by
    ``λ^(2p/(p+1))``, energies by ``λ²``, and the clock runs ``λ^((p−1)/(p+1))`` times
    faster after the impact ``t0``. A precompressed chain is mapped onto the chain whose
    static force is ``λ^(2p/(p+1))`` times larger (static overlaps ``λ^(2/(p+1))``): the only
    loaded chain the law holds for. The prediction is as accurate as the run it comes from.

    Parameters
    ----------
    run : Trajectory or xarray.Dataset
        A solved run (its scene gives ``v0``, the chain and the window), or a dataset of
        runs from :func:`chainode.to_dataset` (every run is mapped; ``lam`` becomes
        ``λ lam``).
    lam : float
        The velocity factor λ (> 0). ``rescale(rescale(run, lam), 1 / lam)`` is ``run``.
    p : float, optional
        Contact exponent; default: the (single) exponent of the run's chain.

    Returns
    -------
    Trajectory or xarray.Dataset
        Of the same kind as ``run``. A trajectory's scene is
        :func:`scaled_scene` ``(scene, lam, scale_precompression=True, scale_damping=True,
        scale_gaps=True)`` (the only scene the law holds for); its statistics say
        it was rescaled (``stats.extra['rescaled_by']``; no RHS calls, the wall time of the
        rescaling).

    Examples
    --------
    >>> import chainode as cn
    >>> scene = cn.Scene(cn.Chain.uniform(6, radius=2e-3), impact_velocity=0.1, t_end=6e-5, n_out=61)
    >>> one = cn.solve(scene, method="DOP853", rtol=1e-11)
    >>> eight = cn.rescale(one, 8.0)                         # the run at 0.8 m/s, without solving it
    >>> eight.scene.impact_velocity, eight.stats.nrhs
    (0.8, 0)
    >>> direct = cn.solve(eight.scene, method="DOP853", rtol=1e-11)
    >>> bool(abs(eight.displacement - direct.displacement).max() < 1e-7 * abs(direct.displacement).max())
    True
    """
    import time as _time

    if _is_dataset(run):
        return _rescale_dataset_by(run, lam, p)
    if not isinstance(run, Trajectory):
        raise InputError(
            f"run: expected a chainode Trajectory or a dataset from chainode.to_dataset, got {type(run).__name__}"
        )
    t_wall = _time.perf_counter()
    lam = _lam("lam", lam)
    e = ScalingExponents(chain_exponent(run.scene) if p is None else p)
    f = e.factors(lam)
    scene = scaled_scene(run.scene, lam, scale_precompression=True, scale_damping=True, scale_gaps=True)

    def sc(a, factor):
        return None if a is None else a * factor

    s = run.stats
    t0 = run.scene.t_start
    extra = {**s.extra, "rescaled_by": lam, "source_nrhs": s.nrhs, "source_wall_time": s.wall_time}
    stats = replace(
        s,
        nrhs=0,
        njac=0,
        nsteps=0,
        nreject=0,
        extra=extra,
        t_reached=t0 + (s.t_reached - t0) / f["time"],
        message=f"rescaled by lam = {lam:.12g} from a run whose solver said: {s.message}",
        wall_time=_time.perf_counter() - t_wall,
    )
    return Trajectory(
        scene=scene,
        time=np.asarray(scene.times),
        bead=run.bead,
        contact=run.contact,
        displacement=sc(run.displacement, f["amplitude"]),
        velocity=sc(run.velocity, f["velocity"]),
        force=sc(run.force, f["force"]),
        overlap=sc(run.overlap, f["amplitude"]),
        energy=run.energy * f["energy"],
        stats=stats,
        sensor=sc(run.sensor, f["force"]),
        dissipated=sc(run.dissipated, f["energy"]),
    )


def _to_reference(traj: Trajectory, lam: float, p: float | None = None) -> ScaledRun:
    """Map a ``λ``-run onto the reference frame (``λ = 1``), for comparing it sample by sample."""
    lam = _lam("lam", lam)
    e = ScalingExponents(chain_exponent(traj.scene) if p is None else p)
    f = e.factors(lam)

    def sc(a, factor):
        return None if a is None else a / factor

    t0 = traj.scene.t_start
    return ScaledRun(
        lam=lam,
        time=t0 + (traj.time - t0) * f["time"],
        bead=traj.bead,
        contact=traj.contact,
        displacement=sc(traj.displacement, f["amplitude"]),
        velocity=sc(traj.velocity, f["velocity"]),
        force=sc(traj.force, f["force"]),
        overlap=sc(traj.overlap, f["amplitude"]),
        energy=traj.energy / f["energy"],
        t0=float(t0),
    )


@dataclass(frozen=True, eq=False)
class LambdaSweep:
    """Runs of one scene at several velocity factors ``λ`` (see :func:`lambda_sweep`).

    Attributes
    ----------
    scene : Scene
        The reference scene (``λ = 1``).
    lams : tuple of float
        The velocity factors, in the order of ``runs``.
    runs : tuple of Trajectory
        One trajectory per ``λ``, sampled at the reference output times mapped by
        ``t0 + (t − t0)/λ^((p−1)/(p+1))``.
    p : float
        The contact exponent.
    scale_precompression : bool
        Whether the static force was scaled with ``λ``.
    atol_mode : str
        ``'fixed'``, ``'scaled'`` (each run's own default) or ``'given'``.
    """

    scene: Scene
    lams: tuple[float, ...]
    runs: tuple[Trajectory, ...]
    p: float
    scale_precompression: bool = False
    atol_mode: str = "fixed"
    options: dict = field(default_factory=dict)

    @property
    def exponents(self) -> ScalingExponents:
        return ScalingExponents(self.p)

    def run(self, lam: float) -> Trajectory:
        """The run at velocity factor ``lam``."""
        lam = _lam("lam", lam)
        for lm, tr in zip(self.lams, self.runs):
            if math.isclose(lm, lam, rel_tol=1e-12):
                return tr
        raise InputError(f"lam: {lam!r} is not in this sweep; it has {list(self.lams)}")

    def rescaled(self) -> list[ScaledRun]:
        """Every run mapped onto the reference frame."""
        return [_to_reference(tr, lm, self.p) for lm, tr in zip(self.lams, self.runs)]

    def pairs(self) -> list[tuple[float, Trajectory]]:
        return list(zip(self.lams, self.runs))


def _solve_one(args):
    scene, method, rtol, atol, options = args
    return solve(scene, method=method, rtol=rtol, atol=atol, **options)


#: The former name of :class:`LambdaSweep` (kept so that old code runs; ``chainode.sweep`` is the
#: parameter-sweep function, a different thing).
Sweep = LambdaSweep


def lambda_sweep(
    scene: Scene,
    lams: Sequence[float] = (1.0, 6.0, 8.0),
    *,
    method: str = "RK45",
    rtol: float = 1e-10,
    atol: Any = "fixed",
    scale_precompression: bool = False,
    scale_damping: bool = False,
    scale_gaps: bool = False,
    executor: Executor | None = None,
    **options: Any,
) -> LambdaSweep:
    """Solve ``scene`` struck at ``λ v0`` for each ``λ``, sampled on one scaled grid.

    Run ``λ`` is :func:`scaled_scene` ``(scene, λ)``: its output times are the scene's
    mapped by ``t0 + (t − t0)/λ^((p−1)/(p+1))``, so every run, rescaled, lands on the
    scene's own output times.

    Parameters
    ----------
    scene : Scene
        The reference scene (its impact velocity is ``v0``; SI units).
    lams : sequence of float
        Velocity factors (> 0, distinct). The first is the reference of
        :func:`collapse_residual` unless told otherwise; include 1 to compare with
        ``scene`` itself.
    method : str
        Integration method (default ``'RK45'``, always available and monotone in
        ``rtol`` on the container; see :func:`chainode.available_methods` for faster
        compiled ones).
    rtol : float
        Relative tolerance (default 1e-10).
    atol : 'fixed', 'scaled', None, float or array_like
        ``'fixed'`` (default): the reference scene's default absolute tolerance
        (:func:`chainode.solvers.resolve_atol`), the same for every run, so that the
        collapse residual follows the solver error. ``'scaled'`` or ``None``: each run's
        own default, which grows with ``λ`` like the solution and makes the step
        sequences nearly self-similar (the residual then under-reports the error).
        A number or a per-state array: used for every run as it is.
    scale_precompression : bool
        Scale the static force by ``λ^(2p/(p+1))`` (see :func:`scaled_scene`).
    scale_damping, scale_gaps : bool
        Scale the constants of dissipative contact laws by ``λ^σ`` and the gaps of a loose
        chain by ``λ^(2/(p+1))`` (see :func:`scaled_scene`).
    executor : concurrent.futures.Executor, optional
        Run the solves through ``executor.map`` (for instance a process pool);
        default: one after the other in this process.
    **options
        Method options passed to :func:`chainode.solve`.

    Returns
    -------
    LambdaSweep

    Examples
    --------
    >>> import chainode as cn
    >>> scene = cn.Scene(cn.Chain.uniform(10, radius=2e-3), impact_velocity=0.1, t_end=1e-4, n_out=401)
    >>> sweep = cn.lambda_sweep(scene, (1, 2, 4), method="DOP853", rtol=1e-11)
    >>> sweep.lams, sweep.p, [run.impact_velocity for run in (r.scene for r in sweep.runs)]
    ((1.0, 2.0, 4.0), 1.5, [0.1, 0.2, 0.4])
    >>> bool(cn.collapse_residual(sweep).max < 1e-7)    # the law holds to the solver's accuracy
    True
    """
    if not isinstance(scene, Scene):
        raise InputError(f"scene: expected a chainode Scene, got {type(scene).__name__}")
    p = chain_exponent(scene)
    if isinstance(lams, (str, bytes)) or not isinstance(lams, Sequence) and not isinstance(lams, np.ndarray):
        raise InputError(f"lams: expected a sequence of velocity factors, got {lams!r}")
    lam_arr = finite_array("lams", list(lams), positive=True)
    if lam_arr.size == 0:
        raise InputError("lams: give at least one velocity factor")
    if np.unique(lam_arr).size != lam_arr.size:
        raise InputError(f"lams: the velocity factors must be distinct, got {lam_arr.tolist()}")
    if executor is not None and not callable(getattr(executor, "map", None)):
        raise InputError(f"executor: expected a concurrent.futures.Executor (or None), got {executor!r}")
    from .solvers.registry import get_method

    if get_method(method).adaptive:
        rtol = finite_scalar("rtol", rtol)
    if isinstance(atol, str):
        if atol not in ("fixed", "scaled"):
            raise InputError(f"atol: expected 'fixed', 'scaled', None, a number or an array, got {atol!r}")
        mode = atol
    elif atol is None:
        mode = "scaled"
    else:
        mode = "given"
    if mode == "fixed":
        info = get_method(method)
        atol_value = resolve_atol(scene, rtol if info.adaptive else 1e-8, None)
    elif mode == "scaled":
        atol_value = None
    else:
        atol_value = atol
    scenes = [
        scaled_scene(
            scene,
            float(lm),
            scale_precompression=scale_precompression,
            scale_damping=scale_damping,
            scale_gaps=scale_gaps,
        )
        for lm in lam_arr
    ]
    jobs = [(s, method, rtol, atol_value, dict(options)) for s in scenes]
    runs = tuple(executor.map(_solve_one, jobs)) if executor is not None else tuple(map(_solve_one, jobs))
    return LambdaSweep(
        scene=scene,
        lams=tuple(float(x) for x in lam_arr),
        runs=runs,
        p=p,
        scale_precompression=bool(scale_precompression),
        atol_mode=mode,
        options=dict(options),
    )


def _pairs(
    sweep: LambdaSweep | Sequence[tuple[float, Trajectory]],
) -> tuple[list[float], list[Trajectory], float | None]:
    if isinstance(sweep, LambdaSweep):
        return list(sweep.lams), list(sweep.runs), sweep.p
    try:
        items = list(sweep)
        lams = [_lam("sweep", lm) for lm, _ in items]
        runs = [tr for _, tr in items]
    except (TypeError, ValueError):
        raise InputError("sweep: expected a LambdaSweep or a sequence of (lam, Trajectory) pairs") from None
    for tr in runs:
        if not isinstance(tr, Trajectory):
            raise InputError(f"sweep: expected (lam, Trajectory) pairs, got a {type(tr).__name__}")
    if len(lams) < 2:
        raise InputError("sweep: a collapse needs at least two runs")
    if len(set(lams)) != len(lams):
        raise InputError(f"sweep: the velocity factors must be distinct, got {lams}")
    return lams, runs, None


def _exponent_of(runs: Sequence[Trajectory], p: float | None) -> float:
    if p is not None:
        return exponent("p", p)
    ps = {chain_exponent(tr.scene) for tr in runs}
    if len(ps) > 1:
        raise InputError(f"sweep: the runs have different contact exponents {sorted(ps)}")
    return ps.pop()


def _reference_index(lams: Sequence[float], reference: float | None) -> int:
    if reference is None:
        return 0
    ref = _lam("reference", reference)
    for i, lm in enumerate(lams):
        if math.isclose(lm, ref, rel_tol=1e-12):
            return i
    raise InputError(f"reference: {reference!r} is not one of the sweep's lams {list(lams)}")


# --------------------------------------------------------------------------- datasets
def _is_dataset(obj: Any) -> bool:
    try:
        import xarray as xr
    except ImportError:  # pragma: no cover - xarray is a dependency
        return False
    return isinstance(obj, xr.Dataset)


def _dataset_exponent(ds) -> tuple[np.ndarray, list[Scene], float]:
    from .dataset import scene_from_dataset

    if "lam" not in ds.coords:
        raise InputError("ds: expected a chainode dataset with a 'lam' coordinate")
    lams = np.asarray(ds["lam"].values, dtype=float)
    scenes = [scene_from_dataset(ds, float(lm)) for lm in lams]
    ps = {chain_exponent(sc) for sc in scenes}
    if len(ps) > 1:
        raise InputError(f"ds: the runs have different contact exponents {sorted(ps)}")
    return lams, scenes, ps.pop()


def _quantity_exponents(e: ScalingExponents) -> dict[str, float]:
    """The power of ``λ`` by which each recorded dataset variable scales (``q(λ v0) = λ^a q(v0)``)."""
    return {"displacement": e.amplitude, "overlap": e.amplitude, "velocity": e.velocity, "force": e.force,
            "sensor": e.force, "energy": e.energy, "dissipated": e.energy}


def rescale_dataset(ds: xr.Dataset, p: float | None = None) -> xr.Dataset:
    """Every run of a dataset mapped onto the reference (``λ = 1``) frame.

    Parameters
    ----------
    ds : xarray.Dataset
        A dataset from :func:`chainode.to_dataset` (dims ``lam, time, bead``).
    p : float, optional
        Contact exponent; default: the (single) exponent of the dataset's scenes.

    Returns
    -------
    xarray.Dataset
        A copy in which ``displacement`` and ``overlap`` are divided by
        ``λ^(2/(p+1))``, ``velocity`` by ``λ``, ``force`` and ``sensor`` by
        ``λ^(2p/(p+1))``, ``energy`` and ``dissipated`` by ``λ²``, and ``time_phys`` (s) is replaced by the scaled time
        ``t0 + λ^((p−1)/(p+1)) (t − t0)``; the global attribute ``rescaled`` is 1 and
        ``scaling_p`` records ``p``.

    Examples
    --------
    >>> import chainode as cn
    >>> scene = cn.Scene(cn.Chain.uniform(6, radius=2e-3), impact_velocity=0.1, t_end=6e-5, n_out=61)
    >>> sweep = cn.lambda_sweep(scene, (1, 8), method="DOP853", rtol=1e-11)
    >>> ds = cn.rescale_dataset(cn.to_dataset(list(sweep.runs), lam=sweep.lams))
    >>> x = ds.displacement
    >>> bool(abs(x.sel(lam=8.0) - x.sel(lam=1.0)).max() < 1e-7 * abs(x.sel(lam=1.0)).max()), ds.attrs["rescaled"]
    (True, 1)
    """
    if not _is_dataset(ds):
        raise InputError(f"ds: expected an xarray.Dataset, got {type(ds).__name__}")
    lams, scenes, p_ds = _dataset_exponent(ds)
    e = ScalingExponents(p_ds if p is None else p)
    import xarray as xr

    lam = xr.DataArray(lams, dims=("lam",), coords={"lam": ds["lam"].values})
    out = ds.copy()
    for name, ex in _quantity_exponents(e).items():
        if name in ds.data_vars:
            v = ds[name] / lam**ex
            v.attrs = dict(ds[name].attrs)
            v.attrs["long_name"] = f"{ds[name].attrs.get('long_name', name)}, divided by lam^{ex:.6g}"
            out[name] = v.transpose(*ds[name].dims)
    if "time_phys" in ds.coords or "time_phys" in ds.variables:
        t0 = xr.DataArray([sc.t_start for sc in scenes], dims=("lam",), coords={"lam": ds["lam"].values})
        tp = t0 + (ds["time_phys"] - t0) * lam**e.time
        tp.attrs = dict(ds["time_phys"].attrs)
        tp.attrs["long_name"] = f"output time mapped to the lam = 1 clock, t0 + (t - t0) lam^{e.time:.6g}"
        out = out.assign_coords(time_phys=tp.transpose(*ds["time_phys"].dims))
    out.attrs = dict(ds.attrs)
    out.attrs["rescaled"] = 1
    out.attrs["scaling_p"] = float(e.p)
    return out


def _rescale_dataset_by(ds, lam: float, p: float | None = None):
    """:func:`rescale` of a dataset: every run predicted at ``λ`` times its velocity (``lam`` becomes ``λ lam``)."""
    import xarray as xr

    from .encoding import scene_record

    lam = _lam("lam", lam)
    lams, scenes, p_ds = _dataset_exponent(ds)
    e = ScalingExponents(p_ds if p is None else p)
    f = e.factors(lam)
    out = ds.copy()
    for name, ex in {**_quantity_exponents(e), "impact_velocity": e.velocity}.items():
        if name in ds.data_vars:
            v = ds[name] * lam**ex
            v.attrs = dict(ds[name].attrs)
            out[name] = v
    t0 = xr.DataArray([sc.t_start for sc in scenes], dims=("lam",), coords={"lam": ds["lam"].values})
    if "time_phys" in ds.variables:
        tp = t0 + (ds["time_phys"] - t0) / f["time"]
        tp.attrs = dict(ds["time_phys"].attrs)
        out = out.assign_coords(time_phys=tp.transpose(*ds["time_phys"].dims))
    if ds.attrs.get("time_mapping") == "physical":
        tt = float(scenes[0].t_start) + (ds["time"].values - float(scenes[0].t_start)) / f["time"]
        out = out.assign_coords(time=("time", tt, dict(ds["time"].attrs)))
    out = out.assign_coords(lam=("lam", lams * lam, dict(ds["lam"].attrs)))
    new_scenes = [scaled_scene(sc, lam, scale_precompression=True, scale_damping=True, scale_gaps=True)
                  for sc in scenes]
    out.attrs = dict(ds.attrs)
    out.attrs.update(scene_record(new_scenes, lam=lams * lam)[1])
    out.attrs["history"] = f"{ds.attrs.get('history', '')}; rescaled by lam = {lam:.12g} (chainode.rescale)"
    out.attrs["rescaled_by"] = lam
    return out


def _dataset_runs(ds) -> tuple[list[float], list[ScaledRun], float]:
    """The runs of a dataset as :class:`ScaledRun` objects (mapped to the λ = 1 frame)."""
    lams, scenes, p = _dataset_exponent(ds)
    r = rescale_dataset(ds, p)
    runs = []
    for i, lm in enumerate(lams):

        def get(name, i=i):
            return None if name not in r.data_vars else np.asarray(r[name].isel(lam=i).values)

        if "time_phys" in r.variables:
            t = np.asarray(r["time_phys"].isel(lam=i).values)
        else:
            t = np.asarray(r["time"].values)
        runs.append(
            ScaledRun(
                lam=float(lm),
                time=t,
                bead=np.asarray(r["bead"].values),
                contact=np.asarray(r["contact"].values) if "contact" in r.coords else np.zeros(0, int),
                displacement=get("displacement"),
                velocity=get("velocity"),
                force=get("force"),
                overlap=get("overlap"),
                energy=get("energy"),
                t0=float(scenes[i].t_start),
            )
        )
    return [float(x) for x in lams], runs, p


# --------------------------------------------------------------------------- collapse
#: Quantities the collapse compares, with the dimension their samples run along.
COLLAPSE_QUANTITIES = {"displacement": "bead", "velocity": "bead", "force": "contact"}
#: Normalisations of a residual: by the reference run's largest value over every bead
#: (``global``) or by each bead's (contact's) own largest value (``bead``).
COLLAPSE_NORMS = ("global", "bead")
#: Time windows of a residual: the whole run, the first traverse (up to the reference
#: wave's arrival at the last recorded bead) and what follows it.
COLLAPSE_WINDOWS = ("all", "first_traverse", "later")


@dataclass(frozen=True, eq=False)
class CollapseResidual:
    """How far rescaled runs are from the reference run: the wave, not only the drift.

    The headline fields (``max`` … ``per_lam_rms``) are those of ``quantity`` over the
    whole run, normalised globally: ``|Y_λ − X_ref| / max |X_ref|`` with ``Y_λ`` the
    rescaled ``λ``-run, compared sample by sample. A displacement residual normalised
    this way is divided by the largest ``|x|`` of the run, which late drift can reach: it
    under-reports a change of the wave itself. :attr:`data` therefore holds every
    measure, labelled:

    - the residuals of displacement, velocity and contact force (those recorded),
    - normalised globally and by each bead's (contact's) own amplitude
      ``max_t |X_ref,i(t)|``,
    - over the whole run, the first traverse and later (:attr:`split_time`),
    - and the arrival-time shift of every bead (:attr:`arrival_shift`).

    Attributes
    ----------
    max, rms : float
        Of ``quantity``, over every time, bead and ``λ`` other than the reference.
    per_bead_max, per_bead_rms : ndarray, shape (n_beads,)
        Over time and ``λ``, for each bead (``bead`` labels; contacts for ``force``).
    per_lam_max, per_lam_rms : ndarray, shape (n_lams,)
        Over time and beads, for each ``λ`` (0 for the reference).
    lams : tuple of float
    reference : float
        The reference ``λ``.
    bead : ndarray of int
        Labels along which the headline ``per_bead_*`` run (contact labels for ``force``).
    scale : float
        ``max |X_ref|`` of ``quantity``, in its SI unit.
    quantity : str
    p : float
        The exponent used to rescale.
    split_time : float
        End of the first traverse on the reference clock, in s: the reference wave's
        arrival at the last recorded bead (NaN if it never arrives: then every sample
        is in the first traverse).
    arrival_time : ndarray, shape (n_beads,)
        The reference run's arrival time at every recorded bead, s: the first time the
        bead's velocity reaches 1 % of its own peak, located on the solution by
        :func:`chainode.arrival_times` (independent of the output grid). NaN where not
        located (``arrivals=False``).
    arrival_shift : ndarray, shape (n_lams, n_beads)
        Rescaled ``λ``-run's arrival time (at 1 % of its own peak) minus the
        reference's, s (reference clock).
    data : xarray.Dataset
        Every measure, labelled (see :func:`collapse_residual`).
    """

    max: float
    rms: float
    per_bead_max: np.ndarray
    per_bead_rms: np.ndarray
    per_lam_max: np.ndarray
    per_lam_rms: np.ndarray
    lams: tuple[float, ...]
    reference: float
    bead: np.ndarray
    scale: float
    quantity: str
    p: float
    split_time: float = float("nan")
    arrival_time: np.ndarray = field(default_factory=lambda: np.zeros(0))
    arrival_shift: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    data: Any = None

    @property
    def quantities(self) -> tuple[str, ...]:
        """The compared quantities."""
        return tuple(q for q in COLLAPSE_QUANTITIES if f"{q}_residual" in self.data)

    def measure(self, quantity: str = "velocity", norm: str = "bead", window: str = "all", stat: str = "max") -> float:
        """One number: the residual of ``quantity`` over the non-reference runs.

        Parameters
        ----------
        quantity : {'displacement', 'velocity', 'force'}
        norm : {'global', 'bead'}
            Divide by the reference's largest value over every bead, or by each
            bead's own largest value.
        window : {'all', 'first_traverse', 'later'}
        stat : {'max', 'rms'}

        Returns
        -------
        float
            ``nan`` if the window holds no sample.
        """
        if quantity not in self.quantities:
            raise InputError(f"quantity: {quantity!r} was not compared; compared: {list(self.quantities)}")
        if norm not in COLLAPSE_NORMS:
            raise InputError(f"norm: expected one of {COLLAPSE_NORMS}, got {norm!r}")
        if window not in COLLAPSE_WINDOWS:
            raise InputError(f"window: expected one of {COLLAPSE_WINDOWS}, got {window!r}")
        if stat not in ("max", "rms"):
            raise InputError(f"stat: expected 'max' or 'rms', got {stat!r}")
        da = self.data[f"{quantity}_{'residual' if stat == 'max' else 'rms'}"].sel(norm=norm, window=window)
        da = da.where(da["lam"] != self.reference, drop=True)
        v = np.asarray(da.values, dtype=float)
        if not np.isfinite(v).any():
            return float("nan")
        return float(np.nanmax(v)) if stat == "max" else float(np.sqrt(np.nanmean(v**2)))

    @property
    def arrival_shift_max(self) -> float:
        """Largest ``|arrival shift| / (t_arrival − t0)`` over beads and non-reference runs.

        The relative change of the time the wave takes to reach a bead: a change of the
        wave speed. ``nan`` if no bead's arrival is measured.
        """
        r = np.asarray(self.data["relative_arrival_shift"].values, dtype=float)
        keep = np.asarray(self.data["lam"].values) != self.reference
        r = np.abs(r[keep])
        return float(np.nanmax(r)) if np.isfinite(r).any() else float("nan")

    def summary(self) -> dict[str, float]:
        """The headline numbers, flat: ``'<quantity>_<norm>_<window>'`` (max) and ``arrival_shift_max``."""
        out = {}
        for q in self.quantities:
            for n in COLLAPSE_NORMS:
                for w in COLLAPSE_WINDOWS:
                    out[f"{q}_{n}_{w}"] = self.measure(q, n, w)
        out["arrival_shift_max"] = self.arrival_shift_max
        return out

    def __str__(self) -> str:
        others = ", ".join(f"λ={lm:g}: {m:.3e}" for lm, m in zip(self.lams, self.per_lam_max) if lm != self.reference)
        lines = [
            f"collapse residual of {self.quantity} (max, relative to max |{self.quantity}| = "
            f"{self.scale:.4g}): {self.max:.3e} (RMS {self.rms:.3e}); {others}"
        ]
        for q in self.quantities:
            first, later = self.measure(q, "bead", "first_traverse"), self.measure(q, "bead", "later")
            lines.append(
                f"  {q:<12} global {self.measure(q, 'global'):.3e}, per-bead amplitude "
                f"{self.measure(q, 'bead'):.3e}; first traverse {first:.3e}, later {later:.3e}"
            )
        lines.append(f"  arrival-time shift (relative) {self.arrival_shift_max:.3e}")
        return "\n".join(lines)


def _window_stats(A: np.ndarray, mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Max and RMS over time (axis 1) of ``A`` (lam, time, n) on the samples ``mask``; NaN if empty."""
    n_l, _, n = A.shape
    if not mask.any():
        nan = np.full((n_l, n), np.nan)
        return nan, nan.copy()
    S = A[:, mask, :]
    with np.errstate(invalid="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        return np.nanmax(S, axis=1), np.sqrt(np.nanmean(S**2, axis=1))


def _arrival_times(sweep, lams: Sequence[float], runs: Sequence[Trajectory] | None, labels: np.ndarray) -> np.ndarray:
    """Event-located arrival times (s, each run's own clock) of every run at ``labels``; (lam, bead).

    Each run is solved again with its own method and tolerances
    (:func:`chainode.arrival_times`: the velocity reaches 1 % of the bead's own peak). A
    failed run has no arrival times (NaN).
    """
    from .events import arrival_times, solve_spec, solve_specs

    if runs is None:
        specs = [s for _, s in solve_specs(sweep)]
        ok = (
            np.asarray(sweep["success"].values, dtype=bool)
            if "success" in sweep.variables
            else np.ones(len(lams), bool)
        )
    else:
        specs = [solve_spec(tr) for tr in runs]
        ok = np.array([bool(tr.stats.success) for tr in runs])
    out = np.full((len(lams), labels.size), np.nan)
    beads = [int(b) for b in labels]
    for i, spec in enumerate(specs):
        if ok[i]:
            out[i] = np.asarray(arrival_times(spec, beads=beads).values, dtype=float)
    return out


def collapse_residual(
    sweep: LambdaSweep | Sequence[tuple[float, Trajectory]],
    *,
    reference: float | None = None,
    quantity: str = "displacement",
    split_time: float | None = None,
    arrivals: bool = True,
) -> CollapseResidual:
    """The collapse residuals of a ``λ``-sweep, sample by sample (no interpolation).

    Parameters
    ----------
    sweep : LambdaSweep, sequence of (lam, Trajectory), or xarray.Dataset
        Runs sampled on one scaled grid (as :func:`lambda_sweep` makes them; a dataset
        from :func:`chainode.to_dataset` of such runs, or loaded from its file): run
        ``λ``'s times, mapped by ``t0 + λ^((p−1)/(p+1)) (t − t0)``, must equal the
        reference's times.
    reference : float, optional
        The ``λ`` the others are compared with; default the first.
    quantity : {'displacement', 'velocity', 'force'}
        The quantity of the headline fields (``max``, ``per_bead_max`` …). Every
        recorded one of the three is compared in :attr:`CollapseResidual.data`.
    split_time : float, optional
        End of the first traverse on the reference clock, in s; default the reference
        wave's arrival at the last recorded bead.
    arrivals : bool
        Locate every run's arrival times (default): each run is solved again with its
        own method and tolerances by :func:`chainode.arrival_times` (the first time a
        bead's velocity reaches 1 % of its own peak, located on the solution, not read
        off the samples), which costs a few solves per run. With ``False`` nothing is
        solved: the arrival fields are NaN and, unless ``split_time`` is given, so are
        the ``first_traverse`` and ``later`` windows.

    Returns
    -------
    CollapseResidual
        Its ``data`` is an :class:`xarray.Dataset` with coordinates ``norm``
        (``global``, ``bead``), ``window`` (``all``, ``first_traverse``, ``later``),
        ``lam``, ``bead`` (and ``contact``) and variables ``<q>_residual`` and
        ``<q>_rms`` (max and RMS over time of ``|Y_λ − X_ref|`` divided by the norm),
        ``<q>_amplitude`` (each bead's largest ``|X_ref|``), ``arrival_time``,
        ``arrival_shift`` (s) and ``relative_arrival_shift``.

    Examples
    --------
    >>> import chainode as cn
    >>> scene = cn.Scene(cn.Chain.uniform(10, radius=2e-3), impact_velocity=0.1, t_end=1e-4, n_out=201)
    >>> res = cn.collapse_residual(cn.lambda_sweep(scene, (1, 8), method="DOP853", rtol=1e-11))
    >>> bool(res.max < 1e-7), res.per_bead_max.shape, res.reference
    (True, (10,), 1.0)
    >>> bool(res.measure("velocity", norm="bead", window="first_traverse") < 1e-6)
    True
    >>> res.data["velocity_residual"].dims
    ('norm', 'window', 'lam', 'bead')
    """
    import xarray as xr

    if quantity not in COLLAPSE_QUANTITIES:
        raise InputError(f"quantity: expected one of {list(COLLAPSE_QUANTITIES)}, got {quantity!r}")
    if not isinstance(arrivals, (bool, np.bool_)):
        raise InputError(f"arrivals: expected True (locate the arrival times) or False, got {arrivals!r}")
    runs = None
    if _is_dataset(sweep):
        lams, scaled, pe = _dataset_runs(sweep)
    else:
        lams, runs, p_sweep = _pairs(sweep)
        pe = _exponent_of(runs, p_sweep)
        scaled = [_to_reference(tr, lm, pe) for lm, tr in zip(lams, runs)]
    iref = _reference_index(lams, reference)
    ref = scaled[iref]
    if getattr(ref, quantity) is None:
        raise InputError(f"quantity: {quantity!r} was not recorded in the reference run")
    tscale = max(abs(ref.time[-1]), abs(ref.time[0]), np.finfo(float).tiny)
    for s, lm in zip(scaled, lams):
        if s.time.shape != ref.time.shape or np.max(np.abs(s.time - ref.time)) > TIME_MATCH_RTOL * tscale:
            raise InputError(
                f"sweep: the run at λ = {lm:g} is not sampled at the reference times mapped by "
                f"λ^((p−1)/(p+1)); build the runs with lambda_sweep or scaled_scene"
            )
        if not np.array_equal(s.bead, ref.bead):
            raise InputError(f"sweep: the run at λ = {lm:g} records other beads than the reference")
    compared = [
        q for q in COLLAPSE_QUANTITIES if getattr(ref, q) is not None and all(getattr(s, q) is not None for s in scaled)
    ]
    if quantity not in compared:
        bad = next(lm for s, lm in zip(scaled, lams) if getattr(s, quantity) is None)
        raise InputError(f"quantity: {quantity!r} was not recorded in the run at λ = {bad:g}")
    if "force" in compared and not all(np.array_equal(s.contact, ref.contact) for s in scaled):
        compared.remove("force")

    # arrival times, located on each run's own solution, mapped onto the reference clock
    t = ref.time
    t0 = ref.t0
    arrival = np.full(ref.bead.size, np.nan)
    shift = np.full((len(lams), ref.bead.size), np.nan)
    if arrivals:
        own = _arrival_times(sweep, lams, runs, np.asarray(ref.bead))
        factor = np.asarray([ScalingExponents(pe).factors(lm)["time"] for lm in lams])
        mapped = (
            np.stack([s.t0 for s in scaled])[:, None]
            + (own - np.stack([s.t0 for s in scaled])[:, None]) * factor[:, None]
        )
        arrival = mapped[iref]
        shift = mapped - arrival[None, :]
    if split_time is None:
        split = float(arrival[-1]) if arrival.size else float("nan")
    else:
        split = finite_scalar("split_time", split_time, unit="s")
    masks = {"all": np.ones(t.size, bool)}
    if np.isfinite(split):
        masks["first_traverse"], masks["later"] = t <= split, t > split
    elif arrivals:  # the wave never reaches the last bead: every sample is in the first traverse
        masks["first_traverse"], masks["later"] = np.ones(t.size, bool), np.zeros(t.size, bool)
    else:  # not located: the windows are not measured
        masks["first_traverse"], masks["later"] = np.zeros(t.size, bool), np.zeros(t.size, bool)
    with np.errstate(invalid="ignore", divide="ignore"):
        span = arrival - t0
        rel_shift = shift / np.where(span > 0, span, np.nan)[None, :] if arrival.size else shift

    lam_coord = np.asarray(lams, dtype=float)
    data_vars, headline = {}, None
    units = {"displacement": "m", "velocity": "m s-1", "force": "N"}
    for q in compared:
        X0 = getattr(ref, q)
        D = np.stack([getattr(s, q) - X0 for s in scaled])  # (lam, time, n)
        with np.errstate(invalid="ignore"), warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            amp = np.nanmax(np.abs(X0), axis=0)
        scale = float(np.nanmax(amp)) if np.isfinite(amp).any() else float("nan")
        if q == quantity and not scale > 0:
            raise InputError(f"sweep: the reference run's {q} is zero everywhere; nothing to collapse")
        norms = {"global": np.full(amp.shape, scale), "bead": np.where(amp > 0, amp, np.nan)}
        rmax = np.full((len(COLLAPSE_NORMS), len(COLLAPSE_WINDOWS), len(lams), amp.size), np.nan)
        rrms = rmax.copy()
        for a, n in enumerate(COLLAPSE_NORMS):
            with np.errstate(invalid="ignore", divide="ignore"):
                A = np.abs(D) / norms[n][None, None, :]
            for b, w in enumerate(COLLAPSE_WINDOWS):
                rmax[a, b], rrms[a, b] = _window_stats(A, masks[w])
        dim = COLLAPSE_QUANTITIES[q]
        dims = ("norm", "window", "lam", dim)
        data_vars[f"{q}_residual"] = (
            dims,
            rmax,
            {"long_name": f"max over the window of |rescaled {q} - reference {q}| / norm", "units": "1"},
        )
        data_vars[f"{q}_rms"] = (
            dims,
            rrms,
            {"long_name": f"RMS over the window of |rescaled {q} - reference {q}| / norm", "units": "1"},
        )
        data_vars[f"{q}_amplitude"] = (
            (dim,),
            amp,
            {"long_name": f"largest |{q}| of the reference run", "units": units[q]},
        )
        if q == quantity:
            A = np.abs(D) / scale
            others = [i for i in range(len(lams)) if i != iref]
            Ao = A[others]
            with np.errstate(invalid="ignore"), warnings.catch_warnings():
                warnings.simplefilter("ignore", RuntimeWarning)
                headline = dict(
                    max=float(np.nanmax(Ao)),
                    rms=float(np.sqrt(np.nanmean(Ao**2))),
                    per_bead_max=np.nanmax(Ao, axis=(0, 1)),
                    per_bead_rms=np.sqrt(np.nanmean(Ao**2, axis=(0, 1))),
                    per_lam_max=np.nanmax(A, axis=(1, 2)),
                    per_lam_rms=np.sqrt(np.nanmean(A**2, axis=(1, 2))),
                    bead=np.asarray(ref.contact if dim == "contact" else ref.bead),
                    scale=scale,
                )
    data_vars["arrival_time"] = (
        ("bead",),
        arrival,
        {
            "long_name": "reference arrival time, event-located (the velocity reaches 1 % of the bead's own peak)",
            "units": "s",
        },
    )
    data_vars["arrival_shift"] = (
        ("lam", "bead"),
        shift,
        {"long_name": "rescaled arrival time minus the reference's, on the reference clock", "units": "s"},
    )
    data_vars["relative_arrival_shift"] = (
        ("lam", "bead"),
        rel_shift,
        {"long_name": "arrival shift / (reference arrival time - t0)", "units": "1"},
    )
    coords = {
        "norm": ("norm", list(COLLAPSE_NORMS)),
        "window": ("window", list(COLLAPSE_WINDOWS)),
        "lam": ("lam", lam_coord, {"long_name": "impact-velocity factor", "units": "1"}),
        "bead": ("bead", np.asarray(ref.bead), {"long_name": "bead label (1-based)"}),
    }
    if "force" in compared:
        coords["contact"] = ("contact", np.asarray(ref.contact), {"long_name": "contact label"})
    ds = xr.Dataset(
        data_vars,
        coords=coords,
        attrs={
            "title": "chainode collapse residuals",
            "reference_lam": float(lams[iref]),
            "p": float(pe),
            "split_time": split,
            "headline_quantity": quantity,
        },
    )
    ds["lam"].encoding["_FillValue"] = None
    return CollapseResidual(
        lams=tuple(lams),
        reference=lams[iref],
        quantity=quantity,
        p=pe,
        split_time=split,
        arrival_time=arrival,
        arrival_shift=shift,
        data=ds,
        **headline,
    )


# --------------------------------------------------------------------------- exponent fit
@dataclass(frozen=True)
class ExponentFit:
    """Exponents found by minimising the collapse residual (see :func:`fit_exponents`).

    Attributes
    ----------
    amplitude, time : float
        Fitted exponents of ``X(t; λ v0) = λ^amplitude X(λ^time t; v0)``.
    amplitude_theory, time_theory : float
        ``2/(p+1)`` and ``(p−1)/(p+1)`` for the chain's ``p`` (NaN if it has none).
    amplitude_stderr, time_stderr : float
        Standard errors from the curvature of the residual (Gauss–Newton covariance
        ``s² (JᵀJ)⁻¹``). The samples are strongly correlated, so these are lower bounds.
    amplitude_loo, time_loo : float
        Jackknife standard errors from leaving out one ``λ`` at a time (NaN with fewer
        than two non-reference runs).
    amplitude_start, time_start : float
        The starting point: a log–log fit of a feature (largest displacement, arrival
        time at a bead in the middle) against ``λ``.
    residual_rms, residual_max : float
        Collapse residual at the fitted exponents (relative to max ``|X_ref|``).
    interpolation_error : float
        Largest relative error of the cubic Hermite interpolant of a run built on every
        other sample, checked at the samples left out: a bound (about 16×) on the
        interpolation error of the fit.
    lams : tuple of float
    reference : float
    n_points : int
        Number of compared samples.
    """

    amplitude: float
    time: float
    amplitude_theory: float
    time_theory: float
    amplitude_stderr: float
    time_stderr: float
    amplitude_loo: float
    time_loo: float
    amplitude_start: float
    time_start: float
    residual_rms: float
    residual_max: float
    interpolation_error: float
    lams: tuple[float, ...]
    reference: float
    n_points: int

    @property
    def amplitude_error(self) -> float:
        """``amplitude − 2/(p+1)``."""
        return self.amplitude - self.amplitude_theory

    @property
    def time_error(self) -> float:
        """``time − (p−1)/(p+1)``."""
        return self.time - self.time_theory

    def __str__(self) -> str:
        return (
            f"amplitude exponent {self.amplitude:.8f} ± {self.amplitude_stderr:.1e} (LOO {self.amplitude_loo:.1e})"
            f" vs 2/(p+1) = {self.amplitude_theory:.8f}; time exponent {self.time:.8f} ± "
            f"{self.time_stderr:.1e} (LOO {self.time_loo:.1e}) vs (p-1)/(p+1) = {self.time_theory:.8f}"
        )


def _feature_start(lams, runs, iref, probe):
    """Log–log fit of the largest displacement and of the time bead ``probe`` reaches half of it (a start)."""
    amps, tarr = [], []
    for tr in runs:
        x = tr.displacement
        amps.append(float(np.nanmax(np.abs(x))))
        xp = x[:, probe]
        hit = np.flatnonzero(np.abs(xp) >= 0.5 * float(np.nanmax(np.abs(xp))))  # a start: the first sample will do
        tarr.append(float(tr.time[hit[0]] - tr.scene.t_start) if hit.size else float("nan"))
    ll = np.log(np.asarray(lams))
    a = np.polyfit(ll, np.log(amps), 1)[0]
    tt = np.asarray(tarr)
    ok = np.isfinite(tt) & (tt > 0)
    b = -np.polyfit(ll[ok], np.log(tt[ok]), 1)[0] if ok.sum() >= 2 else 0.5 * (2.0 - a)
    return float(a), float(b)


def fit_exponents(
    sweep: LambdaSweep | Sequence[tuple[float, Trajectory]],
    *,
    reference: float | None = None,
    beads: Sequence[int] | None = None,
    window: float = 0.9,
    start: tuple[float, float] | None = None,
    leave_one_out: bool = True,
) -> ExponentFit:
    """Fit both exponents of the law by minimising the collapse residual.

    For trial exponents ``(a, b)`` each non-reference run is evaluated at the times
    ``t0 + (t' − t0)/λ^b`` that map onto the reference samples ``t'`` (``t0`` the
    impact) and compared with
    ``λ^a X_ref(t')``. Those times are not samples of the run: it is evaluated by cubic
    Hermite interpolation of its recorded displacement *and velocity* (error
    ``O(h⁴)`` in the sample spacing ``h``), so runs must be densely sampled; the fit
    reports a bound of that error (``interpolation_error``). The runs need not be
    sampled on a scaled grid. The sum of squares is minimised by Levenberg–Marquardt
    with the exact Jacobian of the interpolant, from a feature-based start.

    Parameters
    ----------
    sweep : LambdaSweep or sequence of (lam, Trajectory)
        At least two runs with displacement and velocity recorded, whose windows
        cover the same stretch of the reference run's dynamics.
    reference : float, optional
        The ``λ`` of the reference run (default the first).
    beads : sequence of int, optional
        Bead labels to compare (default all recorded).
    window : float
        Fraction (0, 1] of the reference window that is compared, so that trial
        exponents near the answer stay inside every run's window. Default 0.9.
    start : (float, float), optional
        Starting exponents; default from the features.
    leave_one_out : bool
        Also refit without each non-reference ``λ`` (jackknife errors).

    Returns
    -------
    ExponentFit

    Examples
    --------
    >>> import chainode as cn
    >>> scene = cn.Scene(cn.Chain.uniform(10, radius=2e-3), impact_velocity=0.1, t_end=1e-4, n_out=401)
    >>> fit = cn.fit_exponents(cn.lambda_sweep(scene, (1, 2, 4), method="DOP853", rtol=1e-11))
    >>> round(fit.amplitude, 6), round(fit.time, 6), fit.amplitude_theory, fit.time_theory
    (0.8, 0.2, 0.8, 0.2)
    """
    from scipy.interpolate import CubicHermiteSpline
    from scipy.optimize import least_squares

    lams, runs, p_sweep = _pairs(sweep)
    try:
        p = _exponent_of(runs, p_sweep)
        a_th, b_th = ScalingExponents(p).amplitude, ScalingExponents(p).time
    except InputError:
        a_th = b_th = float("nan")
    window = finite_scalar("window", window, positive=True)
    if window > 1:
        raise InputError(f"window: must lie in (0, 1], got {window!r}")
    if not isinstance(leave_one_out, (bool, np.bool_)):
        raise InputError(f"leave_one_out: expected True or False, got {leave_one_out!r}")
    if beads is not None:
        if isinstance(beads, (str, bytes)) or np.ndim(beads) != 1 or len(beads) == 0:
            raise InputError(f"beads: expected a non-empty sequence of bead labels, or None for all; got {beads!r}")
        for b in beads:
            if (
                isinstance(b, (bool, np.bool_))
                or not isinstance(b, (int, np.integer, float, np.floating))
                or not float(b).is_integer()
            ):
                raise InputError(f"beads: labels must be whole numbers, got {b!r} in {beads!r}")
    if start is not None:
        if isinstance(start, (str, bytes)) or np.ndim(start) != 1 or len(start) != 2:
            raise InputError(f"start: expected two starting exponents (amplitude, time), got {start!r}")
    iref = _reference_index(lams, reference)
    for lm, tr in zip(lams, runs):
        if tr.displacement is None or tr.velocity is None:
            raise InputError(f"sweep: the run at λ = {lm:g} must record displacement and velocity")
        if not np.all(np.isfinite(tr.displacement)):
            raise InputError(f"sweep: the run at λ = {lm:g} has non-finite displacements (a failed solve?)")
    ref = runs[iref]
    if beads is None:
        cols = [np.arange(tr.bead.size) for tr in runs]
    else:
        cols = []
        for lm, tr in zip(lams, runs):
            idx = []
            for b in beads:
                hit = np.flatnonzero(tr.bead == int(b))
                if hit.size == 0:
                    raise InputError(f"beads: bead {b} is not recorded in the run at λ = {lm:g}")
                idx.append(int(hit[0]))
            cols.append(np.array(idx))
    X0 = ref.displacement[:, cols[iref]]
    t0 = ref.time - ref.scene.t_start
    scale = float(np.max(np.abs(X0)))
    if not scale > 0:
        raise InputError("sweep: the reference run does not move; nothing to fit")
    keep = t0 <= t0[0] + window * (t0[-1] - t0[0])
    tq, Xq = t0[keep], X0[keep] / scale
    others = [i for i in range(len(lams)) if i != iref]
    lam_rel = [lams[i] / lams[iref] for i in others]
    splines, spans = [], []
    for i in others:
        tr = runs[i]
        t = tr.time - tr.scene.t_start
        splines.append(
            CubicHermiteSpline(t, tr.displacement[:, cols[i]] / scale, tr.velocity[:, cols[i]] / scale, axis=0)
        )
        spans.append((t[0], t[-1]))

    def parts(theta, use):
        a, b = theta
        res, jac = [], []
        for k in use:
            lm, sp = lam_rel[k], splines[k]
            s = np.clip(tq * lm ** (-b), *spans[k])
            H = sp(s)
            dH = sp(s, 1)
            w = lm ** (-a)
            res.append(w * H - Xq)
            ll = math.log(lm)
            jac.append(np.stack([(-ll * w * H).ravel(), (-ll * w * dH * (s[:, None])).ravel()], axis=1))
        return np.concatenate([r.ravel() for r in res]), np.concatenate(jac)

    def solve_fit(use, x0):
        sol = least_squares(
            lambda th: parts(th, use)[0],
            x0,
            jac=lambda th: parts(th, use)[1],
            method="lm",
            xtol=1e-15,
            ftol=1e-15,
            gtol=1e-15,
            max_nfev=200,
        )
        return sol

    if start is None:
        probe = int(np.argmin(np.abs(np.arange(ref.bead.size) - ref.bead.size // 2)))
        start = _feature_start(lams, runs, iref, probe)
        start = (start[0], start[1])
    x0 = np.array([finite_scalar("start", start[0]), finite_scalar("start", start[1])])
    all_k = list(range(len(others)))
    sol = solve_fit(all_k, x0)
    r, J = parts(sol.x, all_k)
    n = r.size
    s2 = float(r @ r) / max(n - 2, 1)
    try:
        cov = s2 * np.linalg.inv(J.T @ J)
        se = np.sqrt(np.abs(np.diag(cov)))
    except np.linalg.LinAlgError:
        se = np.array([np.nan, np.nan])
    loo = np.array([np.nan, np.nan])
    if leave_one_out and len(others) >= 2:
        thetas = np.array([solve_fit([k for k in all_k if k != drop], sol.x).x for drop in all_k])
        m = len(all_k)
        loo = np.sqrt((m - 1) / m * np.sum((thetas - thetas.mean(axis=0)) ** 2, axis=0))
    # interpolation check: every other sample, evaluated at the ones left out
    ierr = 0.0
    for i in range(len(runs)):
        tr = runs[i]
        t = tr.time
        if t.size < 5:
            continue
        X, V = tr.displacement[:, cols[i]], tr.velocity[:, cols[i]]
        half = CubicHermiteSpline(t[::2], X[::2], V[::2], axis=0)
        mx = float(np.max(np.abs(X)))
        ierr = max(ierr, float(np.max(np.abs(half(t[1::2]) - X[1::2]))) / mx)
    return ExponentFit(
        amplitude=float(sol.x[0]),
        time=float(sol.x[1]),
        amplitude_theory=a_th,
        time_theory=b_th,
        amplitude_stderr=float(se[0]),
        time_stderr=float(se[1]),
        amplitude_loo=float(loo[0]),
        time_loo=float(loo[1]),
        amplitude_start=float(x0[0]),
        time_start=float(x0[1]),
        residual_rms=float(np.sqrt(np.mean(r**2))),
        residual_max=float(np.max(np.abs(r))),
        interpolation_error=ierr,
        lams=tuple(lams),
        reference=lams[iref],
        n_points=int(n),
    )
