"""Files chainode writes: the one atomic writer.

Every file the package writes (datasets, sweep blocks and ``sweep.json``, figures,
benchmark results, the summaries of the studies) goes through :func:`atomic_path`:
the content is written to a temporary file in the target's own folder, given the
permissions a newly created file gets under the process's umask (``0o666 & ~umask``:
group-readable under the usual ``022`` or ``002``, so a results folder shared by a
group stays readable), and only then renamed into place. A reader therefore sees
either the old file or the complete new one, never a part; an interrupted or failed
write leaves the old file (or none) untouched and removes its temporary file.

Temporary files are named ``.<name>.<host>-<pid>.<random>.tmp`` beside their target
(:data:`TEMP_SUFFIX`). A process killed during a write (SIGKILL, a power cut) leaves its
temporary file behind; the next write to the same target removes the leftovers of
processes of this host that are no longer running (:func:`remove_stale_temps`), and never
the file of a writer that is still at work.

Examples
--------
>>> import pathlib, tempfile, shutil
>>> from chainode.files import atomic_path, write_text
>>> folder = pathlib.Path(tempfile.mkdtemp())
>>> with atomic_path(folder / "notes.txt") as tmp:
...     _ = tmp.write_text("complete or absent\\n")
>>> (folder / "notes.txt").read_text()
'complete or absent\\n'
>>> _ = write_text(folder / "notes.txt", "replaced\\n")
>>> sorted(p.name for p in folder.iterdir())        # no temporary file is left behind
['notes.txt']
>>> shutil.rmtree(folder)
"""

from __future__ import annotations

import contextlib
import errno
import glob
import json
import os
import re
import socket
import tempfile
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import Any

from .errors import InputError

__all__ = ["TEMP_SUFFIX", "atomic_path", "write_text", "write_json", "file_path", "new_file_mode", "current_umask",
           "remove_stale_temps", "DURABLE_ENV"]

#: Suffix of the temporary files :func:`atomic_path` writes beside their target.
TEMP_SUFFIX = ".tmp"


def current_umask() -> int:
    """The process's file-mode creation mask (read without changing it for long)."""
    mask = os.umask(0o077)
    os.umask(mask)
    return mask


def new_file_mode() -> int:
    """The permission bits an ordinary new file gets under the current umask (``0o666 & ~umask``)."""
    return 0o666 & ~current_umask()


def file_path(path: Any, name: str = "path") -> Path:
    """``path`` as a :class:`~pathlib.Path` of a file to write, or an :class:`InputError` naming ``name``."""
    if isinstance(path, bool) or not isinstance(path, (str, os.PathLike)):
        raise InputError(f"{name}: expected a file name (str or path-like), got {path!r}")
    p = Path(os.fspath(path))
    if not str(p) or p.is_dir():
        raise InputError(f"{name}: {str(p)!r} is a folder; give a file name")
    return p


def _exists_error(path: Path) -> InputError:
    return InputError(f"overwrite: {str(path)!r} already exists; pass overwrite=True to replace it")


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike, *, overwrite: bool = True, make_folder: bool = False,
                name: str = "path", durable: bool | None = None) -> Iterator[Path]:
    """Write a file atomically: yield a temporary path to write; rename it into place on success.

    Parameters
    ----------
    path : str or path-like
        The file to write.
    overwrite : bool
        Replace an existing file (default). With False an existing ``path`` is an
        :class:`~chainode.errors.InputError`, checked before anything is written and
        again at the rename (which then does not replace a file that appeared meanwhile).
    make_folder : bool
        Create the target's folder (and its parents) if missing. Default False: a
        missing folder is an InputError.
    name : str
        The argument name used in error messages.
    durable : bool, optional
        Flush the file and its folder to disk (see Notes). Default: yes, unless
        ``CHAINODE_DURABLE=0``; False for files whose loss costs only a recomputation and whose
        reader checks them (a sweep's per-point journal).

    Yields
    ------
    pathlib.Path
        A path in the target's folder, not yet existing as far as the caller is
        concerned (an empty file may be there): write the whole content to it.

    Notes
    -----
    The file gets mode ``0o666 & ~umask``, like a file created by ``open``. If the
    body raises, the temporary file is removed and the target is left as it was.
    The content is flushed to disk (``fsync``) before the rename and the folder after it,
    so a power cut too leaves the old file or the complete new one; a flush costs a few
    milliseconds per file. ``CHAINODE_DURABLE=0`` in the environment turns the flushes off
    (a kill of the process is still safe then; a power cut may lose the newest files).
    """
    if not isinstance(overwrite, bool):
        raise InputError(f"overwrite: expected True or False, got {overwrite!r}")
    if durable is not None and not isinstance(durable, bool):
        raise InputError(f"durable: expected True, False or None (the environment's default), got {durable!r}")
    target = file_path(path, name)
    folder = target.parent
    if make_folder:
        folder.mkdir(parents=True, exist_ok=True)
    elif not folder.is_dir():
        raise InputError(f"{name}: the folder {str(folder)!r} does not exist")
    if not overwrite and target.exists():
        raise _exists_error(target)
    remove_stale_temps(target)
    fd, tmp_name = tempfile.mkstemp(prefix=f".{target.name}.{_HOST}-{os.getpid()}.", suffix=TEMP_SUFFIX,
                                    dir=folder)
    os.close(fd)
    tmp = Path(tmp_name)
    try:
        yield tmp
        os.chmod(tmp, new_file_mode())
        durable = _durable() if durable is None else durable
        if durable:
            _fsync_file(tmp)
        if overwrite:
            os.replace(tmp, target)
        else:
            _rename_no_clobber(tmp, target)
        if durable:
            _fsync_folder(folder)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()
        raise


