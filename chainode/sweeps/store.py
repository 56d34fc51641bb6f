"""A sweep on disk: its folder, its block files, and reading them back.

The parent process writes (blocks complete together may be handed to the workers of a local
pool, :mod:`chainode.sweeps.writer`). A sweep folder holds ``sweep.json`` (the resolved
configuration, :data:`CONFIG_FILE`) and one netCDF file per block
(:data:`BLOCK_PATTERN`), each written by the package's one writer and encoder
(:mod:`chainode.files`, :mod:`chainode.encoding`): a block file exists only once it is
complete. :func:`open_sweep` opens the blocks together as one :class:`xarray.Dataset`
along a ``point`` dimension, with the swept parameters as coordinates along it;
:func:`lam_dataset` turns a sweep over ``lam`` alone into a dataset of runs.
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ..encoding import (
    SWEEP_COMPLEVEL,
    global_attrs,
    json_text,
    provenance,
    read_netcdf,
    scene_record,
    timestamp,
    write_netcdf,
)
from ..errors import DataError, InputError
from ..files import write_json
from ..params import PARAMETERS, SOLVER_KEYS, scene_from_params, solver_settings
from ..solvers.base import Result
from .spec import SweepSpec
from .worker import SOLVED, STATUS_EXCEPTION, Layout

if TYPE_CHECKING:
    import xarray as xr

__all__ = ["SWEEP_FORMAT", "CONFIG_FILE", "BLOCK_PATTERN", "PER_BEAD", "bead_variable", "reserved_names",
           "sweep_coordinates", "sweep_text", "block_dataset", "write_block",
           "read_block", "read_config", "prepare_dir", "open_sweep", "unstack_grid", "lam_dataset"]

#: Version of the on-disk layout of a sweep directory.
SWEEP_FORMAT = "chainode-sweep/1"
CONFIG_FILE = "sweep.json"
BLOCK_PATTERN = "block_{:06d}.nc"


#: Per-point statistics: (dtype, value for "not reported").
_STATS = {
    "nrhs": ("int64", -1), "njac": ("int64", -1), "nsteps": ("int64", -1), "nreject": ("int64", -1),
    "wall_time": ("float64", None), "success": ("int8", None), "suspect": ("int8", None),
    "status": ("int32", None), "message": ("object", None), "t_reached": ("float64", None),
    "energy_error": ("float64", None), "solver_extra": ("object", None),
    "rescaled_from": ("int64", -1), "rescale_factor": ("float64", None), "verify_residual": ("float64", None),
}

#: Per-bead variables of a block: named ``bead_<name>`` in a sweep of a parameter of the same name
#: (a sweep over ``radius`` has the swept ``radius`` along ``point`` and ``bead_radius`` per bead).
PER_BEAD = ("radius", "mass")


def bead_variable(name: str, swept) -> str:
    """The name of the per-bead variable ``name`` (one of :data:`PER_BEAD`) in a sweep of ``swept``."""
    return f"bead_{name}" if name in swept else name


def reserved_names() -> frozenset[str]:
    """The dims and variables of a block file: no swept parameter may take one of these names
    (``radius`` and ``mass`` may: the per-bead variable is renamed, :func:`bead_variable`)."""
    return frozenset({"point", "time", "bead", "contact", "time_phys", *_BULK, "impact_velocity", "solver_method",
                      "result", *_STATS, *(f"bead_{n}" for n in PER_BEAD)})


#: Long names of the provenance of a point in a symmetry-aware sweep (:mod:`chainode.sweeps.symmetry`).
_PROVENANCE = {
    "rescaled_from": "the point whose solve this point was rescaled from; -1: solved directly",
    "rescale_factor": "lam of this point relative to the point it was rescaled from (1: solved directly)",
    "verify_residual": "max |rescaled - direct| / max |direct| of the displacements of a rescaled point also "
                       "solved directly; NaN: not checked",
}

_BULK = {
    "displacement": ("time", "bead"), "velocity": ("time", "bead"),
    "force": ("time", "contact"), "overlap": ("time", "contact"), "energy": ("time",), "dissipated": ("time",),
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
    from ..dataset import VARIABLE_ATTRS

    a = dict(VARIABLE_ATTRS.get(name, {"long_name": name}))
    if name in ("success", "suspect"):
        a["flag_values"] = np.array([0, 1], dtype=np.int8)
        a["flag_meanings"] = "failed succeeded" if name == "success" else "plausible suspect"
    if name == "status":
        a["long_name"] += f"; {STATUS_EXCEPTION}: the point raised (see message)"
    if name == "message":
        a["long_name"] = "the solver's message, or the error of a point that raised"
    if name in _PROVENANCE:
        a = {"long_name": _PROVENANCE[name], "units": "1"}
    return a


def sweep_coordinates(spec: SweepSpec) -> dict[str, np.ndarray]:
    """Every swept parameter's values at every point, one dtype per parameter for the whole sweep."""
    return {key: _coord_array(key, spec.coordinate_values(key, range(spec.n_points))) for key in spec.swept}


