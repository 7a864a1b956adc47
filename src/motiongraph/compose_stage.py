"""Library call behind `motiongraph compose`: input stage -> layered output stage.

Phases: read and analyse (reusing stored analysis), design the scene (placements, flow,
constraints), plan every instance's walks (all instances of a template together, since the
global pass compares neighbours), then play back and write the instances in chunks, in
spawned worker processes when asked, and last the root layer.

An edit: when OUT holds an earlier result of the same stage, its run folder's RunState
says what each instance was; edits.find_edit sorts the new instances into kept, edited and
new; only the edited frames and the new instances are planned and played, and a chunk
whose instances are all kept is linked from the earlier run, not written.
"""

from __future__ import annotations

import hashlib
import os
import time
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from contextlib import contextmanager
from dataclasses import dataclass, field
from multiprocessing import get_context

import numpy as np

from motiongraph import __version__
from motiongraph.analysis import MotionGraphLayer
from motiongraph.analyze_stage import analyze_templates
from motiongraph.edits import find_edit, fresh_reason, template_hash
from motiongraph.errors import ContractError, ParameterError
from motiongraph.output_lock import output_lock
from motiongraph.run_state import STATE_NAME, Record, RunState, save_state
from motiongraph.scene import DefaultForceArrow, Instance, design_scene
from motiongraph.stage_data import Template
from motiongraph.synthesis.playback import Rig, play, prepare_crossfades, rig
from motiongraph.synthesis.synthesize import GroupPlan, Settings, plan_template
from motiongraph.usd.contract import MAX_FRAMES, MAX_SEED, MIN_FRAMES
from motiongraph.usd.read import open_stage, read_stage
from motiongraph.usd.trusted_run import trusted_state, verify_written
from motiongraph.usd.write import (
    OutputFiles,
    earlier_run,
    link_file,
    template_prim_types,
    write_chunk,
    write_root,
)
from motiongraph.validate import check_output_length

CHUNK_INSTANCES = 25  # instances per chunk layer: the unit a worker writes


@dataclass
class ComposeResult:
    instances: int
    frames: int
    layers: int
    bytes_written: int
    seconds: dict[str, float] = field(default_factory=dict)
    redone: str = ""  # what was composed afresh, or what an edit reused and redid
    replayed: dict[str, tuple[int, int]] = field(default_factory=dict)  # edited: frames


@dataclass(frozen=True)
class Playback:
    """What every chunk shares: plain data (a worker keeps the first copy it is sent)."""

    templates: dict[str, Template]
    layers: dict[str, MotionGraphLayer]
    rigs: dict[str, Rig]  # with their caches of crossfades, filled as chunks play
    template_types: dict[str, str]
    times: np.ndarray
    up_axis: str
    time_codes_per_second: float


@dataclass(frozen=True)
class ChunkJob:
    """One chunk to play back and write: plain data only."""

    path: str
    instances: list[Instance]
    plans: list[list[GroupPlan]]
    # For an edit: instances copied from an earlier chunk (name -> (its file, first frame
    # replayed)), the frames each edited one replays, and an earlier chunk file that holds
    # exactly this chunk (then it is linked, not written).
    copies: dict[str, tuple[str, int]] = field(default_factory=dict)
    spans: dict[str, tuple[int, int]] = field(default_factory=dict)
    same_as: str | None = None


def compose_stage(
    file: str | os.PathLike,
    output: str | os.PathLike,
    frames: int | None = None,
    seed: int | None = None,
    workers: int = 1,
    fresh: bool = False,
    command: str = "",
    progress: Callable[[str], None] = lambda message: None,
) -> ComposeResult:
    """Compose the output stage of `file` into `output` (a .usda root over .usdc chunks).

    When `output` holds an earlier result of the same stage, only what changed since is
    re-synthesized and rewritten (see edits.py); fresh=True composes everything anew."""
    for name, value, minimum, maximum in (
        ("frames", frames, MIN_FRAMES, MAX_FRAMES),
        ("seed", seed, 0, MAX_SEED),
        ("workers", workers, 1, None),
    ):
        valid = isinstance(value, int) and not isinstance(value, bool) and value >= minimum
        if value is not None and not (valid and (maximum is None or value <= maximum)):
            bound = f"an int >= {minimum}" + (f" and <= {maximum}" if maximum else "")
            raise ParameterError(f"The '{name}' parameter must be {bound}. Got {value!r} instead.")
    with output_lock(output), _workers(workers) as pool:  # one compose at a time into OUT
        return _compose(file, output, frames, seed, pool, fresh, command, progress)


