"""What a sweep computes: :class:`SweepSpec` and its TOML configuration.

A sweep is a set of *points*. Each point is a small, picklable dictionary of
parameters of the parameter language (:mod:`chainode.params`): the sweep's fixed
``base`` parameters, overridden by the point's own values. The points are the outer
product of the ``grid`` axes, taken for each entry of an explicit list of ``points``
(either may be left out), cut into blocks of ``block_size`` consecutive points.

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

import functools
import math
import os
import tomllib
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .._validate import finite_scalar
from ..encoding import SWEEP_COMPLEVEL, check_complevel
from ..errors import InputError
from ..params import PARAMETERS, SOLVER_KEYS, Parameter, check_params, check_value, prefixed, resolve_params
from .symmetry import DEFAULT_VERIFY

__all__ = ["DEFAULT_BLOCK_SIZE", "ENCODING_SETTINGS", "SweepSpec", "load_sweep_config"]

#: Points per block when the configuration does not say.
DEFAULT_BLOCK_SIZE = 16

#: Settings that choose how the block files are encoded, not what the sweep computes: a folder
#: resumes with any value of them (:meth:`SweepSpec.identity` leaves them out).
ENCODING_SETTINGS = ("complevel",)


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
        start, stop = (check_value(f"{name}.{k}", Parameter(k, 0.0, "float", "", ""), spec[k])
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
        Parameters shared by every point (see :data:`~chainode.params.PARAMETERS`).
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
        parameters; default :func:`~chainode.params.scene_from_params`. A custom builder receives
        every parameter; only the solver keys (:data:`~chainode.params.SOLVER_KEYS`) are checked here.
    title : str
        A title for the output files.
    use_symmetry : bool
        Solve one representative per group of points that are images of one another under
        the scaling group and rescale it for the others (:mod:`chainode.sweeps.symmetry`).
        Default True; points that are no image of another are solved directly either way.
    verify : float
        Fraction of each group's rescaled points also solved directly, their disagreement
        recorded (``verify_residual``) and flagged beyond the solver's error (default
        :data:`~chainode.sweeps.symmetry.DEFAULT_VERIFY`, at least one per group; 0: none).
    verify_bound : float, optional
        Disagreement (relative to the largest displacement or velocity) beyond which a
        verified point flags its group; default the solver's own error bar
        (:func:`~chainode.sweeps.symmetry.verify_bound`).
    complevel : int
        zlib level of the block files, 0 (not compressed) to 4; default
        :data:`~chainode.encoding.SWEEP_COMPLEVEL`, 0: an uncompressed block writes several
        times faster than at level 2, for a larger file (measured in docs/sweep.rst). Every
        level keeps the Fletcher-32 checksums that let a resumed sweep recognise a corrupt
        block. Not part of what the sweep computes: a folder resumes at another level,
        and its blocks may differ in level.
    """

    base: Mapping = field(default_factory=dict)
    grid: Mapping = field(default_factory=dict)
    points: Sequence[Mapping] = ()
    block_size: int = DEFAULT_BLOCK_SIZE
    builder: str | None = None
    title: str = "chainode parameter sweep"
    use_symmetry: bool = True
    verify: float = DEFAULT_VERIFY
    verify_bound: float | None = None
    complevel: int = SWEEP_COMPLEVEL

    def __post_init__(self) -> None:
        if self.builder is not None:
            from ..builders import check_builder

            check_builder(self.builder)
        known = self.builder is None
        if not isinstance(self.base, Mapping):
            raise InputError(f"base: expected a table of parameters, got {self.base!r}")
        base = check_params(self.base, name=prefixed("base"), known=known, bounds=False)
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
                values = tuple(check_value(name, par, v, bounds=False) for v in values)
            grid[key] = values
        if isinstance(self.points, (str, bytes, Mapping)) or not isinstance(self.points, Iterable):
            raise InputError(f"points: expected a list of tables, got {self.points!r}")
        points = []
        for i, pt in enumerate(self.points):
            if not isinstance(pt, Mapping):
                raise InputError(f"points[{i}]: expected a table of parameters, got {pt!r}")
            pt = check_params(pt, name=prefixed(f"points[{i}]"), known=known, bounds=False)
            for key in pt:
                if key in grid:
                    raise InputError(f"points[{i}].{key}: also swept in grid; sweep a parameter in one place")
            points.append(pt)
        from .store import reserved_names  # the block files' own names (store imports this module)

        taken = reserved_names()
        named = [(f"grid.{key}", key) for key in grid]
        named += [(f"points[{i}].{key}", key) for i, pt in enumerate(points) for key in pt]
        for where, key in named:
            if key in taken:
                raise InputError(f"{where}: {key!r} is the name of a dim or variable of the sweep's "
                                 "files; give the builder's parameter another name")
        bs = self.block_size
        if isinstance(bs, bool) or not isinstance(bs, (int, np.integer)) or bs < 1:
            raise InputError(f"block_size: expected a whole number >= 1, got {bs!r}")
        if not isinstance(self.title, str):
            raise InputError(f"title: expected a string, got {self.title!r}")
        if not isinstance(self.use_symmetry, (bool, np.bool_)):
            raise InputError(f"use_symmetry: expected true or false, got {self.use_symmetry!r}")
        object.__setattr__(self, "use_symmetry", bool(self.use_symmetry))
        v = self.verify
        if (isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating)) or not math.isfinite(v)
                or not 0 <= v <= 1):
            raise InputError(f"verify: expected the fraction (0 to 1) of rescaled points to solve directly as "
                             f"a check, got {v!r}")
        object.__setattr__(self, "verify", float(v))
        if self.verify_bound is not None:
            object.__setattr__(self, "verify_bound", finite_scalar("verify_bound", self.verify_bound, positive=True))
        object.__setattr__(self, "base", base)
        object.__setattr__(self, "grid", grid)
        object.__setattr__(self, "points", tuple(points))
        object.__setattr__(self, "block_size", int(bs))
        object.__setattr__(self, "complevel", check_complevel(self.complevel))
        if known:  # the merged parameters of the first point must make sense together
            for i in range(min(self.n_points, 1)):
                resolve_params(self.point_params(i))

    # ------------------------------------------------------------ derived
    @functools.cached_property
    def swept(self) -> tuple[str, ...]:
        """Names of the parameters that vary from point to point (explicit list first; found once)."""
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
        default = self.base.get(key, PARAMETERS[key].default if key in PARAMETERS else None)
        return [self.overrides(i).get(key, default) for i in indices]    # (point_params(i), without the base)

    # ------------------------------------------------------------ (de)serialisation
    def to_dict(self) -> dict:
        """A JSON-ready description (grid ranges expanded to lists)."""
        return {"base": dict(self.base), "grid": {k: list(v) for k, v in self.grid.items()},
                "points": [dict(p) for p in self.points], "block_size": self.block_size,
                "builder": self.builder, "title": self.title, "use_symmetry": self.use_symmetry,
                "verify": self.verify, "verify_bound": self.verify_bound, "complevel": self.complevel}

    def identity(self) -> dict:
        """What the sweep computes: :meth:`to_dict` without the encoding settings
        (:data:`~chainode.sweeps.spec.ENCODING_SETTINGS`).

        The block files' ``sweep_json``, the folder's ``sweep.json`` and the journal of finished
        points hold this, so that a folder resumes whatever level its blocks are compressed at.
        """
        return {k: v for k, v in self.to_dict().items() if k not in ENCODING_SETTINGS}

    @classmethod
    def from_dict(cls, d: Mapping) -> "SweepSpec":
        """Inverse of :meth:`to_dict`; also reads a parsed TOML configuration.

        Top-level keys: ``sweep`` (a table with ``block_size``, ``builder``, ``title``,
        ``use_symmetry``, ``verify``, ``verify_bound``, ``complevel``),
        ``base``, ``grid``, ``points``; or those of :meth:`to_dict`. Unknown keys are
        an :class:`InputError` naming them.
        """
        if not isinstance(d, Mapping):
            raise InputError(f"config: expected a table, got {d!r}")
        settings_keys = ("block_size", "builder", "title", "use_symmetry", "verify", "verify_bound", "complevel")
        top = ("sweep", "base", "grid", "points", *settings_keys)
        for key in d:
            if key not in top:
                raise InputError(f"{key}: unknown top-level key of a sweep configuration; allowed: "
                                 f"{list(top[:4])}")
        settings = d.get("sweep", {})
        if not isinstance(settings, Mapping):
            raise InputError(f"sweep: expected a table [sweep] ({', '.join(settings_keys)}), got {settings!r}")
        settings = dict(settings)
        for key in settings:
            if key not in settings_keys:
                raise InputError(f"sweep.{key}: unknown key; allowed: {list(settings_keys)}")
        for key in settings_keys:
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
    except OSError as e:                         # a folder, no permission, ...
        raise InputError(f"config: cannot read {str(p)!r} ({e.strerror or e})") from None
    except UnicodeDecodeError as e:
        raise InputError(f"config: {str(p)!r} is not UTF-8 text (byte {e.start}: {e.reason}); TOML files are "
                         "UTF-8: save it with that encoding") from None
    except tomllib.TOMLDecodeError as e:
        raise InputError(f"config: {p.name} is not valid TOML: {e}") from None
    return SweepSpec.from_dict(data)
