"""Granular chains: beads, contacts, walls and precompression.

Beads ``i = 1..M`` sit in a line; ``x_i`` is the displacement of bead ``i`` (in m)
from its static configuration. Contact ``c`` joins beads ``c`` and ``c+1`` with
overlap ``δ_c = δ0_c + x_c − x_{c+1}`` and the compressive force of its contact law
(:mod:`chainode.contacts`; by default the power law ``f_c = k_c max(δ_c, 0)^p_c``).
A left wall touches bead 1 with overlap ``δ0 − x_1``; a right wall touches bead M with
overlap ``δ0 + x_M``.

Precompression is a static force ``F0`` (in N) carried by every contact: contact ``c``
sits at its own equilibrium overlap, the law's static inversion (``δ0_c = (F0/k_c)^(1/p_c)``
for a power law). Where there is no
wall at an end, a constant external force ``F0`` pushes that end bead inwards.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING, Any

import numpy as np

from ._validate import exponent, finite_array, finite_scalar, index_range
from .contacts import NPAR, ContactLaw, PowerLaw, law_from_spec
from .errors import ChainodeError, InputError
from .materials import STEEL, Material
from .materials import check_material as _material

if TYPE_CHECKING:
    from .kernel import KernelParams

__all__ = ["Wall", "Chain", "hertz_constant", "two_body_collision"]

HERTZ_EXPONENT = 1.5

#: How a wall's contact constant was obtained.
WALL_KINDS = ("same", "rigid", "material", "given")

#: Largest net static force on any bead, relative to F0, that counts as equilibrium.
STATIC_RESIDUAL_BOUND = 1e-12

#: Contacts computed at a time where a value is computed per contact (static overlaps, kernel tables,
#: overlap bounds): the temporaries stay this size, whatever the chain's length.
CONTACT_BLOCK = 1 << 12


def blocks(start: int, stop: int) -> list[tuple[int, int]]:
    """``(a, b)`` covering ``start .. stop − 1`` in order, :data:`CONTACT_BLOCK` at a time: what is computed
    per contact (or per bead) is computed a block at a time, its temporaries bounded whatever the chain's
    length."""
    return [(a, min(stop, a + CONTACT_BLOCK)) for a in range(start, stop, CONTACT_BLOCK)]


def hertz_constant(radius_1: float, radius_2: float | None, material_1: Material,
                   material_2: Material | None = None, *, rigid: bool = False) -> float:
    """Hertz contact constant ``k = (4/3) E* sqrt(R*)`` of two spheres, in N m-1.5.

    Parameters
    ----------
    radius_1 : float
        Radius of the first sphere, in m.
    radius_2 : float or None
        Radius of the second sphere, in m; ``None`` (or ``inf``) for a flat wall.
    material_1 : Material
        Material of the first sphere.
    material_2 : Material, optional
        Material of the second body; defaults to ``material_1``.
    rigid : bool
        Treat the second body as rigid (infinite modulus).

    Examples
    --------
    >>> from chainode import STEEL, hertz_constant
    >>> f"{hertz_constant(4e-3, 4e-3, STEEL):.4g}"
    '6.651e+09'
    """
    if not isinstance(material_1, Material):
        raise InputError(f"material_1: expected a Material, got {material_1!r}")
    if material_2 is not None and not isinstance(material_2, Material):
        raise InputError(f"material_2: expected a Material or None (the same as material_1), got {material_2!r}")
    R1 = finite_scalar("radius_1", radius_1, positive=True, unit="m")
    if radius_2 is None or (isinstance(radius_2, float) and math.isinf(radius_2)):
        R_star = R1
    else:
        R2 = finite_scalar("radius_2", radius_2, positive=True, unit="m")
        R_star = R1 * R2 / (R1 + R2)
    m2 = material_1 if material_2 is None else material_2
    if rigid:
        E_star = 1.0 / material_1.compliance
    else:
        E_star = material_1.reduced_modulus_with(m2)
    return 4.0 / 3.0 * E_star * math.sqrt(R_star)


def two_body_collision(mass_1: float, mass_2: float, k: float, p: float, v: float) -> dict:
    """Closed-form head-on collision of two free beads under ``f = k δ^p``.

    Parameters
    ----------
    mass_1, mass_2 : float
        Masses in kg (``mass_2 = inf`` for a fixed wall).
    k : float
        Contact constant, in N m-p.
    p : float
        Contact exponent (> 1).
    v : float
        Approach speed, in m s-1 (> 0).

    Returns
    -------
    dict
        ``delta_max`` (m), ``contact_time`` (s), and the elastic outgoing velocities
        ``v1_out``, ``v2_out`` (m s-1) when bead 1 arrives at ``v`` onto bead 2 at rest.

    Examples
    --------
    >>> from chainode import two_body_collision
    >>> c = two_body_collision(1.0, 1.0, 1.0, 1.5, 1.0)
    >>> round(c["contact_time"] / (2.9433 * (5 * 0.5 / 4) ** 0.4), 4)
    1.0
    """
    m1 = finite_scalar("mass_1", mass_1, positive=True, unit="kg")
    m2 = float(mass_2) if mass_2 == math.inf else finite_scalar("mass_2", mass_2, positive=True, unit="kg")
    k = finite_scalar("k", k, positive=True)
    p = exponent("p", p)
    v = finite_scalar("v", v, positive=True, unit="m s-1")
    mu = m1 if math.isinf(m2) else m1 * m2 / (m1 + m2)
    dmax = ((p + 1.0) * mu * v * v / (2.0 * k)) ** (1.0 / (p + 1.0))
    a = 1.0 / (p + 1.0)
    tc = 2.0 * dmax / v * math.sqrt(math.pi) * math.gamma(1.0 + a) / math.gamma(0.5 + a)
    if math.isinf(m2):
        v1, v2 = -v, 0.0
    else:
        v1, v2 = (m1 - m2) / (m1 + m2) * v, 2.0 * m1 / (m1 + m2) * v
    return {"delta_max": dmax, "contact_time": tc, "v1_out": v1, "v2_out": v2}


@dataclass(frozen=True)
class Wall:
    """A flat wall at one end of the chain.

    Parameters
    ----------
    k : float
        Contact constant of the wall–bead contact, in N m-p.
    p : float
        Contact exponent of the wall contact (> 1).
    kind : str
        How ``k`` was obtained (``"same"``, ``"rigid"``, ``"material"``, ``"given"``).
    law : ContactLaw, str or dict
        Contact law of the wall contact (default :class:`~chainode.contacts.PowerLaw`).
    """

    k: float
    p: float = HERTZ_EXPONENT
    kind: str = "given"
    law: ContactLaw = PowerLaw()

    def __post_init__(self) -> None:
        object.__setattr__(self, "k", finite_scalar("wall k", self.k, positive=True))
        object.__setattr__(self, "p", exponent("wall p", self.p))
        if self.kind not in WALL_KINDS:
            raise InputError(f"wall kind: expected one of {WALL_KINDS}, got {self.kind!r}")
        object.__setattr__(self, "law", law_from_spec(self.law, "wall law"))

    def to_dict(self) -> dict:
        return {"k": self.k, "p": self.p, "kind": self.kind, "law": self.law.to_dict()}


def _make_wall(spec: Any, side: str, radius: float, material: Material | None,
               p: float, law: ContactLaw | None = None) -> Wall | None:
    """Turn a user wall specification into a :class:`Wall` (or None)."""
    name = f"{side}_wall"
    if spec is None or spec is False or (isinstance(spec, str) and spec == "none"):
        return None
    if isinstance(spec, Wall):
        return spec
    law = PowerLaw() if law is None else law
    if isinstance(spec, Material) or (isinstance(spec, str) and spec in ("same", "rigid")):
        if material is None:
            raise InputError(f"{name}: {spec!r} needs the end bead's material; give the wall "
                             "as a contact constant (a number, in N m-p) instead")
        if p != HERTZ_EXPONENT:
            raise InputError(f"{name}: Hertz theory gives a wall constant only for p = 1.5 "
                             f"(this contact has p = {p}); give the constant as a number")
        if isinstance(spec, Material):
            return Wall(hertz_constant(radius, None, material, spec), p, "material", law)
        if spec == "same":
            return Wall(hertz_constant(radius, None, material), p, "same", law)
        return Wall(hertz_constant(radius, None, material, rigid=True), p, "rigid", law)
    if isinstance(spec, (int, float)) and not isinstance(spec, bool):
        return Wall(finite_scalar(name, spec, positive=True, unit="N m-p"), p, "given", law)
    raise InputError(f"{name}: expected None, 'none', 'same', 'rigid', a Material, a Wall or a "
                     f"contact constant in N m-p; got {spec!r}")


@dataclass(frozen=True)
class Chain:
    """A one-dimensional chain of beads with power-law contacts.

    Most users build one with :meth:`uniform`, :meth:`container` or :meth:`from_beads`.

    Parameters
    ----------
    radius : array_like, shape (M,)
        Bead radii, in m (> 0).
    mass : array_like, shape (M,)
        Bead masses, in kg (> 0).
    k : array_like, shape (M-1,)
        Contact constants of the bead–bead contacts, in N m-p (> 0).
    p : float or array_like, shape (M-1,)
        Contact exponents (> 1), one for all contacts or one per contact.
    left_wall, right_wall : Wall or None
        Walls at the ends (``None``: a free end).
    static_force : float
        Precompression F0, in N (>= 0): every contact carries F0 at rest.
    materials : tuple of Material, optional
        Bead materials (metadata; used by builders and strikers).
    law : ContactLaw, str, dict or sequence of them, optional
        Contact law of the bead–bead contacts (:mod:`chainode.contacts`): one for all, or
        one per contact (M−1). Default the power law ``k δ^p``.
    gap : float or array_like, shape (M-1,)
        Gap of each bead–bead contact at rest, in m (>= 0; a loose chain). Not with
        ``static_force``.
    background_damping : float or array_like, shape (M,)
        Damping ``η_i`` of each bead against the fixed frame (the force ``−η_i v_i``: a
        surrounding fluid, a track), in kg s-1 (>= 0); one for all beads or one per bead.
        Default 0.

    Examples
    --------
    >>> import chainode as cn
    >>> chain = cn.Chain.container()
    >>> chain.n_beads, f"{chain.mass[0]:.4g}", f"{chain.mass[20]:.4g}"
    (140, '0.002091', '0.0002614')
    >>> cn.Chain.uniform(3, background_damping=0.01).background_damping.tolist()
    [0.01, 0.01, 0.01]
    """

    radius: np.ndarray
    mass: np.ndarray
    k: np.ndarray
    p: np.ndarray
    left_wall: Wall | None = None
    right_wall: Wall | None = None
    static_force: float = 0.0
    materials: tuple[Material, ...] | None = field(default=None, compare=False)
    law: ContactLaw | tuple[ContactLaw, ...] = PowerLaw()
    gap: Any = 0.0
    background_damping: Any = 0.0

    def __post_init__(self) -> None:
        radius = finite_array("radius", self.radius, positive=True, unit="m")
        M = radius.shape[0]
        if M == 0:
            raise InputError("radius: the chain is empty; give at least one bead")
        mass = finite_array("mass", self.mass, positive=True, size=M, unit="kg")
        k_in = [self.k] if np.ndim(self.k) == 0 else self.k
        k = finite_array("k", k_in if M > 1 else np.zeros(0), positive=True, size=M - 1, unit="N m-p")
        p_in = self.p
        if np.ndim(p_in) == 0:
            p_val = exponent("p", p_in)
            p = np.full(M - 1, p_val)
        else:
            p = finite_array("p", p_in, size=M - 1)
            for i, pi in enumerate(p):
                exponent(f"p[{i}]", pi)
        p = p.copy()
        p.setflags(write=False)
        for side in ("left_wall", "right_wall"):
            w = getattr(self, side)
            if w is not None and not isinstance(w, Wall):
                raise InputError(f"{side}: expected a Wall or None, got {w!r}; the builders "
                                 "accept 'same', 'rigid', a Material or a number")
        F0 = finite_scalar("static_force", self.static_force, nonnegative=True, unit="N")
        if self.materials is not None:
            try:
                mats = tuple(self.materials)
            except TypeError:
                raise InputError(f"materials: expected {M} Material objects, one per bead, or None; "
                                 f"got {self.materials!r}") from None
            if len(mats) != M or not all(isinstance(m, Material) for m in mats):
                raise InputError(f"materials: expected {M} Material objects, one per bead")
            object.__setattr__(self, "materials", mats)
        object.__setattr__(self, "law", _normalise_law(self.law, M - 1))
        object.__setattr__(self, "radius", radius)
        object.__setattr__(self, "mass", mass)
        object.__setattr__(self, "k", k)
        object.__setattr__(self, "p", p)
        object.__setattr__(self, "static_force", F0)
        g_in = np.full(M - 1, self.gap, dtype=float) if np.ndim(self.gap) == 0 and not isinstance(
            self.gap, (str, bytes, bool)) and _is_number(self.gap) else self.gap
        gap = finite_array("gap", g_in, nonnegative=True, size=M - 1, unit="m")
        if F0 > 0 and gap.size and gap.max() > 0:
            c = int(np.argmax(gap > 0)) + 1
            raise InputError(f"gap: contact {c} has a gap of {gap[c - 1]:g} m while the chain is preloaded "
                             f"(static_force = {F0:g} N on every contact): a contact cannot be open and preloaded "
                             "at once; give either gaps (a loose chain) or static_force")
        object.__setattr__(self, "gap", gap)
        object.__setattr__(self, "background_damping", _per_bead_damping(self.background_damping, M))

    # ------------------------------------------------------------------ builders
    @classmethod
    def from_beads(cls, radii: Sequence[float], materials: Material | Sequence[Material] = STEEL,
                   *, p: float | Sequence[float] = HERTZ_EXPONENT,
                   k: float | Sequence[float] | None = None, left_wall: Any = None,
                   right_wall: Any = None, static_force: float = 0.0, law: Any = None,
                   gap: Any = 0.0, background_damping: Any = 0.0) -> "Chain":
        """A chain from per-bead radii and materials.

        Parameters
        ----------
        radii : sequence of float
            Bead radii, in m.
        materials : Material or sequence of Material
            One material for all beads, or one per bead. Masses are ``(4/3) π R³ ρ``.
        p : float or sequence of float
            Contact exponent(s) (> 1). Default 1.5 (Hertz).
        k : float or sequence of float, optional
            Contact constant(s), in N m-p. Default: Hertz theory for unequal spheres
            (only for p = 1.5).
        left_wall, right_wall : None, 'none', 'same', 'rigid', Material, Wall or float
            Wall at each end: ``'same'`` is a wall of the end bead's material,
            ``'rigid'`` an undeformable wall, a number is the contact constant in N m-p.
        static_force : float
            Precompression F0, in N.
        law : ContactLaw, str, dict or sequence of them, optional
            Contact law(s) (:mod:`chainode.contacts`); the walls take that of their end contact.
        gap : float or sequence of float
            Gap(s) of the bead–bead contacts at rest, in m (a loose chain).
        background_damping : float or sequence of float
            Damping of each bead against the fixed frame, in kg s-1 (see :class:`Chain`).

        Examples
        --------
        >>> import chainode as cn
        >>> chain = cn.Chain.from_beads([4e-3, 2e-3, 2e-3], cn.STEEL, right_wall="rigid", static_force=0.5)
        >>> chain.n_contacts, chain.right_wall is not None, f"{chain.mass[0] / chain.mass[1]:g}"
        (2, True, '8')
        >>> cn.Chain.from_beads([2e-3] * 3, p=2.5, k=1e14).p.tolist()     # a general exponent needs k
        [2.5, 2.5]
        """
        radius = finite_array("radii", radii, positive=True, unit="m")
        M = radius.shape[0]
        if M == 0:
            raise InputError("radii: the chain is empty; give at least one bead")
        if isinstance(materials, Material):
            mats = (materials,) * M
        else:
            try:
                mats = tuple(materials)
            except TypeError:
                raise InputError(f"materials: expected one Material or {M} of them, got {materials!r}") from None
            if len(mats) != M:
                raise InputError(f"materials: expected one Material or {M} of them, got {len(mats)}")
            for i, m in enumerate(mats):
                if not isinstance(m, Material):
                    raise InputError(f"materials[{i}]: expected a Material, got {m!r}")
        rho = np.array([m.density for m in mats])
        mass = 4.0 / 3.0 * math.pi * radius**3 * rho
        if np.ndim(p) == 0:
            p_arr = np.full(M - 1, exponent("p", p))
        else:
            p_arr = finite_array("p", p, size=M - 1)
            for i, pi in enumerate(p_arr):
                exponent(f"p[{i}]", pi)
        if k is None:
            if M > 1 and not np.all(p_arr == HERTZ_EXPONENT):
                raise InputError("k: Hertz theory gives contact constants only for p = 1.5; "
                                 "give k (in N m-p) for other exponents")
            k_arr = np.array([hertz_constant(radius[i], radius[i + 1], mats[i], mats[i + 1])
                              for i in range(M - 1)])
        elif np.ndim(k) == 0:
            k_arr = np.full(M - 1, finite_scalar("k", k, positive=True, unit="N m-p"))
        else:
            k_arr = finite_array("k", k, positive=True, size=M - 1, unit="N m-p")
        p_first = float(p_arr[0]) if M > 1 else (float(p) if np.ndim(p) == 0 else HERTZ_EXPONENT)
        p_last = float(p_arr[-1]) if M > 1 else p_first
        laws = _normalise_law(law, M - 1)
        first_law = laws if isinstance(laws, ContactLaw) else laws[0]
        last_law = laws if isinstance(laws, ContactLaw) else laws[-1]
        lw = _make_wall(left_wall, "left", radius[0], mats[0], p_first, first_law)
        rw = _make_wall(right_wall, "right", radius[-1], mats[-1], p_last, last_law)
        return cls(radius=radius, mass=mass, k=k_arr, p=p_arr, left_wall=lw, right_wall=rw,
                   static_force=static_force, materials=mats, law=laws, gap=gap,
                   background_damping=background_damping)

    @classmethod
    def uniform(cls, n_beads: int, radius: float = 4e-3, material: Material = STEEL, *,
                p: float = HERTZ_EXPONENT, k: float | None = None, left_wall: Any = None,
                right_wall: Any = None, static_force: float = 0.0, law: Any = None,
                gap: Any = 0.0, background_damping: Any = 0.0) -> "Chain":
        """A chain of ``n_beads`` identical beads of ``radius`` (m).

        Examples
        --------
        >>> import chainode as cn
        >>> cn.Chain.uniform(10, radius=2e-3).n_contacts
        9
        """
        n = _count("n_beads", n_beads, minimum=1)
        r = finite_scalar("radius", radius, positive=True, unit="m")
        _material("material", material)
        return cls.from_beads([r] * n, material, p=p, k=k, left_wall=left_wall,
                              right_wall=right_wall, static_force=static_force, law=law, gap=gap,
                              background_damping=background_damping)

    @classmethod
    def container(cls, n_left: int = 20, n_middle: int = 100, n_right: int = 20, *,
                  r_large: float = 4e-3, r_small: float = 2e-3, material: Material = STEEL,
                  left_wall: Any = None, right_wall: Any = None,
                  static_force: float = 0.0, law: Any = None, gap: Any = 0.0,
                  background_damping: Any = 0.0) -> "Chain":
        """The "granular container": large beads, then small ones, then large ones.

        The defaults are the paper's scene: 20 steel beads of radius 4 mm, 100 of 2 mm,
        20 of 4 mm, free ends.

        Parameters
        ----------
        n_left, n_middle, n_right : int
            Numbers of large beads, small beads, large beads (>= 0, not all zero).
        r_large, r_small : float
            Radii of the large and small beads, in m.
        material : Material
            Material of every bead (masses ``(4/3) π R³ ρ``). Default :data:`STEEL`.
        left_wall, right_wall : None, 'none', 'same', 'rigid', Material, Wall or float
            Wall at each end, as in :meth:`from_beads`.
        static_force : float
            Precompression F0, in N.
        law : ContactLaw, str, dict or sequence of them, optional
            Contact law(s), as in :meth:`from_beads`.
        gap, background_damping
            As in :meth:`from_beads`.

        Examples
        --------
        >>> import chainode as cn
        >>> chain = cn.Chain.container()                       # the paper's 140 beads
        >>> chain.n_beads, chain.radius[[0, 20, 139]].tolist()
        (140, [0.004, 0.002, 0.004])
        >>> [f"{k:.4g}" for k in chain.k[[0, 19, 20]]]         # k_aa, k_ab, k_bb in N m-1.5
        ['6.651e+09', '5.43e+09', '4.703e+09']
        >>> loaded = cn.Chain.container(right_wall="same", static_force=1.0)   # precompressed by 1 N
        >>> bool(loaded.static_residual() < 1e-12)
        True
        """
        nl = _count("n_left", n_left)
        nm = _count("n_middle", n_middle)
        nr = _count("n_right", n_right)
        if nl + nm + nr == 0:
            raise InputError("n_left, n_middle, n_right: the container is empty; give at least one bead")
        a = finite_scalar("r_large", r_large, positive=True, unit="m")
        b = finite_scalar("r_small", r_small, positive=True, unit="m")
        _material("material", material)
        radii = [a] * nl + [b] * nm + [a] * nr
        return cls.from_beads(radii, material, left_wall=left_wall, right_wall=right_wall,
                              static_force=static_force, law=law, gap=gap,
                              background_damping=background_damping)

    # ------------------------------------------------------------- derived data
    @property
    def n_beads(self) -> int:
        """Number of beads M."""
        return int(self.radius.shape[0])

    @property
    def n_contacts(self) -> int:
        """Number of bead–bead contacts, M − 1."""
        return self.n_beads - 1

    def law_groups(self) -> list[tuple[ContactLaw, np.ndarray]]:
        """The contact laws of the bead–bead contacts and the 0-based contacts of each."""
        every = np.arange(self.n_contacts)
        return [(law, every[idx]) for law, idx in self._laws_of(0, self.n_contacts)]

    def _laws_of(self, start: int, stop: int) -> list[tuple[ContactLaw, Any]]:
        """The laws of the contacts ``start .. stop − 1`` and their indices among them (a slice when one
        law holds them all)."""
        if isinstance(self.law, ContactLaw):
            return [(self.law, slice(0, stop - start))]
        out: dict[ContactLaw, list[int]] = {}
        for c in range(start, stop):
            out.setdefault(self.law[c], []).append(c - start)
        return [(law, np.array(idx)) for law, idx in out.items()]

    def _blocks(self, start: int = 0, stop: int | None = None):
        """``(a, b)`` over the contacts ``start .. stop − 1`` (default all), :data:`CONTACT_BLOCK` at a time."""
        return blocks(start, self.n_contacts if stop is None else stop)

    def _delta0_of(self, start: int, stop: int) -> np.ndarray:
        """:attr:`delta0` of the contacts ``start .. stop − 1``."""
        out = np.zeros(stop - start)
        k, p = self.k[start:stop], self.p[start:stop]
        for law, idx in self._laws_of(start, stop):
            out[idx] = law.static_overlap(self.static_force, k[idx], p[idx])
        return np.subtract(out, self.gap[start:stop], out=out)

    def contact_law(self, contact: int) -> ContactLaw:
        """The law of the 0-based bead–bead contact ``contact``."""
        return self.law if isinstance(self.law, ContactLaw) else self.law[contact]

    @property
    def law_names(self) -> list[str]:
        """Names of the contact laws in the chain (walls included), each once."""
        names = [law.name for law, _ in self.law_groups()]
        names += [w.law.name for w in (self.left_wall, self.right_wall) if w is not None]
        return list(dict.fromkeys(names))

    @property
    def delta0(self) -> np.ndarray:
        """Static overlap of each bead–bead contact, in m (power law: ``(F0/k_c)^(1/p_c)``)."""
        out = np.empty(self.n_contacts)
        for a, b in self._blocks():
            out[a:b] = self._delta0_of(a, b)
        return out

    def wall_delta0(self, side: str) -> float:
        """Static overlap of the ``side`` (``'left'``/``'right'``) wall contact, in m."""
        w = {"left": self.left_wall, "right": self.right_wall}[side]
        return 0.0 if w is None else float(w.law.static_overlap(self.static_force, np.array([w.k]), np.array([w.p]))[0])

    @property
    def external_force(self) -> tuple[float, float]:
        """Constant forces on bead 1 and bead M, in N (positive: towards +x).

        Under precompression a free end is pushed inwards by F0.
        """
        F0 = self.static_force
        return (0.0 if self.left_wall is not None else F0,
                0.0 if self.right_wall is not None else -F0)

    @property
    def is_precompressed(self) -> bool:
        return self.static_force > 0.0

    def with_static_force(self, static_force: float) -> "Chain":
        """This chain under precompression ``static_force`` (N)."""
        return replace(self, static_force=static_force)

    def overlap_bounds(self, energy: float, start: int = 0,
                       stop: int | None = None) -> tuple[np.ndarray, float, float]:
        """Largest overlaps (m) the contacts can reach with mechanical energy ``energy`` (J).

        Each contact law gives its own bound (:meth:`chainode.contacts.ContactLaw.overlap_bound`;
        for ``k δ^p`` it is ``δ0 + ((p+1) E / k)^(1/(p+1))``). It bounds the Verlet step and
        decides whether a run can leave its laws' range of validity
        (:mod:`chainode.contact_validity`).

        Parameters
        ----------
        energy : float
            The mechanical energy above the static state, in J.
        start, stop : int, optional
            Only the bead–bead contacts ``start .. stop − 1`` (0-based; default all of them): the
            bounds of a long chain can be taken a block at a time (the same values).

        Returns
        -------
        d : ndarray
            Bound for each bead–bead contact (of ``start .. stop − 1``), in m.
        d_left, d_right : float
            Bounds for the wall contacts, in m (0 where there is no wall).
        """
        start, stop = index_range(start, stop, self.n_contacts, "0-based contacts")
        d = np.zeros(stop - start)
        for a, b in self._blocks(start, stop):
            part, k, p, d0 = d[a - start:b - start], self.k[a:b], self.p[a:b], self._delta0_of(a, b)
            for law, idx in self._laws_of(a, b):
                part[idx] = law.overlap_bound(k[idx], p[idx], d0[idx], energy)
        walls = []
        for side, w in (("left", self.left_wall), ("right", self.right_wall)):
            walls.append(0.0 if w is None else float(w.law.overlap_bound(
                np.array([w.k]), np.array([w.p]), np.array([self.wall_delta0(side)]), energy)[0]))
        return np.ascontiguousarray(d), walls[0], walls[1]

    def static_force_for_overlap(self, overlap: float, contact: int | str) -> float:
        """The F0 (N) that gives ``contact`` the static overlap ``overlap`` (m).

        Parameters
        ----------
        overlap : float
            The wanted static overlap l0, in m.
        contact : int or {'left_wall', 'right_wall'}
            1-based contact label (contact ``c`` joins beads ``c`` and ``c+1``) or a wall.
        """
        l0 = finite_scalar("overlap", overlap, nonnegative=True, unit="m")
        if contact in ("left_wall", "right_wall"):
            w = self.left_wall if contact == "left_wall" else self.right_wall
            if w is None:
                raise InputError(f"contact: the chain has no {contact}")
            return w.law.static_force(l0, w.k, w.p)
        c = _count("contact", contact, minimum=1)
        if c > self.n_contacts:
            raise InputError(f"contact: must be a contact label in 1..{self.n_contacts} "
                             f"or 'left_wall'/'right_wall', got {contact!r}")
        return self.contact_law(c - 1).static_force(l0, float(self.k[c - 1]), float(self.p[c - 1]))

    def kernel_params(self) -> KernelParams:
        """The arrays the compiled kernel works on (see :mod:`chainode.kernel`)."""
        from .contacts import HertzCompiled
        from .kernel import KernelParams

        compiled: list = []

        def code(cl) -> int:
            if cl not in compiled:
                compiled.append(cl)
            return compiled.index(cl)

        n_c = self.n_contacts
        law = np.zeros(n_c + 2, dtype=np.int64)       # the bead–bead contacts, then the left and right walls
        par = np.zeros((n_c + 2, NPAR), order="F")    # (column by column, as the kernel keeps it)
        if isinstance(self.law, ContactLaw):          # one law: its compiled variant from every exponent at once
            groups = [(self.law, self.p, slice(0, n_c))] if n_c else []
        else:
            groups = [(cl, self.p[idx], idx) for cl, idx in self.law_groups() if idx.size]
        for contact_law, p_group, idx in groups:
            law[idx] = code(contact_law.compiled(p_group))
        for a, b in self._blocks():                   # the tables a block at a time (bounded temporaries)
            k, p, rows = self.k[a:b], self.p[a:b], par[a:b]
            for contact_law, idx in self._laws_of(a, b):
                rows[idx] = contact_law.table(k[idx], p[idx])
        walls = (self.left_wall, self.right_wall)
        wall = np.array([0 if w is None else 1 for w in walls])
        for s, w in enumerate(walls):
            if w is not None:
                law[n_c + s] = code(w.law.compiled(np.array([w.p])))
                par[n_c + s] = w.law.table(np.array([w.k]), np.array([w.p]))[0]
        if not compiled:
            compiled.append(HertzCompiled)          # no contact at all: any law types the kernel
        wall_d0 = np.array([self.wall_delta0("left"), self.wall_delta0("right")])
        return KernelParams.make(
            inv_mass=1.0 / self.mass, delta0=self.delta0, law=law, par=par, wall=wall,
            wall_delta0=wall_d0, external=np.array(self.external_force),
            drag=self.background_damping.copy(), kinds=tuple(cl.Kind(i) for i, cl in enumerate(compiled)),
            copy=False,                               # (every array above is this call's own)
        )

    def static_residual(self) -> float:
        """Largest net force on any bead at rest in the static state, in N."""
        from .kernel import net_forces

        f = net_forces(np.zeros(self.n_beads), self.kernel_params())
        return float(np.max(np.abs(f))) if f.size else 0.0

    def check_static_equilibrium(self) -> float:
        """Check the static residual against ``1e-12 F0``; return it relative to F0.

        Raises
        ------
        ChainodeError
            If some bead is not in equilibrium.
        """
        if self.static_force == 0.0:
            return 0.0
        rel = self.static_residual() / self.static_force
        if not rel < STATIC_RESIDUAL_BOUND:
            raise ChainodeError(f"static_force: the precompressed chain is not in equilibrium "
                                f"(net force {rel:.3g} F0 > {STATIC_RESIDUAL_BOUND:g} F0)")
        return rel

    def to_dict(self) -> dict:
        """A JSON-ready description from which :meth:`from_dict` rebuilds the chain."""
        return {
            "radius": self.radius.tolist(), "mass": self.mass.tolist(), "k": self.k.tolist(),
            "p": self.p.tolist(),
            "left_wall": None if self.left_wall is None else self.left_wall.to_dict(),
            "right_wall": None if self.right_wall is None else self.right_wall.to_dict(),
            "static_force": self.static_force,
            "materials": None if self.materials is None else [m.to_dict() for m in self.materials],
            "law": (self.law.to_dict() if isinstance(self.law, ContactLaw)
                    else [law.to_dict() for law in self.law]),
            "gap": self.gap.tolist(),
            "background_damping": self.background_damping.tolist(),
        }

    @classmethod
    def from_dict(cls, d: dict) -> "Chain":
        """Inverse of :meth:`to_dict`."""
        mats = d.get("materials")
        return cls(radius=np.array(d["radius"]), mass=np.array(d["mass"]), k=np.array(d["k"]),
                   p=np.array(d["p"]),
                   left_wall=None if d.get("left_wall") is None else Wall(**d["left_wall"]),
                   right_wall=None if d.get("right_wall") is None else Wall(**d["right_wall"]),
                   static_force=d.get("static_force", 0.0),
                   materials=None if mats is None else tuple(Material(**m) for m in mats),
                   law=d.get("law"), gap=d.get("gap", 0.0),
                   background_damping=d.get("background_damping", 0.0))

    def __repr__(self) -> str:
        lw = self.left_wall and self.left_wall.kind
        rw = self.right_wall and self.right_wall.kind
        walls = f"left_wall={lw}, right_wall={rw}"
        laws = "" if self.law_names == ["power"] else f", law={'+'.join(self.law_names)}"
        if np.any(self.background_damping > 0):
            laws += f", background_damping up to {self.background_damping.max():g} kg/s"
        return (f"Chain(n_beads={self.n_beads}, radius {self.radius.min():.3g}–{self.radius.max():.3g} m, "
                f"p={np.unique(self.p).tolist()}{laws}, {walls}, static_force={self.static_force:g} N)")


def _normalise_law(spec: Any, n_contacts: int) -> ContactLaw | tuple[ContactLaw, ...]:
    """One law for all contacts, or a tuple of ``n_contacts`` laws (collapsed to one if all equal)."""
    if spec is None or isinstance(spec, (ContactLaw, str, dict)):
        return law_from_spec(spec)
    try:
        items = list(spec)
    except TypeError:
        return law_from_spec(spec)
    if len(items) != n_contacts:
        raise InputError(f"law: expected one contact law or {n_contacts} of them (one per contact), "
                         f"got {len(items)}")
    laws = tuple(law_from_spec(x, f"law[{i}]") for i, x in enumerate(items))
    if laws and all(x == laws[0] for x in laws):
        return laws[0]
    return laws if laws else PowerLaw()


def _per_bead_damping(value: Any, n_beads: int) -> np.ndarray:
    """``background_damping`` as ``n_beads`` values >= 0 (kg s-1): one for all beads, or one per bead."""
    name, unit = "background_damping", "kg s-1"
    if np.ndim(value) == 0:
        eta = finite_scalar(name, value, unit=unit)
        if eta < 0:
            raise InputError(f"{name}: must be >= 0 kg s-1 (a negative damping feeds energy in), got {eta!r}")
        out = np.full(n_beads, eta)
        out.setflags(write=False)
        return out
    if np.ndim(value) == 1 and len(value) != n_beads:
        raise InputError(f"{name}: expected one value for all beads or {n_beads} (one per bead), got {len(value)}")
    eta = finite_array(name, value, size=n_beads, unit=unit)
    if (eta < 0).any():
        i = int(np.flatnonzero(eta < 0)[0])
        raise InputError(f"{name}: must be >= 0 kg s-1 (a negative damping feeds energy in); "
                         f"bead {i + 1} has {float(eta[i])!r}")
    return eta


def _is_number(x: Any) -> bool:
    try:
        float(x)
    except (TypeError, ValueError):
        return False
    return True


def _count(name: str, value: Any, minimum: int = 0) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise InputError(f"{name}: expected a whole number >= {minimum}, got {value!r}")
    if value < minimum:
        raise InputError(f"{name}: expected a whole number >= {minimum}, got {value!r}")
    return int(value)

