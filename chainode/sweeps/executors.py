"""Where the blocks of a sweep run: any :class:`concurrent.futures.Executor`.

A local process pool (one worker per core) by default; this process alone for one
worker; a ``dask.distributed`` cluster (``Client(address).get_executor()``) when a
scheduler address is given; a local Dask cluster on request; or any Executor passed in.
"""

from __future__ import annotations

import contextlib
import os
import sys
from concurrent.futures import Executor, Future, ProcessPoolExecutor
from contextlib import ExitStack, contextmanager
from typing import Any

from ..errors import InputError

__all__ = ["cpu_count", "executor_for"]


def cpu_count() -> int:
    """The cores this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not on Linux
        return os.cpu_count() or 1


class _InlineExecutor(Executor):
    """Runs each task in the calling process when it is submitted (one worker)."""

    def submit(self, fn, /, *args, **kwargs):
        f: Future = Future()
        try:
            f.set_result(fn(*args, **kwargs))
        except BaseException as e:  # noqa: BLE001 - handed to the caller through the future
            f.set_exception(e)
        return f


#: Seconds to wait for a Dask scheduler to answer before the sweep gives up on it.
SCHEDULER_TIMEOUT = 5.0


def _probe(scheduler: str) -> None:
    """Fail at once on a TCP scheduler address that refuses connections or does not resolve.

    A Dask client retries a refused connection until its timeout; a plain socket
    knows within milliseconds. Addresses of other transports are left to the client.
    """
    import socket
    from urllib.parse import urlsplit

    parts = urlsplit(scheduler if "://" in scheduler else f"tcp://{scheduler}")
    if parts.scheme not in ("tcp", "tls"):
        return
    try:
        host, port = parts.hostname, parts.port
    except ValueError:
        port = None
    if not host or port is None:
        raise InputError(f"scheduler: {scheduler!r} is not an address of the form tcp://host:port")
    try:
        socket.create_connection((host, port), timeout=SCHEDULER_TIMEOUT).close()
    except OSError as e:
        raise InputError(f"scheduler: no Dask scheduler answered at {scheduler!r} ({type(e).__name__}: {e}); "
                         "check the address (tcp://host:port) and that the scheduler runs ('dask scheduler')") from None


def _connect(client_class, scheduler):
    """``Client(scheduler)`` within :data:`SCHEDULER_TIMEOUT`, or an InputError naming the address."""
    if not isinstance(scheduler, str):
        raise InputError(f"scheduler: expected the address of a dask.distributed scheduler ('tcp://host:8786'), "
                         f"got {scheduler!r}; pass a Client as executor=")
    _probe(scheduler)
    try:
        return client_class(scheduler, timeout=SCHEDULER_TIMEOUT)
    except (OSError, TimeoutError, ValueError, TypeError) as e:
        raise InputError(f"scheduler: no Dask scheduler answered at {scheduler!r} within {SCHEDULER_TIMEOUT:g} s "
                         f"({type(e).__name__}: {e}); check the address (tcp://host:port) and that the scheduler "
                         "runs ('dask scheduler')") from None


def _die_with_parent(parent: int) -> None:
    """Pool worker initializer: exit when the sweep's process dies; leave Ctrl-C to the parent."""
    import signal
    import threading
    import time

    signal.signal(signal.SIGINT, signal.SIG_IGN)       # the parent stops the sweep (no traceback per worker)
    try:                                                # Linux: the kernel kills us when the parent dies
        import ctypes

        ctypes.CDLL(None, use_errno=True).prctl(1, 9, 0, 0, 0)   # PR_SET_PDEATHSIG, SIGKILL
    except (OSError, AttributeError):  # pragma: no cover - not Linux
        pass

    # A forked or spawned worker is the sweep's child: reparented when the sweep dies. One started by a fork
    # server (the default start method from Python 3.14 on Linux) is the server's: the sweep is watched by its id.
    child = os.getppid() == parent

    def alive() -> bool:
        return os.getppid() == parent if child else _process_exists(parent)

    def watch() -> None:                                # elsewhere (and in case): look twice a second
        while alive():
            time.sleep(0.5)
        os._exit(1)

    threading.Thread(target=watch, daemon=True, name="chainode-parent-watch").start()
    if not _process_exists(parent):                     # the parent died before the prctl
        os._exit(1)


