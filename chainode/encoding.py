"""netCDF encoding of every file chainode writes: datasets, sweep blocks, benchmark results.

One encoder, so that every netCDF file of the package has the same properties:

- netCDF-4 (HDF5) through the ``netcdf4`` engine, written atomically by
  :func:`chainode.files.atomic_path` (group-readable where the umask says so);
- array variables compressed with zlib (level 1–4) and the shuffle filter, with
  Fletcher-32 checksums, so that a corrupted chunk is an error on reading, not
  silently wrong numbers; arrays of two or more dims chunked one run (their first dim,
  ``lam``, ``point`` or ``method``) per chunk, at most :data:`CHUNK_BYTES` a chunk;
- coordinates never carry a ``_FillValue`` (CF forbids missing coordinate values and
  xarray would otherwise add NaN), nor do integers (they would come back as floats);
  float data variables keep the NaN fill value that marks a failed run's padding;
- the same CF-1.11 global attributes (:func:`global_attrs`), flat provenance
  (:func:`provenance`) and one timestamp format (:func:`timestamp`, ISO 8601 UTC).

What a file says about its scenes goes through one pair, :func:`scene_record` and
:func:`read_scene_record`: writers and readers never build or parse that record
themselves, so its layout (today one ``params_json`` attribute) can change in one place.
"""

from __future__ import annotations

import functools
import json
import os
import platform
import time
from collections.abc import Mapping, Sequence
from importlib.metadata import PackageNotFoundError
from importlib.metadata import version as _pkg_version
from pathlib import Path
from typing import Any

import numpy as np

from .errors import DataError, InputError, WriteError
from .files import atomic_path
from .interrupts import deferred_interrupt, to_netcdf

__all__ = [
    "CONVENTIONS", "CHUNK_BYTES", "COMPLEVEL", "REFERENCES", "provenance", "timestamp", "global_attrs",
    "jsonable", "json_text", "netcdf_encoding", "write_netcdf", "read_netcdf", "scene_record",
    "read_scene_record", "check_attribute_value",
]

#: The CF version every file declares.
CONVENTIONS = "CF-1.11"

#: Upper bound on the size of one chunk, in bytes (a chunk never spans two runs).
CHUNK_BYTES = 4 * 2**20

#: Default zlib compression level.
COMPLEVEL = 2

#: The papers every file cites.
REFERENCES = ("Nesterenko, Dynamics of Heterogeneous Materials (Springer, 2001); "
              "Coste, Falcon & Fauve, Phys. Rev. E 56, 6104 (1997)")

#: Leading dims along which one chunk holds one run.
_RUN_DIMS = ("lam", "point", "method")


@functools.lru_cache(maxsize=1)
def provenance() -> dict[str, str]:
    """Versions of the software that made a file (flat, string-valued)."""

    def ver(name: str) -> str:
        try:
            return _pkg_version(name)
        except PackageNotFoundError:
            return "not installed"

    try:
        import sksundae

        sundials = str(sksundae.SUNDIALS_VERSION)
    except Exception:  # noqa: BLE001 - any failure to import means "not available"
        sundials = "not available"
    import xarray as xr

    return {
        "chainode_version": ver("chainode"), "sundials_version": sundials,
        "scikit_sundae_version": ver("scikit-sundae"), "scipy_version": ver("scipy"),
        "numpy_version": np.__version__, "xarray_version": xr.__version__,
        "netcdf4_version": ver("netCDF4"), "numba_version": ver("numba"),
        "python_version": platform.python_version(),
    }


def timestamp() -> str:
    """The current time as ISO 8601 UTC to the second, e.g. ``'2026-01-31T12:00:00Z'``."""
    return time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())


def global_attrs(*, title: str, source: str, history: str, comment: str,
                 institution: str = "not specified", references: str = REFERENCES) -> dict[str, Any]:
    """The CF-1.11 global attributes plus provenance, in the order every chainode file has them.

    ``history`` is one event (what made the file); it is prefixed with :func:`timestamp`.
    """
    return {
        "Conventions": CONVENTIONS, "title": title, "institution": institution, "source": source,
        "history": f"{timestamp()} {history}", "references": references, "comment": comment,
        **provenance(),
    }


def check_attribute_value(key: str, value: Any, name: str = "attrs") -> None:
    """An :class:`InputError` naming ``name`` unless ``value`` can be a netCDF attribute (str or number)."""
    if isinstance(value, bool) or not isinstance(value, (str, int, float, np.integer, np.floating)):
        raise InputError(f"{name}: attribute {key!r} must be a str, int or float (netCDF cannot store "
                         f"{type(value).__name__}), got {value!r}")


def jsonable(obj: Any) -> Any:
    """``obj`` with numpy scalars and arrays (also inside dicts, lists, tuples) as plain Python for JSON."""
    if isinstance(obj, Mapping):
        return {str(k): jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, np.generic):
        return obj.item()
    return obj


def json_text(obj: Any) -> str:
    """``obj`` as compact JSON text with sorted keys (numpy values allowed; NaN is refused)."""
    return json.dumps(jsonable(obj), sort_keys=True, allow_nan=False)


