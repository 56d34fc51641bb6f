"""One scene from a TOML configuration file: what ``chainode run CONFIG.toml`` does.

A run configuration has four tables. Every key is optional except where said; a key
not listed below is an :class:`~chainode.InputError` naming it. Units are SI (m, s,
m s-1, N); the defaults are those of the sweep parameters
(:data:`chainode.params.PARAMETERS`, listed in the sweep guide), so a run and a sweep
point with the same values build the same scene.

``[chain]``
    ``builder`` (``"container"``, ``"uniform"``, or a chain of the literature:
    ``"tapered"``, ``"dimer"``, ``"decorated"``, ``"impurity"``, ``"random"`` with the
    parameters of ``chainode.chain_builders`` listed in the sweep guide; default ``"container"``); for the
    container ``n_left``, ``n_middle``, ``n_right``, ``r_large`` (m), ``r_small`` (m)
    or ``radius_ratio``; for a uniform chain ``n_beads``, ``radius`` (m); for both
    ``material`` (``"steel"`` or a table ``{youngs_modulus, poisson_ratio, density}``
    in Pa, 1, kg m-3), ``p``, ``k`` (N m-p), ``law`` (a contact law of :mod:`chainode.contacts`:
    its name or a table ``{name = ..., <constant> = ...}``), ``left_wall``, ``right_wall``
    (``"none"``, ``"same"``, ``"rigid"`` or a constant in N m-p), ``static_force`` (N)
    or ``l0`` (m, the static overlap of contact 1).
``[scene]``
    ``impact_velocity`` (m s-1, bead 1; default 0.2), ``t_start``, ``t_end`` (s;
    default 2.0204e-3, two program time units), ``n_out``, ``beads`` (1-based labels or
    ``"all"``), ``quantities``.
``[solver]``
    ``method`` (default ``"dp5"``, as everywhere; see :func:`chainode.available_methods`), ``rtol``,
    ``atol``, ``energy_bound``, ``strain_bound``, ``options`` (a table of method options).
``[output]``
    ``path`` (the netCDF file, relative to the working directory; required unless
    given on the command line), ``overwrite`` (default false), ``title``, ``dtype``
    (``"float64"`` or ``"float32"``).

Examples
--------
>>> import chainode as cn
>>> from chainode.run_config import RunConfig
>>> cfg = RunConfig.from_dict({"chain": {"builder": "uniform", "n_beads": 5},
...                            "scene": {"impact_velocity": 0.1, "t_end": 5e-5, "n_out": 11},
...                            "solver": {"method": "DOP853", "rtol": 1e-9},
...                            "output": {"path": "uniform.nc"}})
>>> cfg.scene().chain.n_beads, cfg.solver_settings()["method"]
(5, 'DOP853')
>>> RunConfig.from_dict({"scene": {"t_stop": 1e-3}})  # doctest: +ELLIPSIS
Traceback (most recent call last):
...
chainode.errors.InputError: scene.t_stop: unknown key; allowed in [scene]: impact_velocity, ...
"""

from __future__ import annotations

import os
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from .errors import InputError
from .params import BUILDER_PARAMETERS, resolve_params, scene_from_params, solver_settings

if TYPE_CHECKING:
    from .scene import Scene

__all__ = ["SECTIONS", "RunConfig", "RunResult", "load_run_config", "run_from_config", "summary", "config_name"]

#: The tables of a run configuration and the keys each allows. The keys of ``chain``,
#: ``scene`` and ``solver`` are sweep parameters (:data:`chainode.params.PARAMETERS`),
#: except ``chain.builder`` (the sweep's ``chain``) and ``scene.impact_velocity``
#: (the sweep's ``v0`` at ``lam = 1``).
SECTIONS: dict[str, tuple[str, ...]] = {
    "chain": ("builder", "n_left", "n_middle", "n_right", "r_large", "r_small", "radius_ratio", "n_beads",
              "radius", "material", "p", "k", "law", "left_wall", "right_wall", "static_force", "l0",
              "contact_laws", "gap", "background_damping"),
    "scene": ("impact_velocity", "t_start", "t_end", "n_out", "beads", "quantities"),
    "solver": ("method", "rtol", "atol", "energy_bound", "strain_bound", "options"),
    "output": ("path", "overwrite", "title", "dtype"),
}

SECTIONS["chain"] += BUILDER_PARAMETERS     # the chains of the literature (chainode.chain_builders)

