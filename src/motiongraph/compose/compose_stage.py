"""Library call behind `motiongraph compose`: input stage -> layered output stage.

compose_stage checks its options and the output path, then runs the phases of phases.py
on one RunContext: read the input and the earlier result, analyse (reusing stored
analysis), settle the settings, place the scene, plan every instance's walks, play back
and write the chunks (through the executor seam of executor.py), assemble the run state
and the root layer, and summarize.

An edit: when OUT holds an earlier result of the same stage, its run folder's RunState
says what each instance was; edits.find_edit sorts the new instances into kept, edited and
new; only the edited frames and the new instances are planned and played, and a chunk
whose instances are all kept is linked from the earlier run, not written.
"""

from __future__ import annotations

import dataclasses
import numbers
import os
from collections.abc import Callable
from concurrent.futures import Executor
from dataclasses import dataclass, field

import numpy as np

from motiongraph.compose import phases
from motiongraph.compose.cache import PlaybackCache
from motiongraph.compose.cluster import check_scheduler, cluster_workers
from motiongraph.compose.context import Request, RunContext
from motiongraph.compose.executor import workers as start_workers
from motiongraph.compose.output_lock import output_lock
from motiongraph.core.errors import ParameterError
from motiongraph.usd.contract import MAX_FRAMES, MAX_SEED, MIN_FRAMES
from motiongraph.usd.files import check_output_path, check_replaceable

OUTPUT_KEYS = ("inputsHash", "seed")  # what a root layer compose wrote records


@dataclass
class ComposeResult:
    instances: int
    frames: int
    layers: int
    bytes_written: int
    seconds: dict[str, float] = field(default_factory=dict)
    redone: str = ""  # what was composed afresh, or what an edit reused and redid
    replayed: dict[str, tuple[int, int]] = field(default_factory=dict)  # edited: frames
    start: float = 0.0  # the time code of the first output frame
    cached: tuple[str, ...] = ()  # the templates whose analysis came from the user's cache

    def summary(self, output: str | os.PathLike) -> str:
        """The line compose prints: what it wrote, how long each phase took, what it redid."""
        phases = ", ".join(f"{name} {value:.2f} s" for name, value in self.seconds.items())
        cached = ""
        if self.cached:
            cached = f"; reused the analysis of {', '.join(self.cached)} from the cache"
        return (
            f"wrote {os.fspath(output)}: {self.instances} instances x {self.frames} frames "
            f"(time codes {self.start:g}-{self.start + self.frames - 1:g}) in {self.layers} "
            f"layers, {self.bytes_written / 1e6:.1f} MB ({phases}); {self.redone}{cached}"
        )


def compose_stage(
    file: str | os.PathLike,
    output: str | os.PathLike,
    frames: int | None = None,
    seed: int | None = None,
    workers: int = 1,
    fresh: bool = False,
    command: str = "",
    progress: Callable[[str], None] = lambda message: None,
    executor: Executor | None = None,
    cache: PlaybackCache | None = None,
    overwrite: bool = False,
    scheduler: str | None = None,
    first_answer: Callable[[dict[str, tuple[int, np.ndarray]]], None] | None = None,
    analysis_cache: bool = True,
    velocities: bool = True,
) -> ComposeResult:
    """Compose the output stage of `file` into `output` (a .usda root over .usdc chunks).

    When `output` holds an earlier result of the same stage, only what changed since is
    re-synthesized and rewritten (see edits.py); fresh=True composes everything anew. An
    existing `output` that is not a result of compose is replaced only with overwrite=True.
    Templates are planned and chunks written in `workers` spawned processes, or through
    `executor` when given (any concurrent.futures.Executor; the caller owns it); the result
    is the same, as it is on the Dask cluster whose scheduler is at `scheduler`
    (tcp://HOST:PORT; see cluster.py). `cache` keeps rigs and their projected poses between
    runs in this process. For an edit, `first_answer` is called once planning is done with
    what each replayed instance plays, the quick way (phases.rough_answer: name -> (first
    frame, world points)), before playback proper and the write. analysis_cache=False
    neither reads nor fills the user's cache of analyses (analysis_cache.py);
    velocities=False leaves out the instances' velocities (their motion blur)."""
    request = _request(file, output, frames, seed, workers, fresh, command, overwrite)
    request = dataclasses.replace(
        request, analysis_cache=analysis_cache, velocities=bool(velocities)
    )
    if scheduler is not None:
        check_scheduler(scheduler)
        if workers != 1 or executor is not None:
            raise ParameterError(
                "--scheduler and --workers (or an executor): give one, not both; a "
                "cluster's own workers do its work"
            )
    # One compose at a time into OUT (compose/output_lock.py).
    with (
        output_lock(request.output),
        _workers(request, workers, executor, scheduler, progress) as pool,
    ):
        ctx = RunContext(request, pool, cache or PlaybackCache(), progress, first_answer)
        return _compose(ctx)


def _workers(request: Request, count: int, executor, scheduler, progress):
    """The run's Workers: a Dask cluster's, else the caller's executor or a local pool."""
    if scheduler is None:
        return start_workers(count, executor)
    return cluster_workers(scheduler, request.file, request.output, progress)


def _request(file, output, frames, seed, workers, fresh, command, overwrite) -> Request:
    """The request, once every option and the output path are valid (before any work)."""
    for name, value, minimum, maximum in (
        ("frames", frames, MIN_FRAMES, MAX_FRAMES),
        ("seed", seed, 0, MAX_SEED),
        ("workers", workers, 1, None),
    ):
        whole = isinstance(value, numbers.Integral) and not isinstance(value, bool)
        if value is not None and not (
            whole and int(value) >= minimum and (maximum is None or value <= maximum)
        ):
            bound = f"an int >= {minimum}" + (f" and <= {maximum}" if maximum else "")
            raise ParameterError(f"The '{name}' parameter must be {bound}. Got {value!r} instead.")
    file, output = os.fspath(file), os.fspath(output)
    check_output_path(output, file)
    check_replaceable(output, "compose", OUTPUT_KEYS, overwrite, file)
    return Request(file, output, frames, seed, fresh, command)


def _compose(ctx: RunContext) -> ComposeResult:
    phases.read_input(ctx)
    ctx.earlier, ctx.distrust = phases.load_earlier(ctx)
    phases.analyse(ctx)
    ctx.lap("analyze")
    ctx.settled = phases.settle(ctx)
    ctx.placed = phases.place(ctx)
    ctx.lap("scene")
    ctx.plans = phases.plan(ctx)
    ctx.lap("synthesize")
    if ctx.first_answer is not None:
        ctx.first_answer(phases.rough_answer(ctx))
    jobs, total = phases.write_output(ctx)
    ctx.lap("write")
    redone, spans = phases.summarize(ctx, jobs)
    instances = len(ctx.placed.instances)
    start = float(ctx.settled.times[0])
    return ComposeResult(
        instances,
        ctx.settled.length,
        len(jobs) + 1,
        total,
        ctx.seconds,
        redone,
        spans,
        start,
        tuple(sorted(ctx.cached)),
    )
