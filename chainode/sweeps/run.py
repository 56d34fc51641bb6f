"""Running a sweep: :func:`sweep` hands blocks to an executor and writes what comes back.

Running the same sweep into the same directory again skips every finished block,
which is how an interrupted sweep resumes.
"""

from __future__ import annotations

import gc
import os
import sys
import time
import uuid
from collections.abc import Callable, Mapping
from concurrent.futures import FIRST_COMPLETED, Executor, Future, ProcessPoolExecutor, wait
from contextlib import ExitStack, contextmanager
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from ..errors import ChainodeError, DataError, InputError
from ..params import solver_settings
from ..progress import progress_bar
from . import writer as writer_module
from .executors import _InlineExecutor, cpu_count, executor_for
from .journal import FolderLock, PointJournal, block_problem, set_aside, spec_digest
from .spec import SweepSpec, load_sweep_config
from .store import BLOCK_PATTERN, SWEEP_FORMAT, prepare_dir, read_block, sweep_coordinates, sweep_text
from .symmetry import (
    Group,
    floor_params,
    group_part,
    member_records,
    merge_extra,
    plan_groups,
    recorded_bytes,
    verification,
    verify_bound,
    verify_threshold,
)
from .worker import (
    BEAD_KEYS,
    Layout,
    join_parts,
    load_builder,
    record_parts,
    reference_times,
    run_block,
    run_group,
    scale_of,
    warm_up_all,
)
from .writer import BlockContent, BlockWriter, load_write_modules

__all__ = ["SweepResult", "sweep"]


@dataclass(frozen=True)
class SweepResult:
    """What one call of :func:`sweep` did.

    Attributes
    ----------
    path : Path
        The sweep directory.
    n_points, n_blocks : int
        Size of the whole sweep.
    computed : int
        Points computed by this call.
    resumed : int
        Points found already written (skipped).
    failed : int
        Points of this call that failed (recorded with ``success = 0``).
    complete : bool
        Every block is written.
    elapsed : float
        Wall time of this call, in s.
    rejected : tuple of str
        Block files found that did not hold what the configuration assigns them
        (unreadable, corrupt, of another sweep or another block): set aside as
        ``<name>.rejected`` and recomputed.
    solved, rescaled : int
        Of the points computed, those solved directly and those produced by rescaling
        the solve of an image (:mod:`chainode.sweeps.symmetry`).
    verified : int
        Rescaled points also solved directly as a check.
    flagged : int
        Points flagged suspect because a check disagreed beyond the solver's error.
    verify_residual : float
        The largest disagreement of a check (relative; NaN if none ran).
    verify_floor : float
        The largest rounding floor of a check's direct solve: how much that solve moves when
        the impact velocity changes by one ulp (relative; NaN if no check ran). A residual at
        or below it is as good as any comparison with a direct solve can show.
    symmetry : bool
        Whether the sweep used symmetry.
    workers : int
        Worker processes this call ran its tasks on: 1 when it ran them in this process (asked
        with ``workers = 1``, or chosen for a sweep of one task with little to write: see
        docs/sweep.rst), 0 when it had nothing to compute.
    timings : dict
        Wall time (s) of this call spent ``'planning'`` the groups of images, ``'solving'``
        (waiting for the executor's tasks), ``'rescaling'`` (producing the rescaled points made
        in this process and checking them) and ``'writing'`` block files (building their datasets
        included; for blocks written on the pool's workers, handing them over and waiting for the
        last: those workers rescale their blocks' points themselves, within this time).
    """

    path: Path
    n_points: int
    n_blocks: int
    computed: int
    resumed: int
    failed: int
    complete: bool
    elapsed: float
    rejected: tuple[str, ...] = ()
    solved: int = 0
    rescaled: int = 0
    verified: int = 0
    flagged: int = 0
    verify_residual: float = float("nan")
    verify_floor: float = float("nan")
    symmetry: bool = True
    workers: int = 0
    timings: dict = field(default_factory=dict, compare=False)