_RENAMED = {"builder": "chain", "impact_velocity": "v0"}


@dataclass(frozen=True)
class RunConfig:
    """A checked run configuration: one scene, how to solve it, where to write it.

    Parameters
    ----------
    params : mapping
        Sweep parameters (:data:`chainode.params.PARAMETERS`) describing the chain, the
        scene and the solver, SI units.
    output : str or path-like, optional
        The netCDF file to write.
    overwrite : bool
        Replace an existing output file. Default False.
    title : str, optional
        The dataset's ``title`` attribute.
    dtype : {'float64', 'float32'}
        Precision of the stored arrays.
    source : str, optional
        Where the configuration came from (a file name), for messages and the
        dataset's ``history``.
    """

    params: Mapping = field(default_factory=dict)
    output: str | os.PathLike | None = None
    overwrite: bool = False
    title: str | None = None
    dtype: str = "float64"
    source: str | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.params, Mapping):
            raise InputError(f"params: expected a table of parameters, got {self.params!r}")
        resolve_params(self.params, name=config_name)   # names, types and bounds, named as in the file
        if not isinstance(self.overwrite, bool):
            raise InputError(f"output.overwrite: expected true or false, got {self.overwrite!r}")
        if self.title is not None and not isinstance(self.title, str):
            raise InputError(f"output.title: expected a string, got {self.title!r}")
        if self.dtype not in ("float64", "float32"):
            raise InputError(f"output.dtype: expected 'float64' or 'float32', got {self.dtype!r}")
        if self.output is not None and not isinstance(self.output, (str, os.PathLike)):
            raise InputError(f"output.path: expected a file name, got {self.output!r}")

    @classmethod
    def from_dict(cls, d: Mapping, source: str | None = None) -> RunConfig:
        """A configuration from the tables of a parsed TOML file.

        Raises
        ------
        InputError
            For an unknown table or key (``section.key: unknown key; ...``) or a value
            of the wrong type, named the same way.
        """
        if not isinstance(d, Mapping):
            raise InputError(f"config: expected tables {list(SECTIONS)}, got {type(d).__name__}")
        params: dict[str, Any] = {}
        out: dict[str, Any] = {}
        for section, table in d.items():
            if section not in SECTIONS:
                raise InputError(f"{section}: unknown table; allowed: {', '.join(SECTIONS)}")
            if not isinstance(table, Mapping):
                raise InputError(f"{section}: expected a table [{section}], got {table!r}")
            for key, value in table.items():
                if key not in SECTIONS[section]:
                    raise InputError(f"{section}.{key}: unknown key; allowed in [{section}]: "
                                     f"{', '.join(SECTIONS[section])}")
                if section == "output":
                    out[key] = value
                else:
                    params[_RENAMED.get(key, key)] = value
        return cls(params=params, output=out.get("path"), overwrite=out.get("overwrite", False),
                   title=out.get("title"), dtype=out.get("dtype", "float64"), source=source)

    def scene(self) -> Scene:
        """The :class:`~chainode.Scene` this configuration describes."""
        return scene_from_params(self.params, name=config_name)

    def solver_settings(self) -> dict:
        """Keyword arguments of :func:`chainode.solve` (method, tolerances, options)."""
        return solver_settings(self.params)


#: The table and the key of each parameter in a run configuration.
_WHERE = {_RENAMED.get(key, key): f"{section}.{key}" for section, keys in SECTIONS.items() if section != "output"
          for key in keys}


def config_name(key: str) -> str:
    """A parameter's name in a run configuration: ``'t_end'`` -> ``'scene.t_end'``, ``'v0'`` ->
    ``'scene.impact_velocity'``."""
    return _WHERE.get(key, key)


