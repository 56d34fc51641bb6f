"""netCDF files of chainode datasets: save, load and validate.

Files are written by the package's one netCDF encoder (:mod:`chainode.encoding`):
netCDF-4 (HDF5) through the ``netcdf4`` engine, compressed with zlib (level 1–4, default 2;
0: not compressed) and the shuffle filter, with Fletcher-32 checksums at every level (so a
corrupted chunk is an error, not silently wrong numbers), the ``(lam, time, ...)`` arrays chunked in whole runs (as many
``lam`` as :data:`chainode.encoding.RUN_CHUNK_BYTES` holds). Writes are atomic (:mod:`chainode.files`): the
file is written to a temporary file in the target folder and then renamed into place,
so a failed write leaves the old file (or none) untouched; the file is group-readable
where the umask says so. Encoding rules (see ``docs/data.rst``):

- coordinates never carry a ``_FillValue`` (CF forbids missing coordinate values,
  xarray would otherwise add NaN);
- integers never carry a fill value either (they would come back as floats); counts
  a method does not report are stored as -1;
- float data variables carry the NaN fill value, which marks the NaN padding of a
  failed run.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import xarray as xr

from .dataset import BEAD_QUANTITIES, CONTACT_QUANTITIES, READABLE_SCHEMA_VERSIONS, SCHEMA_VERSION, TIME_MAPPINGS
from .encoding import (
    COMPLEVEL,
    LEGACY_SCENE_RECORD_ATTR,
    SCENE_RECORD_ATTR,
    check_complevel,
    read_netcdf,
    read_scene_record,
    write_netcdf,
)
from .errors import DataError, InputError
from .files import file_path

__all__ = ["save_dataset", "load_dataset", "validate_dataset", "REQUIRED_ATTRS", "REQUIRED_VARIABLES",
           "BULK_VARIABLES"]

#: Global attributes every chainode dataset has.
REQUIRED_ATTRS = (
    "Conventions", "title", "institution", "source", "history", "references", "comment",
    "chainode_schema_version", "chainode_version", "sundials_version", "scipy_version", "numpy_version",
    "xarray_version", "solver_method", "solver_backend", "rtol", "atol_kind", "time_mapping", "quantities",
)
# plus the scene record (``scenes_json``, or ``params_json`` in files of schema 1) and, when one
# scalar absolute tolerance was used, ``atol`` (never NaN: a per-state atol has no attribute)

#: Variables (and coordinates) every chainode dataset has, with their dims.
REQUIRED_VARIABLES: dict[str, tuple[str, ...]] = {
    "lam": ("lam",), "time": ("time",), "bead": ("bead",), "time_phys": ("lam", "time"),
    "radius": ("bead",), "mass": ("bead",), "impact_velocity": ("lam",),
    "nrhs": ("lam",), "njac": ("lam",), "nsteps": ("lam",), "nreject": ("lam",), "wall_time": ("lam",),
    "success": ("lam",), "status": ("lam",), "message": ("lam",), "t_reached": ("lam",),
    "energy_error": ("lam",),
}

#: The large variables that ``dtype="float32"`` stores in single precision, with their dims.
BULK_VARIABLES: dict[str, tuple[str, ...]] = {
    **{q: ("lam", "time", "bead") for q in BEAD_QUANTITIES},
    **{q: ("lam", "time", "contact") for q in CONTACT_QUANTITIES},
    "energy": ("lam", "time"),
}

_DTYPES = {"float64": np.float64, "float32": np.float32}


def save_dataset(ds: xr.Dataset, path: str | os.PathLike, *, overwrite: bool = False,
                 dtype: str = "float64", complevel: int = COMPLEVEL) -> Path:
    """Write a chainode dataset to a netCDF-4 file, atomically.

    Parameters
    ----------
    ds : xarray.Dataset
        A dataset made by :func:`chainode.to_dataset` (it is validated first).
    path : str or path-like
        The file to write (conventionally ``*.nc``).
    overwrite : bool
        Replace an existing file. Default False: an existing ``path`` is an error.
    dtype : {'float64', 'float32'}
        Precision of the bulk variables (displacement, velocity, force, overlap,
        energy); coordinates and statistics stay float64. float32 halves the file
        and keeps about 7 significant digits.
    complevel : int
        zlib compression level, 1 (fast) to 4, or 0: not compressed (faster to write, larger;
        the Fletcher-32 checksums stay; the trade measured is in the sweep guide's "Compression
        of the block files"). Default 2 (:data:`chainode.encoding.COMPLEVEL`).

    Returns
    -------
    pathlib.Path
        The path written.

    Raises
    ------
    InputError
        For a bad argument, or when ``path`` exists and ``overwrite`` is False.
    DataError
        If ``ds`` is not a valid chainode dataset.

    Examples
    --------
    >>> import tempfile, pathlib, shutil
    >>> import xarray as xr
    >>> import chainode as cn
    >>> scene = cn.Scene(cn.Chain.uniform(5), impact_velocity=0.1, t_end=5e-5, n_out=11)
    >>> ds = cn.to_dataset(cn.solve(scene, method="DOP853", rtol=1e-8))
    >>> folder = pathlib.Path(tempfile.mkdtemp())
    >>> path = cn.save_dataset(ds, folder / "run.nc")
    >>> xr.testing.assert_identical(cn.load_dataset(path), ds)       # the round trip is exact
    >>> cn.save_dataset(ds, path)                                     # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    chainode.errors.InputError: overwrite: ... already exists; pass overwrite=True to replace it
    >>> shutil.rmtree(folder)
    """
    if not isinstance(ds, xr.Dataset):
        raise InputError(f"ds: expected an xarray.Dataset, got {type(ds).__name__}")
    if not isinstance(overwrite, bool):
        raise InputError(f"overwrite: expected True or False, got {overwrite!r}")
    if not isinstance(dtype, str) or dtype not in _DTYPES:
        raise InputError(f"dtype: expected 'float64' or 'float32', got {dtype!r}")
    complevel = check_complevel(complevel)
    path = file_path(path)
    if path.exists() and not overwrite:
        raise InputError(f"overwrite: {str(path)!r} already exists; pass overwrite=True to replace it")
    folder = path.parent if str(path.parent) else Path(".")
    if not folder.is_dir():
        raise InputError(f"path: the folder {str(folder)!r} does not exist")
    validate_dataset(ds)
    out = ds.copy()
    for name in BULK_VARIABLES:
        if name in out.data_vars and out[name].dtype != _DTYPES[dtype]:
            out[name] = out[name].astype(_DTYPES[dtype])
    return write_netcdf(out, path, overwrite=overwrite, complevel=complevel)


def load_dataset(path: str | os.PathLike) -> xr.Dataset:
    """Read a chainode netCDF file into memory and validate it.

    Parameters
    ----------
    path : str or path-like
        A file written by :func:`save_dataset`.

    Returns
    -------
    xarray.Dataset
        Identical (``xarray.testing.assert_identical``) to the dataset saved.

    Raises
    ------
    DataError
        If the file does not exist, is not netCDF, is truncated or corrupt, or is
        not a chainode dataset; the message says which.

    Examples
    --------
    >>> import chainode as cn
    >>> cn.load_dataset("no-such-file.nc")
    Traceback (most recent call last):
    ...
    chainode.errors.DataError: path: no such file 'no-such-file.nc'

    See :func:`save_dataset` for a round trip.
    """
    ds = read_netcdf(path)
    _check(ds, where=str(Path(os.fspath(path))))
    return ds


def validate_dataset(path_or_ds: xr.Dataset | str | os.PathLike) -> xr.Dataset:
    """Check that a dataset (or file) follows the chainode schema; return the dataset.

    Checks the schema version, the required global attributes and their types, the
    required variables and their dims, ``long_name`` (and ``units`` where physical)
    on every variable, the lam values, no fill value on coordinates, and that
    ``params_json`` describes one scene per run.

    Raises
    ------
    DataError
        Listing every problem found.
    """
    if isinstance(path_or_ds, xr.Dataset):
        _check(path_or_ds, where="dataset")
        return path_or_ds
    if isinstance(path_or_ds, (str, os.PathLike)):
        return load_dataset(path_or_ds)
    raise InputError(f"path_or_ds: expected an xarray.Dataset or a file name, got {type(path_or_ds).__name__}")


def _check(ds: xr.Dataset, where: str) -> None:
    version = ds.attrs.get("chainode_schema_version")
    if version is None and "sweep_format" in ds.attrs:
        raise DataError(f"{where}: one block of a chainode sweep, not a dataset of runs; open the sweep's "
                        "folder instead (chainode.open_sweep(DIR), chainode info DIR, chainode validate DIR)")
    if version is None:
        raise DataError(f"{where}: not a chainode dataset (no 'chainode_schema_version' attribute)")
    if str(version) not in READABLE_SCHEMA_VERSIONS:
        raise DataError(f"{where}: chainode schema version {version!r}; this chainode reads versions "
                        f"{', '.join(READABLE_SCHEMA_VERSIONS)}")
    problems: list[str] = []
    legacy = str(version) == "1"
    for a in REQUIRED_ATTRS:
        if a not in ds.attrs and not (legacy and a == "atol_kind"):
            problems.append(f"missing global attribute {a!r}")
    record_attr = LEGACY_SCENE_RECORD_ATTR if legacy else SCENE_RECORD_ATTR
    if record_attr not in ds.attrs:
        problems.append(f"missing global attribute {record_attr!r}")
    if ds.attrs.get("atol_kind") == "scalar" and "atol" not in ds.attrs:
        problems.append("missing global attribute 'atol' (atol_kind is 'scalar')")
    if isinstance(ds.attrs.get("atol"), float) and not np.isfinite(ds.attrs["atol"]) and not legacy:
        problems.append("global attribute 'atol' is not finite; a per-state atol has no attribute")
    for a, v in ds.attrs.items():
        if isinstance(v, (bool, np.bool_)) or v is None or isinstance(v, dict):
            problems.append(f"global attribute {a!r} has type {type(v).__name__} (netCDF allows str and numbers)")
    if not str(ds.attrs.get("Conventions", "")).startswith("CF-"):
        problems.append("attribute 'Conventions' must name the CF version, e.g. 'CF-1.11'")
    if "time_mapping" in ds.attrs and ds.attrs["time_mapping"] not in TIME_MAPPINGS:
        problems.append(f"attribute 'time_mapping' must be one of {TIME_MAPPINGS}, got {ds.attrs['time_mapping']!r}")
    for name, dims in REQUIRED_VARIABLES.items():
        if name not in ds.variables:
            problems.append(f"missing variable {name!r}")
        elif ds[name].dims != dims:
            problems.append(f"variable {name!r} has dims {ds[name].dims}, expected {dims}")
    present = [q for q in BULK_VARIABLES if q in ds.data_vars]
    if not present:
        problems.append(f"no recorded quantity: expected at least one of {tuple(BULK_VARIABLES)}")
    for q in present:
        if ds[q].dims != BULK_VARIABLES[q]:
            problems.append(f"variable {q!r} has dims {ds[q].dims}, expected {BULK_VARIABLES[q]}")
    if "quantities" in ds.attrs and sorted(str(ds.attrs["quantities"]).split()) != sorted(present):
        problems.append(f"attribute 'quantities' ({ds.attrs['quantities']!r}) does not match the variables "
                        f"present {present}")
    if any(q in ds.data_vars for q in CONTACT_QUANTITIES) and "contact" not in ds.coords:
        problems.append("force/overlap need the 'contact' coordinate")
    for name, var in ds.variables.items():
        if "long_name" not in var.attrs:
            problems.append(f"variable {name!r} has no long_name")
        if np.issubdtype(var.dtype, np.number) and "units" not in var.attrs and "flag_values" not in var.attrs:
            problems.append(f"variable {name!r} has no units")
        if "units" in var.attrs and "since" in str(var.attrs["units"]):
            problems.append(f"variable {name!r}: simulation time has no calendar ('since' in units)")
        for a, v in var.attrs.items():
            if isinstance(v, (bool, np.bool_)) or v is None or isinstance(v, dict):
                problems.append(f"attribute {name}.{a} has type {type(v).__name__}")
        if name in ds.coords and var.encoding.get("_FillValue") is not None:
            problems.append(f"coordinate {name!r} has a _FillValue ({var.encoding['_FillValue']!r}); "
                            "coordinates must have none")
    if "lam" in ds.coords:
        lam = np.asarray(ds["lam"].values, dtype=float)
        if not (np.all(np.isfinite(lam)) and np.all(lam > 0) and np.unique(lam).size == lam.size):
            problems.append(f"coordinate 'lam' must hold distinct finite values > 0, got {lam.tolist()}")
        if isinstance(ds.attrs.get(record_attr), str):
            try:
                record = read_scene_record(ds)
                known = np.asarray(record["lam"], dtype=float)
                missing = [v for v in lam.tolist() if not np.any(np.isclose(known, v, rtol=1e-12, atol=0))]
                if missing:  # a subset of the runs (ds.isel(lam=...)) is fine; an unknown run is not
                    problems.append(f"attribute {record_attr!r} has no scene for lam = {missing}")
                problems.extend(_scene_problems(record["scenes"]))
            except (DataError, ValueError, TypeError) as e:
                problems.append(f"attribute {record_attr!r} is not the expected scene record ({e})")
    if "success" in ds.variables and not np.issubdtype(ds["success"].dtype, np.integer):
        problems.append(f"variable 'success' must be an integer flag (0/1), got dtype {ds['success'].dtype}")
    if problems:
        raise DataError(f"{where}: not a valid chainode dataset (schema {SCHEMA_VERSION}): " + "; ".join(problems))


def _scene_problems(scenes: list) -> list[str]:
    """One problem per recorded scene that does not rebuild into a Scene (an edited or damaged record)."""
    from .scene import Scene

    out = []
    for i, d in enumerate(scenes):
        try:
            Scene.from_dict(d)
        except Exception as e:  # noqa: BLE001 - whatever a damaged record raises, it is a problem of the file
            out.append(f"attribute {SCENE_RECORD_ATTR!r}: scene {i} does not describe a scene "
                       f"({type(e).__name__}: {e})")
    return out
