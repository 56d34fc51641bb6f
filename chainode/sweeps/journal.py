"""Who writes a sweep folder, and what in it can be trusted on resume.

Three guarantees, each in one place:

- **One writer per folder.** :class:`FolderLock` holds an exclusive lock on ``DIR/.lock``
  (``flock``) for the whole run and writes into it who holds it (process, host, start
  time, command). A second run into the same folder is refused at once with a message
  naming the first; the lock goes with its process, so a killed run never leaves the
  folder locked.
- **Computed points reach disk as they finish.** Each point's result is written by the
  parent to ``DIR/.points/point_<index>.npz`` (atomically, zip CRC-checked, no pickles)
  as soon as its worker returns it, within the time of one point; a block file is
  assembled when its last point is in and its point files are then removed. A kill
  loses only the points being computed at that moment (one per worker). The points of a
  group of images (:mod:`chainode.sweeps.symmetry`) are written together, as one
  ``DIR/.points/bundle_<first index>.npz``, removed once all of them are in block files.
- **Resume trusts contents, not names.** Every block file is read in full (its Fletcher-32
  checksums are verified by the read) and must hold exactly the points the configuration
  assigns it: same sweep, same block number, the same point indices and swept values. A
  point file must name its point and the sweep. What fails is set aside
  (``block_000003.nc.rejected``, never deleted: it may be someone's data) and recomputed;
  the run says so.
"""

from __future__ import annotations

import contextlib
import datetime as _dt
import hashlib
import json
import os
import socket
import sys
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import DataError, InputError
from ..files import atomic_path
from .worker import TIME_ARRAYS

__all__ = ["LOCK_FILE", "POINTS_DIR", "FolderLock", "spec_digest", "PointJournal", "block_problem",
           "set_aside"]

#: The lock file of a sweep folder.
LOCK_FILE = ".lock"
#: The folder of per-point results not yet gathered into a block file.
POINTS_DIR = ".points"

_ARRAYS = (*TIME_ARRAYS, "radius", "mass")


def spec_digest(spec_text: str) -> str:
    """A short fingerprint of a sweep configuration: of its text as every block file holds it
    (:func:`chainode.sweeps.store.sweep_text`, ``json.dumps(spec.identity(), sort_keys=True)``)."""
    return hashlib.sha256(spec_text.encode()).hexdigest()[:16]


class FolderLock:
    """An exclusive, process-lifetime lock on a sweep folder (see the module docstring)."""

    def __init__(self, folder: Path) -> None:
        self.folder = Path(folder)
        self.path = self.folder / LOCK_FILE
        self._fd: int | None = None

    def __enter__(self) -> FolderLock:
        import fcntl

        fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o666)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            try:
                owner = os.pread(fd, 4096, 0).decode("utf-8", "replace").strip()
                info = json.loads(owner)
                who = (f"process {info.get('pid')} on {info.get('host')}, started {info.get('started')}: "
                       f"{info.get('command')}")
            except (OSError, ValueError):
                who = "a process that has not said who it is yet"
            os.close(fd)
            raise InputError(f"out: another chainode sweep is writing into {str(self.folder)!r} ({who}); one "
                             "run per folder: wait for it to finish (it resumes nothing twice), stop it, or use "
                             "another folder") from None
        except OSError as e:  # a file system without locks: say so rather than race
            os.close(fd)
            raise InputError(f"out: cannot lock {str(self.path)!r} ({e.strerror or e}); the sweep folder must be on "
                             "a file system with file locks (flock)") from None
        info = {"pid": os.getpid(), "host": socket.gethostname(),
                "started": _dt.datetime.now(_dt.UTC).replace(microsecond=0).isoformat(),
                "command": " ".join([os.path.basename(sys.argv[0] or "python"), *sys.argv[1:]])[:300]}
        os.ftruncate(fd, 0)
        os.pwrite(fd, (json.dumps(info) + "\n").encode(), 0)
        self._fd = fd
        return self

    def __exit__(self, *exc: Any) -> None:
        if self._fd is not None:
            with contextlib.suppress(OSError):
                os.ftruncate(self._fd, 0)
            os.close(self._fd)  # releases the lock
            self._fd = None