def _compose(file, output, frames, seed, pool, fresh, command, progress) -> ComposeResult:
    """compose_stage, with its worker pool (None: everything in this process)."""
    clock = time.perf_counter()
    seconds: dict[str, float] = {}

    def phase(name: str) -> None:
        nonlocal clock
        now = time.perf_counter()
        seconds[name] = now - clock
        clock = now

    stage = open_stage(file)
    data = read_stage(stage)
    if not data.templates:
        raise ContractError(
            f"{file}: has no motion templates; apply MotionGraphTemplateAPI to a Mesh whose "
            "points are time-sampled"
        )
    length = frames or check_output_length(data, os.fspath(file))  # before any analysis
    earlier_folder = None if fresh else earlier_run(output)
    state, distrust = trusted_state(earlier_folder)  # None unless the earlier run is whole
    layers, _ = analyze_templates(stage, data, progress, state.analyses if state else None)
    phase("analyze")

    used_seed = data.settings.seed if seed is None else seed
    times = data.start_time_code + np.arange(length, dtype=np.float64)
    instances, arrows = design_scene(data, length, data.start_time_code)
    if not instances:
        raise ContractError(
            f"{file}: places no instances; add a MotionGraphScatter or a MotionGraphPath"
        )
    settings = Settings(
        data.settings.constraint_weight,
        data.settings.transition_weight,
        used_seed,
        data.time_codes_per_second,
    )
    used_settings = {
        "seed": used_seed,
        "frames": length,
        "constraintWeight": settings.constraint_weight,
        "transitionWeight": settings.transition_weight,
    }
    state_settings = {
        **used_settings,
        "version": __version__,
        "timeCodesPerSecond": settings.fps,
        "start": float(data.start_time_code),
        "upAxis": data.up_axis,
    }
    input_path = os.path.realpath(stage.GetRootLayer().realPath)
    reason = "--fresh" if fresh else distrust or fresh_reason(state, state_settings)
    hashes = {path: template_hash(template) for path, template in data.templates.items()}
    known = {path: (hashes[path], layers[path].data_hash) for path in data.templates}
    edit = None if reason else find_edit(state, instances, known)
    phase("scene")

    plans: dict[str, list[GroupPlan]] = {}
    tasks = []
    for path, template in data.templates.items():
        members = [inst for inst in instances if inst.template == path]
        earlier = None if edit is None else [edit.earlier.get(inst.name) for inst in members]
        if earlier and all(e is not None and not e.changed.any() for e in earlier):
            plans.update((inst.name, e.plans) for inst, e in zip(members, earlier, strict=True))
        elif members:
            tasks.append((layers[path], template, members, settings, earlier))
    for (_, template, members, *_), planned in zip(tasks, _plan(tasks, pool), strict=True):
        plans.update((inst.name, plan) for inst, plan in zip(members, planned, strict=True))
        if edit is not None:
            for inst in members:
                if inst.name in edit.earlier:
                    edit.replayed(inst.name, plans[inst.name])
        progress(f"{template.path}: planned {len(members)} instances x {length} frames")
    phase("synthesize")

    types = template_prim_types(stage, list(data.templates))
    run_hash = inputs_hash([layer.realPath for layer in stage.GetUsedLayers()], used_settings)
    used = sorted({inst.template for inst in instances})
    shared = Playback(
        templates={p: data.templates[p] for p in used},
        layers={p: layers[p] for p in used},
        rigs=_rigs({p: (data.templates[p], layers[p], hashes[p]) for p in used}),
        template_types=types,
        times=times,
        up_axis=data.up_axis,
        time_codes_per_second=data.time_codes_per_second,
    )
    total = 0
    with OutputFiles(output, stage, run_hash) as files:
        jobs = _jobs(files, instances, plans, edit, state, earlier_folder, length)
        for done, size in enumerate(_run(jobs, shared, pool), start=1):
            total += size
            progress(f"writing chunks {done}/{len(jobs)} ({total / 1e6:.1f} MB)")
        # Read back what was written or linked before the root swaps the run in.
        verify_written({job.path: [inst.name for inst in job.instances] for job in jobs})
        save_state(
            os.path.join(files.run_folder, STATE_NAME),
            RunState(
                input_path,
                state_settings,
                {p: hashes[p] for p in used},
                {p: layers[p] for p in used},
                {
                    inst.name: Record.of(inst, index, plans[inst.name])
                    for index, job in enumerate(jobs)
                    for inst in job.instances
                },
                [os.path.basename(job.path) for job in jobs],
            ),
        )
        write_root(
            output,
            stage,
            [job.path for job in jobs],
            data,
            times,
            [a for a in arrows if isinstance(a, DefaultForceArrow)],
            used_settings,
            command,
            run_hash,
        )
    total += os.path.getsize(output)
    phase("write")
    if edit is None:
        redone = f"composed afresh ({reason})"
    else:
        linked = sum(job.same_as is not None for job in jobs)
        redone = f"edited: {edit.describe()}; {linked} of {len(jobs)} chunks reused"
    spans = {} if edit is None else edit.spans
    return ComposeResult(len(instances), length, len(jobs) + 1, total, seconds, redone, spans)


