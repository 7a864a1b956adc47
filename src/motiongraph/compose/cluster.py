"""compose on a Dask cluster (`--scheduler`): the executor seam's Workers over a
distributed Client.

The address is a running `dask scheduler`'s (tcp://host:port). distributed is imported
only here, and only once a scheduler is asked for (the `distributed` extra). There is no
`local:N`: a LocalCluster runs the same tasks in as many processes as `--workers N`, plus a
scheduler, and took 1.07x the time of `--workers 2` (benchmarks/bench_scale.py, 400 flags).

The tasks are those of the local pool, plain functions of plain data: a template's
instances to plan, a chunk's plans to play and write. The run's shared Playback goes to
each worker once (scatter), and tasks return plans and chunk sizes, so the client never
holds played points. Dask re-runs a lost worker's tasks elsewhere: a chunk is written
under a temporary name and renamed, with the same bytes each time, and the temporaries of
writes that never finished are removed before the chunks are read back
(OutputFiles.remove_temporaries), so a task that ran twice leaves nothing behind.
"""

from __future__ import annotations

import contextlib
import logging
import os
import re
import secrets
import time
import warnings
from collections.abc import Callable, Iterator
from concurrent.futures import CancelledError, Executor, Future
from dataclasses import dataclass
from typing import Any, TypeVar

from motiongraph import __version__
from motiongraph.compose.executor import Workers
from motiongraph.core.errors import ClusterError, ParameterError, StageFileError

T = TypeVar("T")

CONNECT_SECONDS = 10  # to reach the scheduler, and for it to have a worker
STOP_SECONDS = 120  # how long a stopped run waits for the tasks already running to end
ADDRESS = re.compile(r"^[a-z][a-z0-9+]*://\S+$")
INSTALL = "pip install 'motiongraph[distributed]'"


def check_scheduler(address: object) -> None:
    """A ParameterError unless `address` is a scheduler's address."""
    if not (isinstance(address, str) and ADDRESS.match(address)):
        raise ParameterError(
            "The 'scheduler' parameter must be a Dask scheduler's address (tcp://HOST:PORT). "
            f"Got {address!r} instead."
        )


@contextlib.contextmanager
def cluster_workers(
    address: str, file: str, output: str, progress: Callable[[str], None]
) -> Iterator[ClusterWorkers]:
    """The Workers of a compose on the cluster at `address`, once every worker has shown
    that it sees the input and can write beside the output."""
    distributed = _distributed()
    with _quiet(), _client(distributed, address) as client:
        count = check_shared_storage(client, file, output)
        progress(f"cluster {address}: {count} workers see the input and the output folder")
        try:
            yield ClusterWorkers(NamedTasks(client), client=client)
        except distributed.KilledWorker as error:
            raise ClusterError(
                f"{address}: a task killed every worker it ran on ({error})"
            ) from None
        except CancelledError:
            raise ClusterError(
                f"{address}: the cluster dropped the run's tasks (did the scheduler stop?)"
            ) from None


def _distributed():
    try:
        import distributed
    except ImportError:
        raise ClusterError(f"--scheduler needs Dask, which is not installed: {INSTALL}") from None
    return distributed


@contextlib.contextmanager
def _client(distributed, address: str):
    """A Client of the scheduler at `address` that has at least one worker, or a one-line
    ClusterError within CONNECT_SECONDS or so."""
    try:
        client = distributed.Client(address, timeout=CONNECT_SECONDS, set_as_default=False)
    except (OSError, TimeoutError, ValueError) as error:
        raise ClusterError(f"cannot reach a Dask scheduler at {address} ({error})") from None
    with client:
        try:
            client.wait_for_workers(1, timeout=CONNECT_SECONDS)
        except (OSError, TimeoutError):
            raise ClusterError(
                f"{address}: the scheduler has no workers after {CONNECT_SECONDS} s; start "
                f"`dask worker {address}` on the machines that compose"
            ) from None
        yield client


