"""Whether a run stayed inside its contact laws' range of validity.

A contact law is a model of two touching spheres, valid for overlaps small against the
spheres: Hertz theory assumes a contact radius ``a = sqrt(R* δ)`` small against the
reduced radius ``R* = R_i R_j / (R_i + R_j)`` (``R*`` is the bead's own radius at a flat
wall). A solver does not know that: with ``p = 10, k = 1e9`` or an impact at
1000 m/s it integrates overlaps of a whole radius (bead centres crossing) to full
accuracy. Every :func:`chainode.solve` therefore measures the largest *strain*
``δ / R*`` of each contact and compares it with the bound of the contact's law
(:attr:`chainode.ContactLaw.max_strain`, 0.1 for the shipped laws, where
``a ≈ 0.32 R*``) or one the caller gives; a run beyond it is marked suspect and warns
with :class:`ContactValidityWarning`.

How the strain is known (:attr:`OverlapValidity.basis`):

``"energy bound"``
    The scene's energy bounds every overlap a priori
    (:meth:`chainode.Chain.overlap_bounds`): if that bound is inside the
    validity range no run of the scene can leave it. Most scenes end here (the
    reference container at 0.2 m/s reaches at most a strain of about 1.5e-3).
``"output samples"``
    Otherwise the recorder tracks the largest overlap of *every* contact (recorded or
    not) at each output time. Peaks between output times are not seen, so the
    measured strain is a lower bound on the true one: a run it flags is certainly
    outside; one it passes is inside up to what falls between two outputs.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from typing import Any

import numpy as np

from .errors import InputError, SuspectResultWarning
from .trajectory import Trajectory

__all__ = [
    "ContactValidityWarning",
    "OverlapValidity",
    "STRAIN_TRACK_FLOOR",
    "contact_radii",
    "energy_strain_bound",
    "energy_strain_max",
    "overlap_validity",
    "scene_strain_limits",
    "strain_limits",
]

#: Below this a priori strain (energy bound) the recorder does not track overlaps (a cost of
#: O(M) per output time): the shipped laws' bound 0.1 lies far above it, so the energy
#: bound alone decides. A ``strain_bound`` below the a priori strain of such a scene is
#: reported ``"not checked"``.
STRAIN_TRACK_FLOOR = 1e-2


class ContactValidityWarning(SuspectResultWarning):
    """A run's overlaps left the range in which its contact law is a model of the contact."""


@dataclass(frozen=True)
class OverlapValidity:
    """The largest strain ``δ / R*`` a run reached, against its contact laws' bounds.

    Attributes
    ----------
    strain : float
        Largest ratio of the strain to its contact's bound, times that bound: the worst
        contact's strain ``δ / R*`` (dimensionless). For ``basis = "energy bound"`` an
        upper bound, for ``"output samples"`` the largest value seen.
    limit : float
        The strain bound of that contact (dimensionless).
    contact : str
        Where: ``"contact c"`` (joining beads ``c`` and ``c+1``), ``"left wall"``,
        ``"right wall"``.
    basis : str
        ``"energy bound"``, ``"output samples"`` or ``"not checked"`` (see the module).
    exceeds : bool
        True when ``strain > limit``: the run is outside its contact law's validity.
    """

    strain: float
    limit: float
    contact: str
    basis: str
    exceeds: bool

    def __str__(self) -> str:
        if self.basis == "not checked":
            return "overlap validity not checked"
        rel = "above" if self.exceeds else "within"
        how = "at most" if self.basis == "energy bound" else "reached"
        return (
            f"largest strain δ/R* {how} {self.strain:.3g} at {self.contact} ({self.basis}), "
            f"{rel} the contact law's bound {self.limit:g}"
        )

    def to_dict(self) -> dict[str, Any]:
        return {
            "max_strain": self.strain,
            "strain_limit": self.limit,
            "strain_contact": self.contact,
            "strain_basis": self.basis,
        }


def contact_radii(chain, start: int = 0, stop: int | None = None) -> tuple[np.ndarray, float, float]:
    """Reduced radii ``R* = R_i R_j / (R_i + R_j)`` (m) of the contacts of ``chain``.

    Returns the bead–bead values (of the contacts ``start .. stop − 1``, 0-based; default all
    ``M − 1``) and the left and right wall values (the end bead's radius: a flat wall is a sphere
    of infinite radius; ``nan`` without a wall).
    """
    r = np.asarray(chain.radius, dtype=float)
    stop = r.shape[0] - 1 if stop is None else stop
    r1, r2 = r[start:stop], r[start + 1:stop + 1]
    rc = r1 * r2 / (r1 + r2)
    left = float(r[0]) if chain.left_wall is not None else float("nan")
    right = float(r[-1]) if chain.right_wall is not None else float("nan")
    return rc, left, right


