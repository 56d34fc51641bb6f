"""Chain builders the literature uses: tapered, dimer, decorated, impurity and random chains.

Each builder returns an ordinary :class:`~chainode.Chain` (masses ``(4/3) π R³ ρ``,
Hertz contact constants for unequal spheres unless ``k`` is given), so every solver,
sweep and reduced model takes it. All take the keyword arguments of
:meth:`Chain.from_beads <chainode.Chain.from_beads>` (``p``, ``k``, ``left_wall``,
``right_wall``, ``static_force``). Lengths in m.

- :func:`tapered_chain`: radii shrinking by a fixed ratio per bead, ``R_i = R_1 (1 − q)^(i−1)``
  (*forward*, struck at the large end; Sen, Manciu & Wright, PRE 57, 2386 (1998)), or
  the mirror image (*backward*, struck at the small end).
- :func:`dimer_chain`: two beads (radii or materials) alternating (Jayaprakash, Starosvetsky
  & Vakakis, PRE 83, 036606 (2011)).
- :func:`decorated_chain`: one large bead, then ``n_small`` small ones, repeated (Harbola,
  Rosas, Romero & Lindenberg, PRE 80, 051302 (2009)).
- :func:`impurity_chain`: a uniform host with some beads replaced (light or heavy
  impurities; Hascoët & Herrmann, Eur. Phys. J. B 14, 183 (2000)).
- :func:`random_chain`: radii drawn from a distribution with a seed (polydisperse chains;
  reproducible: the same seed gives the same chain).

:func:`chainode.plot_chain` draws any chain to scale.

Examples
--------
>>> import chainode as cn
>>> c = cn.tapered_chain(5, radius=4e-3, taper=0.1)
>>> [round(float(r) * 1e3, 3) for r in c.radius]
[4.0, 3.6, 3.24, 2.916, 2.624]
>>> bool(cn.tapered_chain(5, radius=4e-3, taper=0.1, direction="backward").radius[0] == c.radius[-1])
True
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from ._validate import finite_scalar
from ._validate import positive_count as _count
from .chain import Chain
from .errors import InputError
from .materials import STEEL, Material
from .materials import check_material as _mat

__all__ = ["tapered_chain", "dimer_chain", "decorated_chain", "impurity_chain", "random_chain", "BUILDERS"]


def tapered_chain(n_beads: int, radius: float = 4e-3, taper: float = 0.05, *, direction: str = "forward",
                  material: Material = STEEL, **chain_options: Any) -> Chain:
    """A chain whose radii change by the factor ``1 − taper`` from bead to bead.

    Parameters
    ----------
    n_beads : int
        Number of beads (>= 1).
    radius : float
        Radius of the largest bead, in m.
    taper : float
        Taper ratio ``q`` in [0, 1): forward, ``R_i = radius (1 − q)^(i−1)``. ``q = 0`` is
        a uniform chain.
    direction : {'forward', 'backward'}
        ``'forward'``: the largest bead is bead 1 (the struck one); ``'backward'``: the
        same beads in reverse order (bead 1 the smallest).
    material : Material
        Material of every bead.
    **chain_options
        ``p``, ``k``, ``left_wall``, ``right_wall``, ``static_force`` as in
        :meth:`Chain.from_beads <chainode.Chain.from_beads>`.

    Returns
    -------
    Chain

    Examples
    --------
    >>> import chainode as cn
    >>> c = cn.tapered_chain(20, taper=0.1)
    >>> bool(c.mass[1] / c.mass[0] - 0.9**3 < 1e-12), c.n_beads
    (True, 20)
    """
    n = _count("n_beads", n_beads)
    r = finite_scalar("radius", radius, positive=True, unit="m")
    q = finite_scalar("taper", taper, nonnegative=True)
    if not q < 1:
        raise InputError(f"taper: the ratio q must lie in [0, 1) (radii shrink by 1 - q per bead), got {q!r}")
    if direction not in ("forward", "backward"):
        raise InputError(f"direction: expected 'forward' (largest bead struck) or 'backward' (smallest bead "
                         f"struck), got {direction!r}")
    radii = r * (1.0 - q) ** np.arange(n)
    if direction == "backward":
        radii = radii[::-1]
    if radii.min() <= 0:
        raise InputError(f"taper: {n} beads tapered by {q!r} underflow to radius 0; use fewer beads or a "
                         "smaller taper")
    return Chain.from_beads(radii, _mat("material", material), **chain_options)


def dimer_chain(n_pairs: int, radius_a: float = 4e-3, radius_b: float = 2e-3, *, material_a: Material = STEEL,
                material_b: Material | None = None, odd: bool = False, **chain_options: Any) -> Chain:
    """Two beads alternating: ``a b a b ...`` (radii or materials or both).

    Parameters
    ----------
    n_pairs : int
        Number of ``a b`` pairs (>= 1).
    radius_a, radius_b : float
        Radii of the two beads, in m. Equal radii and two materials make a mass dimer
        of equal sizes.
    material_a, material_b : Material
        Their materials (``material_b`` defaults to ``material_a``).
    odd : bool
        Append one more ``a`` bead, so that the chain starts and ends with ``a``.
    **chain_options
        As in :meth:`Chain.from_beads <chainode.Chain.from_beads>`.

    Examples
    --------
    >>> import chainode as cn
    >>> c = cn.dimer_chain(3)
    >>> (c.radius * 1e3).tolist(), f"{c.mass[0] / c.mass[1]:g}"
    ([4.0, 2.0, 4.0, 2.0, 4.0, 2.0], '8')
    """
    n = _count("n_pairs", n_pairs)
    ra = finite_scalar("radius_a", radius_a, positive=True, unit="m")
    rb = finite_scalar("radius_b", radius_b, positive=True, unit="m")
    ma = _mat("material_a", material_a)
    mb = ma if material_b is None else _mat("material_b", material_b)
    if not isinstance(odd, (bool, np.bool_)):
        raise InputError(f"odd: expected True or False, got {odd!r}")
    radii = [ra, rb] * n + ([ra] if odd else [])
    mats = [ma, mb] * n + ([ma] if odd else [])
    return Chain.from_beads(radii, mats, **chain_options)


def decorated_chain(n_cells: int, radius_large: float = 4e-3, radius_small: float = 2e-3, *, n_small: int = 1,
                    material: Material = STEEL, material_small: Material | None = None, closed: bool = True,
                    **chain_options: Any) -> Chain:
    """Large beads decorated by ``n_small`` small ones between each two (``L s s L s s L``).

    Parameters
    ----------
    n_cells : int
        Number of cells ``L s..s`` (>= 1).
    radius_large, radius_small : float
        Radii, in m.
    n_small : int
        Small beads between two large ones (>= 1).
    material, material_small : Material
        Materials of the large and small beads (``material_small`` defaults to ``material``).
    closed : bool
        End with a large bead (default True), so the chain is symmetric.
    **chain_options
        As in :meth:`Chain.from_beads <chainode.Chain.from_beads>`.

    Examples
    --------
    >>> import chainode as cn
    >>> c = cn.decorated_chain(2, n_small=2)
    >>> (c.radius * 1e3).tolist()
    [4.0, 2.0, 2.0, 4.0, 2.0, 2.0, 4.0]
    """
    n = _count("n_cells", n_cells)
    ns = _count("n_small", n_small)
    rl = finite_scalar("radius_large", radius_large, positive=True, unit="m")
    rs = finite_scalar("radius_small", radius_small, positive=True, unit="m")
    ml = _mat("material", material)
    ms = ml if material_small is None else _mat("material_small", material_small)
    if not isinstance(closed, (bool, np.bool_)):
        raise InputError(f"closed: expected True or False, got {closed!r}")
    radii = ([rl] + [rs] * ns) * n + ([rl] if closed else [])
    mats = ([ml] + [ms] * ns) * n + ([ml] if closed else [])
    return Chain.from_beads(radii, mats, **chain_options)


def impurity_chain(n_beads: int, radius: float = 4e-3, *, impurities: Mapping[int, Any] | Sequence[int] = (),
                   impurity_radius: float | None = None, impurity_material: Material | None = None,
                   material: Material = STEEL, **chain_options: Any) -> Chain:
    """A uniform host chain with some beads replaced by impurities.

    Parameters
    ----------
    n_beads : int
        Number of beads of the host (>= 1).
    radius : float
        Host bead radius, in m.
    impurities : sequence of int, or mapping of int to radius or (radius, Material)
        1-based labels of the impurity beads. With a sequence every impurity has
        ``impurity_radius`` and ``impurity_material``; a mapping gives each label its own
        radius (m) or ``(radius, material)``.
    impurity_radius : float, optional
        Radius of the impurities given as a sequence, in m (default: the host radius).
    impurity_material : Material, optional
        Their material (default: the host material).
    material : Material
        Host material.
    **chain_options
        As in :meth:`Chain.from_beads <chainode.Chain.from_beads>`.

    Examples
    --------
    >>> import chainode as cn
    >>> c = cn.impurity_chain(6, impurities=[3], impurity_radius=2e-3)
    >>> (c.radius * 1e3).tolist()
    [4.0, 4.0, 2.0, 4.0, 4.0, 4.0]
    >>> cn.impurity_chain(6, impurities={2: 3e-3, 5: (1e-3, cn.STEEL)}).radius[[1, 4]].tolist()
    [0.003, 0.001]
    """
    n = _count("n_beads", n_beads)
    r = finite_scalar("radius", radius, positive=True, unit="m")
    host = _mat("material", material)
    ri = r if impurity_radius is None else finite_scalar("impurity_radius", impurity_radius, positive=True, unit="m")
    mi = host if impurity_material is None else _mat("impurity_material", impurity_material)
    if isinstance(impurities, Mapping):
        items = list(impurities.items())
    elif isinstance(impurities, (str, bytes)) or not isinstance(impurities, (Sequence, np.ndarray)):
        raise InputError(f"impurities: expected bead labels or a mapping label -> radius, got {impurities!r}")
    else:
        items = [(b, None) for b in impurities]
    radii = [r] * n
    mats = [host] * n
    seen = set()
    for label, spec in items:
        if isinstance(label, (bool, np.bool_)) or not isinstance(label, (int, np.integer)) or not 1 <= label <= n:
            raise InputError(f"impurities: label {label!r} is not a bead label in 1..{n}")
        if label in seen:
            raise InputError(f"impurities: label {label} is repeated")
        seen.add(int(label))
        if spec is None:
            rad, mat = ri, mi
        elif isinstance(spec, tuple) and len(spec) == 2:
            rad = finite_scalar(f"impurities[{label}] radius", spec[0], positive=True, unit="m")
            mat = _mat(f"impurities[{label}] material", spec[1])
        else:
            rad, mat = finite_scalar(f"impurities[{label}]", spec, positive=True, unit="m"), mi
        radii[int(label) - 1] = rad
        mats[int(label) - 1] = mat
    return Chain.from_beads(radii, mats, **chain_options)


def random_chain(n_beads: int, radius: float = 4e-3, spread: float = 0.1, *, seed: int,
                 distribution: str = "uniform", material: Material = STEEL, **chain_options: Any) -> Chain:
    """A polydisperse chain: radii drawn at random, reproducibly from ``seed``.

    Parameters
    ----------
    n_beads : int
        Number of beads (>= 1).
    radius : float
        Mean radius, in m.
    spread : float
        ``'uniform'``: radii uniform in ``radius (1 ± spread)`` (spread in [0, 1));
        ``'lognormal'``: ``ln R`` normal with standard deviation ``spread`` and
        mean ``ln radius``.
    seed : int
        Seed of :func:`numpy.random.default_rng` (required: the same seed gives the same chain).
    distribution : {'uniform', 'lognormal'}
    material : Material
    **chain_options
        As in :meth:`Chain.from_beads <chainode.Chain.from_beads>`.

    Examples
    --------
    >>> import chainode as cn
    >>> a = cn.random_chain(8, spread=0.2, seed=1)
    >>> b = cn.random_chain(8, spread=0.2, seed=1)
    >>> bool((a.radius == b.radius).all()), bool(abs(a.radius / 4e-3 - 1).max() <= 0.2)
    (True, True)
    """
    n = _count("n_beads", n_beads)
    r = finite_scalar("radius", radius, positive=True, unit="m")
    s = finite_scalar("spread", spread, nonnegative=True)
    if isinstance(seed, (bool, np.bool_)) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise InputError(f"seed: expected a whole number >= 0 (the same seed gives the same chain), got {seed!r}")
    rng = np.random.default_rng(int(seed))
    if distribution == "uniform":
        if not s < 1:
            raise InputError(f"spread: a uniform spread must lie in [0, 1), got {s!r}")
        radii = r * (1.0 + s * rng.uniform(-1.0, 1.0, n))
    elif distribution == "lognormal":
        radii = r * np.exp(s * rng.standard_normal(n))
    else:
        raise InputError(f"distribution: expected 'uniform' or 'lognormal', got {distribution!r}")
    return Chain.from_beads(radii, _mat("material", material), **chain_options)


#: The builders by name (as the configuration files call them).
BUILDERS = {"tapered": tapered_chain, "dimer": dimer_chain, "decorated": decorated_chain,
            "impurity": impurity_chain, "random": random_chain}
