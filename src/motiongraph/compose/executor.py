"""Where compose's parallel work runs: one concurrent.futures Executor seam.

compose plans templates and writes chunks through an Executor: its own pool of spawned
processes for `--workers N`, any Executor a caller passes (a thread pool in tests, a Dask
client's executor on a cluster), or none (everything in this process). Tasks are plain
functions of plain data; what the chunks of one run share travels with each task and is
kept by the worker's PlaybackCache, installed by the pool's initializer.

Ctrl-C reaches this process only: its own pool's workers start with SIGINT ignored (see
_sigint_held), and on Ctrl-C, or any failure, this process kills and reaps them at once.
"""

from __future__ import annotations

import contextlib
import os
import signal
import threading
from collections.abc import Iterator
from concurrent.futures import Executor, Future, ProcessPoolExecutor, wait
from dataclasses import dataclass
from multiprocessing import get_context
from typing import TypeVar

from motiongraph.compose.cache import PlaybackCache
from motiongraph.core.kernels import use_threads

T = TypeVar("T")


@dataclass
class Workers:
    """The executor of one compose (None: run in this process) and whether compose owns it
    (then it ends its workers when a run fails)."""

    executor: Executor | None
    owned: bool = False

    def share(self, value: T) -> T:
        """What tasks are given for `value`, data that every task of a run takes: the value
        itself, or on a cluster a reference to the one copy sent to each worker (which the
        worker's task is given as the value)."""
        return value

    def stop(self, futures: list[Future]) -> None:
        """After a failed task or a Ctrl-C: no task may still write once the caller removes
        the run's files. An owned pool's workers are ended at once; on a caller's executor,
        what has not started is cancelled and what has is waited for."""
        if self.owned and isinstance(self.executor, ProcessPoolExecutor):
            _end(self.executor)
            return
        for future in futures:
            future.cancel()
        wait(futures)


@contextlib.contextmanager
def workers(count: int, executor: Executor | None = None) -> Iterator[Workers]:
    """The Workers of a compose: the caller's executor if given, else a pool of `count`
    spawned processes (none for one). A pool's processes start at once, so their imports
    overlap this process's reading and analysis."""
    if executor is not None:
        yield Workers(executor)
        return
    if count == 1:
        yield Workers(None)
        return
    pool = ProcessPoolExecutor(
        count, mp_context=get_context("spawn"), initializer=install_cache, initargs=(count,)
    )
    try:
        # A spawn pool starts one process in each submit while it has fewer than `count`
        # and none idle, and none later: each of these starts one, with SIGINT ignored.
        with _sigint_held():
            for _ in range(count):
                pool.submit(_ready)
        yield Workers(pool, owned=True)
        pool.shutdown()
    except BaseException:
        _end(pool)
        raise


@contextlib.contextmanager
def _sigint_held() -> Iterator[None]:
    """SIGINT ignored, which a process spawned meanwhile keeps (so Ctrl-C never reaches it:
    Python installs no KeyboardInterrupt handler when SIGINT is ignored at startup), and
    blocked in this thread, so a Ctrl-C meanwhile is delivered once the handler is back
    rather than lost. Only the main thread may change it; elsewhere nothing changes."""
    handler = signal.getsignal(signal.SIGINT)
    if handler is None or threading.current_thread() is not threading.main_thread():
        yield
        return
    mask = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, handler)
        signal.pthread_sigmask(signal.SIG_SETMASK, mask)


def _end(pool: ProcessPoolExecutor) -> None:
    """End an owned pool at once: cancel what has not started, kill the workers (a task may
    run for seconds, and Ctrl-C must be prompt) and reap them, with Ctrl-C held so a second
    one cannot leave a worker running. The pool's manager thread then finds them gone and
    ends (closing this process's end of the result pipe ends its read of a result a killed
    worker sent only in part), and is waited for. Ending it again does nothing."""
    with _sigint_held():
        # (Taken before shutdown, which lets go of them.)
        processes = list((pool._processes or {}).values())
        results = pool._result_queue
        manager = getattr(pool, "_executor_manager_thread", None)
        pool.shutdown(wait=False, cancel_futures=True)
        for process in processes:
            process.kill()
        for process in processes:
            process.join()
        if results is not None:
            results._writer.close()  # pyright: ignore[reportAttributeAccessIssue] (private)
        # Its manager thread closes its wake-up pipe as it ends; Python 3.11's exit hook can
        # write to that pipe meanwhile (EBADF, a traceback at exit): wait for it here.
        if manager is not None:
            manager.join(10)


# A worker process's cache: made by the pool's initializer (or by the first task, on an
# executor compose did not start), the one piece of state a worker keeps between tasks.
_worker_cache: PlaybackCache | None = None


# The threads a task's kernels run on in a pool's worker: the pool's share of the cores.
_pool_threads: int | None = None


def install_cache(processes: int | None = None) -> PlaybackCache:
    """Pool initializer: a fresh cache for this worker process, one of `processes`."""
    global _worker_cache, _pool_threads
    _worker_cache = PlaybackCache()
    if processes:
        _pool_threads = max(1, (os.cpu_count() or 1) // processes)
    return _worker_cache


def task_threads() -> None:
    """What every task run in a worker does first: set the threads its kernels run on, to
    the pool's share of the cores or, on a Dask worker, OMP_NUM_THREADS (which its nanny
    sets to 1 per task thread). Numba keeps the count per thread, so it is set per task."""
    threads = _pool_threads or os.environ.get("OMP_NUM_THREADS", "")
    if str(threads).isdigit():
        use_threads(int(threads))


def worker_cache() -> PlaybackCache:
    """This worker process's cache."""
    if _worker_cache is None:
        return install_cache()
    return _worker_cache


def _ready() -> None:
    """A worker's first task: nothing, once it has started and imported this module."""
