"""netCDF encoding of every file chainode writes: datasets, sweep blocks, benchmark results.

One encoder, so that every netCDF file of the package has the same properties:

- netCDF-4 (HDF5) through the ``netcdf4`` engine, written atomically by
  :func:`chainode.files.atomic_path` (group-readable where the umask says so);
- array variables with Fletcher-32 checksums, so that a corrupted chunk is an error on
  reading, not silently wrong numbers, and compressed with zlib and the shuffle filter at
  the level the writer asks for (``complevel`` 1–4; 0: not compressed, checksums and chunks
  kept; :func:`check_complevel`): :data:`COMPLEVEL` for datasets and benchmark results,
  :data:`SWEEP_COMPLEVEL` (none) for a sweep's block files;
- arrays of two or more dims chunked in whole runs (their first dim,
  ``lam``, ``point`` or ``method``), as many as :data:`RUN_CHUNK_BYTES` holds, and a run above
  :data:`CHUNK_BYTES` split along time;
- coordinates never carry a ``_FillValue`` (CF forbids missing coordinate values and
  xarray would otherwise add NaN), nor do integers (they would come back as floats);
  float data variables keep the NaN fill value that marks a failed run's padding;
- the same CF-1.11 global attributes (:func:`global_attrs`), flat provenance
  (:func:`provenance`) and one timestamp format (:func:`timestamp`, ISO 8601 UTC).

What a file says about its scenes goes through one pair, :func:`scene_record` and
:func:`read_scene_record`: writers and readers never build or parse that record
themselves: per-bead and per-contact data are variables, what is left a small attribute.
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
    "CONVENTIONS", "CHUNK_BYTES", "RUN_CHUNK_BYTES", "COMPLEVEL", "SWEEP_COMPLEVEL", "REFERENCES", "provenance",
    "timestamp", "global_attrs", "jsonable", "json_text", "netcdf_encoding", "write_netcdf", "read_netcdf",
    "scene_record", "read_scene_record", "check_attribute_value", "check_complevel",
]

#: The CF version every file declares.
CONVENTIONS = "CF-1.11"

#: Upper bound on the size of one run's chunk, in bytes: a longer run is split along time.
CHUNK_BYTES = 4 * 2**20

#: What a chunk of whole runs holds at most, in bytes (at least one run): HDF5's default chunk cache
#: per variable, so that reading one run decompresses its chunk once.
RUN_CHUNK_BYTES = 2**20

#: Default zlib compression level of single datasets and benchmark results (0: none, 1 fast ... 4).
COMPLEVEL = 2

#: Default level of a sweep's block files, none: zlib was most of a block's write, and the writes most of a
#: symmetric sweep's time (docs/sweep.rst has the measurement).
SWEEP_COMPLEVEL = 0

#: The papers every file cites.
REFERENCES = ("Nesterenko, Dynamics of Heterogeneous Materials (Springer, 2001); "
              "Coste, Falcon & Fauve, Phys. Rev. E 56, 6104 (1997)")

#: Leading dims whose entries are runs (a chunk holds whole runs).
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


def check_complevel(complevel: Any, name: str = "complevel") -> int:
    """``complevel`` as an int, or an :class:`InputError` naming ``name`` unless it is a whole number 0 to 4.

    0 writes no zlib and no shuffle filter (Fletcher-32 checksums and the chunks stay); 1 (fast) to 4
    compress with zlib at that level after the shuffle filter.
    """
    if isinstance(complevel, (bool, np.bool_)) or not isinstance(complevel, (int, np.integer)) \
            or not 0 <= complevel <= 4:
        raise InputError(f"{name}: expected a whole number from 0 (no compression) to 4, got {complevel!r}")
    return int(complevel)


def netcdf_encoding(ds, complevel: int = COMPLEVEL) -> dict[str, dict[str, Any]]:
    """The per-variable encoding of ``ds`` (fill values, compression, checksums, chunks).

    ``complevel`` 0 leaves out zlib and shuffle; every array keeps its Fletcher-32 checksum and chunks.
    """
    level = check_complevel(complevel)
    enc: dict[str, dict[str, Any]] = {}
    for name, var in ds.variables.items():
        e: dict[str, Any] = {}
        if name in ds.coords or not np.issubdtype(var.dtype, np.floating):
            e["_FillValue"] = None
        if var.dtype.kind in "OUS":
            enc[name] = e
            continue
        if var.ndim >= 1 and var.size > 0:  # checksummed and compressed (HDF5 filters need chunks)
            if level:
                e.update(zlib=True, complevel=level, shuffle=True, fletcher32=True)
            else:
                e.update(zlib=False, shuffle=False, fletcher32=True)
            shape = list(var.shape)
            if var.ndim >= 2 and var.dims[0] in _RUN_DIMS:
                e["chunksizes"] = _run_chunks(var.shape, var.dtype.itemsize)
            else:
                e["chunksizes"] = tuple(shape)
        enc[name] = e
    return enc


def _run_chunks(shape: tuple[int, ...], itemsize: int) -> tuple[int, ...]:
    """Chunk shape of an array of runs (first dim ``lam``, ``point`` or ``method``, then ``time``, ...):
    whole runs, as many as :data:`RUN_CHUNK_BYTES` holds (at least one); a run above :data:`CHUNK_BYTES`
    alone, split along its second dim.

    Each chunk passes through the filters on its own (zlib resets its tables for every chunk): a
    chunk of one short run, a few kilobytes, costs about as much to write as its compression.
    """
    row_bytes = max(int(np.prod(shape[2:], dtype=np.int64)) * itemsize, 1)
    along = max(1, min(shape[1], CHUNK_BYTES // row_bytes))
    if along < shape[1]:                        # a long run: split along time, one run per chunk
        return (1, along, *shape[2:])
    runs = max(1, min(shape[0], RUN_CHUNK_BYTES // max(along * row_bytes, 1)))
    return (runs, along, *shape[2:])


def write_netcdf(ds, path: str | os.PathLike, *, overwrite: bool = True, complevel: int = COMPLEVEL,
                 make_folder: bool = False) -> Path:
    """Write ``ds`` to a netCDF-4 file atomically with the package's encoding; return the path.

    ``overwrite=False`` refuses an existing file (an InputError naming ``overwrite``); ``complevel``
    is the zlib level, 0 (no compression) to 4 (:func:`check_complevel`).
    """
    encoding = netcdf_encoding(ds, check_complevel(complevel))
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
#: The global attribute that holds what is left of the scenes once their per-bead and
#: per-contact arrays are variables (a few hundred bytes a run).
SCENE_RECORD_ATTR = "scenes_json"

#: The attribute of files written before the scene record had variables: every scene in full,
#: as JSON (1.8 MB for 3000 beads). Still read.
LEGACY_SCENE_RECORD_ATTR = "params_json"

#: Variables of the scene record: name -> (chain dict key, dim, attributes).
SCENE_VARIABLES: dict[str, tuple[str, str, dict[str, str]]] = {
    "chain_radius": ("radius", "chain_bead", {"long_name": "bead radius (every bead of the chain)", "units": "m"}),
    "chain_mass": ("mass", "chain_bead", {"long_name": "bead mass (every bead of the chain)", "units": "kg"}),
    "contact_k": ("k", "chain_contact", {"long_name": "contact constant k of F = k delta^p", "units": "N m-p",
                                         "comment": "units N m^-p with p the contact's exponent"}),
    "contact_p": ("p", "chain_contact", {"long_name": "contact exponent p of F = k delta^p", "units": "1"}),
    "chain_background_damping": ("background_damping", "chain_bead",
                                 {"long_name": "background damping eta of each bead against the fixed frame "
                                               "(force -eta v)", "units": "kg s-1"}),
}
_MATERIAL_FIELDS = {
    "youngs_modulus": {"long_name": "Young's modulus", "units": "Pa"},
    "poisson_ratio": {"long_name": "Poisson's ratio", "units": "1"},
    "density": {"long_name": "density", "units": "kg m-3"},
}


def _chain_arrays(chain: Mapping[str, Any]) -> tuple[dict[str, Any], dict[str, Any]]:
    """Split a chain dict into ``(arrays by variable name, the rest)``; any further per-bead or
    per-contact list (a contact law's names and constants) becomes a ``chain_*``/``contact_*`` variable."""
    m = len(chain["radius"])
    arrays: dict[str, Any] = {}
    rest: dict[str, Any] = {}
    known = {key: name for name, (key, _, _) in SCENE_VARIABLES.items()}
    for key, value in chain.items():
        if key in known:
            arrays[known[key]] = value
        elif key == "materials" and isinstance(value, list) and all(isinstance(v, Mapping) for v in value):
            arrays["materials"] = value
        elif (key == "law" and isinstance(value, list) and len(value) == m - 1 and m > 2
              and all(isinstance(v, Mapping) and isinstance(v.get("name"), str) for v in value)):
            arrays.update(_law_arrays(value))       # one law per contact: its name and constants on the contact
        elif (isinstance(value, list) and len(value) in (m, m - 1) and m > 2
              and all(isinstance(v, (str, int, float)) and not isinstance(v, bool) for v in value)):
            arrays[("chain_" if len(value) == m else "contact_") + str(key)] = value
        else:
            rest[key] = value
    return arrays, rest


#: Prefix of the per-contact variables of a chain's contact laws: ``contact_law`` (the name) and
#: ``contact_law_<constant>`` (NaN where the contact's law has no such constant).
LAW_VARIABLE = "contact_law"


def _law_arrays(laws: list) -> dict[str, list]:
    """Per-contact law dicts ``[{"name": ..., <constant>: value}, ...]`` as per-contact columns."""
    constants = list(dict.fromkeys(k for d in laws for k in d if k != "name"))
    out: dict[str, list] = {LAW_VARIABLE: [d["name"] for d in laws]}
    for k in constants:
        out[f"{LAW_VARIABLE}_{k}"] = [float(d[k]) if k in d else float("nan") for d in laws]
    return out


def _law_attrs(name: str) -> dict[str, str]:
    """``long_name`` and ``units`` of a per-contact law variable, from the laws' parameters."""
    from .contacts import known_laws

    if name == LAW_VARIABLE:
        return {"long_name": "contact law of each contact (chainode.contacts)"}
    const = name[len(LAW_VARIABLE) + 1:]
    for cls in known_laws().values():
        for par in cls.parameters:
            if par.name == const:
                return {"long_name": f"{par.description} of each contact's law (NaN: its law has none)",
                        "units": par.unit}
    return {"long_name": f"{const} of each contact's law (NaN: its law has none)"}


def _laws_from_columns(chain: dict) -> None:
    """Undo :func:`_law_arrays` in a chain dict read back from the variables (in place)."""
    prefix = "law_"
    cols = {k[len(prefix):]: chain.pop(k) for k in [k for k in chain if k.startswith(prefix)]}
    names = chain.get("law")
    if not isinstance(names, list) or not all(isinstance(n, str) for n in names):
        return
    chain["law"] = [{"name": n, **{k: v[i] for k, v in cols.items() if v[i] == v[i]}} for i, n in enumerate(names)]


def scene_record(scenes: Sequence[Any], lam: Sequence[float] | None = None) -> tuple[dict, dict[str, Any]]:
    """What a file stores about the scenes of its runs: ``(variables, global attributes)``.

    Per-bead data (radius, mass, material) lie on a ``chain_bead`` dim (every bead of the
    chain, labels 1..M; the recorded beads are the ``bead`` dim), per-contact data (k, p,
    static overlap ``delta0``, and any further per-contact parameter such as a contact
    law's name and constants) on ``chain_contact``, materials in a small ``material``
    table. Runs with one chain share 1-D variables; runs with different chains of one
    length get a leading ``lam``. What is left (walls, static force, impact, window,
    striker) is the small JSON attribute ``scenes_json``. (Runs with chains of different
    lengths keep their chains in that attribute.)

    Parameters
    ----------
    scenes : sequence of Scene or of scene dicts (:meth:`~chainode.Scene.to_dict`)
        One per run, in the order of the runs.
    lam : sequence of float, optional
        Each run's factor λ (default: no λ, a file of one scene).

    Returns
    -------
    variables : dict
        Variables to add to the dataset, ``{name: (dims, values, attrs)}``, coordinates
        ``chain_bead``, ``chain_contact`` and ``material`` among them.
    attrs : dict
        Global attributes to add: ``scenes_json``.
    """
    from .chain import Chain

    objs = list(scenes)
    dicts = [s if isinstance(s, Mapping) else s.to_dict() for s in objs]
    record: dict[str, Any] = {"format": 2}
    if lam is not None:
        record["lam"] = [float(v) for v in lam]
    chains = [d["chain"] for d in dicts]
    texts = [json_text(c) for c in chains]
    lengths = {len(c["radius"]) for c in chains}
    shared = len(set(texts)) == 1
    if not shared and (len(lengths) != 1 or lam is None):
        record["scenes"] = dicts                 # chains of different lengths: kept whole
        return {}, {SCENE_RECORD_ATTR: json_text(record)}
    m = lengths.pop()
    split = [_chain_arrays(c) for c in (chains[:1] if shared else chains)]
    if len({tuple(sorted(a)) for a, _ in split}) > 1:   # runs with other per-contact data (other laws): kept whole
        record["scenes"] = dicts
        return {}, {SCENE_RECORD_ATTR: json_text(record)}
    materials: list[str] = []
    for arrays, _ in split:
        for mat in arrays.get("materials") or []:
            t = json_text(mat)
            if t not in materials:
                materials.append(t)
    lead = () if shared else ("lam",)

    def stack(values: list) -> np.ndarray:
        arr = np.asarray(values if not shared else values[0])
        return arr.astype(object) if arr.dtype.kind in "US" else arr

    variables: dict[str, tuple] = {
        "chain_bead": ("chain_bead", np.arange(1, m + 1, dtype=np.int64),
                       {"long_name": "bead label, every bead of the chain (1-based)", "units": "1"}),
        "chain_contact": ("chain_contact", np.arange(1, m, dtype=np.int64),
                          {"long_name": "contact label, every contact of the chain (c joins beads c and c+1)",
                           "units": "1"}),
    }
    names = [n for n in split[0][0] if n != "materials"]
    for name in names:
        dim = "chain_bead" if name.startswith("chain_") else "chain_contact"
        attrs = dict(SCENE_VARIABLES[name][2]) if name in SCENE_VARIABLES else (
            _law_attrs(name) if name.startswith(LAW_VARIABLE) else {
                "long_name": f"{name.split('_', 1)[1].replace('_', ' ')} of each {dim.split('_')[1]}"})
        values = stack([a[name] for a, _ in split])
        if values.dtype.kind in "if" and "units" not in attrs:
            attrs["units"] = "1"
        if name == "contact_k":
            ps = {float(v) for a, _ in split for v in a["contact_p"]}
            if len(ps) == 1:                       # one exponent: a unit UDUNITS can parse
                attrs["units"] = f"N m-{ps.pop():g}"
        variables[name] = ((*lead, dim), values, attrs)
    if materials:
        table = [json.loads(t) for t in materials]
        variables["material"] = ("material", np.arange(len(table), dtype=np.int64),
                                 {"long_name": "index of a bead material", "units": "1"})
        variables["material_name"] = ("material", np.array([str(t.get("name", "")) for t in table], dtype=object),
                                      {"long_name": "name of the bead material"})
        for field, attrs in _MATERIAL_FIELDS.items():
            variables[field] = ("material", np.array([float(t[field]) for t in table]), dict(attrs))
        index = [[materials.index(json_text(mat)) for mat in a["materials"]] for a, _ in split]
        variables["chain_material"] = ((*lead, "chain_bead"), np.asarray(index if not shared else index[0],
                                                                         dtype=np.int32),
                                       {"long_name": "material of each bead (index on the material dim)",
                                        "units": "1"})
    delta0 = [Chain.from_dict(c).delta0 for c in (chains[:1] if shared else chains)]
    variables["contact_delta0"] = ((*lead, "chain_contact"), np.asarray(delta0[0] if shared else delta0),
                                   {"long_name": "static overlap of each contact (precompression)", "units": "m"})
    scenes_left = []
    for i, d in enumerate(dicts):
        left = {k: v for k, v in d.items() if k != "chain"}
        left["chain"] = split[0 if shared else i][1]
        if left.get("t_out") is not None:
            left["t_out"] = [float(v) for v in left["t_out"]]
            if len(left["t_out"]) > 16:
                left["t_out"] = "time_phys"          # the run's output times: that coordinate
        if isinstance(left.get("beads"), list) and len(left["beads"]) > 16:
            left["beads"] = "bead"                   # the recorded beads: that coordinate
        scenes_left.append(left)
    record["scenes"] = scenes_left
    record["materials"] = bool(materials)
    record["variables"] = names
    return variables, {SCENE_RECORD_ATTR: json_text(record)}


class _NotHere(Exception):
    """The run of a record is not in this (sub)set of the dataset's runs."""


def _row(ds, name: str, lam: float | None):
    var = ds[name]
    if "lam" in var.dims:
        lams = np.asarray(ds["lam"].values, dtype=float)
        hits = np.flatnonzero(np.isclose(lams, float(lam), rtol=1e-12, atol=0.0))
        if hits.size == 0:
            raise _NotHere(lam)
        var = var.isel(lam=int(hits[0]))
    return np.asarray(var.values)


def read_scene_record(ds) -> dict[str, list]:
    """The scene record of a file: ``{"lam": [...], "scenes": [Scene.to_dict() of each run]}``.

    Reads the variables and ``scenes_json`` attribute :func:`scene_record` writes, and the
    ``params_json`` attribute of older files.

    Raises
    ------
    DataError
        If the dataset has no scene record or it is malformed; the message says which.
    """
    text = ds.attrs.get(SCENE_RECORD_ATTR)
    legacy = text is None
    name = LEGACY_SCENE_RECORD_ATTR if legacy else SCENE_RECORD_ATTR
    if legacy:
        text = ds.attrs.get(LEGACY_SCENE_RECORD_ATTR)
    if not isinstance(text, str):
        raise DataError(f"{SCENE_RECORD_ATTR}: the dataset has no {SCENE_RECORD_ATTR} (or older "
                        f"{LEGACY_SCENE_RECORD_ATTR}) attribute; it was not written by chainode.to_dataset")
    try:
        d = json.loads(text)
    except json.JSONDecodeError as e:
        raise DataError(f"{name}: not valid JSON ({e})") from None
    if not isinstance(d, dict) or not isinstance(d.get("scenes"), list) or not isinstance(d.get("lam"), list):
        raise DataError(f"{name}: expected a JSON object with 'lam' and 'scenes' lists")
    if len(d["scenes"]) != len(d["lam"]):
        raise DataError(f"{name}: {len(d['scenes'])} scenes for {len(d['lam'])} lam values")
    bad = [i for i, scene in enumerate(d["scenes"]) if not isinstance(scene, dict)
           or (not legacy and "variables" in d and not isinstance(scene.get("chain"), dict))]
    if bad:
        raise DataError(f"{name}: scene {bad[0]} is {d['scenes'][bad[0]]!r}, not a JSON object "
                        "describing a scene (the attribute was edited or damaged)")
    if legacy or "variables" not in d:
        return {"lam": d["lam"], "scenes": d["scenes"]}
    try:
        scenes, lams = [], []
        for lam, left in zip(d["lam"], d["scenes"]):
            scene = dict(left)
            chain = dict(scene.pop("chain"))
            try:
                for var in d["variables"]:
                    key = SCENE_VARIABLES[var][0] if var in SCENE_VARIABLES else var.split("_", 1)[1]
                    chain[key] = _row(ds, var, lam).tolist()
            except _NotHere:           # a subset of the runs (ds.isel(lam=...)) lacks this one
                continue
            _laws_from_columns(chain)
            if d.get("materials"):
                index = _row(ds, "chain_material", lam)
                table = [{"youngs_modulus": float(ds["youngs_modulus"].values[j]),
                          "poisson_ratio": float(ds["poisson_ratio"].values[j]),
                          "density": float(ds["density"].values[j]), "name": str(ds["material_name"].values[j])}
                         for j in range(ds.sizes["material"])]
                chain["materials"] = [table[int(j)] for j in index]
            else:
                chain.setdefault("materials", None)
            scene["chain"] = chain
            if scene.get("t_out") == "time_phys":
                scene["t_out"] = _row(ds, "time_phys", lam).tolist()
            if scene.get("beads") == "bead":
                scene["beads"] = np.asarray(ds["bead"].values).tolist()
            scenes.append(scene)
            lams.append(lam)
    except (KeyError, ValueError, TypeError, IndexError) as e:
        raise DataError(f"{SCENE_RECORD_ATTR}: the scene variables are missing or malformed "
                        f"({type(e).__name__}: {e})") from None
    return {"lam": lams, "scenes": scenes}
