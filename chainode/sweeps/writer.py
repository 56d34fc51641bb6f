"""Writing a sweep's block files: in the parent, or several at once on the sweep's own process pool.

A block file is written by :func:`chainode.sweeps.store.write_block` (the package's one netCDF
encoder and atomic writer) wherever it is written, so the file is the same. Most blocks are
written by the parent as their last point comes back, while the workers go on solving. When
several blocks are complete at once (the members of a group of images, rescaled from one
solve, :mod:`chainode.sweeps.symmetry`), the parent would write them one after the other
with the workers idle: compressing the arrays (zlib) is most of a block's write. Then, if the
sweep runs on a local process pool that it started itself (its workers share this machine's
file system), :class:`BlockWriter` hands the writes to the pool's workers, at most
:data:`WRITES_IN_FLIGHT_PER_WORKER` per worker at a time (the parent builds the next
block's dataset meanwhile). On an executor given by the caller or a Dask cluster, whose
workers may not see the output folder, the parent writes every block.

A write that fails in a worker leaves no file (the writer is atomic: the temporary file is
removed, the target left as it was); the writer then waits for the other writes in flight
and raises a :class:`~chainode.errors.WriteError` naming the block. The blocks written are
kept; the next run computes the rest. An interrupt or an error of the sweep waits for the
writes already running (pool workers ignore Ctrl-C, so they finish or fail cleanly) and
cancels the others.
"""

from __future__ import annotations

import contextlib
import time
from collections.abc import Callable
from concurrent.futures import FIRST_COMPLETED, Executor, Future, wait
from pathlib import Path

from ..errors import WriteError
from .store import write_block

__all__ = ["PARALLEL_MIN_BYTES", "WRITES_IN_FLIGHT_PER_WORKER", "BlockWriter", "load_write_modules"]

#: Least size (bytes of recorded arrays) of the blocks of a sweep of one task (a single group of images) for
#: which a pool is started to write them: below it, starting the workers (~0.05 s) costs more than sharing the
#: writes saves (compressing ~60 MB/s per core).
PARALLEL_MIN_BYTES = 8 * 2**20

#: Block writes handed to the pool at a time, per worker (each holds one block's dataset in memory
#: until its worker has it).
WRITES_IN_FLIGHT_PER_WORKER = 2


def load_write_modules() -> None:
    """Load here what a block write needs, by writing a tiny file once (in a temporary folder).

    Called before the pool's workers are forked, so that they inherit it: a freshly started
    process spends more on its first write (xarray imports ``dask.distributed`` to learn the
    scheduler, netCDF4 and HDF5 start) than on the write itself, a few tenths of a second.
    """
    import tempfile

    import numpy as np
    import xarray as xr

    from ..encoding import write_netcdf

    try:
        with tempfile.TemporaryDirectory(prefix="chainode-") as folder:
            write_netcdf(xr.Dataset({"x": (("point", "time"), np.zeros((1, 2)))}), Path(folder) / "x.nc")
    except OSError:       # no temporary folder to write in: the workers load it on their first write
        pass


class BlockWriter:
    """Writes block files, and says when each is on disk.

    Parameters
    ----------
    pool : concurrent.futures.Executor or None
        A local process pool whose workers may write into the sweep's folder; None: the
        parent writes every block.
    n_workers : int
        Workers of ``pool``.
    on_written : callable
        Called in the parent with the block index once that block's file is in place.
    timings : dict
        Its ``'writing'`` entry is increased by the parent's wall time spent writing or
        waiting for the pool's writes to finish (s).
    """

    def __init__(self, pool: Executor | None, n_workers: int, on_written: Callable[[int], None],
                 timings: dict) -> None:
        self.pool = pool
        self.limit = max(1, WRITES_IN_FLIGHT_PER_WORKER * max(1, int(n_workers)))
        self.on_written = on_written
        self.timings = timings
        self.pending: dict[Future, tuple[int, Path]] = {}

    def write(self, block: int, ds, path: Path, *, parallel: bool) -> None:
        """Write ``ds`` as block ``block`` at ``path``: here, or on the pool when ``parallel`` and there is one."""
        t = time.perf_counter()
        if self.pool is None or not parallel:
            write_block(ds, path)
            self.timings["writing"] += time.perf_counter() - t
            self.on_written(block)
            return
        while len(self.pending) >= self.limit:
            self._collect(wait(list(self.pending), return_when=FIRST_COMPLETED)[0])
        self.pending[self.pool.submit(write_block, ds, path)] = (block, path)
        self.timings["writing"] += time.perf_counter() - t

    def futures(self) -> list[Future]:
        """The writes in flight (to wait on together with the solves)."""
        return list(self.pending)

    def poll(self, finished=None) -> None:
        """Account for the writes that have finished (``finished``: those known to be done; default: look)."""
        done = [f for f in self.pending if f.done()] if finished is None else [f for f in finished if f in self.pending]
        if done:
            self._collect(done)

    def drain(self) -> None:
        """Wait for every write in flight; raise the first failure once all have ended."""
        t = time.perf_counter()
        while self.pending:
            self._collect(wait(list(self.pending), return_when=FIRST_COMPLETED)[0])
        self.timings["writing"] += time.perf_counter() - t

    def abandon(self) -> None:
        """Cancel the writes not yet started and wait for the running ones (no worker is killed mid-write)."""
        for fut in list(self.pending):
            if fut.cancel():
                del self.pending[fut]
        if self.pending:
            wait(list(self.pending))
        for fut, (block, _path) in sorted(self.pending.items(), key=lambda item: item[1][0]):
            if not fut.cancelled() and fut.exception() is None:
                with contextlib.suppress(Exception):   # a block written meanwhile is reported written
                    self.on_written(block)
        self.pending.clear()      # the next run checks each block file it finds

    def _collect(self, done) -> None:
        failed = None
        for fut in sorted(done, key=lambda f: self.pending[f][0]):
            block, path = self.pending.pop(fut)
            error = fut.exception()
            if error is None:
                self.on_written(block)
            elif failed is None:
                failed = (block, path, error)
        if failed is None:
            return
        block, path, error = failed
        self.abandon()                           # the other writes end first: no file half written
        if isinstance(error, WriteError):
            raise error
        raise WriteError(f"path: writing block {block} ({str(path)!r}) on a worker of the sweep's pool failed "
                         f"({type(error).__name__}: {error}); no file was left in its place; the blocks already "
                         "written are kept, run the sweep again to compute the rest") from error