def _process_exists(pid: int) -> bool:
    """Whether a process of id ``pid`` exists (signal 0: nothing is sent)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:                             # it exists, under another user
        return True
    return True


def _stop_pool(pool: ProcessPoolExecutor) -> None:
    """Kill the pool's workers now (their points in flight are recomputed on resume) and shut it down."""
    for proc in list(getattr(pool, "_processes", {}).values()):
        with contextlib.suppress(OSError, AttributeError):
            proc.kill()
    pool.shutdown(wait=True, cancel_futures=True)


@contextmanager
def _dask_executor(scheduler: str | None, local: bool, workers: int | None):
    try:
        from distributed import Client, LocalCluster
    except ImportError:
        raise InputError("scheduler: dask.distributed is not installed; "
                         "pip install 'chainode[dask]'") from None
    with ExitStack() as stack:
        if local:
            n = workers or cpu_count()
            # Every listening socket on the loopback interface: the scheduler, the workers and the
            # scheduler's small HTTP server (no dashboard; any free port).
            cluster = stack.enter_context(LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                                                       host="127.0.0.1", dashboard_address="127.0.0.1:0",
                                                       scheduler_kwargs={"dashboard": False}))
            client = stack.enter_context(Client(cluster))
        else:
            client = stack.enter_context(_connect(Client, scheduler))
            n = workers or _dask_threads(client)
        yield client.get_executor(), n


def _is_dask_client(obj: Any) -> bool:
    """True for a ``distributed.Client`` (checked without importing dask)."""
    if "distributed" not in sys.modules:
        return False
    from distributed import Client

    return isinstance(obj, Client)


def _active_dask_client() -> Any:
    """The ``distributed.Client`` made current in this process, if any (dask itself is not imported)."""
    if "distributed" not in sys.modules:
        return None
    from distributed import default_client

    try:
        client = default_client()
    except ValueError:                       # no client
        return None
    return None if getattr(client, "status", "running") in ("closed", "closing") else client


def _dask_threads(client: Any) -> int:
    workers = client.scheduler_info().get("workers", {}).values()
    return max(1, sum(w.get("nthreads", 1) for w in workers))


def _start_worker(parent: int, setup=None, setup_args: tuple = ()) -> None:
    """Pool worker initializer: :func:`_die_with_parent`, then ``setup(*setup_args)`` if given."""
    _die_with_parent(parent)
    if setup is not None:
        setup(*setup_args)


@contextmanager
def executor_for(executor: Executor | None, workers: int | None, scheduler: str | None, local_dask: bool,
                 worker_setup: tuple | None = None):
    """Yield ``(executor, n_workers)``; shut down what this function started.

    ``worker_setup``: ``(function, args)`` that each worker of a local process pool started here calls
    once, when it starts (with the fork start method its arguments are inherited, not pickled): what
    every task of a sweep would otherwise carry.
    """
    given = sum([executor is not None, scheduler is not None, bool(local_dask)])
    if given > 1:
        raise InputError("executor: give at most one of executor, scheduler and local_dask")
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int) or workers < 1):
        raise InputError(f"workers: expected a whole number >= 1, got {workers!r}")
    if executor is not None:
        if _is_dask_client(executor):
            yield executor.get_executor(), workers or _dask_threads(executor)
            return
        if not isinstance(executor, Executor):
            raise InputError(f"executor: expected a concurrent.futures.Executor or a dask.distributed Client, "
                             f"got {executor!r}")
        yield executor, workers or getattr(executor, "_max_workers", None) or cpu_count()
        return
    if not given and workers is None and (client := _active_dask_client()) is not None:
        yield client.get_executor(), _dask_threads(client)
        return
    if scheduler is not None or local_dask:
        with _dask_executor(scheduler, bool(local_dask), workers) as out:
            yield out
        return
    n = workers or cpu_count()
    if n == 1:
        yield _InlineExecutor(), 1
        return
    pool = ProcessPoolExecutor(max_workers=n, initializer=_start_worker, initargs=(os.getpid(), *(worker_setup or ())))
    try:
        yield pool, n
    except BaseException:                    # Ctrl-C or an error: do not wait for the points in flight
        _stop_pool(pool)
        raise
    pool.shutdown(wait=True, cancel_futures=True)
