"""Edit decision lists: which template frame each vertex group of each instance plays.

For every group of a template, all its instances are solved together:

1. first pass: each instance starts on a frame drawn from those whose feature best meets
   its constraint at the first frame, and walks the graph at least cost
   E = C_T + alpha C_C + beta N_T (transition cost, constraint cost, transitions), with its
   own small random spread of transition costs so that duplicates choose differently,
   over a receding horizon that also charges for replaying what it already played; after
   each transition a walk plays on for at least play_seconds (natural motion, not constant
   blending);
2. a global pass, by repeated subsequence replacement: the windows of the output where an
   instance plays what a neighbour plays (within a couple of frames, for half a second or
   more) or replays a 2-second stretch of its own are re-solved, with everything outside
   pinned, adding penalties for playing what a neighbour plays at the same time and for
   the frames that keep a replay in step (not for every frame played before: coming back
   to frames that meet the constraint, out of step, is no replay); a last pass re-solves
   each replay left in a window of its own, at a higher charge, in rounds. Instances are updated in
   colour classes of the neighbour graph, so neighbours never move at the same time and
   cannot chase each other.

Groups are planned in order. A later group also pays, per frame, for the mismatch along its
border with the groups planned before it (playback bends the groups into each other). Every
group pays for replaying its own frames, in proportion to the moving vertices it holds: a
viewer sees each region of the mesh replay its own motion, whatever the others play.

Random numbers are drawn once per instance and group (synthesis/draws.py), from streams
seeded by the scene seed and the instance's name: results do not depend on order, on the
number of workers, or on how many tries a group's rate takes.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable, Sequence
from functools import partial

import numpy as np

from motiongraph.analysis import MotionGraphLayer
from motiongraph.core.metrics import group_repeated
from motiongraph.core.stage_data import Template
from motiongraph.scene.instance import Instance
from motiongraph.synthesis.masks import dilate, free_frames
from motiongraph.synthesis.neighbours import colour_classes
from motiongraph.synthesis.passes import (
    Problem,
    Walks,
    edit_margin,
    first_pass,
    global_pass,
    resolve_edits,
)
from motiongraph.synthesis.plans import (
    Earlier,
    GroupPlan,
    Settings,
    check_plans,
)
from motiongraph.synthesis.rate import (
    STEPS_PER_OCTAVE,
    keep_to_rate,
    minutes,
    rate,
    rate_step,
    sample_step,
    well_under,
)
from motiongraph.synthesis.search import Edges
from motiongraph.synthesis.tasks import GroupTask, Planning, group_task, planning


def plan_template(
    layer: MotionGraphLayer,
    template: Template,
    instances: list[Instance],
    settings: Settings,
    earlier: Sequence[Earlier | None] | None = None,
    progress: Callable[[str], None] | None = None,
) -> list[list[GroupPlan]]:
    """Plans for every instance (outer list, in order) and group (inner list); `progress`,
    when given, is told each group planned.

    Groups are planned in order; each later group also pays for playing frames whose pose
    at its border with an earlier group differs from what that group plays there, so the
    groups of one instance may drift apart in time but never tear where they meet.

    earlier (one entry per instance, None for an instance planned from scratch) turns this
    into an edit: each earlier walk is re-solved by subsequence replacement over its
    changed frames and a margin around them (widened where the walk cannot reach the new
    constraint in time), with everything else frozen, so its motion runs on unchanged into
    and out of the re-solved frames. An instance with no changed frames keeps its plans."""
    earlier = earlier or [None] * len(instances)
    # Solved in name order (colour classes and neighbour ties follow the order), so that
    # plans do not depend on the order instances come in.
    order = sorted(range(len(instances)), key=lambda n: instances[n].name)
    planned = _plan_by_name(
        layer,
        template,
        [instances[n] for n in order],
        settings,
        [earlier[n] for n in order],
        progress or (lambda message: None),
    )
    plans: list[list[GroupPlan]] = [[] for _ in instances]
    for n, plan in zip(order, planned, strict=True):
        plans[n] = plan
    check_plans(layer, template, instances, plans)
    return plans


def _plan_by_name(layer, template, instances, settings, earlier, progress) -> list[list[GroupPlan]]:
    """plan_template, for instances in name order."""
    shared = planning(layer, template, instances, settings)
    began = time.perf_counter()
    plans = _plan_groups(shared, earlier, settings.params.repeat_penalty, progress, began)
    return _repair_replays(shared, earlier, plans, progress, began)


def _repair_replays(
    planning: Planning, earlier, plans, progress, began: float
) -> list[list[GroupPlan]]:
    """The replays left in the plans (planned at repeat_penalty, or held by a border to the
    groups planned before it) re-solved as an edit of every group at repair_penalty, with
    transitions repair_transition_scale times dearer, since the rate has little room for
    the ones breaking a replay takes. In an edit, only replays in the frames it planned
    anew are repaired, and only by changing those frames."""
    settings = planning.settings
    stretch = int(settings.params.repeat_seconds * settings.time_codes_per_second)
    earlier = earlier or [None] * len(plans)
    moved = [
        np.ones(len(groups[0].frames), bool) if e is None else _moved(groups, e.plans)
        for groups, e in zip(plans, earlier, strict=True)
    ]
    paying = planning.repeat_weights > 0
    replayed = [
        group_repeated(np.stack([plan.frames for plan in groups], axis=1), stretch)[:, paying].any(
            axis=1
        )
        & replanned
        for groups, replanned in zip(plans, moved, strict=True)
    ]
    if not any(mask.any() for mask in replayed):
        return plans
    factor = settings.params.repair_transition_scale
    repair = [
        Earlier(
            [dataclasses.replace(p, transition_scale=p.transition_scale * factor) for p in groups],
            mask,
            replanned,
        )
        for groups, mask, replanned in zip(plans, replayed, moved, strict=True)
    ]
    progress(f"{planning.template.path}: repairing replays")
    repaired = _plan_groups(planning, repair, settings.params.repair_penalty, progress, began)
    repaired = [  # an edit later re-solves with the costs the rate asked for
        [
            dataclasses.replace(p, transition_scale=old.transition_scale)
            for p, old in zip(new, groups, strict=True)
        ]
        for new, groups in zip(repaired, plans, strict=True)
    ]
    return _within_rate(plans, repaired, settings)


def _within_rate(plans, repaired, settings: Settings) -> list[list[GroupPlan]]:
    """The repaired plans of as many instances as keep every group within max_rate
    transitions a minute on average (or within its rate before, if that was over), those
    that add the fewest transitions first: breaking a replay takes transitions."""
    minutes = plans[0][0].frames.size / settings.time_codes_per_second / 60.0
    counts = np.array([[plan.jumps.size for plan in groups] for groups in plans], float)
    added = np.array([[plan.jumps.size for plan in groups] for groups in repaired]) - counts
    cap = np.maximum(settings.params.max_rate * minutes * len(plans), counts.sum(axis=0))
    total, result = counts.sum(axis=0), list(plans)
    for n in np.argsort(added.sum(axis=1), kind="stable"):
        if (total + added[n] <= cap + 1e-9).all():
            total += added[n]
            result[n] = repaired[n]
    return result


def _moved(plans: list[GroupPlan], others: list[GroupPlan]) -> np.ndarray:
    """(L,) the output frames where any group plays another frame than in `others`."""
    return np.any([p.frames != o.frames for p, o in zip(plans, others, strict=True)], axis=0)


def _plan_groups(
    planning: Planning,
    earlier,
    repeat_penalty: float,
    progress=lambda message: None,
    began: float = 0.0,
) -> list[list[GroupPlan]]:
    """Every group's plans, in group order (each later group follows its borders with the
    ones before it), replaying a frame costing repeat_penalty; progress is told each one
    done."""
    count, length = planning.constraint.shape[:2]
    earlier = earlier or [None] * count
    changed = np.stack(
        [np.ones(length, bool) if e is None else np.asarray(e.changed, bool) for e in earlier]
    )
    within = np.stack(
        [np.ones(length, bool) if e is None or e.within is None else e.within for e in earlier]
    )
    # The frames that may change: an edit widens them where a group needs a longer run-up,
    # and the groups after it may change there too (to follow it at their borders).
    active = dilate(changed, edit_margin(planning.settings)) & within
    walks: list[np.ndarray] = []
    per_group = []
    for g in range(planning.layer.group_count):
        plans_before = [None if e is None else e.plans[g] for e in earlier]
        task = group_task(planning, g, walks, plans_before, changed, within, repeat_penalty)
        plans, active = plan_group(task, active)
        walks.append(np.stack([plan.frames for plan in plans]))
        per_group.append(plans)
        groups, seconds = planning.layer.group_count, time.perf_counter() - began
        progress(
            f"{planning.template.path}: groups {g + 1}/{groups} planned ({count} instances, "
            f"{seconds:.1f} s)"
        )
    return [list(groups) for groups in zip(*per_group, strict=True)]


def plan_group(
    task: GroupTask, active: np.ndarray, solve=None, step: int | None = None
) -> tuple[list[GroupPlan], np.ndarray]:
    """One group's plans for every instance, with its transitions as much dearer than the
    scene's as keeping to max_rate transitions a minute asks (or 2^(step/8) times, to
    start with, where a step is given), solved by `solve` (solve_group) over the active
    frames (N, L); with them, the active frames as an edit widened them."""
    solve = solve or solve_group
    planned_with = {plan.transition_scale for plan in task.earlier if plan is not None}
    settings = task.settings
    if planned_with:  # an edit: from the costs the earlier run planned with (the dearest,
        # where an earlier edit made some dearer); each try starts from the frames the
        # tries before it opened
        transition_scale = max(planned_with)
        plans, active = solve(task, transition_scale, active)
        return keep_to_rate(plans, partial(solve, task), transition_scale, active, settings)
    params = settings.params
    if step is None:
        step = rate_step(task.costs, task.edges, settings, well_under(settings))
        if task.sample is not None:
            part = task.subset(task.sample)
            step = sample_step(
                partial(solve, part), step, np.ones(part.changed.shape, bool), settings
            )
    transition_scale = 2.0 ** (step / STEPS_PER_OCTAVE)
    plans, active = solve(task, transition_scale, active)
    if task.sample is not None and step > 0 and rate(plans, settings) < well_under(settings):
        # The sample's step left the group well under the rate, whose unspent transitions
        # are constraint it does not follow: one step cheaper, where that keeps to it.
        cheaper, _ = solve(task, 2.0 ** ((step - 1) / STEPS_PER_OCTAVE), active)
        plans = cheaper if rate(cheaper, settings) <= params.max_rate else plans
    if rate(plans, settings) <= params.max_rate:
        return plans, active
    # Repeats and neighbours broken up in the global pass add transitions the single walks
    # that set the step do not make: the instances over the aim are planned again, against
    # the others' walks, with dearer transitions (the fewer re-solved, the less it costs).
    # The global pass may also move those that count one of them as a neighbour: only they
    # see where it plays what they play.
    length = active.shape[1]
    aim = (params.max_rate - params.rate_headroom / 2) * minutes(length, settings)
    over = np.array([plan.jumps.size > aim for plan in plans])
    near = over | over[task.neighbours].any(axis=1)
    retry = dataclasses.replace(
        task,
        earlier=[None if o else plan for o, plan in zip(over, plans, strict=True)],
        changed=np.repeat(over[:, None], length, axis=1),
    )
    near_frames = np.repeat(near[:, None], length, axis=1)
    plans, _ = keep_to_rate(plans, partial(solve, retry), transition_scale, near_frames, settings)
    return plans, active  # (no walk of a fresh plan is an edit's: none widened its frames)


def solve_group(
    task: GroupTask, transition_scale: float, active: np.ndarray
) -> tuple[list[GroupPlan], np.ndarray]:
    """The plans with every transition `dearer` times its cost, changing the active frames
    (N, L) alone: a first pass for the new walks, re-solving the edited ones, the global
    pass against neighbours and replays, and a last pass that breaks up what replays
    remain; with them, the active frames as an edit widened them."""
    edges, costs, neighbours, settings = task.edges, task.costs, task.neighbours, task.settings
    earlier, changed = task.earlier, task.changed
    jump_costs = (
        edges.costs[None] * task.draws.spread + settings.transition_weight
    ) * transition_scale
    unsolved = np.array([plan is None for plan in earlier])
    edited = ~unsolved & changed.any(axis=1)
    walks = Walks.of(earlier, changed.shape[1])
    problem = Problem(
        costs,
        edges,
        jump_costs,
        neighbours,
        settings,
        task.draws.open_starts,
        free_frames(active, edges.blend),
        task.repeat,
    )
    # First pass, one colour class after another: each class already avoids what the
    # neighbours solved before it play (an unsolved walk is far from every frame).
    for members in colour_classes(neighbours, np.flatnonzero(unsolved)):
        walks = first_pass(walks, members, problem, task.draws.starts)
    best = task.best if edited.any() else np.zeros(changed.shape)
    walks, active = resolve_edits(walks, problem, changed, task.within, active, best, edited)
    problem = dataclasses.replace(problem, free=free_frames(active, edges.blend))
    walks = global_pass(walks, problem)
    return _plans(walks, edges, earlier, problem.free, transition_scale), active


def _plans(walks: Walks, edges: Edges, earlier, free, transition_scale: float) -> list[GroupPlan]:
    """The walks as plans (an earlier plan none of whose frames was free, as it was)."""
    blend_of = {
        (int(a), int(b)): int(c)
        for a, b, c in zip(edges.sources, edges.targets, edges.blends, strict=True)
    }
    return [
        plan
        if plan is not None and not free[n].any()
        else GroupPlan(
            walks.frames[n].copy(),
            walks.jumps[n],
            np.array(
                [blend_of[int(frames[u - 1]), int(frames[u])] for u in walks.jumps[n]],
                dtype=np.int64,
            ),
            transition_scale,
        )
        for n, (plan, frames) in enumerate(zip(earlier, walks.frames, strict=True))
    ]


__all__ = ["plan_template"]
