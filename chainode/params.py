"""The parameter language of run configurations and sweeps.

A scene and its solve are described by a flat table of named parameters
(:data:`PARAMETERS`: the chain, what happens to it, what to record, how to solve it),
SI units throughout. ``chainode run`` reads one such table from the ``[chain]``,
``[scene]`` and ``[solver]`` tables of a configuration; a sweep point is one too
(the sweep's ``base`` updated by the point's own values). Both go through the same
three functions:

- :func:`resolve_params` checks names and types, on the shared input checks of the
  package, and fills in the defaults;
- :func:`scene_from_params` builds the :class:`~chainode.Scene`;
- :func:`solver_settings` gives the keyword arguments of :func:`chainode.solve`.

Every error names the parameter it is about. Callers that show parameters under other
names (``scene.t_end`` in a run configuration, ``base.rtol`` in a sweep) pass a
``name`` function that maps a parameter's key to the name they show; the prefix is
built from it, never by editing a message afterwards.

Examples
--------
>>> from chainode.params import resolve_params, scene_from_params
>>> resolve_params({"chain": "uniform", "n_beads": 5})["radius"]
0.004
>>> resolve_params({"n_out": 1}, name=lambda key: f"scene.{key}")
Traceback (most recent call last):
...
chainode.errors.InputError: scene.n_out: expected a whole number >= 2, got 1
>>> scene_from_params({"chain": "uniform", "n_beads": 5, "lam": 2.0}).impact_velocity
0.4
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from ._validate import finite_scalar, positive_count
from .errors import InputError
from .solvers.registry import DEFAULT_METHOD

__all__ = ["Parameter", "PARAMETERS", "SOLVER_KEYS", "CHAINS", "CONTACT_TYPES", "DEFAULT_METHOD", "check_value",
           "check_params", "resolve_params", "scene_from_params", "solver_settings", "time_scale", "prefixed",
           "contact_types", "check_law", "BUILDER_PARAMETERS"]


#: A function from a parameter's key to the name an error message shows.
Namer = Callable[[str], str]


def _same(key: str) -> str:
    return key


def prefixed(where: str) -> Namer:
    """The name function of parameters inside a table: ``prefixed("base")("rtol") == "base.rtol"``."""
    return (lambda key: f"{where}.{key}") if where else _same


@dataclass(frozen=True)
class Parameter:
    """A parameter of the language understood by :func:`scene_from_params`.

    Attributes
    ----------
    name : str
    default : object
        Value when none is given (``None``: unset).
    kind : str
        ``'float'``, ``'int'``, ``'str'``, ``'bool'``, ``'labels'`` (list of ints or
        ``'all'``), ``'names'`` (list of str), ``'wall'``, ``'material'``, ``'law'``,
        ``'laws'`` (a table of laws by contact type), ``'floats'`` (a number or a list of
        numbers: one for all contacts or beads, or one each), ``'table'``.
    unit : str
        SI unit (``''`` for dimensionless).
    description : str
    chains : tuple of str
        The ``chain`` builders it applies to (empty: all).
    bound : str
        For numbers: ``''`` (any finite value), ``'positive'`` (> 0), ``'nonnegative'``
        (>= 0); for whole numbers the least value as text (``'1'``, ``'2'``).
    """

    name: str
    default: Any
    kind: str
    unit: str
    description: str
    chains: tuple[str, ...] = ()
    bound: str = ""

    @property
    def sweepable(self) -> bool:
        """Whether the parameter may vary from point to point (scalars only)."""
        return self.kind in ("float", "int", "str", "bool", "wall", "floats")


def _p(name, default, kind, unit, description, chains=(), bound=""):
    return name, Parameter(name, default, kind, unit, description, chains, bound)


#: Every parameter :func:`scene_from_params` understands, with its default.
PARAMETERS: dict[str, Parameter] = dict([
    _p("chain", "container", "str", "", "chain builder: 'container', 'uniform', 'tapered', 'dimer', 'decorated', "
       "'impurity' or 'random'"),
    _p("n_left", 20, "int", "", "large beads before the small ones", ("container",), "0"),
    _p("n_middle", 100, "int", "", "small beads in the middle", ("container",), "0"),
    _p("n_right", 20, "int", "", "large beads after the small ones", ("container",), "0"),
    _p("r_large", 4e-3, "float", "m", "radius of the large beads", ("container",), "positive"),
    _p("r_small", None, "float", "m", "radius of the small beads (default 2e-3 m, or radius_ratio * r_large)",
       ("container",), "positive"),
    _p("radius_ratio", None, "float", "", "r_small / r_large (instead of r_small)", ("container",), "positive"),
    _p("n_beads", 10, "int", "", "number of beads", ("uniform", "tapered", "impurity", "random"), "1"),
    _p("radius", 4e-3, "float", "m", "bead radius (tapered: of bead 1, forward; random: the mean)",
       ("uniform", "tapered", "impurity", "random"), "positive"),
    _p("material", "steel", "material", "", "'steel' or a table {youngs_modulus, poisson_ratio, density}"),
    _p("p", 1.5, "float", "", "contact exponent of every contact (> 1)"),
    _p("k", None, "float", "N m-p", "contact constant of every contact (default: Hertz theory, p = 1.5 only)",
       bound="positive"),
    _p("law", "power", "law", "", "contact law of every contact (chainode.contacts): a name or a table "
       "{name = ..., <constant> = ...}"),
    _p("contact_laws", {}, "laws", "", "contact laws by contact type, overriding law: a table {<type> = <law>}; "
       "types 'large-large', 'large-small', 'small-small' (container), 'bead-bead' (uniform), 'wall'"),
    _p("gap", 0.0, "floats", "m", "gap of the bead-bead contacts at rest, one for all or a list of one per "
       "contact (a loose chain; not with static_force or l0)", bound="nonnegative"),
    _p("background_damping", 0.0, "floats", "kg s-1", "damping of the beads against the fixed frame (a force "
       "-eta v), one for all or a list of one per bead", bound="nonnegative"),
    _p("left_wall", "none", "wall", "N m-p", "'none', 'same', 'rigid' or a wall contact constant"),
    _p("right_wall", "none", "wall", "N m-p", "'none', 'same', 'rigid' or a wall contact constant"),
    _p("static_force", 0.0, "float", "N", "precompression F0 carried by every contact", bound="nonnegative"),
    _p("l0", None, "float", "m", "static overlap of contact 1 (instead of static_force)", bound="positive"),
    _p("lam", 1.0, "float", "", "impact-velocity factor: bead 1 starts at lam * v0"),
    _p("v0", 0.2, "float", "m s-1", "reference impact velocity of bead 1"),
    _p("t_start", 0.0, "float", "s", "start of the time window (the impact)"),
    _p("t_end", 2.0204e-3, "float", "s", "end of the time window (of the lam = 1 clock if scale_time)"),
    _p("n_out", 201, "int", "", "number of equally spaced output times", bound="2"),
    _p("scale_time", False, "bool", "", "shrink the window after t_start by lam^(-(p-1)/(p+1)) (self-similar time)"),
    _p("beads", "all", "labels", "", "1-based labels of the beads to record, or 'all'"),
    _p("quantities", ["displacement", "velocity", "energy"], "names", "", "quantities to record"),
    _p("method", DEFAULT_METHOD, "str", "", "integration method (see chainode.available_methods())"),
    _p("rtol", 1e-8, "float", "", "relative tolerance", bound="positive"),
    _p("atol", None, "float", "", "absolute tolerance (default: scaled to the scene)", bound="positive"),
    _p("energy_bound", 1e-3, "float", "", "relative energy change beyond which a result is flagged suspect",
       bound="positive"),
    _p("strain_bound", "law", "strain", "", "largest strain overlap/R* accepted before a result is flagged "
       "suspect: 'law' (each contact law's own, 0.1), a number, or 'none' (no check)"),
    _p("options", {}, "table", "", "method-specific options passed to chainode.solve"),
    # the chains of the literature (chainode.chain_builders), one parameter per builder argument
    _p("taper", 0.05, "float", "", "radius ratio step q: R_i = R_1 (1 - q)^(i-1)", ("tapered",), "nonnegative"),
    _p("direction", "forward", "str", "", "'forward' (struck at the large end) or 'backward' (the small end)",
       ("tapered",)),
    _p("n_pairs", 10, "int", "", "number of a-b pairs", ("dimer",), "1"),
    _p("radius_a", 4e-3, "float", "m", "radius of bead a", ("dimer",), "positive"),
    _p("radius_b", 2e-3, "float", "m", "radius of bead b", ("dimer",), "positive"),
    _p("material_b", None, "material", "", "material of bead b (default: material)", ("dimer",)),
    _p("odd", False, "bool", "", "end with one more bead a", ("dimer",)),
    _p("n_cells", 10, "int", "", "number of cells (one large bead, n_small small ones)", ("decorated",), "1"),
    _p("radius_large", 4e-3, "float", "m", "radius of the large beads", ("decorated",), "positive"),
    _p("radius_small", 2e-3, "float", "m", "radius of the small beads", ("decorated",), "positive"),
    _p("n_small", 1, "int", "", "small beads between two large ones", ("decorated",), "1"),
    _p("material_small", None, "material", "", "material of the small beads (default: material)", ("decorated",)),
    _p("closed", True, "bool", "", "end with a large bead", ("decorated",)),
    _p("impurities", [], "labels", "", "1-based labels of the impurity beads", ("impurity",)),
    _p("impurity_radius", None, "float", "m", "radius of the impurities (default: radius)", ("impurity",),
       "positive"),
    _p("impurity_material", None, "material", "", "material of the impurities (default: material)", ("impurity",)),
    _p("spread", 0.1, "float", "", "uniform: radii in radius (1 +- spread); lognormal: sd of ln R", ("random",),
       "nonnegative"),
    _p("seed", None, "int", "", "seed of the random radii (required: the same seed gives the same chain)",
       ("random",), "0"),
    _p("distribution", "uniform", "str", "", "'uniform' or 'lognormal'", ("random",)),
])

#: The parameters of the chain builders of :mod:`chainode.chain_builders` (chain = 'tapered', ...).
BUILDER_PARAMETERS = ("taper", "direction", "n_pairs", "radius_a", "radius_b", "material_b", "odd", "n_cells",
                      "radius_large", "radius_small", "n_small", "material_small", "closed", "impurities",
                      "impurity_radius", "impurity_material", "spread", "seed", "distribution")

#: Parameters that go to :func:`chainode.solve`, whatever the builder.
SOLVER_KEYS = ("method", "rtol", "atol", "energy_bound", "strain_bound", "options")

#: The chain builders of the ``chain`` parameter (the last five: :mod:`chainode.chain_builders`).
CHAINS = ("container", "uniform", "tapered", "dimer", "decorated", "impurity", "random")

_WALLS = ("none", "same", "rigid")

#: The contact types of each chain builder (keys of ``contact_laws``).
CONTACT_TYPES: dict[str, tuple[str, ...]] = {"container": ("large-large", "large-small", "small-small", "wall"),
                                            "uniform": ("bead-bead", "wall")}
CONTACT_TYPES.update({name: ("bead-bead", "wall") for name in CHAINS[2:]})   # the chains of the literature
_MATERIAL_KEYS = ("youngs_modulus", "poisson_ratio", "density", "name")


def check_value(name: str, par: Parameter, value: Any, *, bounds: bool = True) -> Any:
    """Check one value of parameter ``par``, shown as ``name`` in errors; return it normalised.

    Types, and with ``bounds`` the parameter's bound (``Parameter.bound``), are
    checked here; what depends on other parameters (a bead label beyond the chain,
    ``t_end`` before ``t_start``) is checked when the scene is built.
    """
    if not bounds:
        par = Parameter(par.name, par.default, par.kind, par.unit, par.description, par.chains)
    k = par.kind
    if value is None:
        if par.default is None:
            return None
        raise InputError(f"{name}: a value is needed (default {par.default!r})")
    if k == "float":
        return finite_scalar(name, value, positive=par.bound == "positive",
                             nonnegative=par.bound == "nonnegative", unit=par.unit)
    if k == "floats":
        if isinstance(value, (list, tuple)):
            if not value:
                raise InputError(f"{name}: expected a number{' in ' + par.unit if par.unit else ''} or a "
                                 "non-empty list of them")
            return [check_value(f"{name}[{i}]", Parameter(par.name, par.default, "float", par.unit, "", par.chains,
                                                           par.bound), v, bounds=bounds) for i, v in enumerate(value)]
        return finite_scalar(name, value, positive=bounds and par.bound == "positive",
                             nonnegative=bounds and par.bound == "nonnegative", unit=par.unit)
    if k == "int":
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
            raise InputError(f"{name}: expected a whole number, got {value!r}")
        least = int(par.bound or "0")
        if least >= 1:
            positive_count(name, value)
        if value < least:
            raise InputError(f"{name}: expected a whole number >= {least}, got {value!r}")
        return int(value)
    if k == "bool":
        if not isinstance(value, (bool, np.bool_)):
            raise InputError(f"{name}: expected true or false, got {value!r}")
        return bool(value)
    if k == "str":
        if not isinstance(value, str):
            raise InputError(f"{name}: expected a string, got {value!r}")
        return value
    if k == "wall":
        wanted = f"expected {', '.join(map(repr, _WALLS))} or a contact constant in N m-p"
        if isinstance(value, str):
            if value not in _WALLS:
                raise InputError(f"{name}: {wanted}, got {value!r}")
            return value
        if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
            raise InputError(f"{name}: {wanted}, got {value!r}")
        return finite_scalar(name, value, positive=bounds, unit="N m-p")
    if k == "strain":
        if isinstance(value, str):
            if value not in ("law", "none"):
                raise InputError(f"{name}: expected 'law', 'none' or a positive number, got {value!r}")
            return value
        return finite_scalar(name, value, positive=True)
    if k == "material":
        if isinstance(value, str):
            if value != "steel":
                raise InputError(f"{name}: the only named material is 'steel'; give others as a table "
                                 "{youngs_modulus, poisson_ratio, density}")
            return value
        if not isinstance(value, Mapping):
            raise InputError(f"{name}: expected 'steel' or a table {{youngs_modulus, poisson_ratio, density}}, "
                             f"got {value!r}")
        for key in value:
            if key not in _MATERIAL_KEYS:
                raise InputError(f"{name}.{key}: unknown material key; allowed: {list(_MATERIAL_KEYS)}")
        missing = [key for key in _MATERIAL_KEYS if key not in value]
        if missing:
            raise InputError(f"{name}: the material table lacks {', '.join(missing)}; give all of "
                             f"{{{', '.join(_MATERIAL_KEYS)}}} (Pa, 1, kg m-3), or 'steel'")
        return dict(value)
    if k == "labels":
        if isinstance(value, str):
            if value != "all":
                raise InputError(f"{name}: expected 'all' or a list of bead labels, got {value!r}")
            return value
        if not isinstance(value, (list, tuple)) or not all(
                isinstance(b, (int, np.integer)) and not isinstance(b, bool) for b in value):
            raise InputError(f"{name}: expected 'all' or a list of whole-number bead labels, got {value!r}")
        return [int(b) for b in value]
    if k == "names":
        if not isinstance(value, (list, tuple)) or not all(isinstance(q, str) for q in value):
            raise InputError(f"{name}: expected a list of names, got {value!r}")
        return list(value)
    if k == "law":
        check_law(name, value)                                                      # checked here, built later
        return dict(value) if isinstance(value, Mapping) else value
    if k == "laws":
        if not isinstance(value, Mapping):
            raise InputError(f"{name}: expected a table {{<contact type> = <law>}}, e.g. "
                             "{large-small = {name = \"dashpot\", c = 2.0}}; got " + repr(value))
        for key, spec in value.items():
            check_law(f"{name}.{key}", spec)
        return {str(key): (dict(spec) if isinstance(spec, Mapping) else spec) for key, spec in value.items()}
    if k == "table":
        if not isinstance(value, Mapping):
            raise InputError(f"{name}: expected a table (a dict), got {value!r}")
        return dict(value)
    raise AssertionError(k)  # pragma: no cover


def check_law(name: str, spec: Any) -> None:
    """Build the law ``spec`` once to check it; errors name ``name`` (a constant as ``name.constant``)."""
    from .contacts import law_from_spec

    try:
        law_from_spec(dict(spec) if isinstance(spec, Mapping) else spec, name)
    except InputError as e:
        if e.argument == name or e.argument.startswith(name + "."):
            raise
        raise e.about(f"{name}.{e.argument}") from None


def check_params(values: Mapping, *, name: Namer = _same, known: bool = True, bounds: bool = True) -> dict:
    """Check the names and the types of the parameters in ``values``; return them normalised.

    ``known=False`` (a sweep with its own builder) lets unknown keys through
    unchecked; the solver keys (:data:`SOLVER_KEYS`) are checked either way.
    ``bounds=False`` checks types only (a sweep point's values are checked in full
    when its scene is built, so that one bad point fails alone).
    """
    out = {}
    for key, value in values.items():
        if not isinstance(key, str):
            raise InputError(f"{name('').rstrip('.') or 'params'}: parameter names must be strings, got {key!r}")
        if key in PARAMETERS and (known or key in SOLVER_KEYS):
            out[key] = check_value(name(key), PARAMETERS[key], value, bounds=bounds)
        elif known:
            raise InputError(f"{name(key)}: unknown parameter; known parameters: {', '.join(PARAMETERS)}")
        else:
            out[key] = value
    return out


def resolve_params(params: Mapping, *, name: Namer = _same) -> dict:
    """``params`` checked and completed with the defaults of :data:`PARAMETERS`.

    Parameters
    ----------
    params : mapping
        Parameters named in :data:`PARAMETERS`; SI units.
    name : callable, optional
        Maps a parameter's key to the name errors show (default: the key itself).

    Raises
    ------
    InputError
        For an unknown key (named in the message), a value of the wrong type, a
        parameter that does not apply to the chosen ``chain``, or two parameters
        that say the same thing (``r_small`` and ``radius_ratio``; ``static_force``
        and ``l0``).
    """
    return _complete_params(check_params(params, name=name), name=name)


#: Per chain builder: the defaults of the parameters that apply to it (in the order of :data:`PARAMETERS`), and the
#: names of those whose default is a list or a table (copied for each caller). Made on first use.
_DEFAULTS: dict[str, tuple[dict, tuple[str, ...]]] = {}


def _defaults_of(chain: str) -> tuple[dict, tuple[str, ...]]:
    made = _DEFAULTS.get(chain)
    if made is None:
        table = {k: p.default for k, p in PARAMETERS.items() if not p.chains or chain in p.chains}
        made = _DEFAULTS[chain] = (table, tuple(k for k, v in table.items() if isinstance(v, (list, dict))))
    return made


def _complete_params(given: Mapping, *, name: Namer = _same, copy_defaults: bool = True) -> dict:
    """Parameters already checked one by one (:func:`check_params`; internal: unchecked input is not
    refused here) checked together and completed with the defaults: ``resolve_params(params)`` is
    ``_complete_params(check_params(params))``.

    ``copy_defaults=False`` leaves the defaults that are lists or tables shared with every other such
    call (for a caller that only reads them: a sweep's plan, whose points then share their objects).
    """
    chain = given.get("chain", PARAMETERS["chain"].default)
    if chain not in CHAINS:
        raise InputError(f"{name('chain')}: expected one of {list(CHAINS)}, got {chain!r}")
    for key in given:
        ch = PARAMETERS[key].chains
        if ch and chain not in ch:
            raise InputError(f"{name(key)}: applies only to chain = {' or '.join(map(repr, ch))}, not {chain!r}")
    if given.get("r_small") is not None and given.get("radius_ratio") is not None:
        raise InputError(f"{name('radius_ratio')}: give r_small or radius_ratio, not both")
    if given.get("l0") is not None and given.get("static_force", 0.0) != 0.0:
        raise InputError(f"{name('l0')}: give static_force or l0, not both")
    gap = given.get("gap", 0.0)
    if max(gap if isinstance(gap, list) else [gap]) > 0.0 and (given.get("static_force", 0.0) > 0.0
                                                               or given.get("l0") is not None):
        other = "static_force" if given.get("static_force", 0.0) > 0.0 else "l0"
        raise InputError(f"{name('gap')}: a contact cannot be open (a gap) and preloaded ({name(other)}) at once; "
                         "give gap (a loose chain) or the preload, not both")
    for key in given.get("contact_laws", {}):
        if key not in CONTACT_TYPES[chain]:
            raise InputError(f"{name('contact_laws')}.{key}: not a contact type of chain = {chain!r}; its types: "
                             f"{', '.join(CONTACT_TYPES[chain])}")
    table, mutable = _defaults_of(chain)
    out = table.copy()
    if copy_defaults:
        for k in mutable:          # (in place: the order of the keys stays that of PARAMETERS)
            out[k] = type(out[k])(out[k])
    out.update(given)
    return out


#: Arguments of the builders (Chain, Scene) that carry another parameter's value.
_BUILT_FROM = {"impact_velocity": "v0", "overlap": "l0", "contact": "l0"}
_BUILT_FROM.update(material_a="material")     # dimer_chain's first material is the chain's material


def _parameter_name(argument: str, name: Namer) -> str | None:
    """The name of the parameter behind a builder's ``argument``, or None if none is."""
    if argument in _MATERIAL_KEYS:
        return f"{name('material')}.{argument}"
    key = _BUILT_FROM.get(argument, argument)
    return name(key) if key in PARAMETERS else None


def scene_from_params(params: Mapping, *, name: Namer = _same):
    """Build the :class:`~chainode.Scene` that a table of parameters describes.

    Parameters
    ----------
    params : mapping
        Parameters named in :data:`PARAMETERS` (others are an :class:`InputError`).
        Lengths in m, velocities in m s-1, times in s, forces in N. The solver
        settings (``method``, ``rtol``, ``atol``, ``options``) are checked here too but
        used by :func:`solver_settings`.
    name : callable, optional
        Maps a parameter's key to the name errors show (default: the key itself).

    Returns
    -------
    Scene

    Examples
    --------
    >>> from chainode.params import scene_from_params
    >>> s = scene_from_params({"lam": 2.0, "n_middle": 10, "beads": [1, 60]})
    Traceback (most recent call last):
    ...
    chainode.errors.InputError: beads: label 60 is out of range; beads are numbered 1..50
    >>> s = scene_from_params({"lam": 2.0, "n_middle": 10, "beads": [1, 21]})
    >>> s.impact_velocity, s.chain.n_beads
    (0.4, 50)
    """
    q = resolve_params(params, name=name)
    try:
        return _build(q)
    except InputError as e:  # found by a builder: name the parameter it is about, as the caller calls it
        shown = _parameter_name(e.argument, name)
        if shown is None or shown == e.argument:
            raise
        raise e.about(shown) from None


def _build(q: Mapping):
    from .chain import Chain
    from .materials import STEEL, Material
    from .scene import Scene

    mat = STEEL if q["material"] == "steel" else Material(**q["material"])
    walls = {side: (None if q[side] == "none" else q[side]) for side in ("left_wall", "right_wall")}
    if q["chain"] == "container":
        r_small = q["r_small"]
        if r_small is None:
            r_small = 2e-3 if q["radius_ratio"] is None else q["radius_ratio"] * q["r_large"]
        radii = Chain.container(q["n_left"], q["n_middle"], q["n_right"], r_large=q["r_large"],
                                r_small=r_small, material=mat).radius
    elif q["chain"] == "uniform":
        radii = Chain.uniform(q["n_beads"], radius=q["radius"], material=mat).radius
    laws = q["law"]
    by_type = q["contact_laws"]
    options = {"p": q["p"], "k": q["k"], "static_force": q["static_force"], "gap": q["gap"],
               "background_damping": q["background_damping"], **walls}
    if q["chain"] in ("container", "uniform"):
        if by_type:
            types = contact_types(q)
            laws = [by_type.get(t, q["law"]) for t in types] if types else q["law"]
        chain = Chain.from_beads(radii, mat, law=laws, **options)
    else:                                   # the chains of the literature: one bead-bead type
        chain = _literature_chain(q, mat, law=by_type.get("bead-bead", q["law"]), **options)
    if "wall" in by_type:
        from dataclasses import replace

        from .contacts import law_from_spec

        wall_law = law_from_spec(by_type["wall"], "contact_laws.wall")
        chain = replace(chain, **{side: replace(getattr(chain, side), law=wall_law)
                                  for side in ("left_wall", "right_wall") if getattr(chain, side) is not None})
    if q["l0"] is not None:
        if chain.n_contacts == 0:
            raise InputError("l0: the chain has one bead and no contact to precompress")
        chain = chain.with_static_force(chain.static_force_for_overlap(q["l0"], contact=1))
    scale = time_scale(q)
    beads = None if q["beads"] == "all" else q["beads"]
    t0 = q["t_start"]
    return Scene(chain, impact_velocity=q["lam"] * q["v0"], t_start=t0, t_end=t0 + (q["t_end"] - t0) * scale,
                 n_out=q["n_out"], beads=beads, quantities=tuple(q["quantities"]))


def contact_types(q: Mapping) -> list[str]:
    """The type (:data:`CONTACT_TYPES`) of each bead–bead contact of the chain the resolved parameters ``q`` build.

    Container: ``'large-large'`` between two beads of the outer sections, ``'small-small'``
    between two small beads, ``'large-small'`` across an interface; uniform: ``'bead-bead'``.

    Examples
    --------
    >>> from chainode.params import contact_types, resolve_params
    >>> contact_types(resolve_params({"n_left": 2, "n_middle": 2, "n_right": 1}))
    ['large-large', 'large-small', 'small-small', 'large-small']
    """
    if q["chain"] == "uniform":
        return ["bead-bead"] * max(q["n_beads"] - 1, 0)
    section = [0] * q["n_left"] + [1] * q["n_middle"] + [0] * q["n_right"]
    names = {(0, 0): "large-large", (1, 1): "small-small"}
    return [names.get((a, b), "large-small") for a, b in zip(section[:-1], section[1:])]


def _material(value):
    from .materials import STEEL, Material

    return None if value is None else STEEL if value == "steel" else Material(**value)


def _literature_chain(q: Mapping, mat, **options):
    """A chain of :mod:`chainode.chain_builders` from the resolved parameters ``q``."""
    from .chain_builders import BUILDERS

    kind = q["chain"]
    if kind == "tapered":
        args = {"n_beads": q["n_beads"], "radius": q["radius"], "taper": q["taper"], "direction": q["direction"]}
    elif kind == "dimer":
        args = {"n_pairs": q["n_pairs"], "radius_a": q["radius_a"], "radius_b": q["radius_b"], "material_a": mat,
                "material_b": _material(q["material_b"]), "odd": q["odd"]}
        mat = None
    elif kind == "decorated":
        args = {"n_cells": q["n_cells"], "radius_large": q["radius_large"], "radius_small": q["radius_small"],
                "n_small": q["n_small"], "material_small": _material(q["material_small"]), "closed": q["closed"]}
    elif kind == "impurity":
        args = {"n_beads": q["n_beads"], "radius": q["radius"], "impurities": list(q["impurities"]),
                "impurity_radius": q["impurity_radius"], "impurity_material": _material(q["impurity_material"])}
    else:
        if q["seed"] is None:
            raise InputError("seed: a random chain needs a seed (a whole number >= 0: the same seed gives the "
                             "same chain)")
        args = {"n_beads": q["n_beads"], "radius": q["radius"], "spread": q["spread"], "seed": q["seed"],
                "distribution": q["distribution"]}
    if mat is not None:
        args["material"] = mat
    return BUILDERS[kind](**args, **options)


def time_scale(q: Mapping) -> float:
    """``lam^(-(p-1)/(p+1))`` if the resolved parameters ``q`` ask for ``scale_time``, else 1."""
    if not q.get("scale_time", False):
        return 1.0
    lam, p = q["lam"], q["p"]
    if not lam > 0:
        raise InputError(f"lam: must be > 0 when scale_time is true, got {lam!r}")
    return lam ** (-(p - 1.0) / (p + 1.0))


def solver_settings(params: Mapping) -> dict:
    """The keyword arguments of :func:`chainode.solve` that a table of parameters gives.

    Examples
    --------
    >>> from chainode.params import solver_settings
    >>> solver_settings({"lam": 2.0, "rtol": 1e-6})
    {'method': 'dp5', 'rtol': 1e-06, 'atol': None, 'energy_bound': 0.001, 'strain_bound': 'law'}
    """
    out = {k: params.get(k, PARAMETERS[k].default) for k in SOLVER_KEYS}
    if out["strain_bound"] == "none":
        out["strain_bound"] = None
    out.update(dict(out.pop("options") or {}))
    return out
