"""Writing a sweep's block files: in the parent, or several at once on the sweep's own process pool.

A block file is written by :func:`chainode.sweeps.store.write_block` (the package's one netCDF
encoder and atomic writer) wherever it is written, so the file is the same. Most blocks are
written by the parent as their last point comes back, while the workers go on solving. When
several blocks are complete at once (the members of a group of images, rescaled from one
solve, :mod:`chainode.sweeps.symmetry`), the parent would write them one after the other
with the workers idle (a block's write is measured in docs/sweep.rst; at ``complevel = 2`` zlib
is most of it). Then, if the
sweep runs on a local process pool that it started itself (its workers share this machine's
file system), :class:`BlockWriter` hands the writes to the pool's workers, at most
:data:`WRITES_IN_FLIGHT_PER_WORKER` per worker at a time. What a worker is handed is a
:class:`BlockContent`: the records of the block's points solved directly and, for its
rescaled points, the representative's solution at the times they sample
(:class:`~chainode.sweeps.symmetry.GroupPart`); the worker rescales them and builds the
block's dataset itself, so the parent hands over a few kB instead of the block's arrays and
the rescaling is shared by the workers too. The sweep's specification and its configuration text,
which every block's dataset reads, are handed to each worker once, when the pool starts it
(:func:`share`): a block's task does not carry them, so it stays small however many points the
sweep has. On an executor given by the caller or a Dask cluster, whose workers may not see the
output folder, the parent writes every block.

A write that fails in a worker leaves no file (the writer is atomic: the temporary file is
removed, the target left as it was); the writer then waits for the other writes in flight
and raises a :class:`~chainode.errors.WriteError` naming the block. The blocks written are
kept; the next run computes the rest. An interrupt or an error of the sweep waits for the
writes already running (pool workers ignore Ctrl-C, so they finish or fail cleanly) and
cancels the others.
"""

from __future__ import annotations

import contextlib
import dataclasses
import time
from collections.abc import Callable
from concurrent.futures import FIRST_COMPLETED, Executor, Future, wait
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import WriteError
from .spec import SweepSpec
from .store import block_dataset, write_block
from .symmetry import GroupPart
from .worker import Layout

__all__ = ["PARALLEL_MIN_BYTES", "WRITES_IN_FLIGHT_PER_WORKER", "BlockContent", "BlockWriter", "load_write_modules",
           "share", "write_content"]

#: Least size (bytes of recorded arrays) of the blocks of a sweep of one task (a single group of images) for
#: which a pool is started to write them: below it, starting the workers and handing them the blocks costs
#: more than sharing the writes saves, and the parent, which already holds the solution, writes them itself.
#: Set from the crossover ``studies/symmetric_sweeps.py`` measures on 2 workers (its one-process and pool
#: times of such sweeps, from 4 to 32 blocks, are in docs/sweep.rst); with more workers the pool pays from
#: fewer bytes, so there this errs towards one process.
PARALLEL_MIN_BYTES = 32 * 2**20

#: Block writes handed to the pool at a time, per worker (each holds one block's dataset in memory
#: until its worker has it).
WRITES_IN_FLIGHT_PER_WORKER = 2


_LOADED: list[bool] = []

#: What the sweeps running here handed to this process once (:func:`share`): ``token -> (spec, sweep_json)``.
_SHARED: dict[str, tuple[SweepSpec, str | None]] = {}


def share(token: str, spec: SweepSpec, sweep_json: str | None) -> None:
    """Keep a sweep's ``spec`` and configuration text in this process under ``token``.

    A pool worker's initializer calls it (:func:`chainode.sweeps.executors.executor_for`); the block contents
    handed to that pool then name the token instead of carrying both (:class:`BlockWriter`).
    """
    _SHARED[token] = (spec, sweep_json)


def load_write_modules() -> None:
    """Load here what a block write needs, by writing a tiny file once (in a temporary folder).

    Called before the pool's workers are forked, so that they inherit it: a freshly started
    process spends more on its first write (xarray imports ``dask.distributed`` to learn the
    scheduler, netCDF4 and HDF5 start) than on the write itself, a few tenths of a second.
    Once per process: a later call does nothing.
    """
    if _LOADED:
        return
    import tempfile

    import xarray as xr

    from ..dataset import VARIABLE_ATTRS  # noqa: F401 - the attributes of a block's variables
    from ..encoding import provenance, write_netcdf

    provenance()          # every block file's software versions (looked up once, in this process)

    try:
        with tempfile.TemporaryDirectory(prefix="chainode-") as folder:
            write_netcdf(xr.Dataset({"x": (("point", "time"), np.zeros((1, 2)))}), Path(folder) / "x.nc")
    except OSError:       # no temporary folder to write in: the workers load it on their first write
        return
    _LOADED.append(True)