def netcdf_encoding(ds, complevel: int = COMPLEVEL) -> dict[str, dict[str, Any]]:
    """The per-variable encoding of ``ds`` (fill values, compression, checksums, chunks)."""
    enc: dict[str, dict[str, Any]] = {}
    for name, var in ds.variables.items():
        e: dict[str, Any] = {}
        if name in ds.coords or not np.issubdtype(var.dtype, np.floating):
            e["_FillValue"] = None
        if var.dtype.kind in "OUS":
            enc[name] = e
            continue
        if var.ndim >= 1 and var.size > 0:  # compressed and checksummed (HDF5 filters need chunks)
            e.update(zlib=True, complevel=int(complevel), shuffle=True, fletcher32=True)
            shape = list(var.shape)
            if var.ndim >= 2 and var.dims[0] in _RUN_DIMS:  # one run per chunk
                shape[0] = 1
                row_bytes = int(np.prod(shape[2:], dtype=np.int64)) * var.dtype.itemsize
                shape[1] = max(1, min(shape[1], CHUNK_BYTES // max(row_bytes, 1)))
            e["chunksizes"] = tuple(shape)
        enc[name] = e
    return enc


def write_netcdf(ds, path: str | os.PathLike, *, overwrite: bool = True, complevel: int = COMPLEVEL,
                 make_folder: bool = False) -> Path:
    """Write ``ds`` to a netCDF-4 file atomically with the package's encoding; return the path.

    ``overwrite=False`` refuses an existing file (an InputError naming ``overwrite``).
    """
    if isinstance(complevel, bool) or not isinstance(complevel, (int, np.integer)) or not 1 <= complevel <= 4:
        raise InputError(f"complevel: expected a whole number from 1 to 4, got {complevel!r}")
    encoding = netcdf_encoding(ds, int(complevel))
    # Ctrl-C inside the HDF5 library could deadlock xarray's clean-up: it is held back and acted on
    # between two chunks (the write abandoned, the target left as it was), see chainode.interrupts
    with deferred_interrupt(repr(os.fspath(path))) as held, \
            atomic_path(path, overwrite=overwrite, make_folder=make_folder) as tmp:
        try:
            to_netcdf(ds, tmp, encoding, held)
        except (OSError, RuntimeError) as e:  # "NetCDF: HDF error": disk full, file-size limit, ...
            raise WriteError(f"path: writing {os.fspath(path)!r} failed ({type(e).__name__}: {e}); the disk may "
                             "be full or the folder not writable; the file was left as it was") from None
    return Path(os.fspath(path))


def read_netcdf(path: str | os.PathLike, *, remedy: str = ""):
    """Read a netCDF file into memory (no time decoding), or a :class:`DataError` that says why not.

    ``remedy`` is appended to the message of a file that cannot be read.
    """
    import xarray as xr

    try:
        p = Path(os.fspath(path))
    except TypeError:
        raise InputError(f"path: expected a file name, got {path!r}") from None
    if not p.is_file():
        raise DataError(f"path: no such file {str(p)!r}")
    try:
        return xr.load_dataset(p, engine="netcdf4", decode_times=False, decode_timedelta=False)
    except Exception as e:  # noqa: BLE001 - every read failure becomes one clear error
        raise DataError(f"path: {str(p)!r} cannot be read as netCDF: it is not a netCDF file, or it is truncated or "
                        f"corrupt ({type(e).__name__}: {e})" + (f"; {remedy}" if remedy else "")) from None


# ------------------------------------------------------------------------- the scene record
#: The global attribute that holds the scene record.
SCENE_RECORD_ATTR = "params_json"


def scene_record(scenes: Sequence[Any], lam: Sequence[float] | None = None) -> tuple[dict, dict[str, Any]]:
    """What a file stores about the scenes of its runs: ``(variables, global attributes)``.

    Parameters
    ----------
    scenes : sequence of Scene or of scene dicts (:meth:`~chainode.Scene.to_dict`)
        One per run, in the order of the runs.
    lam : sequence of float, optional
        Each run's factor λ (default: no λ, a file of one scene).

    Returns
    -------
    variables : dict
        Variables to add to the dataset (``{name: (dims, values, attrs)}``); empty today.
    attrs : dict
        Global attributes to add (today ``params_json``: ``{"lam": [...], "scenes": [...]}``).
    """
    dicts = [s if isinstance(s, Mapping) else s.to_dict() for s in scenes]
    record: dict[str, Any] = {"scenes": dicts}
    if lam is not None:
        record["lam"] = [float(v) for v in lam]
    return {}, {SCENE_RECORD_ATTR: json_text(record)}


def read_scene_record(ds) -> dict[str, list]:
    """The scene record of a file written with :func:`scene_record`: ``{"lam": [...], "scenes": [dicts]}``.

    Raises
    ------
    DataError
        If the dataset has no scene record or it is malformed; the message says which.
    """
    text = ds.attrs.get(SCENE_RECORD_ATTR)
    if not isinstance(text, str):
        raise DataError(f"{SCENE_RECORD_ATTR}: the dataset has no {SCENE_RECORD_ATTR} attribute; it was not written "
                        "by chainode.to_dataset")
    try:
        d = json.loads(text)
    except json.JSONDecodeError as e:
        raise DataError(f"{SCENE_RECORD_ATTR}: not valid JSON ({e})") from None
    if not isinstance(d, dict) or not isinstance(d.get("scenes"), list) or not isinstance(d.get("lam"), list):
        raise DataError(f"{SCENE_RECORD_ATTR}: expected a JSON object with 'lam' and 'scenes' lists")
    if len(d["scenes"]) != len(d["lam"]):
        raise DataError(f"{SCENE_RECORD_ATTR}: {len(d['scenes'])} scenes for {len(d['lam'])} lam values")
    bad = [i for i, scene in enumerate(d["scenes"]) if not isinstance(scene, dict)]
    if bad:
        raise DataError(f"{SCENE_RECORD_ATTR}: scene {bad[0]} is {d['scenes'][bad[0]]!r}, not a JSON object "
                        "describing a scene (the attribute was edited or damaged)")
    return d
