"""compose's phases, in the order compose_stage runs them on one RunContext.

read_input and load_earlier open the input and the result now at the output; analyse
reuses stored analysis; settle works out the settings; place designs the scene and sorts
instances against an earlier result; plan plans every instance's walks (all instances of
a template together, since the global pass compares neighbours); write_output plays back
and writes the chunks, then assembles the run state and the root layer; summarize says
what was made and what an edit reused.
"""

from __future__ import annotations

import os
import secrets
import warnings
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from motiongraph import __version__
from motiongraph.analysis import MotionGraphLayer
from motiongraph.compose.analyze_stage import analyze_templates
from motiongraph.compose.cache import Playback
from motiongraph.compose.chunks import ChunkJob, chunk_jobs, play_and_write
from motiongraph.compose.context import EarlierRun, Placed, RunContext, Settled, required
from motiongraph.compose.edits import find_edit, fresh_reason, template_hash
from motiongraph.compose.executor import task_threads
from motiongraph.compose.method import method_hash
from motiongraph.compose.run_state import STATE_NAME, Record, RunState, save_state
from motiongraph.compose.trusted_state import trusted_state
from motiongraph.compose.validate import check_output_length, output_length
from motiongraph.core.errors import ContractError, MotionGraphWarning
from motiongraph.core.hashing import inputs_hash
from motiongraph.core.stage_data import Template
from motiongraph.scene import DefaultForceArrow, Instance, design_scene
from motiongraph.synthesis.plans import Earlier, GroupPlan, Settings
from motiongraph.synthesis.rough import rough_points
from motiongraph.synthesis.synthesize import plan_template
from motiongraph.usd.files import check_not_input
from motiongraph.usd.read import open_stage, read_stage
from motiongraph.usd.run_folder import OutputFiles, earlier_run
from motiongraph.usd.trusted_run import verify_written
from motiongraph.usd.write import template_prim_types
from motiongraph.usd.write_root import write_root


def read_input(ctx: RunContext) -> None:
    """Open the input (refusing an output over any file it uses) and read it."""
    request = ctx.request
    ctx.stage = open_stage(request.file)
    check_not_input(request.output, ctx.stage)
    ctx.data = read_stage(ctx.stage)
    if not ctx.data.templates:
        raise ContractError(
            f"{request.file}: has no motion templates; apply MotionGraphTemplateAPI to a Mesh "
            "whose points are time-sampled"
        )
    if not request.frames:  # the length the stage gives, checked before any analysis
        check_output_length(ctx.data, request.file)
    for template in ctx.data.templates.values():
        if not np.allclose(template.local_to_world, np.eye(4)):
            warnings.warn(
                f"{template.path}: has a transform (its own or a parent's), which its "
                "instances do not take: each authors its own placement over the points as "
                "they are; bake the transform into the points to keep it",
                MotionGraphWarning,
                stacklevel=2,
            )


def load_earlier(ctx: RunContext) -> tuple[EarlierRun | None, str | None]:
    """The result now at the output, unless fresh or it cannot be trusted whole; and why
    an earlier run was not reused (one line), when there was one."""
    folder = None if ctx.request.fresh else earlier_run(ctx.request.output)
    if folder is None:
        return None, None
    state, distrust = trusted_state(folder)  # None unless the earlier run is whole
    return (EarlierRun(folder, state) if state else None), distrust


def analyse(ctx: RunContext) -> None:
    """Each template's analysis: the earlier run's or the stored one while current."""
    known = ctx.earlier.state.analyses if ctx.earlier else None
    ctx.layers, _, ctx.cached = analyze_templates(
        ctx.stage, ctx.data, ctx.progress, known, ctx.request.analysis_cache
    )


def settle(ctx: RunContext) -> Settled:
    """The run's settings: the options, else the scene prim's, else the stage's range."""
    data, request = ctx.data, ctx.request
    length = output_length(data, request.frames)
    seed = data.settings.seed if request.seed is None else request.seed
    settings = Settings(
        data.settings.constraint_weight,
        data.settings.transition_weight,
        seed,
        data.time_codes_per_second,
    )
    used = {"frames": length, **settings.record()}
    state = {
        **used,
        "version": __version__,
        "method": method_hash(),
        "playback": repr(ctx.cache.params),  # (a run played otherwise plays every frame anew)
        "timeCodesPerSecond": settings.time_codes_per_second,
        "start": float(data.start_time_code),
        "upAxis": data.up_axis,
        "velocities": ctx.request.velocities,
    }
    times = data.start_time_code + np.arange(length, dtype=np.float64)
    return Settled(length, times, settings, used, state)


