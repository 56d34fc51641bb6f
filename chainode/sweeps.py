"""Parameter sweeps: many scenes through any :class:`concurrent.futures.Executor`.

A sweep is a set of *points*. Each point is a small, picklable dictionary of
parameters (see :data:`PARAMETERS`): the sweep's fixed ``base`` parameters, overridden
by the point's own values. The points are the outer product of the ``grid`` axes,
taken for each entry of an explicit list of ``points`` (either may be left out).

The points are cut into *blocks* of ``block_size`` consecutive points. Each block is
one task: a worker process builds each point's :class:`~chainode.Scene` with a builder
function (:func:`scene_from_params` by default), solves it with
``chainode.solve(..., raise_on_failure=False)`` and sends the recorded trajectories
back. Only the parent process writes: one netCDF file per block, written to a
temporary file and renamed into place, so that a block file exists only once it is
complete. Running the same sweep into the same directory again skips every finished
block, which is how an interrupted sweep resumes. A point whose scene cannot be built
or whose solve fails or raises is recorded (``success = 0`` and the message, data
NaN) and the sweep goes on.

Executors: a local process pool (one worker per core) by default; a
``dask.distributed`` cluster (``Client(address).get_executor()``) when a scheduler
address is given; a local Dask cluster on request; or any Executor you pass.

:func:`open_sweep` opens the blocks together as one :class:`xarray.Dataset` along a
``point`` dimension, with the swept parameters as coordinates along it.

Examples
--------
>>> import chainode as cn
>>> spec = cn.SweepSpec(base={"chain": "uniform", "n_beads": 4, "t_end": 4e-5, "n_out": 5,
...                           "rtol": 1e-6},
...                     grid={"lam": [1.0, 2.0, 4.0]}, block_size=2)
>>> spec.n_points, spec.n_blocks, spec.swept
(3, 2, ('lam',))
>>> spec.point_params(2)["lam"]
4.0
"""

from __future__ import annotations

import json
import math
import os
import sys
import time
import tomllib
import warnings
from collections.abc import Callable, Iterable, Mapping, Sequence
from concurrent.futures import FIRST_COMPLETED, Executor, Future, ProcessPoolExecutor, wait
from contextlib import ExitStack, contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from .encoding import global_attrs, json_text, provenance, read_netcdf, scene_record, timestamp, write_netcdf
from .errors import ChainodeError, DataError, InputError
from .files import write_json
from .progress import progress_bar

if TYPE_CHECKING:
    import xarray as xr

__all__ = [
    "PARAMETERS", "SOLVER_KEYS", "Parameter", "SweepSpec", "SweepResult",
    "scene_from_params", "solver_settings", "resolve_params", "sweep", "open_sweep", "load_sweep_config",
    "run_sweep_command", "describe_sweep", "lam_dataset", "unstack_grid",
]

#: Version of the on-disk layout of a sweep directory.
SWEEP_FORMAT = "chainode-sweep/1"
CONFIG_FILE = "sweep.json"
BLOCK_PATTERN = "block_{:06d}.nc"
DEFAULT_BLOCK_SIZE = 16

#: Status code of a point whose scene could not be built or whose solve raised.
STATUS_EXCEPTION = -100


# --------------------------------------------------------------------------- parameters
@dataclass(frozen=True)
class Parameter:
    """A parameter of a sweep point understood by :func:`scene_from_params`.

    Attributes
    ----------
    name : str
    default : object
        Value when neither the base nor the point gives one (``None``: unset).
    kind : str
        ``'float'``, ``'int'``, ``'str'``, ``'bool'``, ``'labels'`` (list of ints or
        ``'all'``), ``'names'`` (list of str), ``'wall'``, ``'material'``, ``'table'``.
    unit : str
        SI unit (``''`` for dimensionless).
    description : str
    chains : tuple of str
        The ``chain`` builders it applies to (empty: all).
    """

    name: str
    default: Any
    kind: str
    unit: str
    description: str
    chains: tuple[str, ...] = ()

    @property
    def sweepable(self) -> bool:
        """Whether the parameter may vary from point to point (scalars only)."""
        return self.kind in ("float", "int", "str", "bool", "wall")


def _p(name, default, kind, unit, description, chains=()):
    return name, Parameter(name, default, kind, unit, description, chains)


#: Every parameter :func:`scene_from_params` understands, with its default.
PARAMETERS: dict[str, Parameter] = dict([
    _p("chain", "container", "str", "", "chain builder: 'container' or 'uniform'"),
    _p("n_left", 20, "int", "", "large beads before the small ones", ("container",)),
    _p("n_middle", 100, "int", "", "small beads in the middle", ("container",)),
    _p("n_right", 20, "int", "", "large beads after the small ones", ("container",)),
    _p("r_large", 4e-3, "float", "m", "radius of the large beads", ("container",)),
    _p("r_small", None, "float", "m", "radius of the small beads (default 2e-3 m, or radius_ratio * r_large)",
       ("container",)),
    _p("radius_ratio", None, "float", "", "r_small / r_large (instead of r_small)", ("container",)),
    _p("n_beads", 10, "int", "", "number of beads", ("uniform",)),
    _p("radius", 4e-3, "float", "m", "bead radius", ("uniform",)),
    _p("material", "steel", "material", "", "'steel' or a table {youngs_modulus, poisson_ratio, density}"),
    _p("p", 1.5, "float", "", "contact exponent of every contact (> 1)"),
    _p("k", None, "float", "N m-p", "contact constant of every contact (default: Hertz theory, p = 1.5 only)"),
    _p("law", "power", "law", "", "contact law of every contact (chainode.contacts): a name or a table "
       "{name = ..., <constant> = ...}"),
    _p("left_wall", "none", "wall", "N m-p", "'none', 'same', 'rigid' or a wall contact constant"),
    _p("right_wall", "none", "wall", "N m-p", "'none', 'same', 'rigid' or a wall contact constant"),
    _p("static_force", 0.0, "float", "N", "precompression F0 carried by every contact"),
    _p("l0", None, "float", "m", "static overlap of contact 1 (instead of static_force)"),
    _p("lam", 1.0, "float", "", "impact-velocity factor: bead 1 starts at lam * v0"),
    _p("v0", 0.2, "float", "m s-1", "reference impact velocity of bead 1"),
    _p("t_start", 0.0, "float", "s", "start of the time window (the impact)"),
    _p("t_end", 2.0204e-3, "float", "s", "end of the time window (of the lam = 1 clock if scale_time)"),
    _p("n_out", 201, "int", "", "number of equally spaced output times"),
    _p("scale_time", False, "bool", "", "shrink the window after t_start by lam^(-(p-1)/(p+1)) (self-similar time)"),
    _p("beads", "all", "labels", "", "1-based labels of the beads to record, or 'all'"),
    _p("quantities", ["displacement", "velocity", "energy"], "names", "", "quantities to record"),
    _p("method", "RK45", "str", "", "integration method (see chainode.available_methods())"),
    _p("rtol", 1e-8, "float", "", "relative tolerance"),
    _p("atol", None, "float", "", "absolute tolerance (default: scaled to the scene)"),
    _p("energy_bound", 1e-3, "float", "", "relative energy change beyond which a result is flagged suspect"),
    _p("options", {}, "table", "", "method-specific options passed to chainode.solve"),
])

#: Parameters that go to :func:`chainode.solve`, whatever the builder.
SOLVER_KEYS = ("method", "rtol", "atol", "energy_bound", "options")

_CHAINS = ("container", "uniform")