def load_run_config(path: str | os.PathLike) -> RunConfig:
    """Read and check a run configuration (TOML).

    Parameters
    ----------
    path : str or path-like
        The ``.toml`` file.

    Returns
    -------
    RunConfig

    Raises
    ------
    InputError
        If the file is missing or not valid TOML, or for an unknown table or key.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> from chainode.run_config import load_run_config
    >>> path = pathlib.Path(tempfile.mkdtemp()) / "run.toml"
    >>> _ = path.write_text('[chain]\\nbuilder = "uniform"\\nn_beads = 3\\n\\n[solver]\\nmethod = "dp5"\\n')
    >>> cfg = load_run_config(path)
    >>> cfg.scene().chain.n_beads, cfg.solver_settings()["method"], cfg.output is None
    (3, 'dp5', True)
    >>> import shutil; shutil.rmtree(path.parent)
    """
    if not isinstance(path, (str, os.PathLike)):
        raise InputError(f"config: expected the path of a TOML file (str or path-like), got {path!r}")
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as e:
        raise InputError(f"config: cannot read {str(p)!r} ({e.strerror or e})") from None
    except UnicodeDecodeError as e:
        raise InputError(f"config: {str(p)!r} is not UTF-8 text (byte {e.start}: {e.reason}); TOML files are "
                         "UTF-8: save it with that encoding") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise InputError(f"config: {str(p)!r} is not valid TOML ({e})") from None
    return RunConfig.from_dict(data, source=str(p))


@dataclass(frozen=True)
class RunResult:
    """What :func:`run_from_config` produced.

    Attributes
    ----------
    trajectory : Trajectory
        The solve (possibly failed: check ``trajectory.stats.success``).
    dataset : xarray.Dataset
        The trajectory as a chainode dataset (one ``lam``, 1).
    path : pathlib.Path or None
        The netCDF file written, or None if nothing was written.
    """

    trajectory: Any
    dataset: Any
    path: Path | None


def run_from_config(config: RunConfig | Mapping | str | os.PathLike, output: str | os.PathLike | None = None, *,
               overwrite: bool | None = None, write: bool = True) -> RunResult:
    """Build, solve and save the scene of a run configuration.

    Parameters
    ----------
    config : RunConfig, mapping or path
        A configuration, its tables as a dict, or a TOML file.
    output : str or path-like, optional
        The netCDF file to write, instead of the configuration's ``output.path``.
    overwrite : bool, optional
        Replace an existing file (default: the configuration's ``output.overwrite``).
    write : bool
        Write the file (default True), creating its folder if needed. With False
        nothing is written.

    Returns
    -------
    RunResult

    Raises
    ------
    InputError
        For a bad configuration, or ``output.path`` missing when ``write`` is True.

    Notes
    -----
    A failed solve does not raise: its partial trajectory (NaN past the time reached,
    ``success = 0``, the solver's message) is written like any other, so that the file
    records what happened.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> import chainode as cn
    >>> from chainode.run_config import run_from_config
    >>> folder = pathlib.Path(tempfile.mkdtemp())
    >>> r = run_from_config({"chain": {"builder": "uniform", "n_beads": 4},
    ...                 "scene": {"impact_velocity": 0.1, "t_end": 4e-5, "n_out": 9},
    ...                 "solver": {"method": "DOP853", "rtol": 1e-9}}, folder / "run.nc")
    >>> r.path.name, bool(r.trajectory.stats.success)
    ('run.nc', True)
    >>> dict(cn.load_dataset(r.path).sizes)
    {'lam': 1, 'time': 9, 'bead': 4, 'chain_bead': 4, 'chain_contact': 3, 'material': 1}
    >>> import shutil; shutil.rmtree(folder)
    """
    from .dataset import to_dataset
    from .netcdf import save_dataset
    from .solvers import solve

    if isinstance(config, RunConfig):
        cfg = config
    elif isinstance(config, Mapping):
        cfg = RunConfig.from_dict(config)
    elif isinstance(config, (str, os.PathLike)):
        cfg = load_run_config(config)
    else:
        raise InputError(f"config: expected a RunConfig, a mapping of tables or the path of a TOML file, "
                         f"got {config!r}")
    if output is not None and not isinstance(output, (str, os.PathLike)):
        raise InputError(f"output: expected a file name (str or path-like) or None, got {output!r}")
    if overwrite is not None and not isinstance(overwrite, bool):
        raise InputError(f"overwrite: expected True, False or None (the configuration's), got {overwrite!r}")
    if not isinstance(write, bool):
        raise InputError(f"write: expected True or False, got {write!r}")
    path = output if output is not None else cfg.output
    if write and path is None:
        raise InputError("output.path: give the netCDF file to write in [output] or on the command line (--out)")
    if overwrite is None:
        overwrite = cfg.overwrite
    if write and not overwrite and Path(path).exists():       # refuse before the solve, not after it
        raise InputError(f"overwrite: {str(path)!r} already exists; pass overwrite=True (or set [output] "
                         "overwrite = true) to replace it")
    scene = cfg.scene()
    traj = solve(scene, raise_on_failure=False, **cfg.solver_settings())
    ds = to_dataset(traj, attrs={"title": cfg.title} if cfg.title else None)
    ds.attrs["history"] += f"; run by chainode.run_from_config from {cfg.source or 'a configuration'}"
    written = None
    if write:
        try:
            Path(path).parent.mkdir(parents=True, exist_ok=True)
        except OSError as e:
            raise InputError(f"output.path: cannot create the folder {str(Path(path).parent)!r} of {str(path)!r} "
                             f"({e.strerror or e}); give a path whose folders are folders") from None
        written = save_dataset(ds, path, overwrite=bool(overwrite), dtype=cfg.dtype)
    return RunResult(trajectory=traj, dataset=ds, path=written)