def _coerce_spec(config) -> SweepSpec:
    if isinstance(config, SweepSpec):
        return config
    if isinstance(config, (str, os.PathLike)):
        return load_sweep_config(config)
    if isinstance(config, Mapping):
        return SweepSpec.from_dict(config)
    raise InputError(f"config: expected a SweepSpec, a mapping or a TOML file path, got {config!r}")


def _template_layout(spec: SweepSpec) -> Layout:
    """The recorded layout, from the first point whose scene builds."""
    build = load_builder(spec.builder)
    first_error = None
    for i in range(spec.n_points):
        params = spec.point_params(i)
        try:
            scene = build(params)
            scale = scale_of(spec.builder, params)
        except ChainodeError as e:
            first_error = first_error or e
            continue
        scaled = spec.builder is None and any(spec.coordinate_values("scale_time", range(spec.n_points)))
        contact = scene.bead_index[scene.bead_index < scene.model_chain.n_contacts] + scene.label_offset
        shared = spec.builder is None and not (set(spec.swept) & BEAD_KEYS)
        ch, idx = scene.model_chain, scene.bead_index
        return Layout(times=reference_times(scene, scale), t_start=float(scene.t_start),
                      bead=np.asarray(scene.bead_labels), contact=np.asarray(contact),
                      quantities=tuple(scene.quantities), mapping="scaled" if scaled else "physical",
                      radius=np.asarray(ch.radius[idx]) if shared else None,
                      mass=np.asarray(ch.mass[idx]) if shared else None)
    raise InputError(f"config: no point of the sweep builds a scene; the first error was: {first_error}")


def sweep(config: SweepSpec | Mapping | str | os.PathLike, out: str | os.PathLike, *,
          workers: int | None = None, executor: Executor | None = None, scheduler: str | None = None,
          local_dask: bool = False, progress: bool | None = None, max_blocks: int | None = None,
          on_block: Callable[[int], None] | None = None, use_symmetry: bool | None = None,
          verify: float | None = None, complevel: int | None = None) -> SweepResult:
    """Run (or resume) a parameter sweep into the directory ``out``.

    Parameters
    ----------
    config : SweepSpec, mapping or path
        The sweep: a :class:`SweepSpec`, its dictionary form, or a TOML file.
    out : path
        Output directory: ``sweep.json`` (the resolved configuration) and one netCDF
        file per block. Finished blocks already there are kept and not recomputed; a
        directory holding another sweep is an :class:`InputError`.
    workers : int, optional
        Worker processes (default: one per core). ``1`` without an executor or
        scheduler runs in this process.
    executor : concurrent.futures.Executor or distributed.Client, optional
        Run the blocks on it (it is not shut down here); a ``dask.distributed``
        ``Client`` runs them on its cluster. Default: the active ``Client`` if one was
        created in this process (and ``scheduler``, ``local_dask`` and ``workers`` are
        not given), otherwise a process pool.
    scheduler : str, optional
        Address of a ``dask.distributed`` scheduler (``'tcp://host:8786'``).
    local_dask : bool
        Start a local Dask cluster (``workers`` processes on 127.0.0.1) for this sweep.
    progress : bool, optional
        ``None`` (default): a bar when standard error is a terminal, else progress lines
        through :mod:`logging` (logger ``chainode.progress``, shown when logging is
        configured); ``True``: a bar on a terminal, else progress lines (on standard
        error if logging is not configured); ``False``: none.
    max_blocks : int, optional
        Compute at most this many blocks, then return; the rest waits for a later call.
    on_block : callable, optional
        Called with each block index after that block is written.
    use_symmetry : bool, optional
        Override the configuration's ``use_symmetry`` (default True: points that are images
        of one another under the scaling group are rescaled from one solve; see
        :mod:`chainode.sweeps.symmetry`). It is part of the sweep: a folder resumes only
        with the setting it was started with.
    verify : float, optional
        Override the configuration's ``verify`` fraction.
    complevel : int, optional
        Override the configuration's ``complevel``: the zlib level of the block files written
        now, 0 (not compressed, the default of a sweep) to 4. Not part of the sweep: a folder
        resumes at any level, and :func:`~chainode.open_sweep` reads blocks of different levels together.

    Returns
    -------
    SweepResult

    Examples
    --------
    >>> import tempfile, pathlib, shutil
    >>> import chainode as cn
    >>> folder = pathlib.Path(tempfile.mkdtemp())
    >>> spec = cn.SweepSpec(base={"chain": "uniform", "n_beads": 4, "t_end": 4e-5, "n_out": 5,
    ...                           "method": "DOP853", "rtol": 1e-8},
    ...                     grid={"lam": [1.0, 2.0, 4.0]}, block_size=2)
    >>> r = cn.sweep(spec, folder / "lam", workers=1, progress=False)     # in this process
    >>> r.n_points, r.n_blocks, r.computed, r.failed, r.complete
    (3, 2, 3, 0, True)
    >>> cn.sweep(spec, folder / "lam", workers=1, progress=False).resumed   # nothing left to do
    3
    >>> ds = cn.open_sweep(folder / "lam")
    >>> dict(ds.sizes), ds.lam.values.tolist()
    ({'point': 3, 'time': 5, 'bead': 4}, [1.0, 2.0, 4.0])
    >>> shutil.rmtree(folder)
    """
    t0 = time.perf_counter()
    spec = _coerce_spec(config)
    overrides = {k: v for k, v in (("use_symmetry", use_symmetry), ("verify", verify), ("complevel", complevel))
                 if v is not None}
    if overrides:
        spec = replace(spec, **overrides)
    if max_blocks is not None and (isinstance(max_blocks, bool) or not isinstance(max_blocks, int)
                                   or max_blocks < 0):
        raise InputError(f"max_blocks: expected a whole number >= 0 or None, got {max_blocks!r}")
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise InputError(f"out: {str(out)!r} is a file; give the folder of the sweep")
    out.mkdir(parents=True, exist_ok=True)
    with FolderLock(out):                       # one writer per folder, for the whole run
        return _run_locked(spec, out, t0, workers=workers, executor=executor, scheduler=scheduler,
                           local_dask=local_dask, progress=progress, max_blocks=max_blocks, on_block=on_block)