def set_aside(path: Path) -> Path:
    """Rename a file that failed its check to ``<name>.rejected[.n]`` (a link is renamed, not its target)."""
    target = path.with_name(path.name + ".rejected")
    n = 1
    while target.exists() or target.is_symlink():
        target = path.with_name(f"{path.name}.rejected.{n}")
        n += 1
    os.rename(path, target)
    return target


class PointJournal:
    """Per-point results of one sweep, on disk until their block file is written."""

    def __init__(self, folder: Path, digest: str) -> None:
        self.dir = Path(folder) / POINTS_DIR
        self.digest = digest
        self._bundles: dict[Path, set[int]] = {}   # bundle file -> its points not yet in a block file
        self._files: set[int] = set()             # points with a file of their own (found on disk or written)
        if self.dir.is_dir():
            with os.scandir(self.dir) as entries:
                for entry in entries:
                    name = entry.name
                    index = name[6:-4]
                    if name.startswith("point_") and name.endswith(".npz") and index.isascii() and index.isdigit():
                        self._files.add(int(index))

    def path(self, index: int) -> Path:
        return self.dir / f"point_{index:09d}.npz"

    def write(self, index: int, record: dict) -> None:
        """Write one point's record (the worker's result) atomically."""
        self.dir.mkdir(exist_ok=True)
        arrays = {name: np.asarray(record[name]) for name in _ARRAYS if record.get(name) is not None}
        meta = {"index": int(index), "digest": self.digest, "impact_velocity": float(record["impact_velocity"]),
                "stats": record["stats"]}
        # no flush to disk: a point lost to a power cut is recomputed (read() checks every file)
        with atomic_path(self.path(index), durable=False) as tmp, open(tmp, "wb") as f:
            np.savez(f, __meta__=np.array(json.dumps(meta, allow_nan=True)), **arrays)
        self._files.add(int(index))

    def read(self, index: int) -> dict | None:
        """The record of point ``index`` if its file is whole and belongs to this sweep, else None (set aside)."""
        path = self.path(index)
        if index not in self._files or not path.is_file():
            return None
        try:
            with np.load(path, allow_pickle=False) as z:
                meta = json.loads(str(z["__meta__"]))
                record = {name: (np.array(z[name]) if name in z.files else None) for name in _ARRAYS}
            if meta.get("index") != index or meta.get("digest") != self.digest:
                raise DataError("it belongs to another point or sweep")
            record["impact_velocity"] = float(meta["impact_velocity"])
            record["stats"] = dict(meta["stats"])
        except Exception:  # noqa: BLE001 - a damaged point file is recomputed, whatever is wrong with it
            with contextlib.suppress(OSError):
                set_aside(path)
            self._files.discard(index)
            return None
        return record

    def remove(self, indices) -> None:
        """Delete the journal's files of points now in a block file (only files that are there are touched)."""
        for i in indices:
            if i in self._files:
                with contextlib.suppress(FileNotFoundError):
                    self.path(i).unlink()
                self._files.discard(i)
        self._release(indices)

    # ------------------------------------------------------------------ bundles
    # The points of a group of images (chainode.sweeps.symmetry) reach disk together, as one file:
    # writing (and later deleting) one small file per rescaled point would cost more than computing it.
    def bundle_path(self, first: int) -> Path:
        return self.dir / f"bundle_{first:09d}.npz"

    def write_bundle(self, records: dict[int, dict]) -> None:
        """Write the records of several points (the members of a group) atomically, as one file."""
        indices = sorted(records)
        rows = [records[i] for i in indices]
        arrays = {}
        for name in _ARRAYS:
            present = [r.get(name) is not None for r in rows]
            if any(present) and not all(present):
                raise AssertionError(name)  # pragma: no cover - every point of a sweep records the same
            if all(present):
                arrays[name] = np.stack([np.asarray(r[name]) for r in rows])
        meta = {"indices": indices, "digest": self.digest,
                "impact_velocity": [float(r["impact_velocity"]) for r in rows], "stats": [r["stats"] for r in rows]}
        self.dir.mkdir(exist_ok=True)
        with atomic_path(self.bundle_path(indices[0]), durable=False) as tmp, open(tmp, "wb") as f:
            np.savez(f, __meta__=np.array(json.dumps(meta, allow_nan=True)), **arrays)
        self._bundles[self.bundle_path(indices[0])] = set(indices)

    def read_bundles(self) -> dict[int, dict]:
        """The records of every whole bundle of this sweep on disk (a damaged or foreign one is set aside)."""
        out: dict[int, dict] = {}
        if not self.dir.is_dir():
            return out
        for path in sorted(self.dir.glob("bundle_*.npz")):
            try:
                with np.load(path, allow_pickle=False) as z:
                    meta = json.loads(str(z["__meta__"]))
                    arrays = {name: np.array(z[name]) for name in _ARRAYS if name in z.files}
                if meta.get("digest") != self.digest:
                    raise DataError("it belongs to another sweep")
                indices = [int(i) for i in meta["indices"]]
                got = {}
                for k, i in enumerate(indices):
                    rec = {name: (arrays[name][k] if name in arrays else None) for name in _ARRAYS}
                    rec["impact_velocity"] = float(meta["impact_velocity"][k])
                    rec["stats"] = dict(meta["stats"][k])
                    got[i] = rec
            except Exception:  # noqa: BLE001 - a damaged bundle is recomputed, whatever is wrong with it
                with contextlib.suppress(OSError):
                    set_aside(path)
                continue
            self._bundles[path] = set(indices)
            out.update(got)
        return out

    def _release(self, indices) -> None:
        """Delete the bundles whose every point is now in a block file."""
        gone = set(indices)
        for path, left in list(self._bundles.items()):
            left -= gone
            if not left:
                with contextlib.suppress(FileNotFoundError):
                    path.unlink()
                del self._bundles[path]

    def tidy(self) -> None:
        """Remove the journal's folder once no point is left in it (a finished sweep holds only its files)."""
        with contextlib.suppress(OSError):
            self.dir.rmdir()


