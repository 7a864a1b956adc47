"""The chunks of an output: which instances each holds, what it takes from an earlier run,
and playing back and writing one, here or in a worker.

A chunk only plays back plans that phases.plan made for all instances of a template at
once, so the global pass has compared every neighbour pair before any chunk exists: where
a border falls, and which worker writes either side, changes nothing."""

from __future__ import annotations

import os
from collections.abc import Iterator
from dataclasses import dataclass, field

from motiongraph.compose.cache import Playback
from motiongraph.compose.executor import Workers, task_threads, worker_cache
from motiongraph.scene import Instance
from motiongraph.synthesis.plans import GroupPlan
from motiongraph.synthesis.playback import play
from motiongraph.usd.run_folder import link_file
from motiongraph.usd.write import write_chunk

CHUNK_INSTANCES = 25  # instances per chunk layer: the unit a worker writes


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


def chunk_jobs(files, *, instances, plans, edit, state, earlier_folder, length) -> list[ChunkJob]:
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


def play_and_write(jobs: list[ChunkJob], shared: Playback, workers: Workers) -> Iterator[int]:
    """Chunk sizes in order, written in this process or by the workers."""
    if workers.executor is None or len(jobs) == 1:
        yield from (write_job(job, shared) for job in jobs)
        return
    sent = workers.share(shared)
    futures = [workers.executor.submit(write_task, job, sent) for job in jobs]
    try:
        yield from (future.result() for future in futures)
    except BaseException:
        workers.stop(futures)  # a failed run removes its files: no task may still write one
        raise


def write_task(job: ChunkJob, shared: Playback) -> int:
    """write_job in a worker, on the shared data its cache keeps for the run."""
    task_threads()
    return write_job(job, worker_cache().playback(shared))


def write_job(job: ChunkJob, shared: Playback) -> int:
    """Play back one chunk's instances and write its layer; returns its bytes."""
    if job.same_as is not None:
        return link_file(job.same_as, job.path)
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
        instances=job.instances,
        motions=motions,
        templates=shared.templates,
        times=shared.times,
        up_axis=shared.up_axis,
        time_codes_per_second=shared.time_codes_per_second,
        template_types=shared.template_types,
        copies=job.copies,
        velocities=shared.velocities,
    )