def _verified_blocks(spec: SweepSpec, out: Path, swept: dict,
                     spec_json: str) -> tuple[set[int], list[tuple[str, str]]]:
    """The blocks on disk that hold exactly what the configuration assigns them (``spec_json``: the configuration
    as their ``sweep_json``); set the others aside."""
    done, rejected = set(), []
    for b in range(spec.n_blocks):
        path = out / BLOCK_PATTERN.format(b)
        if not (path.exists() or path.is_symlink()):
            continue
        try:
            why = block_problem(read_block(path), block=b, spec_json=spec_json, points=list(spec.block_points(b)),
                                swept=swept, sweep_format=SWEEP_FORMAT)
        except DataError as e:
            why = f"it cannot be read ({e})"
        if why is None:
            done.add(b)
            continue
        aside = set_aside(path)
        rejected.append((path.name, why))
        print(f"chainode sweep: {path.name} is not block {b} of this sweep: {why}; set aside as {aside.name}, "
              "recomputing it", file=sys.stderr, flush=True)
    return done, rejected


def _run_locked(spec: SweepSpec, out: Path, t0: float, *, workers, executor, scheduler, local_dask, progress,
                max_blocks, on_block) -> SweepResult:
    prepare_dir(spec, out)
    swept = sweep_coordinates(spec)
    spec_json = sweep_text(spec)                               # as every block file holds it
    done, rejected = _verified_blocks(spec, out, swept, spec_json)
    todo = [b for b in range(spec.n_blocks) if b not in done]
    if max_blocks is not None:
        todo = todo[:max_blocks]
    journal = PointJournal(out, spec_digest(spec_json))        # (the text of spec.identity(): its fingerprint)
    have: dict[int, dict] = {}                     # finished points of unfinished blocks (on disk)
    bundled = journal.read_bundles()
    for b in todo:
        for i in spec.block_points(b):
            record = journal.read(i)
            if record is None:
                record = bundled.get(i)
            if record is not None:
                have[i] = record
    journal.remove([i for b in done for i in spec.block_points(b)])   # bundles whose points are all in blocks
    resumed = sum(len(spec.block_points(b)) for b in done) + len(have)
    computed = failed = 0
    tally = {"solved": 0, "rescaled": 0, "verified": 0, "flagged": 0, "residual": float("nan"),
             "floor": float("nan")}
    timings = dict.fromkeys(("planning", "solving", "rescaling", "writing"), 0.0)
    ran_on = 0
    if todo:
        layout = _template_layout(spec)

        def block_written(b: int) -> None:
            journal.remove(list(spec.block_points(b)))
            done.add(b)
            if on_block is not None:
                on_block(b)

        writer = BlockWriter(None, 1, block_written, timings)
        # Per block: the members of groups of images whose records the worker that writes the block makes
        # (group, its solution, the members' positions; their entry in ``have`` is None meanwhile): finish_group.
        later: dict[int, list] = {}

        def finish_block(b: int, parallel: bool = False) -> None:
            points = list(spec.block_points(b))
            t_build = time.perf_counter()
            mine = {k: v[points[0]:points[-1] + 1] for k, v in swept.items()}   # (this block's values only)
            content = BlockContent(spec, b, layout, mine, {i: have[i] for i in points if have[i] is not None},
                                   tuple(group_part(*entry) for entry in later.pop(b, ())), spec_json)
            for i in points:
                del have[i]
            timings["writing"] += time.perf_counter() - t_build
            # here or on the pool, whoever writes the block builds its dataset (and rescales the points left to it)
            writer.write(b, content, out / BLOCK_PATTERN.format(b), parallel=parallel)

        for b in todo:                             # blocks whose every point was already on disk
            if all(i in have for i in spec.block_points(b)):
                finish_block(b)
        queue = [i for b in todo if b not in done for i in spec.block_points(b) if i not in have]
        block_of = {i: b for b in todo for i in spec.block_points(b)}
        missing = {b: sum(i not in have for i in spec.block_points(b)) for b in todo}   # points each block awaits
        one_method = not set(spec.swept) & {"method", "options"}        # every point has the base's method
        methods = sorted({str(solver_settings(spec.point_params(i))["method"]) for i in (queue[:1] if one_method
                                                                                        else queue)})
        t_plan = time.perf_counter()
        groups = plan_groups(spec, layout, fraction=spec.verify)[0] if spec.use_symmetry and queue else []
        timings["planning"] = time.perf_counter() - t_plan
        jobs = _jobs(queue, groups, floors=spec.verify_bound is None)
        pending: dict[int, dict] = {}          # a group's solution and verifications until all are in

        def finish_point(i: int, record: dict | None, journaled: bool = False, success: bool = True) -> int | None:
            """Take point ``i``'s record; return its block if that block is now complete.

            ``record`` None: a rescaled point whose record the worker writing its block makes (it succeeded
            when ``success``, as its representative did)."""
            nonlocal computed, failed
            if not journaled:
                journal.write(i, record)      # on disk as soon as it is back
            b, new = block_of[i], i not in have
            missing[b] -= new
            have[i] = record
            computed += 1
            failed += not (success if record is None else record["stats"]["success"])
            tally["rescaled" if record is None else record_kind(record)] += 1
            bar.update(1)
            return b if new and missing[b] == 0 else None

        def finish_group(g: Group) -> None:
            state = pending[g.rep]
            if state["solution"] is None or any(r is None for r in state["checks"].values()) or any(
                    r is None for r in state["floors"].values()):
                return
            del pending[g.rep]
            t_rescale = time.perf_counter()
            solution = state["solution"]
            wanted = [k for k, m in enumerate(g.members) if m in state["wanted"]]
            members = {g.members[k] for k in wanted}
            complete = {b for b in {block_of[m] for m in members}
                        if all(j in have or j in members for j in spec.block_points(b))}
            # Blocks complete together go to the pool's workers (finish_block): each worker rescales the members
            # in its block itself, from the representative's solution at the times they sample (a few kB to hand
            # over, not the block's arrays). The representative and the checked members are made here.
            deferred = ([k for k in wanted if k > 0 and block_of[g.members[k]] in complete
                         and g.members[k] not in state["checks"]] if writer.pool is not None and len(complete) > 1
                        else [])
            skip = set(deferred)
            records = member_records(g, solution, [k for k in wanted if k not in skip])
            bad = _check_members(records, state["checks"], state["floors"], spec, tally)
            if bad and deferred:              # the group is flagged whole: every record is made here
                records.update(member_records(g, solution, deferred))
                deferred = []
            flagged = _flag_group(g, records, bad)
            # The group's points whose blocks are now complete go straight into their block files; the
            # others reach the journal together, as one file, to wait there for the rest of their blocks.
            waiting = {m: r for m, r in records.items() if block_of[m] not in complete}
            if waiting:
                journal.write_bundle(waiting)
            by_block: dict[int, list[int]] = {}
            for k in deferred:
                by_block.setdefault(block_of[g.members[k]], []).append(k)
            for b, ks in by_block.items():
                later.setdefault(b, []).append((g, solution, ks))
            timings["rescaling"] += time.perf_counter() - t_rescale
            entries = {**records, **{g.members[k]: None for k in deferred}}
            success = bool(solution["stats"]["success"])
            ready = [b for m in sorted(entries)
                     if (b := finish_point(m, entries[m], journaled=True, success=success)) is not None]
            tally["flagged"] += flagged
            for b in ready:                   # several blocks at once: written in parallel where the pool allows
                finish_block(b, parallel=len(ready) > 1)

        local = executor is None and scheduler is None and not local_dask
        single = len(jobs) == 1 and local

        def parts_of(g: Group, n: int):
            return record_parts(spec.point_params(g.rep), g.union, n)

        split_single = single and jobs[0][0] == "group" and parts_of(jobs[0][2], workers or cpu_count()) is not None
        small = recorded_bytes(layout, len(queue)) < writer_module.PARALLEL_MIN_BYTES
        if single and (len({block_of[i] for i in queue}) < 2 or small) and not split_single:
            workers = 1                       # one task (a single group), little to write: no pool to start for it
        if jobs and local and workers != 1 and len(todo) > 1:
            load_write_modules()              # before the pool's workers are forked: they inherit it
        if jobs:
            token = f"sweep-{os.getpid()}-{uuid.uuid4().hex}" if local else None   # the spec, handed once to each
            setup = (writer_module.share, (token, spec, spec_json)) if local else None     # worker of a local pool
            with executor_for(executor, workers, scheduler, local_dask, setup) as (ex, n_workers), \
                    ExitStack() as stack:
                ran_on = n_workers
                # Start the workers and load the compiled code in them before anything else runs here
                # (a fork-based pool forks every worker on its first task, before the progress bar's thread).
                with _frozen_heap(local):
                    warm = [ex.submit(warm_up_all, methods) for _ in range(n_workers)]
                # a pool this sweep started writes the blocks that are complete together (see .writer)
                pool = ex if local and isinstance(ex, ProcessPoolExecutor) else None
                writer = BlockWriter(pool, n_workers, block_written, timings, shared=token if pool else None)
                if single and pool is not None and not split_single:
                    ex = _InlineExecutor()    # the one task here, while the workers start; they write its blocks
                else:
                    for fut in warm:
                        fut.result()
                bar = stack.enter_context(progress_bar(spec.n_points, initial=resumed, unit="point", desc="sweep",
                                                       progress=progress))
                window = max(2 * n_workers, 2)    # at most one task per worker computing, one waiting
                jobs.reverse()
                running: dict[Future, tuple] = {}
                order = 0
                try:
                    while jobs or running:
                        while jobs and len(running) < window:
                            job = jobs.pop()
                            kind, i = job[0], job[1]
                            t_submit = time.perf_counter()      # one worker: the task runs here, now
                            if kind == "group":
                                g = job[2]
                                checked = [j for j in g.verify if j in job[3]]
                                pending[g.rep] = {"solution": None, "wanted": set(job[3]),
                                                  "checks": dict.fromkeys(checked),
                                                  "floors": dict.fromkeys(checked) if spec.verify_bound is None else {}}
                                parts = parts_of(g, n_workers) if pool is not None else None
                                if parts:      # a long recording: in parts, one per worker (worker.record_parts)
                                    pending[g.rep]["parts"] = [None] * len(parts)
                                    for k, part in enumerate(parts):
                                        fut = pool.submit(run_group, spec.builder, spec.point_params(g.rep), g.union,
                                                          layout, part)
                                        running[fut] = (order, ("part", g.rep, g, k))
                                        order += 1
                                    timings["solving"] += time.perf_counter() - t_submit
                                    continue
                                fut = ex.submit(run_group, spec.builder, spec.point_params(g.rep), g.union, layout)
                            elif kind == "floor":
                                fut = ex.submit(run_block, spec.builder, [(i, floor_params(spec.point_params(i)))],
                                                layout)
                            else:
                                fut = ex.submit(run_block, spec.builder, [(i, spec.point_params(i))], layout)
                            timings["solving"] += time.perf_counter() - t_submit
                            running[fut] = (order, job)
                            order += 1
                        t_wait = time.perf_counter()
                        finished, _ = wait(list(running) + writer.futures(), timeout=0.5,
                                           return_when=FIRST_COMPLETED)
                        timings["solving"] += time.perf_counter() - t_wait
                        writer.poll(finished)
                        finished = [f for f in finished if f in running]
                        for fut in sorted(finished, key=lambda f: running[f][0]):
                            _, job = running.pop(fut)
                            kind, i = job[0], job[1]
                            if kind == "point":
                                (record,) = fut.result()
                                if (b := finish_point(i, record)) is not None:
                                    finish_block(b)
                            elif kind == "group":
                                pending[job[2].rep]["solution"] = fut.result()
                                finish_group(job[2])
                            elif kind == "part":
                                g, state = job[2], pending[job[2].rep]
                                state["parts"][job[3]] = fut.result()
                                if all(r is not None for r in state["parts"]):
                                    solution = join_parts(state["parts"])
                                    if solution is None:   # not the same integration: the union in one solve,
                                        fut = ex.submit(run_group, spec.builder, spec.point_params(g.rep),
                                                        g.union, layout)   # on a worker, like any group
                                        running[fut] = (order, ("group", g.rep, g, state["wanted"]))
                                        order += 1
                                        continue
                                    state["solution"] = solution
                                    finish_group(g)
                            else:      # a direct solve that checks a rescaled point, or its twin one ulp away
                                (record,) = fut.result()
                                pending[job[2].rep]["checks" if kind == "verify" else "floors"][i] = record
                                finish_group(job[2])
                    for fut in warm:                  # a worker that could not start says so here
                        fut.result()
                    writer.drain()
                except BaseException:
                    for fut in running:
                        fut.cancel()
                    writer.abandon()                  # no worker is stopped in the middle of a write
                    raise
    journal.tidy()
    return SweepResult(path=out, n_points=spec.n_points, n_blocks=spec.n_blocks, computed=computed,
                       resumed=resumed, failed=failed, complete=len(done) == spec.n_blocks,
                       elapsed=time.perf_counter() - t0, rejected=tuple(name for name, _ in rejected),
                       solved=tally["solved"], rescaled=tally["rescaled"], verified=tally["verified"],
                       flagged=tally["flagged"], verify_residual=tally["residual"], verify_floor=tally["floor"],
                       symmetry=spec.use_symmetry, workers=ran_on,
                       timings=timings)