@dataclass(frozen=True, eq=False)
class BlockContent:
    """What one block file holds, before its rescaled points are made: a small task for a worker.

    Attributes
    ----------
    spec : SweepSpec
    block : int
    layout : Layout
    swept : dict of ndarray
        Every swept parameter's values at the block's points (or at every point;
        :func:`~chainode.sweeps.store.sweep_coordinates`).
    ready : dict
        The records of the block's points already made, by point index.
    parts : tuple of GroupPart
        The block's other points: members of groups of images, rescaled when the block is written.
    sweep_json : str, optional
        The configuration's text as the block files hold it (made once for the whole sweep).
    shared : str, optional
        The token under which the process that builds the dataset keeps ``spec`` and ``sweep_json``
        (:func:`share`); both are then None here.
    """

    spec: SweepSpec | None
    block: int
    layout: Layout
    swept: dict[str, np.ndarray]
    ready: dict[int, dict]
    parts: tuple[GroupPart, ...] = ()
    sweep_json: str | None = None
    shared: str | None = None

    def __post_init__(self) -> None:
        if (self.spec is None) == (self.shared is None):
            raise ValueError(f"sweeps: block {self.block}: give exactly one of spec (the sweep's SweepSpec) and "
                             f"shared (the token a worker keeps it under), not {'both' if self.spec else 'neither'}")

    def sweep(self) -> tuple[SweepSpec, str | None]:
        """The sweep's spec and configuration text: this content's own, or those kept under its token."""
        if self.shared is None:
            return self.spec, self.sweep_json
        if self.shared not in _SHARED:
            raise RuntimeError(f"sweeps: block {self.block} names the sweep {self.shared!r}, which was not "
                               "handed to this process (chainode.sweeps.writer.share)")
        return _SHARED[self.shared]

    def dataset(self):
        """The block's dataset (:func:`~chainode.sweeps.store.block_dataset`), its rescaled points made now."""
        spec, sweep_json = self.sweep()
        records = dict(self.ready)
        for part in self.parts:
            records.update(part.records())
        points = spec.block_points(self.block)
        return block_dataset(spec, self.block, self.layout, [records[i] for i in points], self.swept, sweep_json)

    def without_spec(self, token: str) -> "BlockContent":
        """This content for a process that keeps its spec and configuration text under ``token`` (:func:`share`)."""
        return dataclasses.replace(self, spec=None, sweep_json=None, shared=token)


def write_content(content: BlockContent, path: Path) -> None:
    """Write the block file of ``content`` (its dataset built, its rescaled points made, here), compressed at
    the sweep's ``complevel``."""
    write_block(content.dataset(), path, complevel=content.sweep()[0].complevel)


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
    shared : str, optional
        The token under which the pool's workers keep the sweep's spec and configuration text
        (:func:`share`, called as they start): the contents handed to them then leave both out.
    """

    def __init__(self, pool: Executor | None, n_workers: int, on_written: Callable[[int], None],
                 timings: dict, shared: str | None = None) -> None:
        self.pool = pool
        self.shared = shared
        self.limit = max(1, WRITES_IN_FLIGHT_PER_WORKER * max(1, int(n_workers)))
        self.on_written = on_written
        self.timings = timings
        self.pending: dict[Future, tuple[int, Path]] = {}

    def write(self, block: int, content: BlockContent, path: Path, *, parallel: bool) -> None:
        """Write ``content`` as block ``block`` at ``path``: here, or on the pool when ``parallel`` and there
        is one (the worker then builds the dataset)."""
        t = time.perf_counter()
        if self.pool is None or not parallel:
            write_content(content, path)
            self.timings["writing"] += time.perf_counter() - t
            self.on_written(block)
            return
        while len(self.pending) >= self.limit:
            self._collect(wait(list(self.pending), return_when=FIRST_COMPLETED)[0])
        if self.shared is not None:
            content = content.without_spec(self.shared)
        self.pending[self.pool.submit(write_content, content, path)] = (block, path)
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
        raise WriteError(f"path: block {block} ({str(path)!r}) failed on a worker of the sweep's pool, which "
                         "rescales the block's points, builds its dataset and writes it "
                         f"({type(error).__name__}: {error}); no file was left in its place; the blocks already "
                         "written are kept, run the sweep again to compute the rest") from error