def sweep_text(spec: SweepSpec) -> str:
    """The configuration's text as every block file holds it (its ``sweep_json`` attribute): what the sweep
    computes (:meth:`~chainode.SweepSpec.identity`, without the block files' compression level)."""
    return json.dumps(spec.identity(), sort_keys=True)


def block_dataset(spec: SweepSpec, block: int, layout: Layout, results: list[dict],
                   swept: dict[str, np.ndarray], sweep_json: str | None = None):
    """One block of points as a Dataset with dims (point, time, bead[, contact]).

    ``swept``: every swept parameter's values at every point of the sweep, or at this block's points only.
    ``sweep_json``: :func:`sweep_text` of ``spec`` if already made (the same text)."""
    import xarray as xr

    idx = list(spec.block_points(block))
    keys = spec.swept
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
    for key in keys:
        par = PARAMETERS.get(key) if spec.builder is None or key in SOLVER_KEYS else None
        attrs = {"long_name": f"swept parameter {key}" + (f": {par.description}" if par else "")}
        values = swept[key]
        if values.shape[0] != len(idx):                 # the whole sweep's values: this block's
            values = values[idx[0]:idx[-1] + 1]
        if values.dtype.kind in "iuf":
            attrs["units"] = (par.unit if par is not None and par.unit else "1")
        coords[key] = ("point", values, attrs)
    data: dict[str, Any] = {}
    for name, dims in _BULK.items():
        if results[0][name] is not None:
            data[name] = (("point",) + dims, np.stack([r[name] for r in results]), _attrs(name))
    for name in PER_BEAD:
        vname = bead_variable(name, keys)
        if getattr(layout, name) is not None:       # the same beads at every point: one row, on bead
            coords[vname] = ("bead", getattr(layout, name), _attrs(name))
        else:
            data[vname] = (("point", "bead"), np.stack([r[name] for r in results]), _attrs(name))
    data["impact_velocity"] = ("point", np.array([r["impact_velocity"] for r in results]),
                               _attrs("impact_velocity"))
    data["solver_method"] = ("point", np.array([r["stats"]["method"] for r in results], dtype=object),
                             {"long_name": "integration method"})
    data["result"] = ("point", np.array([Result.from_status(r["stats"]["status"]).name for r in results],
                                        dtype=object), _attrs("result"))
    for name, (dtype, missing) in _STATS.items():
        vals = [r["stats"].get(name, SOLVED.get(name)) for r in results]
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
        "quantities": " ".join(q for q in _BULK if q in data and q != "dissipated"),
        "n_blocks": spec.n_blocks,
        "n_points": spec.n_points,
        "swept": " ".join(keys),
        "sweep_json": sweep_text(spec) if sweep_json is None else sweep_json,
        "symmetry": ("on: points that are images of one another under the scaling group are rescaled from one "
                     "solve (rescaled_from, rescale_factor; checked: verify_residual)" if spec.use_symmetry
                     else "off: every point solved directly"),
    }
    return ds


