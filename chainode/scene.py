"""Scenes: a chain, what happens to it, and what to record."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field, fields, replace
from typing import TYPE_CHECKING, Any

import numpy as np

from ._validate import finite_array, finite_scalar, index_range
from .chain import HERTZ_EXPONENT, Chain, hertz_constant, two_body_collision
from .errors import InputError
from .materials import STEEL, Material

if TYPE_CHECKING:
    from .kernel import KernelParams

__all__ = ["Striker", "Scene", "QUANTITIES"]

#: Quantities a scene can record.
QUANTITIES = ("displacement", "velocity", "force", "overlap", "energy", "sensor")
DEFAULT_QUANTITIES = ("displacement", "velocity", "energy")


def _physical_memory() -> int | None:
    """Bytes of physical memory of this machine, or None where the platform does not say."""
    import os

    try:
        return int(os.sysconf("SC_PHYS_PAGES")) * int(os.sysconf("SC_PAGE_SIZE"))
    except (AttributeError, OSError, ValueError):  # pragma: no cover - not POSIX
        return None


def _check_recording_fits(n_times: int, n_beads: int, n_quantities: int, name: str) -> None:
    """An InputError naming ``name`` if the recorded arrays cannot fit in this machine's memory.

    Each output time holds ``n_quantities`` float64 values per recorded bead (contact
    quantities have one fewer column, counted as a bead's) plus the time and the energy.
    """
    need = 8.0 * n_times * (n_beads * n_quantities + 2)
    have = _physical_memory()
    if have is not None and need > have:
        raise InputError(f"{name}: {n_times} output times of {n_beads} recorded bead(s) and {n_quantities} "
                         f"quantities need {need / 2**30:.3g} GiB for the recorded arrays, more than this "
                         f"machine's memory ({have / 2**30:.3g} GiB); record fewer output times (n_out, t_out) "
                         "or fewer beads (beads=...)")


@dataclass(frozen=True)
class Striker:
    """A free bead that arrives from the left and strikes bead 1.

    It becomes bead 0 of the integrated chain, just touching bead 1 at ``t_start``.

    Parameters
    ----------
    radius : float
        Striker radius, in m.
    velocity : float
        Striker velocity, in m s-1 (> 0: towards the chain).
    material : Material
        Striker material (mass ``(4/3) π R³ ρ``).
    k : float, optional
        Striker–bead-1 contact constant, in N m-p; default from Hertz theory.
    p : float, optional
        Exponent of that contact; default that of the chain's first contact.
    """

    radius: float
    velocity: float
    material: Material = STEEL
    k: float | None = None
    p: float | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "radius", finite_scalar("striker radius", self.radius, positive=True, unit="m"))
        object.__setattr__(self, "velocity", finite_scalar("striker velocity", self.velocity, unit="m s-1"))
        if not isinstance(self.material, Material):
            raise InputError(f"striker material: expected a Material, got {self.material!r}")
        if self.k is not None:
            object.__setattr__(self, "k", finite_scalar("striker k", self.k, positive=True))
        if self.p is not None:
            from ._validate import exponent

            object.__setattr__(self, "p", exponent("striker p", self.p))

    @property
    def mass(self) -> float:
        """Striker mass, in kg."""
        return 4.0 / 3.0 * math.pi * self.radius**3 * self.material.density

    def to_dict(self) -> dict:
        return {"radius": self.radius, "velocity": self.velocity, "material": self.material.to_dict(),
                "k": self.k, "p": self.p}


@dataclass(frozen=True)
class Scene:
    """A chain, its initial condition and what to record.

    Parameters
    ----------
    chain : Chain
        The chain (its static state is the reference of the displacements).
    impact_velocity : float
        Initial velocity of bead 1, in m s-1 (> 0 moves it into the chain). Default 0.
    striker : Striker, optional
        A bead striking bead 1 instead of (or in addition to) ``impact_velocity``.
        It becomes bead label 0.
    t_end : float
        End of the time window, in s (> ``t_start``).
    t_start : float
        Start of the time window, in s. Default 0.
    n_out : int, optional
        Number of equally spaced output times from ``t_start`` to ``t_end``
        (both included). Default 201. Ignored when ``t_out`` is given.
    t_out : array_like, optional
        Explicit increasing output times, in s, within ``[t_start, t_end]``.
    beads : sequence of int, optional
        1-based labels of the beads to record (0 is the striker). Default: all.
    quantities : sequence of str
        Any of ``'displacement'``, ``'velocity'``, ``'force'``, ``'overlap'``,
        ``'energy'``, ``'sensor'`` (the embedded-sensor force of each recorded bead, the
        mean of its two contact forces; see :mod:`chainode.sensor`). Default:
        displacement, velocity and energy.

    Examples
    --------
    >>> import chainode as cn
    >>> scene = cn.Scene(cn.Chain.container(), impact_velocity=0.2, t_end=2.0204e-3)
    >>> scene.times.shape, scene.bead_labels[[0, -1]].tolist()
    ((201,), [1, 140])
    """

    chain: Chain
    impact_velocity: float = 0.0
    t_end: float = 1e-3
    t_start: float = 0.0
    n_out: int = 201
    t_out: Any = None
    beads: Sequence[int] | None = None
    quantities: Sequence[str] = DEFAULT_QUANTITIES
    striker: Striker | None = None
    _times: np.ndarray = field(init=False, repr=False, compare=False, default=None)
    _memo: dict = field(init=False, repr=False, compare=False, default=None)

    def __post_init__(self) -> None:
        if not isinstance(self.chain, Chain):
            raise InputError(f"chain: expected a chainode Chain, got {type(self.chain).__name__}")
        v0 = finite_scalar("impact_velocity", self.impact_velocity, unit="m s-1")
        t0 = finite_scalar("t_start", self.t_start, unit="s")
        t1 = finite_scalar("t_end", self.t_end, unit="s")
        if not t1 > t0:
            raise InputError(f"t_end: must be > t_start = {t0!r} s, got {t1!r}")
        if self.striker is not None:
            if not isinstance(self.striker, Striker):
                raise InputError(f"striker: expected a Striker, got {self.striker!r}")
            if self.chain.static_force > 0:
                raise InputError("striker: a striker on a precompressed chain is not supported; "
                                 "use impact_velocity with static_force, or static_force=0")
            if self.chain.left_wall is not None:
                raise InputError("striker: a striker cannot reach bead 1 through a left wall; "
                                 "use left_wall=None or impact_velocity")
        if self.t_out is not None:
            t = finite_array("t_out", self.t_out, unit="s")
            if t.size == 0:
                raise InputError("t_out: give at least one output time")
            if np.any(np.diff(t) <= 0):
                raise InputError("t_out: output times must be strictly increasing")
            if t[0] < t0 or t[-1] > t1:
                raise InputError(f"t_out: output times must lie in [t_start, t_end] = [{t0!r}, {t1!r}] s; "
                                 f"got {t[0]!r} .. {t[-1]!r}")
            times = np.array(t)
            object.__setattr__(self, "t_out", tuple(t.tolist()))
        else:
            if isinstance(self.n_out, bool) or not isinstance(self.n_out, (int, np.integer)) or self.n_out < 2:
                raise InputError(f"n_out: expected a whole number >= 2 of output times, got {self.n_out!r}")
            times = None  # made below, once the size of the recording is known to fit in memory
        lo = 0 if self.striker is not None else 1
        if self.beads is not None:
            if isinstance(self.beads, (str, bytes)) or np.ndim(self.beads) != 1:
                raise InputError(f"beads: expected a sequence of bead labels (whole numbers), got {self.beads!r}")
            for b in self.beads:
                if isinstance(b, (bool, np.bool_)) or not isinstance(b, (int, np.integer, float, np.floating)):
                    raise InputError(f"beads: labels must be whole numbers, got {b!r} in {self.beads!r}")
                if not float(b).is_integer():
                    raise InputError(f"beads: labels must be whole numbers, got {b!r} in {self.beads!r}")
            labels = [int(b) for b in self.beads]
            if not labels:
                raise InputError("beads: give at least one bead label to record, or None for all")
            for b in labels:
                if not lo <= b <= self.chain.n_beads:
                    raise InputError(f"beads: label {b} is out of range; beads are numbered "
                                     f"{lo}..{self.chain.n_beads}")
            if len(set(labels)) != len(labels):
                raise InputError("beads: a bead label is repeated")
            object.__setattr__(self, "beads", tuple(sorted(labels)))
        if isinstance(self.quantities, str):
            raise InputError(f"quantities: expected a sequence of names, e.g. ({self.quantities!r},)")
        try:
            qs = tuple(self.quantities)
        except TypeError:
            raise InputError(f"quantities: expected a sequence of names from {QUANTITIES}, "
                             f"got {self.quantities!r}") from None
        for q in qs:
            if not isinstance(q, str) or q not in QUANTITIES:
                raise InputError(f"quantities: unknown quantity {q!r}; choose from {QUANTITIES}")
        if not qs:
            raise InputError(f"quantities: record at least one of {QUANTITIES}")
        if len(set(qs)) != len(qs):
            raise InputError(f"quantities: a quantity is repeated in {qs}")
        n_times = int(self.n_out) if times is None else times.size
        n_beads = len(self.beads) if self.beads is not None else self.chain.n_beads + (1 - lo)
        _check_recording_fits(n_times, n_beads, len(qs), "n_out" if times is None else "t_out")
        if times is None:
            times = np.linspace(t0, t1, n_times)
        times.setflags(write=False)
        object.__setattr__(self, "quantities", qs)
        object.__setattr__(self, "impact_velocity", v0)
        object.__setattr__(self, "t_start", t0)
        object.__setattr__(self, "t_end", t1)
        object.__setattr__(self, "_times", times)
        object.__setattr__(self, "_memo", {})

    def __getstate__(self) -> dict:
        """The fields without the memo of derived values (a pickled scene carries only its definition)."""
        state = self.__dict__.copy()
        state["_memo"] = {}
        return state

    def _cached(self, key: Any, compute: Any) -> Any:
        """``compute()``, computed once per scene and kept under ``key``.

        Only for values that depend on the scene alone: a scene, its chain, walls, laws and
        their arrays are immutable, so such a value never goes stale. What is kept is shared
        by every caller and must be treated as read-only. :meth:`with_` (a new scene) and a
        pickled copy start with no memo.
        """
        memo = self._memo
        if key not in memo:
            memo[key] = compute()
        return memo[key]

    # ------------------------------------------------------------------ derived
    @property
    def times(self) -> np.ndarray:
        """The output times, in s."""
        return self._times

    @property
    def model_chain(self) -> Chain:
        """The chain that is integrated: with the striker prepended as bead 0, if any.

        The striker moves through the same surroundings as bead 1: it takes bead 1's
        background damping.
        """
        if self.striker is None:
            return self.chain
        return self._cached("model_chain", self._with_striker)

    def _with_striker(self) -> Chain:
        ch, s = self.chain, self.striker
        p = s.p if s.p is not None else (float(ch.p[0]) if ch.n_contacts else HERTZ_EXPONENT)
        if s.k is not None:
            k = s.k
        else:
            if p != HERTZ_EXPONENT or ch.materials is None:
                raise InputError("striker k: give the striker's contact constant (Hertz theory "
                                 "needs p = 1.5 and the chain's materials)")
            k = hertz_constant(s.radius, ch.radius[0], s.material, ch.materials[0])
        mats = None if ch.materials is None else (s.material,) + ch.materials
        return Chain(radius=np.concatenate([[s.radius], ch.radius]),
                     mass=np.concatenate([[s.mass], ch.mass]),
                     k=np.concatenate([[k], ch.k]), p=np.concatenate([[p], ch.p]),
                     left_wall=None, right_wall=ch.right_wall, static_force=0.0, materials=mats,
                     law=ch.law if not isinstance(ch.law, tuple) else (ch.law[0],) + ch.law,
                     background_damping=np.concatenate([ch.background_damping[:1], ch.background_damping]))

    @property
    def label_offset(self) -> int:
        """Label of the first integrated bead (0 with a striker, else 1)."""
        return 0 if self.striker is not None else 1

    @property
    def bead_labels(self) -> np.ndarray:
        """Labels of the recorded beads."""
        if self.beads is None:
            n = self.model_chain.n_beads if self.striker is not None else self.chain.n_beads
            return np.arange(self.label_offset, self.label_offset + n)
        return np.array(self.beads)

    @property
    def bead_index(self) -> np.ndarray:
        """0-based indices of the recorded beads in the integrated state."""
        return self.bead_labels - self.label_offset

    def kernel_params(self) -> KernelParams:
        """Kernel arrays of the integrated chain (striker included).

        Built once per scene and shared by every solve of it (one solve asks for them several
        times): do not write into their arrays.
        """
        return self._cached("kernel_params", self.model_chain.kernel_params)

    def initial_state(self, start: int = 0, stop: int | None = None) -> np.ndarray:
        """The interleaved state ``[x1, v1, ...]`` at ``t_start`` (SI), of the beads ``start .. stop − 1``
        (0-based, of the integrated chain; default all of them).

        Every bead starts at rest in its static state except the struck one(s)
        (:attr:`initial_extent`): a part of the chain is built without the whole state.
        """
        start, stop = index_range(start, stop, self.model_chain.n_beads, "beads of the integrated chain")
        y = np.zeros(2 * (stop - start))
        for i, v in self._initial_velocities():
            if start <= i < stop:
                y[2 * (i - start) + 1] = v
        return y

    def _initial_velocities(self) -> tuple[tuple[int, float], ...]:
        """``(bead, velocity)`` (0-based, m s-1) of the beads given a velocity at ``t_start``, in bead order."""
        if self.striker is not None:
            return (0, self.striker.velocity), (1, self.impact_velocity)
        return ((0, self.impact_velocity),)

    @property
    def initial_extent(self) -> int:
        """Beads ``0 .. initial_extent − 1`` hold every bead of the integrated chain not at rest at ``t_start``."""
        return max(i for i, _ in self._initial_velocities()) + 1

    def initial_energy(self) -> float:
        """Mechanical energy (J) of the initial state above the static state, computed once per scene.

        :func:`chainode.kernel.energy` of :meth:`initial_state`, without building it: the chain
        starts in its static configuration, where every contact's (and wall's) potential equals
        its static one and no external force has done work, so only the struck beads' kinetic
        energy is left, summed in bead order with the kernel's arithmetic (the same number).
        """
        return self._cached("initial_energy", self._initial_energy)

    def _initial_energy(self) -> float:
        inv_mass = self.kernel_params().inv_mass
        e = 0.0
        for i, v in self._initial_velocities():
            e += 0.5 * v * v / inv_mass[i]
        return float(e)

    def characteristic_scales(self) -> tuple[float, float]:
        """A displacement (m) and a velocity (m s-1) scale of the dynamics.

        The velocity scale is the largest initial speed; the displacement scale the
        maximal overlap of a two-body collision of the first two beads at that speed
        (or, for a chain at rest, its largest static overlap). Default absolute
        tolerances are ``rtol`` times these. Computed once per scene.
        """
        return self._cached("characteristic_scales", self._characteristic_scales)

    def _characteristic_scales(self) -> tuple[float, float]:
        ch = self.model_chain
        v = float(max(abs(v) for _, v in self._initial_velocities()))   # (the beads at rest add only zeros)
        if v > 0 and ch.n_beads > 1:
            c = two_body_collision(ch.mass[0], ch.mass[1], ch.k[0], ch.p[0], v)
            return c["delta_max"], v
        if v > 0:  # one bead: use the distance it flies in the window
            return v * (self.t_end - self.t_start), v
        d = float(np.max(ch.delta0)) if ch.n_contacts and ch.static_force > 0 else 0.0
        if d == 0.0:
            d = 1e-9
        return d, d / (self.t_end - self.t_start)

    def with_(self, **changes: Any) -> "Scene":
        """A copy with some fields changed (validated again)."""
        allowed = [f.name for f in fields(self) if f.init]
        for name in changes:
            if name not in allowed:
                raise InputError(f"{name}: not a field of Scene; its fields are {allowed}")
        return replace(self, **changes)

    def to_dict(self) -> dict:
        """A JSON-ready description; :meth:`from_dict` rebuilds the scene."""
        return {
            "chain": self.chain.to_dict(), "impact_velocity": self.impact_velocity,
            "t_start": self.t_start, "t_end": self.t_end, "n_out": int(self.n_out),
            "t_out": None if self.t_out is None else list(self.t_out),
            "beads": None if self.beads is None else list(self.beads),
            "quantities": list(self.quantities),
            "striker": None if self.striker is None else self.striker.to_dict(),
        }

    @classmethod
    def from_dict(cls, d: dict) -> "Scene":
        """Inverse of :meth:`to_dict`."""
        s = d.get("striker")
        striker = None if s is None else Striker(radius=s["radius"], velocity=s["velocity"],
                                                 material=Material(**s["material"]), k=s.get("k"),
                                                 p=s.get("p"))
        return cls(chain=Chain.from_dict(d["chain"]), impact_velocity=d["impact_velocity"],
                   t_start=d["t_start"], t_end=d["t_end"], n_out=d["n_out"], t_out=d.get("t_out"),
                   beads=d.get("beads"), quantities=tuple(d["quantities"]), striker=striker)