#: Environment variable that turns the flushes to disk off (``0``): see :func:`atomic_path`.
DURABLE_ENV = "CHAINODE_DURABLE"


def _durable() -> bool:
    """Whether writes are flushed to disk before and after the rename (default yes)."""
    return os.environ.get(DURABLE_ENV, "1").strip().lower() not in ("0", "false", "no", "off")


#: errno values of a file system or platform that cannot flush a file (the write goes on without it).
_NO_SYNC = frozenset(getattr(errno, n) for n in ("EINVAL", "ENOTSUP", "EOPNOTSUPP", "EROFS") if hasattr(errno, n))


def _fsync_file(path: Path) -> None:
    """Flush the content of ``path`` to disk (before it is renamed into place), where the file system can."""
    fd = os.open(path, os.O_RDWR)       # some platforms refuse to flush a descriptor opened read-only
    try:
        os.fsync(fd)
    except OSError as e:
        if e.errno not in _NO_SYNC:
            raise
    finally:
        os.close(fd)


def _fsync_folder(folder: Path) -> None:
    """Flush the folder's entry table, so that a rename survives a power cut (where the OS allows it)."""
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:                      # e.g. a platform that cannot open folders
        return
    try:
        os.fsync(fd)
    except OSError:                      # file systems that do not sync folders
        pass
    finally:
        os.close(fd)


_HOST = socket.gethostname().replace(os.sep, "_") or "localhost"


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # alive, another user's
        return True
    return True


def remove_stale_temps(path: str | os.PathLike) -> list[Path]:
    """Remove the temporary files that killed writers of ``path`` left beside it; return those removed.

    A temporary file is stale when the process named in it (``.<name>.<host>-<pid>.*.tmp``)
    ran on this host and is no longer alive. Files of other hosts (a shared file system) and
    of live processes are kept; so are names of another form.
    """
    target = Path(os.fspath(path))
    pattern = re.compile(rf"^\.{re.escape(target.name)}\.(?P<host>.+)-(?P<pid>\d+)\.[^.]+{re.escape(TEMP_SUFFIX)}$")
    removed = []
    folder = target.parent if str(target.parent) else Path(".")
    try:
        candidates = list(folder.glob(f".{glob.escape(target.name)}.*{TEMP_SUFFIX}"))
    except OSError:
        return removed
    for tmp in candidates:
        m = pattern.match(tmp.name)
        if m is None or m["host"] != _HOST or int(m["pid"]) == os.getpid() or _pid_alive(int(m["pid"])):
            continue
        with contextlib.suppress(FileNotFoundError, PermissionError):
            tmp.unlink()
            removed.append(tmp)
    return removed


def _rename_no_clobber(tmp: Path, path: Path) -> None:
    """Rename ``tmp`` to ``path`` unless ``path`` appeared meanwhile (a hard link is atomic)."""
    try:
        os.link(tmp, path)
    except FileExistsError:
        raise _exists_error(path) from None
    except OSError:  # file systems without hard links: fall back to a checked rename
        if path.exists():
            raise _exists_error(path) from None
        os.replace(tmp, path)
        return
    tmp.unlink()


def write_text(path: str | os.PathLike, text: str, *, overwrite: bool = True, make_folder: bool = False,
               name: str = "path") -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically; return the path written."""
    with atomic_path(path, overwrite=overwrite, make_folder=make_folder, name=name) as tmp:
        tmp.write_text(text, encoding="utf-8")
    return Path(os.fspath(path))


def write_json(path: str | os.PathLike, obj: Any, *, overwrite: bool = True, make_folder: bool = False,
               name: str = "path", flat: bool = False, **dump_kw: Any) -> Path:
    """Write ``obj`` as JSON (indented, sorted keys, a final newline) to ``path`` atomically.

    ``flat``: ``obj`` a mapping, one line per key, each value on its line without indentation (a
    configuration of thousands of points stays a file of a few lines, made by json's compiled encoder,
    which an indented dump does not use).
    """
    dump_kw = {"indent": 2, "sort_keys": True, **dump_kw}
    if flat:
        if not (isinstance(obj, Mapping) and all(isinstance(k, str) for k in obj)):
            raise ValueError(f"write_json: flat=True writes a mapping with string keys, got {type(obj).__name__}")
        inner = {**dump_kw, "indent": None}
        keys = sorted(obj) if dump_kw["sort_keys"] else list(obj)
        text = "{\n" + ",\n".join(f"  {json.dumps(k)}: {json.dumps(obj[k], **inner)}" for k in keys) + "\n}" \
            if obj else "{}"
    else:
        text = json.dumps(obj, **dump_kw)
    return write_text(path, text + "\n", overwrite=overwrite, make_folder=make_folder, name=name)