def write_block(ds, path: Path, complevel: int = SWEEP_COMPLEVEL) -> None:
    """Write ``ds`` to ``path`` atomically with the package's netCDF encoding, compressed at ``complevel``
    (0: not compressed; the Fletcher-32 checksums and chunks at every level)."""
    write_netcdf(ds, path, complevel=complevel)


def read_block(path: Path):
    return read_netcdf(path, remedy="delete it and run the sweep again to recompute that block")


def read_config(folder: Path, name: str) -> dict:
    """The ``sweep.json`` of ``folder``, checked for the keys a reader relies on (a DataError naming it if not)."""
    cfg_path = Path(folder) / CONFIG_FILE
    try:
        cfg = json.loads(cfg_path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
        raise DataError(f"{name}: {str(cfg_path)!r} is unreadable ({e}); it is not a sweep.json written by "
                        "chainode.sweep (restore it, or run the sweep into a new folder)") from None
    if not isinstance(cfg, dict):
        raise DataError(f"{name}: {str(cfg_path)!r} holds a JSON {type(cfg).__name__}, not the object chainode.sweep "
                        "writes")
    if cfg.get("format") != SWEEP_FORMAT:
        raise DataError(f"{name}: {str(cfg_path)!r} has format {cfg.get('format')!r}, expected {SWEEP_FORMAT!r}")
    for key in ("n_blocks", "n_points"):
        value = cfg.get(key)
        if isinstance(value, bool) or not isinstance(value, int) or value < 0:
            raise DataError(f"{name}: {str(cfg_path)!r} has {key} = {value!r}, expected a whole number >= 0 "
                            "(the file was edited or damaged)")
    return cfg


def prepare_dir(spec: SweepSpec, out: Path) -> None:
    """Create ``out`` and write the resolved configuration, or check it is the same sweep.

    ``sweep.json`` holds what the sweep computes (``spec``: :meth:`~chainode.SweepSpec.identity`)
    and, apart, ``complevel``: the compression level of the last run into the folder (rewritten when a
    run resumes it at another level; each block file's filters say its own level).
    """
    out.mkdir(parents=True, exist_ok=True)
    cfg_path = out / CONFIG_FILE
    resolved = {"format": SWEEP_FORMAT, "n_points": spec.n_points, "n_blocks": spec.n_blocks,
                "swept": list(spec.swept), "spec": spec.identity()}
    if spec.builder is None:
        resolved["defaults"] = {k: p.default for k, p in PARAMETERS.items()}
    if cfg_path.exists():
        old = read_config(out, "out")
        version, this = old.pop("chainode_version", None), provenance()["chainode_version"]
        if version != this:
            raise InputError(f"out: {str(out)!r} was started by chainode {version}; this is chainode {this}. A sweep "
                             "does not resume across versions (the points already written could differ from the "
                             f"ones computed now): finish it with chainode {version}, or use a new folder")
        level = old.pop("complevel", None)
        if old != json.loads(json.dumps(resolved)):
            raise InputError(f"out: {out} holds a different sweep (its {CONFIG_FILE} differs from this "
                             "configuration); use a new directory to run this one")
        if level != spec.complevel:      # the same sweep, its blocks now written at another level
            write_json(cfg_path, {**resolved, "complevel": spec.complevel, "chainode_version": version}, flat=True)
        return
    resolved["complevel"] = spec.complevel
    resolved["chainode_version"] = provenance()["chainode_version"]
    write_json(cfg_path, resolved, flat=True)      # (a line per entry: the points on one)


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
    cfg = read_config(p, "path")
    n_blocks = cfg["n_blocks"]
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
        ds = xr.concat([read_block(f) for f in present], dim="point", data_vars="minimal", coords="minimal",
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

    from ..dataset import SCHEMA_VERSION, VARIABLE_ATTRS
    from ..netcdf import validate_dataset
    from ..solvers import get_method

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