def place(ctx: RunContext) -> Placed:
    """Every instance and arrow, and the edit of an earlier result they make (if any)."""
    data, settled = ctx.data, ctx.settled
    instances, arrows = design_scene(data, settled.length, data.start_time_code)
    if not instances:
        raise ContractError(
            f"{ctx.request.file}: places no instances; add a MotionGraphScatter or a "
            "MotionGraphPath"
        )
    state = ctx.earlier.state if ctx.earlier else None
    reason = "--fresh" if ctx.request.fresh else ctx.distrust or fresh_reason(state, settled.state)
    hashes = {path: template_hash(template) for path, template in data.templates.items()}
    known = {path: (hashes[path], ctx.layers[path].data_hash) for path in data.templates}
    edit = None if reason or state is None else find_edit(state, instances, known)
    return Placed(instances, arrows, hashes, edit, reason)


def plan(ctx: RunContext) -> dict[str, list[GroupPlan]]:
    """Every instance's plans: kept from the earlier run where nothing changed, else
    planned per template (templates are independent), in the workers if there are."""
    placed, settled = ctx.placed, ctx.settled
    edit = placed.edit
    plans: dict[str, list[GroupPlan]] = {}
    tasks = []
    for path, template in ctx.data.templates.items():
        members = [inst for inst in placed.instances if inst.template == path]
        earlier = None if edit is None else [edit.earlier.get(inst.name) for inst in members]
        unchanged = [e for e in earlier or () if e is not None and not e.changed.any()]
        if earlier and len(unchanged) == len(earlier):
            plans.update((inst.name, e.plans) for inst, e in zip(members, unchanged, strict=True))
        elif members:
            tasks.append(PlanTask(ctx.layers[path], template, members, settled.settings, earlier))
    if tasks:  # (the first line in what can be minutes of planning)
        count = sum(len(task.instances) for task in tasks)
        of = f"{len(tasks)} template" + ("s" if len(tasks) > 1 else "")
        ctx.progress(f"planning {count} instances x {settled.length} frames of {of}")
    for task, planned in zip(tasks, _plan_tasks(ctx, tasks), strict=True):
        template, members = task.template, task.instances
        plans.update((inst.name, plan) for inst, plan in zip(members, planned, strict=True))
        if edit is not None:
            for inst in members:
                if inst.name in edit.earlier:
                    edit.replayed(inst.name, plans[inst.name], ctx.cache.params)
        ctx.progress(f"{template.path}: planned {len(members)} instances x {settled.length} frames")
    return plans


def rough_answer(ctx: RunContext) -> dict[str, tuple[int, np.ndarray]]:
    """For an edit: each replayed instance's first replayed frame and its new walks there,
    played the quick way (synthesis/rough.py), in world space."""
    edit, data = ctx.placed.edit, ctx.data
    if edit is None:
        return {}
    answer = {}
    for inst in ctx.placed.instances:
        span = edit.spans.get(inst.name)
        if span is not None:
            template = data.templates[inst.template]
            labels = ctx.layers[inst.template].labels
            points = rough_points(inst, template, labels, ctx.plans[inst.name], span, data.up_axis)
            answer[inst.name] = (span[0], points)
    return answer


def _plan_tasks(ctx: RunContext, tasks: list[PlanTask]):
    executor = ctx.workers.executor
    if executor is None or len(tasks) <= 1:
        yield from (task.plan(ctx.progress) for task in tasks)
        return
    yield from executor.map(plan_task, tasks)


@dataclass(frozen=True)
class PlanTask:
    """One template's planning: what plan_template takes, sent to a worker as one record."""

    layer: MotionGraphLayer
    template: Template
    instances: list[Instance]
    settings: Settings
    earlier: list[Earlier | None] | None

    def plan(self, progress: Callable[[str], None] | None = None) -> list[list[GroupPlan]]:
        return plan_template(
            self.layer, self.template, self.instances, self.settings, self.earlier, progress
        )


