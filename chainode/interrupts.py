"""Interrupts (Ctrl-C) that arrive while chainode writes a file.

A ``KeyboardInterrupt`` raised in the middle of a netCDF write can leave the HDF5
library or xarray's file manager holding a lock that the clean-up then waits on for
ever (a process hung until a second Ctrl-C, a forked worker hung for minutes). So a
write runs inside :func:`deferred_interrupt`: a SIGINT that arrives meanwhile is only
remembered, and acted on at the next safe point:

- :func:`to_netcdf` (through :func:`interruptible`) cuts the large variables of a dataset into their storage
  chunks (a few MB each) and checks for a held interrupt before each chunk is written:
  the write is then abandoned cleanly (the file closed, the temporary file removed,
  the target left as it was) within one chunk's time, a fraction of a second;
- otherwise the write finishes and the interrupt is raised as soon as it is done.

Examples
--------
>>> from chainode.interrupts import deferred_interrupt
>>> with deferred_interrupt("notes.txt") as held:
...     held.check()                           # raises KeyboardInterrupt if Ctrl-C was pressed
"""

from __future__ import annotations

import contextlib
import signal
import sys
import threading
from collections.abc import Iterator
from typing import Any

__all__ = ["HeldInterrupt", "deferred_interrupt", "interruptible", "to_netcdf"]


class _Abandon(Exception):
    """Raised at a chunk boundary to abandon a write (an ordinary exception: the clean-up runs normally)."""


class HeldInterrupt:
    """The state of one :func:`deferred_interrupt` block."""

    def __init__(self, what: str) -> None:
        self.what = what
        self.received = False

    def hold(self, signum: int, frame: Any) -> None:  # noqa: ARG002 - signal handler signature
        if not self.received:
            print(f"chainode: interrupt received; stopping the write of {self.what} at the next chunk",
                  file=sys.stderr, flush=True)
        self.received = True

    def check(self) -> None:
        """Abandon the write (an internal exception, turned into KeyboardInterrupt on exit) if interrupted."""
        if self.received:
            raise _Abandon(self.what)


@contextlib.contextmanager
def deferred_interrupt(what: str) -> Iterator[HeldInterrupt]:
    """Hold back SIGINT while the body runs; deliver it as ``KeyboardInterrupt`` at a safe point.

    Parameters
    ----------
    what : str
        What is being written (a path), for the one line printed on standard error
        when an interrupt is held back.

    Yields
    ------
    HeldInterrupt
        Its ``check()`` abandons the body at a safe point once an interrupt arrived.

    Notes
    -----
    Only the main thread receives signals: called from another thread, or with SIGINT
    ignored, nothing is held (``check()`` never fires). A held interrupt is delivered with
    the handler installed before (by default a ``KeyboardInterrupt``) when the body
    returns or is abandoned.
    """
    held = HeldInterrupt(what)
    if threading.current_thread() is not threading.main_thread():
        yield held
        return
    previous = signal.getsignal(signal.SIGINT)
    if previous in (signal.SIG_IGN, None):
        yield held
        return
    signal.signal(signal.SIGINT, held.hold)
    try:
        yield held
    except _Abandon:
        pass
    finally:
        signal.signal(signal.SIGINT, previous)
    if held.received:
        signal.raise_signal(signal.SIGINT)
        raise KeyboardInterrupt  # the previous handler did not raise (a custom one): stop all the same


def interruptible(ds: Any, encoding: dict, held: HeldInterrupt, *, min_bytes: int = 2**22) -> Any:
    """``ds`` with each variable of at least ``min_bytes`` split into its storage chunks, checked between them.

    The variables become dask arrays whose chunks are the ``chunksizes`` of their
    ``encoding``; written by :func:`to_netcdf` (dask's synchronous scheduler: one chunk
    made, then stored, then the next), ``held.check()`` runs before each chunk. Without
    dask (an optional dependency) ``ds`` is returned as it is, and a held interrupt waits
    for the end of the write.
    """
    try:
        import dask.array as da
    except ImportError:  # pragma: no cover - dask is installed with chainode[dask]
        return ds

    def checked(block):
        held.check()
        return block

    out = ds.copy()
    for name, var in ds.data_vars.items():
        chunks = encoding.get(name, {}).get("chunksizes")
        if chunks is None or var.nbytes < min_bytes:
            continue
        arr = da.from_array(var.values, chunks=tuple(chunks)).map_blocks(checked, dtype=var.dtype)
        out[name] = var.copy(data=arr)
    return out


def to_netcdf(ds: Any, path: Any, encoding: dict, held: HeldInterrupt) -> None:
    """``ds.to_netcdf(path)`` (netCDF-4), abandoned at the next chunk once ``held`` has an interrupt."""
    out = interruptible(ds, encoding, held)
    try:
        import dask
    except ImportError:  # pragma: no cover - dask is installed with chainode[dask]
        scheduler = contextlib.nullcontext()
    else:
        scheduler = dask.config.set(scheduler="synchronous")
    import netCDF4

    cache = netCDF4.get_chunk_cache()
    # A chunk cache smaller than one chunk: each chunk is compressed and written when it is stored,
    # not all of them at the close (one long call into HDF5 that no interrupt stops)
    netCDF4.set_chunk_cache(2**20, 1, 0.75)
    try:
        with scheduler:
            out.to_netcdf(path, mode="w", format="NETCDF4", engine="netcdf4", encoding=encoding)
    finally:
        netCDF4.set_chunk_cache(*cache)