def _check_bound(strain_bound: Any) -> float | None:
    """``strain_bound`` checked: the number it gives, or None for ``'law'`` (each law's own bound)."""
    if isinstance(strain_bound, str):
        if strain_bound != "law":
            raise InputError(f"strain_bound: expected 'law', a positive number or None, got {strain_bound!r}")
        return None
    from ._validate import finite_scalar

    return finite_scalar("strain_bound", strain_bound, positive=True)


def _limits_of(chain, bound: float | None, start: int, stop: int) -> np.ndarray:
    """The strain bounds of the contacts ``start .. stop − 1``: ``bound``, or (None) each one's law's."""
    if bound is not None:
        return np.full(stop - start, bound)
    lim = np.empty(stop - start)
    for law, idx in chain._laws_of(start, stop):
        lim[idx] = law.max_strain
    return lim


def _wall_limits(chain, bound: float | None) -> tuple[float, float]:
    if bound is not None:
        return bound, bound
    return tuple(float(w.law.max_strain) if w is not None else float("nan")
                 for w in (chain.left_wall, chain.right_wall))


def strain_limits(chain, strain_bound: Any = "law") -> tuple[np.ndarray, float, float]:
    """The strain bound of every contact of ``chain``: its law's ``max_strain``, or ``strain_bound``."""
    bound = _check_bound(strain_bound)
    return (_limits_of(chain, bound, 0, chain.n_contacts), *_wall_limits(chain, bound))


def scene_strain_limits(scene, strain_bound: Any = "law") -> tuple[np.ndarray, float, float]:
    """:func:`strain_limits` of the integrated chain of ``scene`` (a new array each call: a solve's
    checks take the bounds a block of contacts at a time and keep none on the scene)."""
    return strain_limits(scene.model_chain, strain_bound)


def energy_strain_bound(scene, params=None) -> tuple[np.ndarray, float, float]:
    """A priori bound of the strain ``δ / R*`` of every contact of ``scene`` from its energy.

    A new array each call (a solve's checks take it a block of contacts at a time,
    :func:`energy_strain_max`, and keep only what they conclude on the scene).
    """
    chain = scene.model_chain
    d, dl, dr = chain.overlap_bounds(_energy(scene, params))
    rc, rl, rr = contact_radii(chain)
    return d / rc, dl / rl, dr / rr


def _energy(scene, params) -> float:
    """The initial energy of ``scene`` (J), with ``params`` its kernel arrays or others (None: its own)."""
    if params is None or params is scene.kernel_params():
        return scene.initial_energy()
    from . import kernel

    return float(kernel.energy(scene.initial_state(), params))


def _blocks(scene, params=None):
    """``(start, strain bounds)`` of the contacts of ``scene``, a block at a time (:func:`energy_strain_bound`'s
    values; the blocks of :data:`chainode.chain.CONTACT_BLOCK` contacts)."""
    from .chain import blocks

    chain = scene.model_chain
    e = _energy(scene, params)
    for a, b in blocks(0, chain.n_contacts):
        yield a, chain.overlap_bounds(e, a, b)[0] / contact_radii(chain, a, b)[0]


def _wall_strains(scene, params=None) -> tuple[float, float]:
    chain = scene.model_chain
    _, dl, dr = chain.overlap_bounds(_energy(scene, params), 0, 0)
    _, rl, rr = contact_radii(chain, 0, 0)
    return dl / rl, dr / rr


def energy_strain_max(scene, params=None) -> float:
    """The largest a priori strain (:func:`energy_strain_bound`) over the contacts and walls of ``scene``
    (``-inf`` if it has none): whether some contact could pass a given strain, in one number.

    Taken a block of contacts at a time; with the scene's own kernel arrays (``params`` None or
    :meth:`~chainode.Scene.kernel_params`) computed once per scene.
    """

    def compute() -> float:
        best = -np.inf
        for _, s in _blocks(scene, params):
            if s.size and not np.all(np.isnan(s)):
                best = max(best, float(np.nanmax(s)))
        for w in _wall_strains(scene, params):
            if w == w:
                best = max(best, w)
        return best

    if params is None or params is scene.kernel_params():
        return scene._cached("energy_strain_max", compute)
    return compute()


def _bound_key(strain_bound: Any) -> tuple | None:
    """The part of a memo key that stands for ``strain_bound`` (its type and value), or None for a bound
    that is not a plain string or number (it is checked, and refused, on every call instead)."""
    if not isinstance(strain_bound, (str, int, float)) or isinstance(strain_bound, bool):
        return None
    return type(strain_bound), strain_bound