@contextmanager
def _frozen_heap(frozen: bool):
    """Hide this process's objects from the garbage collector of the workers forked meanwhile.

    A forked worker's collector would otherwise walk (and so copy, page by page) the whole heap
    it shares with this process on its first collection: a tenth of a second of a block write.
    """
    if not frozen or gc.get_freeze_count():   # the caller froze objects of its own: leave its choice alone
        yield
        return
    gc.freeze()
    try:
        yield
    finally:
        gc.unfreeze()


def record_kind(record: dict) -> str:
    """``'rescaled'`` for a point produced by rescaling, else ``'solved'``."""
    return "rescaled" if int(record["stats"].get("rescaled_from", -1)) >= 0 else "solved"


def _jobs(queue: list[int], groups: list[Group], floors: bool = True) -> list[tuple]:
    """The tasks for the points of ``queue``: one per group of images (and its checks), one per other point.

    Each check comes with the solve of its rounding floor unless ``floors`` is False (a ``verify_bound``
    given by the configuration is the threshold as it is, so the floor would only cost a solve).
    """
    group_of = {i: g for g in groups for i in g.members}
    wanted = set(queue)
    jobs: list[tuple] = []
    seen: set[int] = set()
    for i in queue:
        g = group_of.get(i)
        if g is None:
            jobs.append(("point", i))
        elif g.rep not in seen:
            seen.add(g.rep)
            missing = [m for m in g.members if m in wanted]
            jobs.append(("group", g.rep, g, missing))
            for j in g.verify:
                if j in wanted:
                    jobs.extend((("verify", j, g), ("floor", j, g)) if floors else (("verify", j, g),))
    return jobs