def _jobs(files, instances, plans, edit, state, earlier_folder, length) -> list[ChunkJob]:
    """The chunks of the output, CHUNK_INSTANCES instances each in order; for an edit, what
    each takes from the earlier chunks."""
    earlier_chunks: dict[int, list[str]] = {}
    if edit is not None:
        for name, record in state.records.items():
            earlier_chunks.setdefault(record.chunk, []).append(name)
    same_length = edit is not None and state.settings["frames"] == length
    jobs = []
    for index, start in enumerate(range(0, len(instances), CHUNK_INSTANCES)):
        members = instances[start : start + CHUNK_INSTANCES]
        copies, spans = {}, {}
        for inst in members:
            if edit is not None and inst.name in edit.earlier:
                chunk = state.chunks[state.records[inst.name].chunk]
                span = edit.spans.get(inst.name)
                copies[inst.name] = (os.path.join(earlier_folder, chunk), span[0] if span else 0)
                if span:
                    spans[inst.name] = span
        names = [inst.name for inst in members]
        same_as = None
        unchanged = not any(edit.earlier[name].changed.any() for name in copies) if edit else False
        if same_length and len(copies) == len(members) and unchanged:
            sources = {source for source, _ in copies.values()}
            if len(sources) == 1 and earlier_chunks.get(state.records[names[0]].chunk) == names:
                same_as = sources.pop()
        jobs.append(
            ChunkJob(
                files.chunk_path(index),
                members,
                [plans[name] for name in names],
                copies,
                spans,
                same_as,
            )
        )
    return jobs


# The rigs of the templates this process composed last, with the crossfades they projected
# (when it played the chunks itself, with one worker): the next run in this process
# (compose --watch) plays the same transitions for free.
_RIGS: dict[tuple[str, str], Rig] = {}


def _rigs(templates: dict[str, tuple[Template, MotionGraphLayer, str]]) -> dict[str, Rig]:
    global _RIGS
    keys = {path: (content, layer.data_hash) for path, (_, layer, content) in templates.items()}
    rigs = {
        path: _RIGS.get(keys[path]) or rig(template, layer)
        for path, (template, layer, _) in templates.items()
    }
    _RIGS = {keys[path]: made for path, made in rigs.items()}
    return rigs


@contextmanager
def _workers(count: int):
    """A pool of `count` spawned worker processes for the whole compose (None for one).
    They start at once, so their imports overlap this process's reading and analysis."""
    if count == 1:
        yield None
        return
    with ProcessPoolExecutor(count, mp_context=get_context("spawn")) as pool:
        for _ in range(count):
            pool.submit(_ready)
        yield pool


def _ready() -> None:
    """A worker's first task: nothing, once it has imported this module."""


def _plan(tasks: list[tuple], pool: ProcessPoolExecutor | None):
    """Each template's plans (templates are independent), in the workers if there are."""
    if pool is None or len(tasks) <= 1:
        yield from (plan_template(*task) for task in tasks)
        return
    yield from pool.map(_plan_task, tasks)


def _plan_task(task: tuple) -> list[list[GroupPlan]]:
    return plan_template(*task)


def _run(jobs: list[ChunkJob], shared: Playback, pool: ProcessPoolExecutor | None):
    """Chunk sizes in order, from this process or from the workers."""
    if pool is None or len(jobs) == 1:
        _share(shared)
        yield from map(write_job, jobs)
        return
    futures = [pool.submit(_write_task, job, shared) for job in jobs]
    try:
        yield from (future.result() for future in futures)
    except BaseException:
        # A failed run removes its files: no worker may still be writing one. (Shutting
        # down also waits for the workers of a broken pool, whose futures fail at once.)
        pool.shutdown(wait=True, cancel_futures=True)
        raise


_shared: Playback | None = None  # this process's shared playback data (see _run)


def _share(shared: Playback) -> None:
    global _shared
    _shared = shared


def _write_task(job: ChunkJob, shared: Playback) -> int:
    """write_job in a worker. Every job brings the shared data, but a worker keeps the copy
    it got first (a pool serves one compose), whose rigs hold the crossfades it projected."""
    if _shared is None:
        _share(shared)
    return write_job(job)


def write_job(job: ChunkJob) -> int:
    """Play back one chunk's instances and write its layer; returns its bytes."""
    if job.same_as is not None:
        return link_file(job.same_as, job.path)
    shared = _shared
    for path in {inst.template for inst in job.instances}:
        whole = [
            plan
            for inst, plan in zip(job.instances, job.plans, strict=True)
            if inst.template == path and inst.name not in job.copies
        ]
        template, layer = shared.templates[path], shared.layers[path]
        prepare_crossfades(template, layer, whole, shared.rigs[path])
    motions = [
        None
        if inst.name in job.copies and inst.name not in job.spans
        else play(
            inst.name,
            shared.templates[inst.template],
            shared.layers[inst.template],
            plan,
            shared.rigs[inst.template],
            job.spans.get(inst.name),
        )
        for inst, plan in zip(job.instances, job.plans, strict=True)
    ]
    return write_chunk(
        job.path,
        job.instances,
        motions,
        shared.templates,
        shared.times,
        shared.up_axis,
        time_codes_per_second=shared.time_codes_per_second,
        template_types=shared.template_types,
        copies=job.copies,
    )


def inputs_hash(files: list[str], settings: dict) -> str:
    """A hash of every file the input stage uses and of the settings used."""
    digest = hashlib.sha256(repr(sorted(settings.items())).encode())
    for path in sorted(f for f in files if f and os.path.isfile(f)):
        with open(path, "rb") as handle:
            digest.update(hashlib.sha256(handle.read()).digest())
    return digest.hexdigest()