def _check_value(where: str, par: Parameter, value: Any) -> Any:
    """Check the type of one parameter value (full checks happen when building)."""
    k = par.kind
    if value is None:
        if par.default is None:
            return None
        raise InputError(f"{where}: a value is needed (default {par.default!r})")
    if k == "float":
        if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
            raise InputError(f"{where}: expected a number{f' in {par.unit}' if par.unit else ''}, got {value!r}")
        return float(value)
    if k == "int":
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
            raise InputError(f"{where}: expected a whole number, got {value!r}")
        return int(value)
    if k == "bool":
        if not isinstance(value, (bool, np.bool_)):
            raise InputError(f"{where}: expected true or false, got {value!r}")
        return bool(value)
    if k == "str":
        if not isinstance(value, str):
            raise InputError(f"{where}: expected a string, got {value!r}")
        return value
    if k == "wall":
        if isinstance(value, str):
            if value not in ("none", "same", "rigid"):
                raise InputError(f"{where}: expected 'none', 'same', 'rigid' or a contact constant in N m-p, "
                                 f"got {value!r}")
            return value
        if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
            raise InputError(f"{where}: expected 'none', 'same', 'rigid' or a contact constant in N m-p, "
                             f"got {value!r}")
        return float(value)
    if k == "material":
        if isinstance(value, str):
            if value != "steel":
                raise InputError(f"{where}: the only named material is 'steel'; give others as a table "
                                 "{youngs_modulus, poisson_ratio, density}")
            return value
        if not isinstance(value, Mapping):
            raise InputError(f"{where}: expected 'steel' or a table {{youngs_modulus, poisson_ratio, density}}, "
                             f"got {value!r}")
        allowed = ("youngs_modulus", "poisson_ratio", "density", "name")
        for key in value:
            if key not in allowed:
                raise InputError(f"{where}.{key}: unknown material key; allowed: {list(allowed)}")
        return dict(value)
    if k == "labels":
        if isinstance(value, str):
            if value != "all":
                raise InputError(f"{where}: expected 'all' or a list of bead labels, got {value!r}")
            return value
        if not isinstance(value, (list, tuple)) or not all(
                isinstance(b, (int, np.integer)) and not isinstance(b, bool) for b in value):
            raise InputError(f"{where}: expected 'all' or a list of whole-number bead labels, got {value!r}")
        return [int(b) for b in value]
    if k == "names":
        if not isinstance(value, (list, tuple)) or not all(isinstance(q, str) for q in value):
            raise InputError(f"{where}: expected a list of names, got {value!r}")
        return list(value)
    if k == "law":
        from .contacts import law_from_spec

        law_from_spec(dict(value) if isinstance(value, Mapping) else value, where)   # checked here, built later
        return dict(value) if isinstance(value, Mapping) else value
    if k == "table":
        if not isinstance(value, Mapping):
            raise InputError(f"{where}: expected a table (a dict), got {value!r}")
        return dict(value)
    raise AssertionError(k)  # pragma: no cover


def _check_keys(where: str, values: Mapping, known: bool) -> dict:
    """Check the names and types of the parameters in ``values``."""
    out = {}
    for key, value in values.items():
        if not isinstance(key, str):
            raise InputError(f"{where}: parameter names must be strings, got {key!r}")
        name = f"{where}.{key}" if where else key
        if known:
            if key not in PARAMETERS:
                raise InputError(f"{name}: unknown parameter; known parameters: {', '.join(PARAMETERS)}")
            out[key] = _check_value(name, PARAMETERS[key], value)
        elif key in SOLVER_KEYS:
            out[key] = _check_value(name, PARAMETERS[key], value)
        else:
            out[key] = value
    return out


def resolve_params(params: Mapping) -> dict:
    """``params`` checked and completed with the defaults of :data:`PARAMETERS`.

    Raises
    ------
    InputError
        For an unknown key (named in the message), a value of the wrong type, a
        parameter that does not apply to the chosen ``chain``, or two parameters
        that say the same thing (``r_small`` and ``radius_ratio``; ``static_force``
        and ``l0``).
    """
    given = _check_keys("", params, known=True)
    chain = given.get("chain", PARAMETERS["chain"].default)
    if chain not in _CHAINS:
        raise InputError(f"chain: expected one of {list(_CHAINS)}, got {chain!r}")
    for key in given:
        ch = PARAMETERS[key].chains
        if ch and chain not in ch:
            raise InputError(f"{key}: applies only to chain = {' or '.join(map(repr, ch))}, not {chain!r}")
    if given.get("r_small") is not None and given.get("radius_ratio") is not None:
        raise InputError("radius_ratio: give r_small or radius_ratio, not both")
    if given.get("l0") is not None and given.get("static_force", 0.0) != 0.0:
        raise InputError("l0: give static_force or l0, not both")
    out = {k: (p.default if not isinstance(p.default, (list, dict)) else type(p.default)(p.default))
           for k, p in PARAMETERS.items() if not p.chains or chain in p.chains}
    out.update(given)
    return out


def _material(spec):
    from .materials import STEEL, Material

    return STEEL if spec == "steel" else Material(**spec)


def scene_from_params(params: Mapping):
    """Build the :class:`~chainode.Scene` that a sweep point describes.

    Parameters
    ----------
    params : mapping
        Parameters named in :data:`PARAMETERS` (others are an :class:`InputError`).
        Lengths in m, velocities in m s-1, times in s, forces in N. The solver
        settings (``method``, ``rtol``, ``atol``, ``options``) are checked here too but
        used by :func:`solver_settings`.

    Returns
    -------
    Scene

    Examples
    --------
    >>> from chainode.sweeps import scene_from_params
    >>> s = scene_from_params({"lam": 2.0, "n_middle": 10, "beads": [1, 60]})
    Traceback (most recent call last):
    ...
    chainode.errors.InputError: beads: label 60 is out of range; beads are numbered 1..50
    >>> s = scene_from_params({"lam": 2.0, "n_middle": 10, "beads": [1, 21]})
    >>> s.impact_velocity, s.chain.n_beads
    (0.4, 50)
    """
    from .chain import Chain
    from .scene import Scene

    q = resolve_params(params)
    mat = _material(q["material"])
    walls = {side: (None if q[side] == "none" else q[side]) for side in ("left_wall", "right_wall")}
    if q["chain"] == "container":
        r_small = q["r_small"]
        if r_small is None:
            r_small = 2e-3 if q["radius_ratio"] is None else q["radius_ratio"] * q["r_large"]
        layout = Chain.container(q["n_left"], q["n_middle"], q["n_right"], r_large=q["r_large"],
                                 r_small=r_small, material=mat)
        radii = layout.radius
    else:
        radii = Chain.uniform(q["n_beads"], radius=q["radius"], material=mat).radius
    chain = Chain.from_beads(radii, mat, p=q["p"], k=q["k"], static_force=q["static_force"], law=q["law"], **walls)
    if q["l0"] is not None:
        if chain.n_contacts == 0:
            raise InputError("l0: the chain has one bead and no contact to precompress")
        chain = chain.with_static_force(chain.static_force_for_overlap(q["l0"], contact=1))
    scale = _time_scale(q)
    beads = None if q["beads"] == "all" else q["beads"]
    t0 = q["t_start"]
    return Scene(chain, impact_velocity=q["lam"] * q["v0"], t_start=t0, t_end=t0 + (q["t_end"] - t0) * scale,
                 n_out=q["n_out"], beads=beads, quantities=tuple(q["quantities"]))


def _time_scale(q: Mapping) -> float:
    """``lam^(-(p-1)/(p+1))`` if ``scale_time``, else 1."""
    if not q.get("scale_time", False):
        return 1.0
    lam, p = q["lam"], q["p"]
    if not lam > 0:
        raise InputError(f"lam: must be > 0 when scale_time is true, got {lam!r}")
    return lam ** (-(p - 1.0) / (p + 1.0))


def solver_settings(params: Mapping) -> dict:
    """The keyword arguments of :func:`chainode.solve` that a point gives.

    Examples
    --------
    >>> from chainode.sweeps import solver_settings
    >>> solver_settings({"lam": 2.0, "rtol": 1e-6})
    {'method': 'RK45', 'rtol': 1e-06, 'atol': None, 'energy_bound': 0.001}
    """
    out = {k: params.get(k, PARAMETERS[k].default) for k in SOLVER_KEYS}
    out.update(dict(out.pop("options") or {}))
    return out