def arrival_text(traj: Any, bead: int, ms: bool = False) -> str:
    """``reaches bead N at t = ... program time units`` (and in ms), or that it does not by ``t_end``.

    ``bead`` is a 1-based label of a recorded bead of ``traj`` (a :class:`~chainode.Trajectory`).
    """
    import math

    from .units import PROGRAM_UNITS as PU

    t = traj.arrival_time(bead)
    if not math.isfinite(t):
        end = float(traj.time[-1])
        return (f"does not reach bead {bead} by the end of the run, t = {PU.from_si(end, 'time'):.4g} program "
                f"time units ({end * 1e3:.4g} ms)")
    if ms:
        return f"reaches bead {bead} at t = {PU.from_si(t, 'time'):.4f} program time units ({t * 1e3:.4f} ms)"
    return f"reaches bead {bead} at t = {PU.from_si(t, 'time'):.4g} program time units"


def summary(result: RunResult, config: RunConfig | None = None) -> str:
    """A few readable lines about a run (what ``chainode run`` prints)."""
    import numpy as np

    from .units import PROGRAM_UNITS as PU

    traj = result.trajectory
    scene, s = traj.scene, traj.stats
    chain = scene.chain
    radii = ", ".join(f"{r * 1e3:g}" for r in sorted(set(np.round(chain.radius, 12).tolist()), reverse=True))
    p_text = ", ".join(f"{v:g}" for v in sorted(set(chain.p.tolist()))) if chain.n_contacts else "-"
    tol = f"rtol {s.rtol:g}" if np.isfinite(s.rtol) else "fixed step"
    walls = [side for side, w in (("left", chain.left_wall), ("right", chain.right_wall)) if w is not None]
    lines = [
        f"chainode run{': ' + config.source if config is not None and config.source else ''}",
        f"  chain      {chain.n_beads} beads (radii {radii} mm), p = {p_text}"
        f", walls: {' and '.join(walls) or 'none'}, static force {chain.static_force:g} N",
        f"  scene      impact {scene.impact_velocity:g} m/s = {PU.from_si(scene.impact_velocity, 'velocity'):.4g} "
        f"program units; t = {scene.t_start:g} .. {scene.t_end:g} s "
        f"({PU.from_si(scene.t_end - scene.t_start, 'time'):.4g} program time units), {traj.time.size} output times, "
        f"{traj.bead.size} beads recorded",
        f"  solver     {s.method} ({s.backend}), {tol}: {'success' if s.success else 'FAILED'}, "
        f"{'?' if s.nsteps is None else s.nsteps} steps, {s.nrhs} RHS calls, {s.wall_time:.3g} s",
    ]
    if not s.success:
        lines.append(f"  message    {s.message} (status {s.status}, reached t = {s.t_reached:.6g} s)")
    if traj.dissipated is None:
        lines.append(f"  energy     relative change {traj.energy_error:.3g}{' (SUSPECT)' if s.suspect else ''}")
    else:
        lines.append(f"  energy     {traj.dissipated[-1] / traj.energy[0]:.4g} of it dissipated by t_end; balance "
                     f"|E + W - E0| / E0 {traj.energy_error:.3g}{' (SUSPECT)' if s.suspect else ''}")
    if traj.displacement is not None:
        x_max = float(np.nanmax(np.abs(traj.displacement)))
        lines.append(f"  wave       max |x| {x_max:.4g} m = {PU.from_si(x_max, 'length'):.4g} program units; "
                     f"{arrival_text(traj, int(traj.bead[-1]))}")
    if result.path is not None:
        lines.append(f"  wrote      {result.path}")
    return "\n".join(lines)