def _check_members(records: dict[int, dict], checks: dict[int, dict], floors: dict[int, dict], spec: SweepSpec,
                   tally: dict) -> list[tuple]:
    """Compare the verified members with their direct solves; return those that disagree beyond the solver's error.

    The solver's error is the larger of its error bar and :data:`~chainode.sweeps.symmetry.FLOOR_FACTOR`
    times the rounding floor of the direct solve (its disagreement with ``floors[j]``, the same
    point one ulp of impact velocity away). ``records`` holds (at least) the checked members' records:
    their residual, floor and threshold are recorded there. Returns ``(j, residual, threshold, direct,
    floor)`` of each member that disagrees (:func:`_flag_group`).
    """
    bad = []
    for j, direct in checks.items():
        r = verification(records[j], direct)
        floor = verification(floors[j], direct) if floors.get(j) is not None else float("nan")
        bound = verify_bound(spec.point_params(j), spec.verify_bound)
        limit = verify_threshold(bound, floor, given=spec.verify_bound is not None)
        stats = records[j]["stats"]
        stats["verify_residual"] = r
        stats["solver_extra"] = merge_extra(stats.get("solver_extra", "{}"), verify_floor=floor,
                                            verify_threshold=limit)
        tally["verified"] += 1
        for key, value in (("residual", r), ("floor", floor)):
            if value == value:
                tally[key] = max(tally[key], value) if tally[key] == tally[key] else value
        if not r <= limit:
            bad.append((j, r, limit, direct, floor))
    return bad