# --------------------------------------------------------------------------- the sweep
def _axis(name: str, spec: Any) -> tuple:
    """One grid axis: a list of values or a table {start, stop, num, spacing}."""
    if isinstance(spec, Mapping):
        allowed = ("start", "stop", "num", "spacing")
        for key in spec:
            if key not in allowed:
                raise InputError(f"{name}.{key}: unknown key of a grid range; allowed: {list(allowed)}")
        for key in ("start", "stop", "num"):
            if key not in spec:
                raise InputError(f"{name}: a grid range needs start, stop and num; {key} is missing")
        num = spec["num"]
        if isinstance(num, bool) or not isinstance(num, (int, np.integer)) or num < 1:
            raise InputError(f"{name}.num: expected a whole number >= 1, got {num!r}")
        spacing = spec.get("spacing", "linear")
        start, stop = (_check_value(f"{name}.{k}", Parameter(k, 0.0, "float", "", ""), spec[k])
                       for k in ("start", "stop"))
        if spacing == "linear":
            values = np.linspace(start, stop, int(num))
        elif spacing == "log":
            if not (start > 0 and stop > 0):
                raise InputError(f"{name}: a log range needs start, stop > 0, got {start!r}, {stop!r}")
            values = np.geomspace(start, stop, int(num))
        else:
            raise InputError(f"{name}.spacing: expected 'linear' or 'log', got {spacing!r}")
        return tuple(float(v) for v in values)
    if isinstance(spec, (str, bytes)) or not isinstance(spec, Iterable):
        raise InputError(f"{name}: expected a list of values or a table {{start, stop, num, spacing}}, "
                         f"got {spec!r}")
    values = tuple(v.item() if isinstance(v, np.generic) else v for v in spec)
    if not values:
        raise InputError(f"{name}: give at least one value")
    return values