def check_shared_storage(client, file: str, output: str) -> int:
    """Ask every worker whether it reads the input and sees and writes the output's folder
    (a probe file this process writes there); a ClusterError naming the first worker that
    does not, and the path. Returns the number of workers."""
    file = os.path.abspath(file)
    folder = os.path.dirname(os.path.abspath(output))  # made by the output lock
    token = secrets.token_hex(8)
    probe = os.path.join(folder, f".motiongraph-probe-{token}")
    try:
        with open(probe, "x") as stream:
            stream.write(token)
    except OSError as error:
        raise StageFileError(f"{folder}: cannot be written ({error.strerror})") from None
    try:
        found = client.run(storage_problem, file, os.path.getsize(file), probe, token, __version__)
    finally:
        os.remove(probe)
    for worker, problem in sorted(found.items()):
        if problem:
            raise ClusterError(f"worker {worker}: {problem}")
    return len(found)


def storage_problem(file: str, size: int, probe: str, token: str, version: str) -> str | None:
    """On a worker: why it cannot take part in this run (None when it can)."""
    from motiongraph import __version__ as own

    if own != version:
        return f"runs motiongraph {own}, the client {version}; install the same on both"
    try:
        with open(file, "rb") as stream:
            seen = os.fstat(stream.fileno()).st_size
    except OSError as error:
        return f"cannot read the input {file} ({error.strerror})"
    if seen != size:
        return f"sees another input at {file} ({seen} bytes, not {size}); share one folder"
    folder = os.path.dirname(probe)
    try:
        with open(probe) as stream:
            shared = stream.read() == token
    except OSError:
        shared = False
    if not shared:
        return f"does not see the client's files in {folder}; share one folder"
    mine = f"{probe}-{secrets.token_hex(4)}"
    try:
        os.close(os.open(mine, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666))
        os.remove(mine)
    except OSError as error:
        return f"cannot write in {folder} ({error.strerror})"
    return None


class NamedTasks(Executor):
    """The client's executor (Client.get_executor), with a name per task: a cancelled task
    that has started runs on (Dask cannot stop it), and stop waits for these names."""

    def __init__(self, client) -> None:
        self._executor = client.get_executor(pure=False)
        self._run = secrets.token_hex(4)
        self.keys: list[str] = []

    def submit(self, fn, /, *args, **kwargs) -> Future:
        key = f"motiongraph-{fn.__name__}-{self._run}-{len(self.keys)}"
        self.keys.append(key)
        return self._executor.submit(fn, *args, key=key, **kwargs)


@dataclass
class ClusterWorkers(Workers):
    """Workers on a cluster: shared data goes to each worker once, and a stopped run
    cancels its tasks and waits for those that had started."""

    executor: NamedTasks
    client: Any = None

    def share(self, value: T) -> T:
        # One copy per worker, not one per task (a run's Playback is megabytes).
        [sent] = self.client.scatter([value], broadcast=True, hash=False)
        return sent

    def stop(self, futures: list[Future]) -> None:
        for future in futures:
            future.cancel()
        keys = set(self.executor.keys)
        deadline = time.monotonic() + STOP_SECONDS
        while time.monotonic() < deadline and keys & _running(self.client):
            time.sleep(0.1)


def _running(client) -> set[str]:
    """The names of the tasks the workers are running now (none when they cannot say)."""
    try:
        found = client.run(executing, on_error="ignore")
    except Exception:  # a cluster that does not answer cannot be waited for
        return set()
    return set().union(*found.values())


def executing(dask_worker) -> list[str]:
    """On a worker: the tasks it runs now, cancelled ones included."""
    return [str(task.key) for task in dask_worker.state.executing]


@contextlib.contextmanager
def _quiet() -> Iterator[None]:
    """distributed logs to stderr (a lost worker, a closed connection); compose says what
    matters in one line. A plan task carries all of a template's instances (megabytes) in
    the graph on purpose: the scheduler then keeps them to run the task again if its worker
    is lost, which scattered data would not survive."""
    # Every logger of theirs, children too: dask's config gives some their own level (a
    # warning of distributed.client's would pass a level set on distributed alone).
    names = [
        name
        for name in ["distributed", "tornado", *logging.Logger.manager.loggerDict]
        if name.split(".")[0] in ("distributed", "tornado")
    ]
    levels = {name: logging.getLogger(name).level for name in names}
    for name in names:
        logging.getLogger(name).setLevel(logging.CRITICAL)
    try:
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", "Sending large graph", UserWarning)
            yield
    finally:
        for name, level in levels.items():
            logging.getLogger(name).setLevel(level)