def _flag_group(g: Group, records: dict[int, dict], bad: list[tuple]) -> int:
    """Flag every record of the group ``records`` suspect if a check disagreed (``bad``, :func:`_check_members`).

    Returns the number of points flagged. A verified point that disagrees keeps its direct solve.
    """
    if not bad:
        return 0
    j0, r0, bound0 = bad[0][:3]
    why = (f"rescaled point {j0} of this group (from point {g.rep}) disagrees with its direct solve by {r0:.3g} "
           f"> {bound0:.3g}, beyond the solver's error: the points are not images of one another")
    print(f"chainode sweep: {why}; its {len(records)} points are flagged suspect (run with use_symmetry = false "
          "to solve every point directly)", file=sys.stderr, flush=True)
    for rec in records.values():
        rec["stats"]["suspect"] = True
        rec["stats"]["message"] = f"symmetry check failed: {why}. {rec['stats']['message']}"
    for j, r, limit, direct, floor in bad:        # a verified point that disagrees keeps its direct solve
        stats = {**direct["stats"], "suspect": True, "verify_residual": r,
                 "message": f"solved directly: {why}. {direct['stats']['message']}",
                 "solver_extra": merge_extra(direct["stats"].get("solver_extra", "{}"), verify_floor=floor,
                                             verify_threshold=limit)}
        records[j] = {**direct, "stats": stats}
    return len(records)