def _worst(blocks, sl: float, sr: float, chain, bound: float | None) -> tuple[float, float, str]:
    """The contact whose strain is largest against its bound: (strain, limit, where).

    ``blocks`` yields ``(start, strains)`` of consecutive contacts (their bounds ``bound``, or each
    law's); ``sl``, ``sr`` the walls' strains. The first contact of the largest ratio, as one
    ``argmax`` over the whole chain would find.
    """
    ll, lr = _wall_limits(chain, bound)
    cand = []
    best = None
    for a, strain in blocks:
        if not strain.size:
            continue
        lim = _limits_of(chain, bound, a, a + strain.size)
        with np.errstate(invalid="ignore"):
            q = np.where(np.isfinite(strain), strain / lim, -np.inf)
        c = int(np.argmax(q))
        if best is None or q[c] > best[0]:
            best = (q[c], float(strain[c]), float(lim[c]), a + c)
    if best is not None:
        cand.append(best)
    for s, lm, name in ((sl, ll, "left wall"), (sr, lr, "right wall")):
        if np.isfinite(s) and np.isfinite(lm):
            cand.append((s / lm, float(s), float(lm), name))
    if not cand:
        return 0.0, float("nan"), "no contact"
    _, s, lm, where = max(cand, key=lambda t: t[0])
    return s, lm, where


def overlap_validity(traj: Trajectory, strain_bound: Any = "law") -> OverlapValidity:
    """Check the overlaps of the run ``traj`` against its contact laws' validity.

    Parameters
    ----------
    traj : Trajectory
        A solve's result.
    strain_bound : 'law', float or None
        The largest strain ``δ / R*`` accepted: ``'law'`` (default) takes each contact
        law's :attr:`~chainode.ContactLaw.max_strain`; a number applies to every
        contact; ``None`` skips the check.

    Returns
    -------
    OverlapValidity

    Examples
    --------
    >>> import chainode as cn
    >>> scene = cn.Scene(cn.Chain.uniform(4, radius=2e-3), impact_velocity=0.1, t_end=4e-5, n_out=9)
    >>> v = cn.overlap_validity(cn.solve(scene, method="dp5"))
    >>> v.basis, v.exceeds
    ('energy bound', False)
    """
    if strain_bound is None:
        return OverlapValidity(float("nan"), float("nan"), "no contact", "not checked", False)
    scene = traj.scene
    bound = _check_bound(strain_bound)
    a_priori = _a_priori(scene, strain_bound, bound)
    if a_priori is not None:
        return a_priori
    offset = scene.label_offset
    seen = traj.max_overlap
    if seen is None:
        return OverlapValidity(float("nan"), float("nan"), "no contact", "not checked", False)
    d, dl, dr = seen
    chain = scene.model_chain
    from .chain import blocks

    _, rl, rr = contact_radii(chain, 0, 0)
    strains = ((a, d[a:b] / contact_radii(chain, a, b)[0]) for a, b in blocks(0, chain.n_contacts))
    s, lm, where = _worst(strains, dl / rl, dr / rr, chain, bound)
    name = where if isinstance(where, str) else f"contact {where + offset}"
    return OverlapValidity(s, lm, name, "output samples", bool(s > lm))


def _a_priori(scene, strain_bound: Any, bound: float | None) -> OverlapValidity | None:
    """The check by the energy bound alone, when it suffices (else None): it depends on the scene and the
    bound only, so it is kept in the scene's memo (for a plain string or number ``strain_bound``; ``bound``
    the number it gives, None for each law's)."""

    def check() -> OverlapValidity | None:
        s, lm, where = _worst(_blocks(scene), *_wall_strains(scene), scene.model_chain, bound)
        name = where if isinstance(where, str) else f"contact {where + scene.label_offset}"
        return None if s > lm else OverlapValidity(s, lm, name, "energy bound", False)

    key = _bound_key(strain_bound)
    return check() if key is None else scene._cached(("a_priori_validity", *key), check)


def warn_if_outside(method: str, check: OverlapValidity, stacklevel: int = 3) -> None:
    """Issue :class:`ContactValidityWarning` for a run outside its laws' validity."""
    if check.exceeds:
        warnings.warn(
            f"{method}: the run left its contact law's range of validity: {check}; the overlaps "
            "are no longer small against the beads (lower the impact velocity, check the contact "
            "constant k and exponent p, or pass strain_bound= to accept larger strains)",
            ContactValidityWarning,
            stacklevel=stacklevel,
        )