def plan_task(task: PlanTask) -> list[list[GroupPlan]]:
    """A PlanTask in a worker."""
    task_threads()
    return task.plan()


def write_output(ctx: RunContext) -> tuple[list[ChunkJob], int]:
    """Play back and write the chunks, then the run state and the root layer; all of it
    lands, or the previous output stays as it was. Returns the chunks and bytes written."""
    stage, data, placed, settled = ctx.stage, ctx.data, ctx.placed, ctx.settled
    used = sorted({inst.template for inst in placed.instances})
    run_hash = inputs_hash([layer.realPath for layer in stage.GetUsedLayers()], settled.used)
    shared = Playback(
        run=secrets.token_hex(8),
        templates={p: data.templates[p] for p in used},
        layers={p: ctx.layers[p] for p in used},
        rigs=ctx.cache.rigs(
            {p: (data.templates[p], ctx.layers[p], placed.hashes[p]) for p in used}
        ),
        template_types=template_prim_types(stage, list(data.templates)),
        times=settled.times,
        up_axis=data.up_axis,
        time_codes_per_second=data.time_codes_per_second,
        velocities=ctx.request.velocities,
    )
    earlier = ctx.earlier
    total = 0
    with OutputFiles(ctx.request.output, stage, run_hash) as files:
        jobs = chunk_jobs(
            files,
            # In name order: instance prims come out sorted, whatever order placement gave.
            instances=sorted(placed.instances, key=lambda inst: inst.name),
            plans=ctx.plans,
            edit=placed.edit,
            state=earlier.state if earlier else None,
            earlier_folder=earlier.folder if earlier else None,
            length=settled.length,
        )
        sizes = play_and_write(jobs, shared, ctx.workers)
        for done, (job, size) in enumerate(zip(jobs, sizes, strict=True), start=1):
            total += size
            what = "kept from the earlier run" if job.same_as is not None else "written"
            name = os.path.basename(job.path)
            ctx.progress(f"chunks {done}/{len(jobs)}: {name} {what} ({size / 1e6:.1f} MB)")
        files.remove_temporaries()  # of writes whose task was lost and ran again elsewhere
        _assemble(ctx, files, jobs, used, run_hash)
    return jobs, total + os.path.getsize(ctx.request.output)


def _assemble(ctx: RunContext, files: OutputFiles, jobs: list[ChunkJob], used, run_hash) -> None:
    """The run's state (what a later edit starts from), then the root layer over the chunks
    (those of an earlier run under the same name when they are the same bytes)."""
    stage, data, placed, settled = ctx.stage, ctx.data, ctx.placed, ctx.settled
    # Read back what was written or linked before the root swaps the run in.
    verify_written({job.path: [inst.name for inst in job.instances] for job in jobs})
    save_state(
        os.path.join(required(files.run_folder, "OutputFiles.run_folder"), STATE_NAME),
        RunState(
            os.path.realpath(stage.GetRootLayer().realPath),
            settled.state,
            {p: placed.hashes[p] for p in used},
            {p: ctx.layers[p] for p in used},
            {
                inst.name: Record.of(inst, index, ctx.plans[inst.name])
                for index, job in enumerate(jobs)
                for inst in job.instances
            },
            [os.path.basename(job.path) for job in jobs],
        ),
    )
    write_root(
        ctx.request.output,
        stage=stage,
        chunk_paths=files.settle([job.path for job in jobs]),
        data=data,
        times=settled.times,
        default_arrows=[a for a in placed.arrows if isinstance(a, DefaultForceArrow)],
        settings=settled.used,
        command=ctx.request.command,
        inputs_hash=run_hash,
    )


def summarize(ctx: RunContext, jobs: list[ChunkJob]) -> tuple[str, dict[str, tuple[int, int]]]:
    """What the run redid, in words, and for an edit the output frames each instance
    replayed."""
    edit = ctx.placed.edit
    if edit is None:
        return f"composed afresh ({ctx.placed.reason})", {}
    linked = sum(job.same_as is not None for job in jobs)
    described = edit.describe(ctx.settled.times[0])
    return f"edited: {described}; {linked} of {len(jobs)} chunks reused", edit.spans
