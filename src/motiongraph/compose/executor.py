"""Where compose's parallel work runs: one concurrent.futures Executor seam.

compose plans templates and writes chunks through an Executor: its own pool of spawned
processes for `--workers N`, any Executor a caller passes (a thread pool in tests, a Dask
client's executor on a cluster), or none (everything in this process). Tasks are plain
functions of plain data; what the chunks of one run share travels with each task and is
kept by the worker's PlaybackCache, installed by the pool's initializer.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator
from concurrent.futures import Executor, Future, ProcessPoolExecutor, wait
from dataclasses import dataclass
from multiprocessing import get_context

from motiongraph.compose.cache import PlaybackCache


@dataclass
class Workers:
    """The executor of one compose (None: run in this process) and whether compose owns it
    (then it may shut it down)."""

    executor: Executor | None
    owned: bool = False

    def share(self, value: object) -> object:
        """What tasks are given for `value`, data that every task of a run takes: the value
        itself, or on a cluster a reference to the one copy sent to each worker."""
        return value

    def stop(self, futures: list[Future]) -> None:
        """After a failed task: cancel what has not started and wait for what has, so no
        task still writes once the caller removes the run's files. An owned pool is shut
        down, which also waits for the workers of a broken pool."""
        if self.owned and self.executor is not None:
            self.executor.shutdown(wait=True, cancel_futures=True)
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
    context = get_context("spawn")
    with ProcessPoolExecutor(count, mp_context=context, initializer=install_cache) as pool:
        for _ in range(count):
            pool.submit(_ready)
        yield Workers(pool, owned=True)


# A worker process's cache: made by the pool's initializer (or by the first task, on an
# executor compose did not start), the one piece of state a worker keeps between tasks.
_worker_cache: PlaybackCache | None = None


def install_cache() -> None:
    """Pool initializer: a fresh cache for this worker process."""
    global _worker_cache
    _worker_cache = PlaybackCache()


def worker_cache() -> PlaybackCache:
    """This worker process's cache."""
    if _worker_cache is None:
        install_cache()
    return _worker_cache


def _ready() -> None:
    """A worker's first task: nothing, once it has started and imported this module."""