@dataclass(frozen=True)
class SweepSpec:
    """What a sweep computes: fixed parameters, swept ones, and the block size.

    Parameters
    ----------
    base : mapping
        Parameters shared by every point (see :data:`PARAMETERS`).
    grid : mapping of str to list or range table
        Swept parameters: every combination of their values is a point (the last axis
        varies fastest). A value list, or a table ``{start, stop, num, spacing}`` with
        ``spacing`` ``'linear'`` (default) or ``'log'``.
    points : sequence of mappings
        An explicit list of points (parameter overrides); with a grid too, each entry
        is combined with every grid combination.
    block_size : int
        Points per block (per task and per output file). Default 16.
    builder : str, optional
        ``'module:function'`` building a :class:`~chainode.Scene` from a point's
        parameters; default :func:`scene_from_params`. A custom builder receives
        every parameter; only the solver keys (:data:`SOLVER_KEYS`) are checked here.
    title : str
        A title for the output files.
    """

    base: Mapping = field(default_factory=dict)
    grid: Mapping = field(default_factory=dict)
    points: Sequence[Mapping] = ()
    block_size: int = DEFAULT_BLOCK_SIZE
    builder: str | None = None
    title: str = "chainode parameter sweep"

    def __post_init__(self) -> None:
        if self.builder is not None:
            from .builders import check_builder

            check_builder(self.builder)
        known = self.builder is None
        if not isinstance(self.base, Mapping):
            raise InputError(f"base: expected a table of parameters, got {self.base!r}")
        base = _check_keys("base", self.base, known)
        if not isinstance(self.grid, Mapping):
            raise InputError(f"grid: expected a table of swept parameters, got {self.grid!r}")
        grid = {}
        for key, axis in self.grid.items():
            name = f"grid.{key}"
            if known and key not in PARAMETERS:
                raise InputError(f"{name}: unknown parameter; known parameters: {', '.join(PARAMETERS)}")
            values = _axis(name, axis)
            if known or key in SOLVER_KEYS:
                par = PARAMETERS[key]
                if not par.sweepable:
                    raise InputError(f"{name}: {key} takes a {par.kind} and cannot be swept; set it in base "
                                     "or use an explicit list of points")
                values = tuple(_check_value(name, par, v) for v in values)
            grid[key] = values
        if isinstance(self.points, (str, bytes, Mapping)) or not isinstance(self.points, Iterable):
            raise InputError(f"points: expected a list of tables, got {self.points!r}")
        points = []
        for i, pt in enumerate(self.points):
            if not isinstance(pt, Mapping):
                raise InputError(f"points[{i}]: expected a table of parameters, got {pt!r}")
            pt = _check_keys(f"points[{i}]", pt, known)
            for key in pt:
                if key in grid:
                    raise InputError(f"points[{i}].{key}: also swept in grid; sweep a parameter in one place")
            points.append(pt)
        bs = self.block_size
        if isinstance(bs, bool) or not isinstance(bs, (int, np.integer)) or bs < 1:
            raise InputError(f"block_size: expected a whole number >= 1, got {bs!r}")
        if not isinstance(self.title, str):
            raise InputError(f"title: expected a string, got {self.title!r}")
        object.__setattr__(self, "base", base)
        object.__setattr__(self, "grid", grid)
        object.__setattr__(self, "points", tuple(points))
        object.__setattr__(self, "block_size", int(bs))
        if known:  # the merged parameters of the first point must make sense together
            for i in range(min(self.n_points, 1)):
                resolve_params(self.point_params(i))

    # ------------------------------------------------------------ derived
    @property
    def swept(self) -> tuple[str, ...]:
        """Names of the parameters that vary from point to point (explicit list first)."""
        keys: dict[str, None] = {}
        for pt in self.points:
            keys.update(dict.fromkeys(pt))
        keys.update(dict.fromkeys(self.grid))
        return tuple(keys)

    @property
    def n_points(self) -> int:
        n = len(self.points) if self.points else 1
        for values in self.grid.values():
            n *= len(values)
        return n

    @property
    def n_blocks(self) -> int:
        return -(-self.n_points // self.block_size)

    def block_points(self, block: int) -> range:
        """Indices of the points of block ``block``."""
        return range(block * self.block_size, min(self.n_points, (block + 1) * self.block_size))

    def overrides(self, index: int) -> dict:
        """The parameters that point ``index`` sets on top of ``base``."""
        if not 0 <= index < self.n_points:
            raise InputError(f"index: expected a point index in 0..{self.n_points - 1}, got {index!r}")
        sizes = [len(v) for v in self.grid.values()]
        n_grid = math.prod(sizes)
        out = dict(self.points[index // n_grid]) if self.points else {}
        rest = index % n_grid
        for (key, values), size, stride in zip(self.grid.items(), sizes, _strides(sizes)):
            out[key] = values[(rest // stride) % size]
        return out

    def point_params(self, index: int) -> dict:
        """All the parameters of point ``index``: ``base`` updated by its overrides."""
        return {**self.base, **self.overrides(index)}

    def coordinate_values(self, key: str, indices: Iterable[int]) -> list:
        """The values of parameter ``key`` at the given points (defaults filled in)."""
        default = PARAMETERS[key].default if key in PARAMETERS else None
        return [self.point_params(i).get(key, default) for i in indices]

    # ------------------------------------------------------------ (de)serialisation
    def to_dict(self) -> dict:
        """A JSON-ready description (grid ranges expanded to lists)."""
        return {"base": dict(self.base), "grid": {k: list(v) for k, v in self.grid.items()},
                "points": [dict(p) for p in self.points], "block_size": self.block_size,
                "builder": self.builder, "title": self.title}

    @classmethod
    def from_dict(cls, d: Mapping) -> "SweepSpec":
        """Inverse of :meth:`to_dict`; also reads a parsed TOML configuration.

        Top-level keys: ``sweep`` (a table with ``block_size``, ``builder``, ``title``),
        ``base``, ``grid``, ``points``; or those of :meth:`to_dict`. Unknown keys are
        an :class:`InputError` naming them.
        """
        if not isinstance(d, Mapping):
            raise InputError(f"config: expected a table, got {d!r}")
        top = ("sweep", "base", "grid", "points", "block_size", "builder", "title")
        for key in d:
            if key not in top:
                raise InputError(f"{key}: unknown top-level key of a sweep configuration; allowed: "
                                 f"{list(top[:4])}")
        settings = dict(d.get("sweep", {}))
        for key in settings:
            if key not in ("block_size", "builder", "title"):
                raise InputError(f"sweep.{key}: unknown key; allowed: ['block_size', 'builder', 'title']")
        for key in ("block_size", "builder", "title"):
            if key in d:
                settings[key] = d[key]
        return cls(base=d.get("base", {}), grid=d.get("grid", {}), points=d.get("points", ()), **settings)


def _strides(sizes: Sequence[int]) -> list[int]:
    out, s = [], 1
    for size in reversed(sizes):
        out.append(s)
        s *= size
    return out[::-1]


def load_sweep_config(path: str | os.PathLike) -> SweepSpec:
    """Read a sweep configuration from a TOML file (see ``docs/sweep.rst``).

    Raises
    ------
    InputError
        If the file is missing, not valid TOML, or has an unknown key (named).
    """
    if not isinstance(path, (str, os.PathLike)):
        raise InputError(f"path: expected the path of a TOML file, got {type(path).__name__}")
    p = Path(path)
    try:
        with open(p, "rb") as f:
            data = tomllib.load(f)
    except FileNotFoundError:
        raise InputError(f"config: no such file {str(p)!r}") from None
    except tomllib.TOMLDecodeError as e:
        raise InputError(f"config: {p.name} is not valid TOML: {e}") from None
    return SweepSpec.from_dict(data)


# --------------------------------------------------------------------------- workers
_WARM: set[str] = set()


def _warm_up(method: str) -> None:
    """Solve a two-bead scene once per process and method (loads the compiled code)."""
    if method.lower() in _WARM:
        return
    from .chain import Chain
    from .scene import Scene
    from .solvers import solve

    scene = Scene(Chain.uniform(2, radius=1e-3), impact_velocity=0.1, t_end=2e-6, n_out=3)
    try:
        solve(scene, method=method, rtol=1e-6, raise_on_failure=False, energy_bound=None)
    except ChainodeError:
        pass  # an unknown method fails again, and is recorded, at the point itself
    _WARM.add(method.lower())


def _warm_up_all(methods: Sequence[str]) -> None:
    for method in methods:
        _warm_up(method)


@dataclass(frozen=True)
class _Layout:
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
_BEAD_KEYS = frozenset({"chain", "n_left", "n_middle", "n_right", "r_large", "r_small", "radius_ratio", "n_beads",
                        "radius", "material"})


def _load_builder(ref: str | None) -> Callable:
    from .builders import load_builder

    return scene_from_params if ref is None else load_builder(ref)


def _scale_of(builder: str | None, params: Mapping) -> float:
    return _time_scale(resolve_params(params)) if builder is None else 1.0


def _reference_times(scene, scale: float) -> np.ndarray:
    """The scene's output times on the λ = 1 clock: ``t0 + (t − t0) / scale``."""
    t0 = scene.t_start
    return t0 + (np.asarray(scene.times) - t0) / scale


def _check_layout(scene, layout: _Layout, scale: float) -> None:
    tau = _reference_times(scene, scale)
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
        "radius": ch.radius[idx], "mass": ch.mass[idx], "impact_velocity": float(scene.impact_velocity),
        "stats": {"method": s.method, "backend": s.backend, "nrhs": s.nrhs, "njac": s.njac, "nsteps": s.nsteps,
                  "nreject": s.nreject, "wall_time": s.wall_time, "success": bool(s.success),
                  "suspect": bool(getattr(s, "suspect", False)), "status": int(s.status),
                  "t_reached": float(s.t_reached), "message": str(s.message),
                  "energy_error": float(traj.energy_error),
                  "solver_extra": json_text(s.extra)},
    }


def _failed_point(layout: _Layout, method: str, error: BaseException) -> dict:
    """The record of a point whose scene could not be built or whose solve raised."""
    nt, nb, nc = layout.times.size, layout.bead.size, layout.contact.size
    q = set(layout.quantities)
    shape = {"displacement": (nt, nb), "velocity": (nt, nb), "force": (nt, nc), "overlap": (nt, nc)}
    out = {name: (np.full(sh, np.nan) if name in q else None) for name, sh in shape.items()}
    out.update(energy=np.full(nt, np.nan), time_phys=np.full(nt, np.nan), radius=np.full(nb, np.nan),
               mass=np.full(nb, np.nan), impact_velocity=float("nan"))
    out["stats"] = {"method": method, "backend": "none", "nrhs": 0, "njac": 0, "nsteps": None, "nreject": None,
                    "wall_time": 0.0, "success": False, "suspect": False, "status": STATUS_EXCEPTION,
                    "t_reached": float("nan"), "message": f"{type(error).__name__}: {error}",
                    "energy_error": float("nan"), "solver_extra": "{}"}
    return out


def _solve_point(builder: str | None, params: Mapping, layout: _Layout) -> dict:
    """Build and solve one point; never raises for a bad point (it is recorded)."""
    from .solvers import solve
    from .solvers.api import SuspectResultWarning

    settings = solver_settings(params)
    try:
        scene = _load_builder(builder)(params)
        _check_layout(scene, layout, _scale_of(builder, params))
        with warnings.catch_warnings():  # recorded as the point's 'suspect' flag instead
            warnings.simplefilter("ignore", SuspectResultWarning)
            traj = solve(scene, raise_on_failure=False, **settings)
    except Exception as e:  # noqa: BLE001 - any failure of one point is recorded, not raised
        return _failed_point(layout, str(settings["method"]), e)
    return _record(traj, scene)


def _run_block(builder: str | None, items: list[tuple[int, dict]], layout: _Layout) -> list[dict]:
    """The task a worker runs: solve the points of one block, in order."""
    for method in dict.fromkeys(str(solver_settings(p)["method"]) for _, p in items):
        _warm_up(method)
    return [_solve_point(builder, params, layout) for _, params in items]


# --------------------------------------------------------------------------- blocks on disk
#: Per-point statistics: (dtype, value for "not reported").
_STATS = {
    "nrhs": ("int64", -1), "njac": ("int64", -1), "nsteps": ("int64", -1), "nreject": ("int64", -1),
    "wall_time": ("float64", None), "success": ("int8", None), "suspect": ("int8", None),
    "status": ("int32", None), "message": ("object", None), "t_reached": ("float64", None),
    "energy_error": ("float64", None), "solver_extra": ("object", None),
}

_BULK = {
    "displacement": ("time", "bead"), "velocity": ("time", "bead"),
    "force": ("time", "contact"), "overlap": ("time", "contact"), "energy": ("time",),
}


def _coord_array(key: str, values: list) -> np.ndarray:
    """A swept parameter's values as one array (numbers, strings, booleans, or JSON text)."""
    if any(isinstance(v, (list, tuple, dict)) for v in values):  # tables and lists of explicit points
        return np.array([json_text(v) for v in values], dtype=object)
    if all(isinstance(v, (bool, np.bool_)) for v in values):
        return np.array(values, dtype=np.int8)
    if all(isinstance(v, str) for v in values):
        return np.array(values, dtype=object)
    if all(v is None or (isinstance(v, (int, float, np.number)) and not isinstance(v, bool)) for v in values):
        if all(isinstance(v, (int, np.integer)) for v in values):
            return np.array(values, dtype=np.int64)
        return np.array([np.nan if v is None else float(v) for v in values])
    return np.array([json_text(v) for v in values], dtype=object)


def _attrs(name: str) -> dict:
    from .dataset import VARIABLE_ATTRS

    a = dict(VARIABLE_ATTRS.get(name, {"long_name": name}))
    if name in ("success", "suspect"):
        a["flag_values"] = np.array([0, 1], dtype=np.int8)
        a["flag_meanings"] = "failed succeeded" if name == "success" else "plausible suspect"
    if name == "status":
        a["long_name"] += f"; {STATUS_EXCEPTION}: the point raised (see message)"
    if name == "message":
        a["long_name"] = "the solver's message, or the error of a point that raised"
    return a


def _sweep_coordinates(spec: SweepSpec) -> dict[str, np.ndarray]:
    """Every swept parameter's values at every point, one dtype per parameter for the whole sweep."""
    return {key: _coord_array(key, spec.coordinate_values(key, range(spec.n_points))) for key in spec.swept}


def _block_dataset(spec: SweepSpec, block: int, layout: _Layout, results: list[dict],
                   swept: dict[str, np.ndarray]):
    """One block of points as a Dataset with dims (point, time, bead[, contact])."""
    import xarray as xr

    idx = list(spec.block_points(block))
    time_attrs = dict(_attrs("time"))
    if layout.mapping == "scaled":
        time_attrs["long_name"] = "time of the lam = 1 clock: t0 + (t - t0) lam^((p-1)/(p+1))"
    coords: dict[str, Any] = {
        "point": ("point", np.array(idx, dtype=np.int64), {"long_name": "index of the sweep point", "units": "1"}),
        "time": ("time", layout.times, time_attrs),
        "bead": ("bead", layout.bead, _attrs("bead")),
        "time_phys": (("point", "time"), np.stack([r["time_phys"] for r in results]), _attrs("time_phys")),
    }
    if "force" in layout.quantities or "overlap" in layout.quantities:
        coords["contact"] = ("contact", layout.contact, _attrs("contact"))
    for key in spec.swept:
        par = PARAMETERS.get(key) if spec.builder is None or key in SOLVER_KEYS else None
        attrs = {"long_name": f"swept parameter {key}" + (f": {par.description}" if par else "")}
        values = swept[key][idx[0]:idx[-1] + 1]
        if values.dtype.kind in "iuf":
            attrs["units"] = (par.unit if par is not None and par.unit else "1")
        coords[key] = ("point", values, attrs)
    data: dict[str, Any] = {}
    for name, dims in _BULK.items():
        if results[0][name] is not None:
            data[name] = (("point",) + dims, np.stack([r[name] for r in results]), _attrs(name))
    for name in ("radius", "mass"):
        if getattr(layout, name) is not None:       # the same beads at every point: one row, on bead
            coords[name] = ("bead", getattr(layout, name), _attrs(name))
        else:
            data[name] = (("point", "bead"), np.stack([r[name] for r in results]), _attrs(name))
    data["impact_velocity"] = ("point", np.array([r["impact_velocity"] for r in results]),
                               _attrs("impact_velocity"))
    data["solver_method"] = ("point", np.array([r["stats"]["method"] for r in results], dtype=object),
                             {"long_name": "integration method"})
    for name, (dtype, missing) in _STATS.items():
        vals = [r["stats"][name] for r in results]
        if missing is not None:
            vals = [missing if v is None else v for v in vals]
        data[name] = ("point", np.array(vals, dtype=dtype), _attrs(name))
    ds = xr.Dataset(data, coords=coords)
    ds.attrs = {
        **global_attrs(
            title=spec.title,
            source=f"chainode {provenance()['chainode_version']} parameter sweep",
            history=f"written by chainode.sweep ({spec.n_points} points in {spec.n_blocks} blocks)",
            references="Coste, Falcon & Fauve, Phys. Rev. E 56, 6104 (1997)",
            comment=("one block of a chainode parameter sweep; open the directory with chainode.open_sweep. "
                     "SI units; time is simulation time. A point that failed is NaN past t_reached, "
                     "success = 0, with its message.")),
        "sweep_format": SWEEP_FORMAT,
        "time_mapping": layout.mapping,
        "quantities": " ".join(q for q in _BULK if q in data),
        "n_blocks": spec.n_blocks,
        "n_points": spec.n_points,
        "swept": " ".join(spec.swept),
        "sweep_json": json.dumps(spec.to_dict(), sort_keys=True),
    }
    return ds


def _write_block(ds, path: Path) -> None:
    """Write ``ds`` to ``path`` atomically with the package's netCDF encoding."""
    write_netcdf(ds, path)


def _read_block(path: Path):
    return read_netcdf(path, remedy="delete it and run the sweep again to recompute that block")

# --------------------------------------------------------------------------- executors
def _cpu_count() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not on Linux
        return os.cpu_count() or 1


class _InlineExecutor(Executor):
    """Runs each task in the calling process when it is submitted (one worker)."""

    def submit(self, fn, /, *args, **kwargs):
        f: Future = Future()
        try:
            f.set_result(fn(*args, **kwargs))
        except BaseException as e:  # noqa: BLE001 - handed to the caller through the future
            f.set_exception(e)
        return f


@contextmanager
def _dask_executor(scheduler: str | None, local: bool, workers: int | None):
    try:
        from distributed import Client, LocalCluster
    except ImportError:
        raise InputError("scheduler: dask.distributed is not installed; "
                         "pip install 'chainode[dask]'") from None
    with ExitStack() as stack:
        if local:
            n = workers or _cpu_count()
            # Every listening socket on the loopback interface: the scheduler, the workers and the
            # scheduler's small HTTP server (no dashboard; any free port).
            cluster = stack.enter_context(LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                                                       host="127.0.0.1", dashboard_address="127.0.0.1:0",
                                                       scheduler_kwargs={"dashboard": False}))
            client = stack.enter_context(Client(cluster))
        else:
            client = stack.enter_context(Client(scheduler))
            n = workers or _dask_threads(client)
        yield client.get_executor(), n


def _is_dask_client(obj: Any) -> bool:
    """True for a ``distributed.Client`` (checked without importing dask)."""
    if "distributed" not in sys.modules:
        return False
    from distributed import Client

    return isinstance(obj, Client)


def _active_dask_client() -> Any:
    """The ``distributed.Client`` made current in this process, if any (dask itself is not imported)."""
    if "distributed" not in sys.modules:
        return None
    from distributed import default_client

    try:
        client = default_client()
    except ValueError:                       # no client
        return None
    return None if getattr(client, "status", "running") in ("closed", "closing") else client


def _dask_threads(client: Any) -> int:
    workers = client.scheduler_info().get("workers", {}).values()
    return max(1, sum(w.get("nthreads", 1) for w in workers))


@contextmanager
def _executor(executor: Executor | None, workers: int | None, scheduler: str | None, local_dask: bool):
    """Yield ``(executor, n_workers)``; shut down what this function started."""
    given = sum([executor is not None, scheduler is not None, bool(local_dask)])
    if given > 1:
        raise InputError("executor: give at most one of executor, scheduler and local_dask")
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int) or workers < 1):
        raise InputError(f"workers: expected a whole number >= 1, got {workers!r}")
    if executor is not None:
        if _is_dask_client(executor):
            yield executor.get_executor(), workers or _dask_threads(executor)
            return
        if not isinstance(executor, Executor):
            raise InputError(f"executor: expected a concurrent.futures.Executor or a dask.distributed Client, "
                             f"got {executor!r}")
        yield executor, workers or getattr(executor, "_max_workers", None) or _cpu_count()
        return
    if not given and workers is None and (client := _active_dask_client()) is not None:
        yield client.get_executor(), _dask_threads(client)
        return
    if scheduler is not None or local_dask:
        with _dask_executor(scheduler, bool(local_dask), workers) as out:
            yield out
        return
    n = workers or _cpu_count()
    if n == 1:
        yield _InlineExecutor(), 1
        return
    pool = ProcessPoolExecutor(max_workers=n)
    try:
        yield pool, n
    finally:
        pool.shutdown(wait=True, cancel_futures=True)


# --------------------------------------------------------------------------- running
@dataclass(frozen=True)
class SweepResult:
    """What one call of :func:`sweep` did.

    Attributes
    ----------
    path : Path
        The sweep directory.
    n_points, n_blocks : int
        Size of the whole sweep.
    computed : int
        Points computed by this call.
    resumed : int
        Points found already written (skipped).
    failed : int
        Points of this call that failed (recorded with ``success = 0``).
    complete : bool
        Every block is written.
    elapsed : float
        Wall time of this call, in s.
    """

    path: Path
    n_points: int
    n_blocks: int
    computed: int
    resumed: int
    failed: int
    complete: bool
    elapsed: float


def _coerce_spec(config) -> SweepSpec:
    if isinstance(config, SweepSpec):
        return config
    if isinstance(config, (str, os.PathLike)):
        return load_sweep_config(config)
    if isinstance(config, Mapping):
        return SweepSpec.from_dict(config)
    raise InputError(f"config: expected a SweepSpec, a mapping or a TOML file path, got {config!r}")


def _prepare_dir(spec: SweepSpec, out: Path) -> None:
    """Create ``out`` and write the resolved configuration, or check it is the same sweep."""
    out.mkdir(parents=True, exist_ok=True)
    cfg_path = out / CONFIG_FILE
    resolved = {"format": SWEEP_FORMAT, "n_points": spec.n_points, "n_blocks": spec.n_blocks,
                "swept": list(spec.swept), "spec": spec.to_dict()}
    if spec.builder is None:
        resolved["defaults"] = {k: p.default for k, p in PARAMETERS.items()}
    if cfg_path.exists():
        try:
            old = json.loads(cfg_path.read_text())
        except (OSError, json.JSONDecodeError) as e:
            raise DataError(f"out: {cfg_path} is unreadable ({e}); use a new directory") from None
        old.pop("chainode_version", None)
        if old != json.loads(json.dumps(resolved)):
            raise InputError(f"out: {out} holds a different sweep (its {CONFIG_FILE} differs from this "
                             "configuration); use a new directory to run this one")
        return
    resolved["chainode_version"] = provenance()["chainode_version"]
    write_json(cfg_path, resolved)


def _template_layout(spec: SweepSpec) -> _Layout:
    """The recorded layout, from the first point whose scene builds."""
    build = _load_builder(spec.builder)
    first_error = None
    for i in range(spec.n_points):
        params = spec.point_params(i)
        try:
            scene = build(params)
            scale = _scale_of(spec.builder, params)
        except ChainodeError as e:
            first_error = first_error or e
            continue
        scaled = spec.builder is None and any(resolve_params(spec.point_params(j))["scale_time"]
                                               for j in range(spec.n_points))
        contact = scene.bead_index[scene.bead_index < scene.model_chain.n_contacts] + scene.label_offset
        shared = spec.builder is None and not (set(spec.swept) & _BEAD_KEYS)
        ch, idx = scene.model_chain, scene.bead_index
        return _Layout(times=_reference_times(scene, scale), t_start=float(scene.t_start),
                       bead=np.asarray(scene.bead_labels), contact=np.asarray(contact),
                       quantities=tuple(scene.quantities), mapping="scaled" if scaled else "physical",
                       radius=np.asarray(ch.radius[idx]) if shared else None,
                       mass=np.asarray(ch.mass[idx]) if shared else None)
    raise InputError(f"config: no point of the sweep builds a scene; the first error was: {first_error}")


def sweep(config: SweepSpec | Mapping | str | os.PathLike, out: str | os.PathLike, *,
          workers: int | None = None, executor: Executor | None = None, scheduler: str | None = None,
          local_dask: bool = False, progress: bool | None = None, max_blocks: int | None = None,
          on_block: Callable[[int], None] | None = None) -> SweepResult:
    """Run (or resume) a parameter sweep into the directory ``out``.

    Parameters
    ----------
    config : SweepSpec, mapping or path
        The sweep: a :class:`SweepSpec`, its dictionary form, or a TOML file.
    out : path
        Output directory: ``sweep.json`` (the resolved configuration) and one netCDF
        file per block. Finished blocks already there are kept and not recomputed; a
        directory holding another sweep is an :class:`InputError`.
    workers : int, optional
        Worker processes (default: one per core). ``1`` without an executor or
        scheduler runs in this process.
    executor : concurrent.futures.Executor or distributed.Client, optional
        Run the blocks on it (it is not shut down here); a ``dask.distributed``
        ``Client`` runs them on its cluster. Default: the active ``Client`` if one was
        created in this process (and ``scheduler``, ``local_dask`` and ``workers`` are
        not given), otherwise a process pool.
    scheduler : str, optional
        Address of a ``dask.distributed`` scheduler (``'tcp://host:8786'``).
    local_dask : bool
        Start a local Dask cluster (``workers`` processes on 127.0.0.1) for this sweep.
    progress : bool, optional
        ``None`` (default): a bar when standard error is a terminal, else progress lines
        through :mod:`logging` (logger ``chainode.progress``, shown when logging is
        configured); ``True``: a bar on a terminal, else progress lines (on standard
        error if logging is not configured); ``False``: none.
    max_blocks : int, optional
        Compute at most this many blocks, then return; the rest waits for a later call.
    on_block : callable, optional
        Called with each block index after that block is written.

    Returns
    -------
    SweepResult

    Examples
    --------
    >>> import tempfile, pathlib, shutil
    >>> import chainode as cn
    >>> folder = pathlib.Path(tempfile.mkdtemp())
    >>> spec = cn.SweepSpec(base={"chain": "uniform", "n_beads": 4, "t_end": 4e-5, "n_out": 5,
    ...                           "method": "DOP853", "rtol": 1e-8},
    ...                     grid={"lam": [1.0, 2.0, 4.0]}, block_size=2)
    >>> r = cn.sweep(spec, folder / "lam", workers=1, progress=False)     # in this process
    >>> r.n_points, r.n_blocks, r.computed, r.failed, r.complete
    (3, 2, 3, 0, True)
    >>> cn.sweep(spec, folder / "lam", workers=1, progress=False).resumed   # nothing left to do
    3
    >>> ds = cn.open_sweep(folder / "lam")
    >>> dict(ds.sizes), ds.lam.values.tolist()
    ({'point': 3, 'time': 5, 'bead': 4}, [1.0, 2.0, 4.0])
    >>> shutil.rmtree(folder)
    """
    t0 = time.perf_counter()
    spec = _coerce_spec(config)
    if max_blocks is not None and (isinstance(max_blocks, bool) or not isinstance(max_blocks, int)
                                   or max_blocks < 0):
        raise InputError(f"max_blocks: expected a whole number >= 0 or None, got {max_blocks!r}")
    out = Path(out)
    _prepare_dir(spec, out)
    for stale in out.glob("block_*.nc.*.tmp"):  # left by an interrupted write
        stale.unlink(missing_ok=True)
    done = {b for b in range(spec.n_blocks) if (out / BLOCK_PATTERN.format(b)).exists()}
    todo = [b for b in range(spec.n_blocks) if b not in done]
    if max_blocks is not None:
        todo = todo[:max_blocks]
    resumed = sum(len(spec.block_points(b)) for b in done)
    computed = failed = 0
    if todo:
        layout = _template_layout(spec)
        swept = _sweep_coordinates(spec)
        methods = sorted({str(solver_settings(spec.point_params(i))["method"])
                          for b in todo for i in spec.block_points(b)})
        with _executor(executor, workers, scheduler, local_dask) as (ex, n_workers), ExitStack() as stack:
            # Start the workers and load the compiled code in them before anything else runs here
            # (a fork-based pool forks every worker on its first task, before the progress bar's thread).
            for fut in [ex.submit(_warm_up_all, methods) for _ in range(n_workers)]:
                fut.result()
            bar = stack.enter_context(progress_bar(spec.n_points, initial=resumed, unit="point", desc="sweep",
                                                   progress=progress))
            window = max(2 * n_workers, 2)
            queue = list(reversed(todo))
            running: dict[Future, int] = {}
            try:
                while queue or running:
                    while queue and len(running) < window:
                        b = queue.pop()
                        items = [(i, spec.point_params(i)) for i in spec.block_points(b)]
                        running[ex.submit(_run_block, spec.builder, items, layout)] = b
                    finished, _ = wait(list(running), return_when=FIRST_COMPLETED)
                    for fut in sorted(finished, key=running.__getitem__):
                        b = running.pop(fut)
                        results = fut.result()
                        ds = _block_dataset(spec, b, layout, results, swept)
                        _write_block(ds, out / BLOCK_PATTERN.format(b))
                        computed += len(results)
                        failed += sum(not r["stats"]["success"] for r in results)
                        bar.update(len(results))
                        if on_block is not None:
                            on_block(b)
            finally:
                for fut in running:
                    fut.cancel()
        done.update(todo)
    return SweepResult(path=out, n_points=spec.n_points, n_blocks=spec.n_blocks, computed=computed,
                       resumed=resumed, failed=failed, complete=len(done) == spec.n_blocks,
                       elapsed=time.perf_counter() - t0)


def open_sweep(path: str | os.PathLike, *, partial: bool = False,
               chunks: int | str | Mapping[str, int] | None = None) -> xr.Dataset:
    """Open a sweep directory as one :class:`xarray.Dataset` along ``point``.

    Parameters
    ----------
    path : path
        A directory written by :func:`sweep`.
    partial : bool
        Open whatever blocks are finished; by default a missing block is a
        :class:`~chainode.DataError`.
    chunks : int, str or dict, optional
        Open lazily with Dask (``pip install "chainode[dask]"``): each block file is read
        only when a value is needed, in these chunks (``{}``: the files' own chunks, one
        point each; ``"auto"``, ``{"point": 64}`` as in :func:`xarray.open_mfdataset`).
        Default: everything is loaded into memory.

    Returns
    -------
    xarray.Dataset
        Dims ``point``, ``time``, ``bead`` (and ``contact``); the swept parameters are
        coordinates along ``point``; per-point statistics (``success``, ``message``,
        ``nrhs``, ...) are variables along it. ``radius`` and ``mass`` are on ``bead``
        alone when every point has the same beads, on ``(point, bead)`` otherwise.
        :func:`unstack_grid` turns a grid sweep's ``point`` into its parameter dims.

    Notes
    -----
    ``xarray.open_mfdataset(DIR + "/block_*.nc", combine="nested", concat_dim="point")``
    also reads a sweep folder: the blocks have one schema and identical global
    attributes (which block a file is, its name and its ``point`` values say), and the
    per-bead data are coordinates that it does not repeat along ``point``.

    Examples
    --------
    See :func:`sweep`.
    """
    import xarray as xr

    p = Path(path)
    cfg_path = p / CONFIG_FILE
    if not cfg_path.is_file():
        raise DataError(f"path: {str(p)!r} is not a sweep directory (no {CONFIG_FILE})")
    try:
        cfg = json.loads(cfg_path.read_text())
    except (OSError, json.JSONDecodeError) as e:
        raise DataError(f"path: {cfg_path} is unreadable: {e}") from None
    if cfg.get("format") != SWEEP_FORMAT:
        raise DataError(f"path: {cfg_path} has format {cfg.get('format')!r}, expected {SWEEP_FORMAT!r}")
    n_blocks = int(cfg["n_blocks"])
    files = [p / BLOCK_PATTERN.format(b) for b in range(n_blocks)]
    present = [f for f in files if f.exists()]
    missing = [b for b, f in enumerate(files) if not f.exists()]
    if missing and not partial:
        shown = ", ".join(map(str, missing[:10])) + (" ..." if len(missing) > 10 else "")
        raise DataError(f"path: the sweep is incomplete: {len(missing)} of {n_blocks} blocks missing "
                        f"(blocks {shown}); run the sweep again to finish it, or pass partial=True")
    if not present:
        raise DataError(f"path: no block of the sweep in {str(p)!r} is finished yet")
    if chunks is not None:
        def _chunk_ok(v: Any) -> bool:
            return v == "auto" or (isinstance(v, (int, np.integer)) and not isinstance(v, bool) and (v > 0 or v == -1))

        if not (_chunk_ok(chunks) or (isinstance(chunks, Mapping) and all(
                isinstance(k, str) and _chunk_ok(v) for k, v in chunks.items()))):
            raise InputError(f"chunks: expected {{}}, 'auto', a chunk length, or {{dim: length}} (a whole number "
                             f"> 0, -1 for the whole dim, or 'auto'), got {chunks!r}")
        try:
            ds = xr.open_mfdataset(present, combine="nested", concat_dim="point", data_vars="minimal",
                                   coords="minimal", compat="override", join="exact", combine_attrs="drop_conflicts",
                                   chunks=chunks, engine="netcdf4", decode_times=False, decode_timedelta=False)
        except ImportError:
            raise InputError('chunks: opening lazily needs dask; pip install "chainode[dask]"') from None
        except (ValueError, TypeError) as e:
            raise InputError(f"chunks: {chunks!r} cannot chunk the sweep ({e})") from None
    else:
        ds = xr.concat([_read_block(f) for f in present], dim="point", data_vars="minimal", coords="minimal",
                       compat="equals", join="exact", combine_attrs="drop_conflicts")
    for key in ("block", "history"):
        ds.attrs.pop(key, None)
    ds.attrs["n_blocks_present"] = len(present)
    return ds


def unstack_grid(ds: xr.Dataset) -> xr.Dataset:
    """A grid sweep with its swept parameters as dims: ``point`` becomes ``(lam, rtol, ...)``.

    Parameters
    ----------
    ds : xarray.Dataset
        A sweep opened with :func:`open_sweep` (lazily or not).

    Returns
    -------
    xarray.Dataset
        Every variable along ``point`` along the swept parameters instead, in the order of
        the sweep's ``swept`` attribute, ahead of the other dims: ``displacement`` on
        ``(lam, rtol, time, bead)`` for a grid over ``lam`` and ``rtol``. Points a partial
        sweep lacks are NaN.

    Raises
    ------
    InputError
        If ``ds`` is not a sweep, nothing was swept, or two points share the values of
        every swept parameter (an explicit list of points that is not a grid).

    Examples
    --------
    >>> import tempfile, chainode as cn
    >>> from chainode.sweeps import unstack_grid
    >>> spec = cn.SweepSpec(base={"chain": "uniform", "n_beads": 4, "t_end": 3e-5, "n_out": 5},
    ...                     grid={"lam": [1.0, 2.0, 4.0], "rtol": [1e-6, 1e-8]})
    >>> out = tempfile.mkdtemp()
    >>> _ = cn.sweep(spec, out, workers=1, progress=False)
    >>> grid = unstack_grid(cn.open_sweep(out))
    >>> grid["displacement"].dims, dict(grid.sizes)["lam"], dict(grid.sizes)["rtol"]
    (('lam', 'rtol', 'time', 'bead'), 3, 2)
    """
    import xarray as xr

    if not isinstance(ds, xr.Dataset) or "sweep_format" not in ds.attrs or "point" not in ds.dims:
        raise InputError("ds: expected a sweep opened with chainode.open_sweep")
    keys = str(ds.attrs.get("swept", "")).split()
    if not keys:
        raise InputError("ds: the sweep varies no parameter; there is nothing to unstack")
    combos = {tuple(np.asarray(ds[k].values)[i].item() for k in keys) for i in range(ds.sizes["point"])}
    if len(combos) != ds.sizes["point"]:
        raise InputError(f"ds: {ds.sizes['point'] - len(combos)} point(s) repeat the values of every swept "
                         f"parameter ({', '.join(keys)}); only a grid unstacks")
    out = ds.set_index(point=keys).unstack("point")
    for k in keys:
        out[k].attrs = dict(ds[k].attrs)
    return out.transpose(*keys, ...)


def lam_dataset(ds):
    """A sweep over ``lam`` alone as a dataset of runs: dims ``(lam, time, bead)``.

    The result has the layout of :func:`~chainode.to_dataset` (it passes
    :func:`~chainode.validate_dataset`, and :func:`~chainode.save_dataset`,
    :func:`~chainode.rescale_dataset`, :func:`~chainode.collapse_residual`,
    :func:`~chainode.scene_from_dataset` and ``chainode plot`` take it).

    Parameters
    ----------
    ds : xarray.Dataset or path
        A sweep opened with :func:`open_sweep`, or its folder.

    Raises
    ------
    InputError
        If the sweep varies anything but ``lam`` (then there is no single run per lam).

    Examples
    --------
    >>> import tempfile, chainode as cn
    >>> from chainode.sweeps import lam_dataset
    >>> spec = cn.SweepSpec(base={"chain": "uniform", "n_beads": 4, "t_end": 5e-5, "n_out": 11,
    ...                           "method": "RK45", "scale_time": True}, grid={"lam": [1.0, 8.0]})
    >>> out = tempfile.mkdtemp()
    >>> _ = cn.sweep(spec, out, workers=1, progress=False)
    >>> runs = lam_dataset(out)
    >>> dict(runs.sizes), float(cn.collapse_residual(runs).max) < 1e-6
    ({'lam': 2, 'time': 11, 'bead': 4, 'chain_bead': 4, 'chain_contact': 3, 'material': 1}, True)
    """
    import xarray as xr

    from .dataset import SCHEMA_VERSION, VARIABLE_ATTRS
    from .netcdf import validate_dataset
    from .solvers import get_method

    if isinstance(ds, (str, os.PathLike)):
        ds = open_sweep(ds)
    if not isinstance(ds, xr.Dataset) or "sweep_format" not in ds.attrs or "point" not in ds.dims:
        raise InputError("ds: expected a sweep opened with chainode.open_sweep (or its folder)")
    swept = str(ds.attrs.get("swept", "")).split()
    if swept != ["lam"]:
        raise InputError(f"ds: only a sweep over lam alone is a dataset of runs; this one sweeps {swept or 'nothing'}"
                         "; select points with ds.isel(point=...) and compare them directly")
    spec = SweepSpec.from_dict(json.loads(ds.attrs["sweep_json"]))
    lams = ds["lam"].values
    if np.unique(lams).size != lams.size:
        raise InputError("ds: the sweep repeats a value of lam")
    for name in ("radius", "mass"):
        if "point" in ds[name].dims and not (ds[name] == ds[name].isel(point=0)).all():
            raise InputError(f"ds: the bead {name} differs between points; no single chain")
    out = ds.drop_vars(["radius", "mass", "solver_method"]).swap_dims(point="lam").drop_vars("point")
    out = out.sortby("lam")
    out["lam"].attrs = dict(VARIABLE_ATTRS["lam"])
    for name in ("radius", "mass"):
        row = ds[name].isel(point=0, drop=True) if "point" in ds[name].dims else ds[name]
        out[name] = row.variable.copy()
    method = str(ds["solver_method"].values[0])
    settings = solver_settings(spec.point_params(0))
    atol = settings.get("atol")
    order = np.argsort(lams)
    scenes = [scene_from_params(spec.point_params(int(i))).to_dict() for i in ds["point"].values[order]]
    attrs = {k: v for k, v in ds.attrs.items()
             if k not in ("sweep_format", "n_blocks", "n_points", "swept", "sweep_json", "n_blocks_present")}
    attrs.update({
        "history": f"{timestamp()} converted by chainode.sweeps.lam_dataset from a sweep over lam",
        "comment": attrs.get("comment", "").replace("one block of a chainode parameter sweep; open the directory "
                                                    "with chainode.open_sweep. ", ""),
        "chainode_schema_version": SCHEMA_VERSION, "solver_method": method,
        "solver_backend": get_method(method).backend, "rtol": float(settings.get("rtol", float("nan"))),
        "atol_kind": "scalar" if np.ndim(atol) == 0 and atol is not None else "per-state, scaled to each scene",
    })
    if np.ndim(atol) == 0 and atol is not None:
        attrs["atol"] = float(atol)
    else:
        attrs.pop("atol", None)
    attrs.pop("params_json", None)
    record_vars, record_attrs = scene_record(scenes, lam=np.sort(lams))
    attrs.update(record_attrs)
    out = out.assign(record_vars)
    for var in out.variables.values():       # the blocks' "coordinates: lam" belonged to the point dim
        var.encoding.pop("coordinates", None)
    out.attrs = attrs
    return validate_dataset(out)


def describe_sweep(ds, name: str = "sweep") -> str:
    """A readable summary of a sweep opened with :func:`open_sweep`.

    Examples
    --------
    See :func:`sweep`; ``chainode info DIR`` prints this.
    """
    import xarray as xr

    if not isinstance(ds, xr.Dataset) or "sweep_format" not in ds.attrs or "point" not in ds.dims:
        raise InputError("ds: expected a sweep opened with chainode.open_sweep")
    n = ds.sizes["point"]
    ok = int(ds["success"].sum())
    suspect = int(ds["suspect"].sum()) if "suspect" in ds else 0
    lines = [f"{name}: chainode parameter sweep, {n} of {int(ds.attrs.get('n_points', n))} points "
             f"({ds.attrs.get('n_blocks_present', '?')} of {ds.attrs.get('n_blocks', '?')} blocks)",
             f"  title      {ds.attrs.get('title', '')}",
             f"  outcome    {ok} succeeded, {n - ok} failed, {suspect} flagged suspect"]
    swept = str(ds.attrs.get("swept", "")).split()
    for key in swept:
        if key not in ds.coords:
            continue
        v = ds[key].values
        if np.issubdtype(v.dtype, np.number):
            lines.append(f"  swept      {key}: {np.unique(v).size} values, {np.nanmin(v):g} .. {np.nanmax(v):g}")
        else:
            lines.append(f"  swept      {key}: {sorted({str(x) for x in v})}")
    lines.append(f"  recorded   {ds.attrs.get('quantities', '')} of beads {ds['bead'].values.tolist()} "
                 f"at {ds.sizes['time']} output times")
    if n - ok:
        bad = ds["message"].values[ds["success"].values == 0]
        lines.append(f"  first failure: {bad[0]}")
    return "\n".join(lines)


def run_sweep_command(config: str | os.PathLike, out: str | os.PathLike, *, scheduler: str | None = None,
                      local_dask: bool = False, workers: int | None = None, progress: bool | None = None) -> int:
    """``chainode sweep CONFIG.toml --out DIR``: run or resume a sweep and print a summary.

    Returns the exit status: 0 when every block is written (failed points are
    recorded in the data, and counted in the summary).
    """
    spec = load_sweep_config(config)
    where = (f"the Dask scheduler at {scheduler}" if scheduler else "a local Dask cluster" if local_dask
             else "this process" if workers == 1 else f"{workers or _cpu_count()} worker processes")
    print(f"chainode sweep: {spec.n_points} points in {spec.n_blocks} blocks of {spec.block_size}, "
          f"swept {', '.join(spec.swept) or 'nothing'}; on {where}")
    r = sweep(spec, out, workers=workers, scheduler=scheduler, local_dask=local_dask, progress=progress)
    print(f"  computed {r.computed} points ({r.failed} failed), {r.resumed} already done, "
          f"in {r.elapsed:.2f} s")
    print(f"  output    {r.path}{os.sep} ({CONFIG_FILE} and {r.n_blocks} block files); "
          "open it with chainode.open_sweep")
    return 0 if r.complete else 1