def block_problem(ds: Any, *, block: int, spec_json: str, points: list[int], swept: dict[str, np.ndarray],
                  sweep_format: str) -> str | None:
    """Why a block file read from disk is not block ``block`` of this sweep, or None if it is."""
    attrs = ds.attrs
    if attrs.get("sweep_format") != sweep_format:
        return f"format {attrs.get('sweep_format')!r}, expected {sweep_format!r}"
    if "block" in attrs and str(attrs["block"]) != str(block):   # blocks carry no number now: their points say it
        return f"it says it is block {attrs.get('block')!r}"
    try:
        same = json.loads(str(attrs.get("sweep_json"))) == json.loads(spec_json)
    except ValueError:
        same = False
    if not same:
        return "it belongs to another sweep (its configuration differs)"
    if "point" not in ds.coords or ds["point"].values.tolist() != list(points):
        got = ds["point"].values.tolist() if "point" in ds.coords else None
        return f"it holds points {got}, expected {list(points)}"
    for key, values in swept.items():
        want = values[points[0]:points[-1] + 1]
        if key not in ds.coords:
            return f"it has no coordinate {key!r}"
        got = ds[key].values
        equal = (np.array_equal(got, want, equal_nan=True) if np.asarray(want).dtype.kind in "fc"
                 else np.array_equal(got.astype(str), np.asarray(want).astype(str)))
        if not equal:
            return f"its {key} values differ from the configuration's"
    return None
