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

Random streams are seeded from the scene seed and the instance's name, so results do not
depend on order or on the number of workers.
"""

from __future__ import annotations

import copy
import dataclasses
import hashlib
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
from scipy.spatial import cKDTree

from motiongraph.analysis import GroupGraph, MotionGraphLayer
from motiongraph.analysis.segment import border_mismatch
from motiongraph.core.errors import PlanError
from motiongraph.core.kernels import replay_ranges
from motiongraph.core.mesh_edges import mesh_edges
from motiongraph.core.metrics import (
    NEAR_FRAMES,
    group_repeated,
    group_weights,
    lengths,
    long_runs,
    moving_vertices,
    repeated_mask,
)
from motiongraph.core.stage_data import Template
from motiongraph.scene.instance import Instance
from motiongraph.synthesis.params import SynthesisParams
from motiongraph.synthesis.search import BLOCKED, Edges, best_walks, make_edges

UNSOLVED = -1_000_000  # the frame of a walk not solved yet: no frame is near it
MEMORY_ELEMENTS = 3_000_000  # instances solved per batch: about this many cost entries
RATE_SAMPLE = 8  # instances whose best walks set how dear a group's transitions are
STEPS_PER_OCTAVE = 8  # a group's transitions cost 2^(k/8) times what they would
MAX_RATE_STEPS = 80  # at most 2^10 times
MAX_DEARER = 2.0 ** (MAX_RATE_STEPS / STEPS_PER_OCTAVE)
BISECTIONS = 2  # tries back toward a step that ran over, where one landed well under
RATE_REPLANS = 8  # plans again at most this often to keep to the rate (a few instances
# make a coarse, uneven rate: four took up to 7 solves)
FRAME_COST_CAP = 1e3  # a frame costing more is as bad as any: a walk's cost stays under
# BLOCKED (up to 10,000 output frames), however large a stage's units make its costs
UNIT_FLOOR = 0.01  # the unit of constraint cost is at least this share of the size of the
# features and constraints: features constant up to float rounding (1e-7 of their size)
# then cost alike on every frame, as exactly constant ones do


@dataclass(frozen=True)
class Settings:
    constraint_weight: float  # alpha
    transition_weight: float  # beta
    seed: int
    fps: float
    params: SynthesisParams = field(default_factory=SynthesisParams)  # the method's


@dataclass(frozen=True)
class GroupPlan:
    """One instance's walk on one group's graph."""

    frames: np.ndarray  # (L,) template frame index played at each output frame
    jumps: np.ndarray  # (K,) output frames at which a transition's target is played
    blends: np.ndarray  # (K,) frames crossfaded from each jump on (odd)
    dearer: float = 1.0  # how much dearer its group's transitions were made (max_rate)


def instance_rng(seed: int, name: str) -> np.random.Generator:
    digest = hashlib.sha256(name.encode()).digest()
    return np.random.default_rng([seed, int.from_bytes(digest[:8], "little")])


@dataclass(frozen=True)
class Earlier:
    """An instance's plans from an earlier run, and the output frames an edit opened."""

    plans: list[GroupPlan]  # one per group, over the new output length
    changed: np.ndarray  # (L,) bool: output frames whose constraint the edit changed


def plan_template(
    layer: MotionGraphLayer,
    template: Template,
    instances: list[Instance],
    settings: Settings,
    earlier: list[Earlier | None] | None = None,
) -> list[list[GroupPlan]]:
    """Plans for every instance (outer list, in order) and group (inner list).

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
        layer, template, [instances[n] for n in order], settings, [earlier[n] for n in order]
    )
    plans: list[list[GroupPlan]] = [[] for _ in instances]
    for n, plan in zip(order, planned, strict=True):
        plans[n] = plan
    check_plans(layer, template, instances, plans)
    return plans


def check_plans(layer, template: Template, instances: list[Instance], plans) -> None:
    """Stop on a plan that would freeze a moving group: one that plays a frame its graph
    does not keep, or one frame on two output frames in a row (a walk plays on or jumps,
    and either changes the frame). Not a setting: a frozen background is never wanted."""
    if not moving_vertices(template.points).any():
        return
    for g, group in enumerate(layer.groups):
        if group.static:
            continue
        for inst, groups in zip(instances, plans, strict=True):
            frames = groups[g].frames
            held = np.flatnonzero(frames[1:] == frames[:-1])
            lost = np.flatnonzero(~group.kept[np.clip(frames, 0, group.kept.size - 1)])
            if held.size or lost.size or frames.min(initial=0) < 0:
                what = (
                    f"holds template frame {int(frames[held[0]])} from output frame "
                    f"{int(held[0])} on"
                    if held.size
                    else f"plays a frame its graph does not keep at output frame "
                    f"{int(lost[0]) if lost.size else int(np.argmin(frames))}"
                )
                raise PlanError(
                    f"{template.path}: vertex group {g} of {inst.name} {what}, which would "
                    "freeze a moving template; nothing was written (please report this "
                    "stage: no setting of it should plan that)"
                )


@dataclass(frozen=True)
class _Planning:
    """What planning one template's instances shares, whatever an edit keeps."""

    layer: MotionGraphLayer
    template: Template
    instances: list[Instance]  # in name order
    settings: Settings
    draws: list[list[np.random.Generator]]  # each instance's random stream per group


def _plan_by_name(layer, template, instances, settings, earlier) -> list[list[GroupPlan]]:
    """plan_template, for instances in name order."""
    rngs = [instance_rng(settings.seed, inst.name) for inst in instances]
    draws = [[rng.spawn(1)[0] for _ in layer.groups] for rng in rngs]
    planning = _Planning(layer, template, instances, settings, draws)
    plans = _plan_groups(planning, earlier)
    if layer.group_count < 2:
        return plans
    return _repair_replays(planning, earlier, plans)


def _repair_replays(planning: _Planning, earlier, plans) -> list[list[GroupPlan]]:
    """Where a group's border holds it to the groups planned before it too tightly to break
    the replays of its own frames, those frames are re-solved as an edit of every group,
    with transitions repair_dearer times dearer, since the rate has little room for the
    ones breaking a replay takes. In an edit, only replays in the frames it planned anew
    are repaired, and only by changing those frames."""
    settings = planning.settings
    stretch = int(settings.params.repeat_seconds * settings.fps)
    earlier = earlier or [None] * len(plans)
    moved = [
        np.ones(len(groups[0].frames), bool) if e is None else _moved(groups, e.plans)
        for groups, e in zip(plans, earlier, strict=True)
    ]
    paying = _repeat_weights(planning.template, planning.layer) > 0
    replayed = [
        group_repeated(np.stack([plan.frames for plan in groups], axis=1), stretch)[:, paying].any(
            axis=1
        )
        & anew
        for groups, anew in zip(plans, moved, strict=True)
    ]
    if not any(mask.any() for mask in replayed):
        return plans
    factor = settings.params.repair_dearer
    repair = [
        Earlier([dataclasses.replace(p, dearer=p.dearer * factor) for p in groups], mask)
        for groups, mask in zip(plans, replayed, strict=True)
    ]
    repaired = _plan_groups(planning, repair)
    repaired = [  # an edit later re-solves with the costs the rate asked for
        [dataclasses.replace(p, dearer=old.dearer) for p, old in zip(new, groups, strict=True)]
        if not (_moved(new, groups) & ~anew).any()
        else groups
        for new, groups, anew in zip(repaired, plans, moved, strict=True)
    ]
    return _within_rate(plans, repaired, settings)


def _within_rate(plans, repaired, settings: Settings) -> list[list[GroupPlan]]:
    """The repaired plans of as many instances as keep every group within max_rate
    transitions a minute on average (or within its rate before, if that was over), those
    that add the fewest transitions first: breaking a replay takes transitions."""
    minutes = plans[0][0].frames.size / settings.fps / 60.0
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


def _repeat_weights(template: Template, layer: MotionGraphLayer) -> np.ndarray:
    """(G,) the share of repeat_penalty each group pays for replaying its own frames: its
    moving vertices over the largest group's (so a group as large pays what one group of
    the whole mesh would, and a corner of a few vertices little)."""
    weights = group_weights(template.points, layer.labels, layer.group_count)
    return weights / weights.max() if weights.max() > 0 else weights


def _plan_groups(planning: _Planning, earlier) -> list[list[GroupPlan]]:
    """Every group's plans, in group order (each later group follows its borders with the
    ones before it)."""
    layer, template, instances = planning.layer, planning.template, planning.instances
    settings = planning.settings
    constraint = np.stack([inst.constraint for inst in instances])  # (N, L, 3)
    length = constraint.shape[1]
    earlier = earlier or [None] * len(instances)
    changed = np.stack(
        [np.ones(length, bool) if e is None else np.asarray(e.changed, bool) for e in earlier]
    )
    active = _dilate(changed, _margin(settings))  # widened in place where needed
    neighbours = _neighbours(instances, settings.params.neighbours)
    borders = border_costs(template, layer, settings.params.coupling_weight)
    unit = constraint_unit(template.features, constraint)
    repeats = settings.params.repeat_penalty * _repeat_weights(template, layer)
    walks: list[np.ndarray] = []
    per_group = []
    for g, group in enumerate(layer.groups):
        costs = FrameCosts(
            constraint,
            template.features,
            group.kept,
            settings.constraint_weight / unit,
            unit,
            [(borders[g, h][0], walks[h]) for h in range(g) if (g, h) in borders],
        )
        task = _GroupTask(
            group_edges(group, settings),
            costs,
            neighbours,
            settings,
            [None if e is None else e.plans[g] for e in earlier],
            changed,
            active,
            float(repeats[g]),
        )
        plans = _plan_group(task, [d[g] for d in planning.draws])
        walks.append(np.stack([plan.frames for plan in plans]))
        per_group.append(plans)
    return [[per_group[g][n] for g in range(len(layer.groups))] for n in range(len(instances))]


def border_costs(
    template: Template, layer: MotionGraphLayer, weight: float
) -> dict[tuple[int, int], tuple[np.ndarray, int]]:
    """For each pair of groups g > h that touch: the (F, F) cost, per output frame, of g
    playing frame f while h plays f' (weight x their border's mismatch in squared edge
    lengths), and the number of border vertices."""
    if layer.group_count < 2 or template.face_vertex_counts is None:
        return {}
    edges = mesh_edges(template)
    return {
        pair: (weight * mismatch, size)
        for pair, (mismatch, size) in border_mismatch(template.points, layer.labels, edges).items()
    }


@dataclass(frozen=True)
class FrameCosts:
    """A group's per-frame costs, made where a search needs them (the whole (N, L, F) cube
    would hold a float for every instance, output frame and template frame at once):
    alpha x the feature distance to the constraint in units of constraint_unit (so that
    alpha trades constraint against transitions alike on every template, whatever units
    its features are authored in), plus the mismatch along the group's borders with what
    the groups planned before it play (BLOCKED on frames not kept)."""

    constraint: np.ndarray  # (N, L, 3)
    features: np.ndarray  # (F, 3)
    kept: np.ndarray  # (F,)
    alpha: float  # the constraint weight over the unit
    unit: float  # constraint_unit of the features and constraints
    borders: list[tuple[np.ndarray, np.ndarray]]  # ((F, F) cost of f against f', (N, L) f')

    def __call__(self, chunk: np.ndarray, a: int, b: int) -> np.ndarray:
        """(C, b - a, F) costs of these instances at output frames [a, b)."""
        costs = self.alpha * feature_distance(self.constraint[chunk, a:b], self.features)
        for matrix, played in self.borders:
            costs += np.moveaxis(matrix[:, played[chunk, a:b]], 0, -1)
        np.minimum(costs, FRAME_COST_CAP, out=costs)
        costs[:, :, ~self.kept] = BLOCKED
        return costs

    @property
    def coupled(self) -> bool:
        return any(matrix.any() for matrix, _ in self.borders)

    def distance_played(self, walks: np.ndarray) -> np.ndarray:
        """(N, L) feature distance at the frames the walks play (0 where not solved yet)."""
        played = lengths(self.features[np.maximum(walks, 0)] - self.constraint)
        return np.where(walks >= 0, played, 0.0)

    def best_distance(self, frames: np.ndarray) -> np.ndarray:
        """(N, len(frames)) the least feature distance over the kept frames at these output
        frames."""
        wanted = self.constraint[:, frames]
        batch = max(1, MEMORY_ELEMENTS // (max(frames.size, 1) * self.features.shape[0]))
        return np.concatenate(
            [
                feature_distance(wanted[lo : lo + batch], self.features[self.kept]).min(2)
                for lo in range(0, len(wanted), batch)
            ]
        )


@dataclass(frozen=True)
class _GroupTask:
    """What planning one group needs for all a template's instances, whatever its
    transitions cost."""

    edges: Edges
    costs: FrameCosts
    neighbours: np.ndarray  # (N, K)
    settings: Settings
    earlier: list[GroupPlan | None]  # an edit's plans (None: an instance planned anew)
    changed: np.ndarray  # (N, L) bool: the frames whose constraint an edit changed
    active: np.ndarray  # (N, L) bool: the frames that may change (an edit widens them in
    # place): re-solved on walks planned anew or edited, else moved by the global pass alone
    repeat: float  # the cost of replaying a frame, per output frame

    @cached_property
    def best(self) -> np.ndarray:
        """(N, L) the least feature distance at the frames whose constraint an edit changed
        (0 elsewhere), which its re-solves are judged against: made once, for every rate
        step."""
        best = np.zeros(self.changed.shape)
        frames = np.flatnonzero(self.changed.any(axis=0))
        best[:, frames] = self.costs.best_distance(frames)
        return best


def _plan_group(task: _GroupTask, rngs: list[np.random.Generator]) -> list[GroupPlan]:
    """One group's plans for every instance, with its transitions as much dearer than the
    scene's as keeping to max_rate transitions a minute asks."""
    planned_with = {plan.dearer for plan in task.earlier if plan is not None}
    if planned_with:  # an edit: from the costs the earlier run planned with (the dearest,
        # where an earlier edit made some dearer)
        return _edit_within_rate(task, rngs, max(planned_with))
    costs, settings = task.costs, task.settings
    params = settings.params
    step = rate_step(costs, task.edges, settings, params.max_rate - params.rate_headroom)
    dearer = 2.0 ** (step / STEPS_PER_OCTAVE)
    plans = _solve_group(task, copy.deepcopy(rngs), dearer)  # (each try draws as the first)
    if _rate(plans, costs, settings) <= params.max_rate:
        return plans
    # Repeats and neighbours broken up in the global pass add transitions the single walks
    # that set the step do not make: the instances over the aim are planned again, against
    # the others' walks, with dearer transitions (the fewer re-solved, the less it costs).
    # The global pass may also move those that count one of them as a neighbour: only they
    # see where it plays what they play.
    aim = (params.max_rate - params.rate_headroom / 2) * _minutes(costs, settings)
    over = np.array([plan.jumps.size > aim for plan in plans])
    near = over | over[task.neighbours].any(axis=1)
    length = costs.constraint.shape[1]
    again = dataclasses.replace(
        task,
        earlier=[None if o else plan for o, plan in zip(over, plans, strict=True)],
        changed=np.repeat(over[:, None], length, axis=1),
        active=np.repeat(near[:, None], length, axis=1),
    )
    return _keep_to_rate(again, rngs, plans, dearer)


def _edit_within_rate(task: _GroupTask, rngs, dearer: float) -> list[GroupPlan]:
    """An edit's plans with the earlier run's transition costs, kept to the rate."""
    draws = copy.deepcopy(rngs)  # every try draws its spread of costs as the first did
    return _keep_to_rate(task, draws, _solve_group(task, rngs, dearer), dearer)


def _keep_to_rate(task: _GroupTask, draws, plans, dearer: float) -> list[GroupPlan]:
    """The plans, or where they take the group over max_rate, the task's active frames
    solved again with dearer transitions. The rest of every walk is frozen, so the steps
    are secant steps on the transitions inside the active frames (log count against log
    cost: the count falls about as cost^-slope; the first step guesses the slope), aimed
    at what leaves the group rate_headroom / 2 under max_rate. Where the last step landed
    well under the rate, it bisects back toward the one that ran over: every transition
    the rate allows and a walk leaves unspent is constraint it does not follow."""
    costs, settings, active = task.costs, task.settings, task.active
    params = settings.params
    scale = _minutes(costs, settings) * costs.constraint.shape[0]
    cap, aim = params.max_rate * scale, (params.max_rate - params.rate_headroom / 2) * scale
    under = (params.max_rate - params.rate_headroom) * scale

    def solve(step: int) -> tuple[list[GroupPlan], int]:
        again = _solve_group(task, copy.deepcopy(draws), dearer * 2.0 ** (step / STEPS_PER_OCTAVE))
        return again, sum(plan.jumps.size for plan in again)

    step, slope, last, over = 0, 0.5, None, None
    # Transitions get at most MAX_RATE_STEPS steps dearer than the scene's, as rate_step
    # has them: far dearer, a jump would cost more than BLOCKED and no walk could move.
    highest = max(0, int(np.floor(STEPS_PER_OCTAVE * np.log2(MAX_DEARER / dearer))))
    total = sum(plan.jumps.size for plan in plans)
    for _ in range(RATE_REPLANS):
        moving = sum(int(active[n, plan.jumps].sum()) for n, plan in enumerate(plans))
        room = aim - (total - moving)
        if total <= cap or room <= 0:  # within the rate, or frozen frames alone run over
            break
        following, slope = _secant(step, moving, room, last, slope)
        following = min(following, highest)
        if following <= step:  # as dear as transitions get: a short clip needs this many
            break
        last, over, step = (step, moving), step, following
        plans, total = solve(step)
    for _ in range(BISECTIONS):
        if over is None or step - over <= 1 or total >= under:
            break
        middle = (over + step) // 2
        closer, closer_total = solve(middle)
        if closer_total <= cap:
            plans, total, step = closer, closer_total, middle
        else:
            over = middle
    return plans


def _secant(step: int, value: float, target: float, last, slope: float) -> tuple[int, float]:
    """The next step toward `target` of a value (a rate, a count of transitions) that falls
    about as cost^-slope, and the slope: measured from the last (step, value) where there
    is one (0.2 to 1), else as guessed."""
    if last is not None:
        fall = np.log2(last[1] / value) / ((step - last[0]) / STEPS_PER_OCTAVE)
        slope = float(np.clip(fall, 0.2, 1.0))
    return step + max(1, int(np.ceil(STEPS_PER_OCTAVE * np.log2(value / target) / slope))), slope


def _rate(plans: list[GroupPlan], costs: FrameCosts, settings: Settings) -> float:
    """The plans' transitions a minute, on average."""
    return float(np.mean([plan.jumps.size for plan in plans])) / _minutes(costs, settings)


def _solve_group(
    task: _GroupTask, rngs: list[np.random.Generator], dearer: float
) -> list[GroupPlan]:
    """The plans with every transition `dearer` times its cost: a first pass for the new
    walks, re-solving the edited ones, the global pass against neighbours and replays, and
    a last pass that breaks up what replays remain."""
    edges, costs, neighbours, settings = task.edges, task.costs, task.neighbours, task.settings
    earlier, changed, active = task.earlier, task.changed, task.active
    count, length = costs.constraint.shape[:2]
    spread = np.stack(
        [np.exp(settings.params.cost_spread * r.standard_normal(edges.sources.size)) for r in rngs]
    )
    jump_costs = (edges.costs[None] * spread + settings.transition_weight) * dearer
    starts, open_starts = _starts(costs, edges, rngs, settings.params.start_tolerance)
    unsolved = np.array([plan is None for plan in earlier])
    edited = ~unsolved & changed.any(axis=1)
    free = _free(active, edges.blend)

    walks = np.full((count, length), UNSOLVED, dtype=np.int64)
    jumps: list[np.ndarray] = [np.zeros(0, dtype=np.int64)] * count
    for n, plan in enumerate(earlier):
        if plan is not None:
            walks[n], jumps[n] = plan.frames, plan.jumps
    problem = _Problem(
        costs, edges, jump_costs, neighbours, settings, open_starts, free, task.repeat
    )
    # First pass, one colour class after another: each class already avoids what the
    # neighbours solved before it play (an unsolved walk is far from every frame).
    for members in _colour_classes(neighbours, np.flatnonzero(unsolved)):
        _first_pass(walks, jumps, members, problem, starts)
    _resolve_edits(walks, jumps, problem, task, edited)
    _global_pass(walks, jumps, problem)
    return _plans(walks, jumps, edges, earlier, free, dearer)


def _minutes(costs: FrameCosts, settings: Settings) -> float:
    return costs.constraint.shape[1] / settings.fps / 60.0


def rate_step(costs: FrameCosts, edges: Edges, settings: Settings, target: float) -> int:
    """The least step k at which the best single walks of a few of the group's instances
    (evenly spaced in name order), with every transition 2^(k/STEPS_PER_OCTAVE) times its
    cost, make at most `target` transitions a minute. Dearer transitions are how a walk
    spends them where the constraint needs them, which a longer hold is not: at one rate,
    a short hold with the costs the rate asks for follows the constraint better than a
    long hold with cheap transitions."""
    count, length = costs.constraint.shape[:2]
    chunk = np.unique(np.linspace(0, count - 1, min(count, RATE_SAMPLE)).round().astype(int))
    frame_costs = costs(chunk, 0, length)
    starts = np.zeros((chunk.size, frame_costs.shape[2]))
    starts[:, ~edges.playable] = BLOCKED
    cap = target * _minutes(costs, settings) * chunk.size
    jump_costs = edges.costs[None] + settings.transition_weight

    def fits(step: int) -> bool:
        dearer = 2.0 ** (step / STEPS_PER_OCTAVE)
        _, jumps = best_walks(frame_costs, edges, starts, jump_costs * dearer)
        return sum(j.size for j in jumps) <= cap

    if fits(0):
        return 0
    low, high = 0, STEPS_PER_OCTAVE  # fits(low) is False: find a high that fits, bisect
    while high < MAX_RATE_STEPS and not fits(high):
        low, high = high, high + STEPS_PER_OCTAVE
    while high - low > 1:
        middle = (low + high) // 2
        low, high = (low, middle) if fits(middle) else (middle, high)
    return high


def group_edges(group: GroupGraph, settings: Settings) -> Edges:
    """The group's graph as the search walks it. Transition costs are relative to the
    group's threshold, whatever the template's own scale of frame-to-frame change: at most
    1 (+ beta) for a jump between like poses. A jump the analysis accepted for a long,
    smooth blend shows as that blend: it costs per frame."""
    relative = np.minimum(group.costs / max(group.threshold, 1e-9), 1.0)
    relative += settings.params.blend_cost * group.blends
    return make_edges(
        group.kept,
        group.sources,
        group.targets,
        relative,
        group.blends,
        _min_hold(settings, group.kept.size),
    )


def _starts(costs: FrameCosts, edges: Edges, rngs, tolerance: float):
    """(N, F) start costs of each walk, and (N, F) every frame it may start on: the frames
    within `tolerance` units (constraint_unit) of the best feature at the first output frame. The
    first group draws its start among them; later ones start where their border agrees."""
    count, frames = costs.constraint.shape[0], costs.features.shape[0]
    first = feature_distance(costs.constraint[:, :1], costs.features)[:, 0]  # (N, F)
    first[:, ~edges.playable] = np.inf
    starts = np.full((count, frames), BLOCKED)
    open_starts = np.full((count, frames), BLOCKED)
    coupled = costs.coupled
    for n, rng in enumerate(rngs):
        allowed = np.flatnonzero(first[n] <= first[n].min() + tolerance * costs.unit)
        open_starts[n, allowed] = 0.0
        starts[n, allowed if coupled else rng.choice(allowed)] = 0.0
    return starts, open_starts


def _resolve_edits(walks, jumps, problem: _Problem, task: _GroupTask, edited) -> None:
    """Re-solve each edited walk over each stretch of its free frames. Where it cannot
    close half the gap from its earlier walk to the best frames for its changed constraint
    (its graph needs a longer run-up to get there), the margin is widened. (A later group
    follows its border with the earlier ones more than the constraint.)"""
    costs, free, neighbours = problem.costs, problem.free, problem.neighbours
    params = problem.settings.params
    before = costs.distance_played(walks)
    changed, active = task.changed, task.active
    best = task.best if edited.any() else np.zeros(walks.shape)
    judged = changed & (walks >= 0)  # frames past an earlier end have nothing to compare
    retry, margin = edited.copy(), _margin(problem.settings)
    for widened in range(params.widenings + 1):
        for lo, hi, members in _stretches(free, retry):
            for part in _colour_classes(neighbours, members):
                _replace(walks, jumps, part, lo, hi, problem)
        retry &= (not costs.coupled) & (
            _mean(costs.distance_played(walks), judged)
            > _mean(best + 0.5 * (before - best), judged) + 1e-3 * costs.unit
        )
        if widened == params.widenings or not retry.any():
            break
        margin *= params.widening
        active[retry] = _dilate(changed[retry], margin)
        free[retry] = _free(active[retry], problem.edges.blend)


def _global_pass(walks, jumps, problem: _Problem) -> None:
    """Re-solve the windows where an instance plays what a neighbour plays for more than
    overlap_seconds, or replays a repeat_seconds stretch. (The first pass already avoids
    what neighbours solved before play, so one pass is enough: a second moved no figure
    past its bar and cost as much again.) Only free frames count and change. Then re-solve
    each replay left in a window of its own, with repeats dearer, breaking_rounds times,
    and run_rounds more against every frame of the long runs it replays."""
    settings, free, neighbours = problem.settings, problem.free, problem.neighbours
    params = settings.params
    window = max(int(params.window_seconds * settings.fps), 2 * problem.edges.hold + 1)
    overlap = int(params.overlap_seconds * settings.fps)
    stretch = int(params.repeat_seconds * settings.fps)
    conflicts = _replayed(walks, stretch, problem.repeat)
    if neighbours.shape[1]:
        same = np.abs(walks[:, None, :] - walks[neighbours]) <= NEAR_FRAMES  # (N, K, L)
        conflicts |= long_runs(same, overlap).any(axis=1)
    conflicts &= free
    for lo, hi, clo, chi in _windows(free.any(axis=0), window):
        moving = np.flatnonzero(conflicts[:, clo:chi].any(axis=1))
        for members in _colour_classes(neighbours, moving):
            _replace(walks, jumps, members, lo, hi, problem)
    for r in range(params.breaking_rounds + params.run_rounds):
        repeats = _replayed(walks, stretch, problem.repeat) & free
        whole_runs = r >= params.breaking_rounds
        for lo, hi, members in _stretches(repeats, repeats.any(axis=1)):
            for part in _colour_classes(neighbours, members):
                _replace(walks, jumps, part, lo, hi, problem, params.repeat_breaking, whole_runs)


def _plans(walks, jumps, edges: Edges, earlier, free, dearer: float) -> list[GroupPlan]:
    """The walks as plans (an earlier plan none of whose frames was free, as it was)."""
    blend_of = {
        (int(a), int(b)): int(c)
        for a, b, c in zip(edges.sources, edges.targets, edges.blends, strict=True)
    }
    return [
        plan
        if plan is not None and not free[n].any()
        else GroupPlan(
            walks[n],
            jumps[n],
            np.array(
                [blend_of[int(walks[n, u - 1]), int(walks[n, u])] for u in jumps[n]],
                dtype=np.int64,
            ),
            dearer,
        )
        for n, plan in enumerate(earlier)
    ]


@dataclass(frozen=True)
class _Problem:
    """What re-solving a window of one group's walks needs, for all its instances."""

    costs: FrameCosts
    edges: Edges
    jump_costs: np.ndarray  # (N, J)
    neighbours: np.ndarray  # (N, K)
    settings: Settings
    open_starts: np.ndarray  # (N, F) the frames a walk may start on
    free: np.ndarray  # (N, L) the frames a walk may change
    repeat: float  # the cost of replaying a frame, per output frame


def _min_hold(settings: Settings, frames: int) -> int:
    """Output frames a walk plays on after each transition, at the least (at most a quarter
    of a short clip, whose graph would otherwise have too few ways on)."""
    return max(1, min(int(round(settings.params.play_seconds * settings.fps)), frames // 4))


def _margin(settings: Settings) -> int:
    return max(1, int(round(settings.params.margin_seconds * settings.fps)))


def _free(active: np.ndarray, hold: int) -> np.ndarray:
    """The active frames less a hold next to frozen ones: a new walk may change those, and
    the blends of its transitions stay inside the active frames."""
    frozen = np.pad(~active, ((0, 0), (hold, hold)))
    return active & ~_dilate(frozen, hold)[:, hold:-hold]


def _mean(values: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """Per row, the mean of values where mask (0 where none)."""
    return (values * mask).sum(axis=1) / np.maximum(mask.sum(axis=1), 1)


def _dilate(mask: np.ndarray, reach: int) -> np.ndarray:
    """mask (N, L) grown by `reach` frames both ways."""
    out = mask.copy()
    for shift in range(1, reach + 1):
        out[:, shift:] |= mask[:, :-shift]
        out[:, :-shift] |= mask[:, shift:]
    return out


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """Each run [lo, hi) of true frames of mask (L,)."""
    edges = np.flatnonzero(np.diff(np.r_[0, mask.astype(np.int8), 0]))
    return [(int(lo), int(hi)) for lo, hi in zip(edges[::2], edges[1::2], strict=True)]


def _windows(free: np.ndarray, window: int) -> list[tuple[int, int, int, int]]:
    """Windows [lo, hi) of at most `window` frames, half overlapping, that cover each run of
    free frames (L,); a run no longer than a window is one window. With each, its core
    [clo, chi): the frames nearer its middle than any other window's, so the cores tile
    the runs and a conflict is re-solved in the one window it sits best in."""
    result = []
    step = window // 2
    for start, stop in _runs(free):
        los = list(range(start, max(start + 1, stop - window + step), step))
        for k, lo in enumerate(los):
            hi = min(stop, lo + window)
            clo = start if k == 0 else lo + step // 2
            chi = stop if k == len(los) - 1 else lo + step + step // 2
            result.append((lo, hi, clo, chi))
    return result


def _stretches(free: np.ndarray, members: np.ndarray):
    """(lo, hi, instances) for every distinct run [lo, hi) of free frames of these instances."""
    runs: dict[tuple[int, int], list[int]] = {}
    for n in np.flatnonzero(members):
        for run in _runs(free[n]):
            runs.setdefault(run, []).append(int(n))
    for (lo, hi), ns in sorted(runs.items()):
        yield lo, hi, np.array(ns)


def _replace(
    walks,
    jumps,
    members,
    lo,
    hi,
    problem: _Problem,
    repeat_weight: float = 1.0,
    whole_runs: bool = False,
) -> None:
    """Re-solve output frames [lo, hi) of these instances with the rest of their walks
    pinned (and, inside the window, the frames that are not free), against what their
    neighbours play and the replays their own walks make now (each frame that keeps one in
    step costs repeat_weight x the group's repeat cost: _aligned_plays). A window at the
    start of the output may also move the walk's first frame, within open_starts.

    A hold before the window keeps new transitions clear of the blends of old ones; two
    holds after it let the new walk rejoin through an old transition there, and the search
    ends past any old transition's hold it would cut (a walk can only be seen to arrive
    through a transition where its hold ends)."""
    edges = problem.edges
    length = walks.shape[1]
    # Only the free frames in the window change: search from the first to the last of them.
    free = np.flatnonzero(problem.free[members, lo:hi].any(axis=0))
    if free.size == 0:
        return
    lo, hi = lo + int(free[0]), lo + int(free[-1]) + 1
    a = max(0, lo - edges.hold)
    b = _search_end(jumps, members, hi + 2 * edges.hold, edges.hold, length)
    frames = problem.costs.features.shape[0]
    pieces = max(1, members.size * (b - a) * frames // MEMORY_ELEMENTS + 1)
    inside = np.zeros(b - a, dtype=bool)
    inside[lo - a : hi - a] = True
    for chunk in np.array_split(members, pieces):
        if chunk.size == 0:
            continue
        costs = problem.costs(chunk, a, b)
        costs += _neighbour_penalty(walks, chunk, problem, a, b, frames)
        stretch = int(problem.settings.params.repeat_seconds * problem.settings.fps)
        weight = repeat_weight * problem.repeat
        costs += weight * _aligned_plays(walks[chunk], a, b, frames, stretch, whole_runs)
        # Pin the walk where it may not change: only its own frame is playable there.
        # (A frame not solved yet, past an earlier output's end, is free wherever it is.)
        pinned = ~(inside[None] & problem.free[chunk, a:b]) & (walks[chunk, a:b] >= 0)
        rows, times = np.nonzero(pinned)
        played = walks[chunk][rows, times + a]
        own = costs[rows, times, played]
        costs[rows, times] += BLOCKED
        costs[rows, times, played] = own
        if a == 0:  # a window at the start may choose another start too
            starts = problem.open_starts[chunk]
        else:
            starts = np.full((chunk.size, frames), BLOCKED)
            starts[np.arange(chunk.size), walks[chunk, a]] = 0.0
        feasible: list = []
        new, new_jumps = best_walks(costs, edges, starts, problem.jump_costs[chunk], feasible)
        for i, n in enumerate(chunk):
            if not feasible[0][i] or (new[i, pinned[i]] != walks[n, a:b][pinned[i]]).any():
                continue  # no walk fits, or none rejoins the pinned walk: keep the old one
            walks[n, a:b] = new[i]
            kept = jumps[n][(jumps[n] <= a) | (jumps[n] >= b)]  # (no new one at a)
            jumps[n] = np.sort(np.r_[kept, new_jumps[i] + a])


def _first_pass(walks, jumps, members, problem: _Problem, starts: np.ndarray) -> None:
    """Walks for these unsolved instances, by a search over a receding horizon: each
    horizon_seconds window is solved from where the walk so far ends (its last hold
    pinned), against everything the walk already played (replaying a frame costs
    repeat_penalty, so no stretch is played twice where a fresh one serves), and its first
    half is kept. Looking a whole window ahead lets a walk set out for frames it needs."""
    edges, fps = problem.edges, problem.settings.fps
    length = walks.shape[1]
    window = max(int(problem.settings.params.horizon_seconds * fps), 2 * edges.hold + 2)
    step = window // 2
    stuck = []  # walks a window could not continue (its holds would run past the end)
    for a in range(0, length, step):
        b = min(length, a + window)
        keep = length if b == length else a + step
        stuck += list(_horizon(walks, jumps, members, problem, starts, a, b, keep))
        members = np.setdiff1d(members, stuck)
        if keep == length:
            break
    # Those are solved over the whole output at once, as a search that sees the end does.
    if stuck:
        stuck = np.array(sorted(stuck))
        walks[stuck] = UNSOLVED
        for n in stuck:
            jumps[n] = np.zeros(0, dtype=np.int64)
        _horizon(walks, jumps, stuck, problem, problem.open_starts, 0, length, length, True)


def _horizon(
    walks, jumps, members, problem: _Problem, starts, a: int, b: int, keep: int, last=False
):
    """Solve output frames [a, b) of these walks from where they are (the hold before a
    pinned) and keep [a, keep); returns the instances no walk could continue (unless this
    is the last try, whose walks are kept whatever they are: check_plans judges them)."""
    edges, frames = problem.edges, problem.costs.features.shape[0]
    lo = max(0, a - edges.hold)
    pieces = max(1, members.size * (b - lo) * frames // MEMORY_ELEMENTS + 1)
    stuck = []
    for chunk in np.array_split(members, pieces):
        if chunk.size == 0:
            continue
        costs = problem.costs(chunk, lo, b)
        costs += _neighbour_penalty(walks, chunk, problem, lo, b, frames)
        if a == 0:
            first = starts[chunk]
        else:
            costs += problem.repeat * _plays_outside(walks[chunk], lo, b, frames, 0)
            _pin(costs, walks[chunk, lo:a])
            first = np.full((chunk.size, frames), BLOCKED)
            first[np.arange(chunk.size), walks[chunk, lo]] = 0.0
        feasible: list = []
        new, new_jumps = best_walks(costs, edges, first, problem.jump_costs[chunk], feasible)
        for i, n in enumerate(chunk):
            if not feasible[0][i] and not last:
                stuck.append(int(n))  # (then solved over the whole output, from any start)
                continue
            walks[n, a:keep] = new[i, a - lo : keep - lo]
            times = new_jumps[i] + lo
            jumps[n] = np.r_[jumps[n], times[(times >= a) & (times < keep)]]
    return stuck


def _pin(costs: np.ndarray, played: np.ndarray) -> None:
    """Make costs (C, W, F) allow only the frames `played` (C, P) on their first P frames."""
    rows, times = np.indices(played.shape)
    own = costs[rows, times, played]
    costs[:, : played.shape[1]] += BLOCKED
    costs[rows, times, played] = own


def _search_end(jumps, members, b: int, hold: int, length: int) -> int:
    """b, or later: past the holds (at most `hold` frames from their jump) of the old
    transitions of these instances that run across b. (One look: a hold that runs across
    the new end keeps that instance's old walk, as any window it cannot rejoin does.)"""
    across = np.concatenate([jumps[n][(jumps[n] > b - hold) & (jumps[n] < b)] for n in members])
    return min(length, int(across.max()) + hold if across.size else b)


def constraint_unit(features: np.ndarray, constraint: np.ndarray) -> float:
    """The unit of constraint cost: the root mean square distance of a template's features
    from their mean, but at least UNIT_FLOOR of the root mean square size of its features
    and constraints together. Features that vary by rounding alone then cost alike on
    every frame (however the rounding falls), and so do features far from every
    constraint; 1 where features and constraints are all zero."""
    features = np.asarray(features, np.float64)
    constraint = np.asarray(constraint, np.float64).reshape(-1, 3)
    spread = float(np.sqrt(((features - features.mean(axis=0)) ** 2).sum(axis=1).mean()))
    size = np.sqrt(((features**2).sum(axis=1).mean() + (constraint**2).sum(axis=1).mean()) / 2)
    unit = max(spread, UNIT_FLOOR * float(size))
    return unit if unit > 0 else 1.0


def feature_distance(constraint: np.ndarray, features: np.ndarray) -> np.ndarray:
    """|feature(f) - c(u)| for every instance, output frame and template frame: (N, L, F).
    In float32 about the features' mean, so that its rounding is a share of the distances
    themselves, not of the features' size (features alike to the last digits stay alike)."""
    centre = np.asarray(features, np.float64).mean(axis=0)
    c = (constraint - centre).astype(np.float32)
    f = (features - centre).astype(np.float32)
    squared = (c * c).sum(axis=2)[:, :, None] + (f * f).sum(axis=1)[None, None]
    squared -= 2 * (c.reshape(-1, 3) @ f.T).reshape(squared.shape)  # one BLAS product
    return np.sqrt(np.maximum(squared, 0.0))


def _neighbour_penalty(walks, chunk, problem: _Problem, a, b, frames) -> np.ndarray:
    """neighbour_penalty per neighbour playing within NEAR_FRAMES of frame f at time u."""
    neighbours, cost = problem.neighbours, problem.settings.params.neighbour_penalty
    penalty = np.zeros((chunk.size, b - a, frames), dtype=np.float32)
    rows, times = np.indices((chunk.size, b - a))
    for k in range(neighbours.shape[1]):
        played = walks[neighbours[chunk, k], a:b]  # (C, W): one frame per row and time...
        for offset in range(-NEAR_FRAMES, NEAR_FRAMES + 1):
            near = played + offset
            inside = (near >= 0) & (near < frames)
            # ...so no index repeats within one neighbour and offset, and += is exact.
            penalty[rows[inside], times[inside], near[inside]] += cost
    return penalty


def _replayed(walks: np.ndarray, stretch: int, weight: float) -> np.ndarray:
    """(N, L) the frames where a walk replays a stretch of its own (none where replaying
    costs nothing: nothing to re-solve)."""
    if weight == 0:
        return np.zeros(walks.shape, dtype=bool)
    return np.stack([repeated_mask(walk, stretch) for walk in walks])


def _aligned_plays(
    walks: np.ndarray, a: int, b: int, frames: int, stretch: int, whole_runs: bool = False
) -> np.ndarray:
    """(C, b - a, F): at each output frame u inside [a, b), how many of the walk's replays
    playing frame f there (within NEAR_FRAMES) keeps: for every shift s at which the walk
    now replays a `stretch`-long run through u, the frame it plays at u - s (u in the later
    playing) or at u + s (u in the earlier). Playing anything else at u breaks that replay,
    so a walk may come back to frames it played, out of step with their first playing: a
    replay is a run in step, not a frame played twice.

    whole_runs: where that other playing lies in a run played on for `stretch` frames or
    more, every frame of the run costs at u (once), not its own alone: playing in step with
    such a run at any other shift replays it too, which stepping aside one shift at a time
    only moves (a walk free of its constraint, on a steady wind, plays such runs)."""
    penalty = np.zeros((walks.shape[0], b - a, frames), np.float32)
    for n, walk in enumerate(walks):
        low, high = _played_on_run(walk, stretch) if whole_runs else (walk, walk)
        diff = np.zeros((b - a, frames + 1), np.float32)
        replay_ranges(walk, stretch, NEAR_FRAMES, a, low - NEAR_FRAMES, high + NEAR_FRAMES, diff)
        counts = np.cumsum(diff, axis=1)[:, :frames]
        penalty[n] = np.minimum(counts, 1.0) if whole_runs else counts
    return penalty


def _played_on_run(walk: np.ndarray, stretch: int) -> tuple[np.ndarray, np.ndarray]:
    """(L,) the first and last template frame of the run the walk plays on through each
    output frame, where that run is at least `stretch` frames long (else the frame alone)."""
    begins = np.r_[True, walk[1:] != walk[:-1] + 1]
    run = np.cumsum(begins) - 1
    first = walk[begins][run]
    last = np.r_[walk[np.flatnonzero(begins)[1:] - 1], walk[-1]][run]
    short = last - first + 1 < stretch
    return np.where(short, walk, first), np.where(short, walk, last)


def _plays_outside(walks: np.ndarray, a: int, b: int, frames: int, far: int) -> np.ndarray:
    """How often playing frame f inside [a, b) replays, within NEAR_FRAMES, what the walk
    plays at least `far` output frames outside it (where it stays as it is): (C, 1, F),
    the same for every frame inside."""
    count, length = walks.shape
    outside = np.ones(length, dtype=bool)
    outside[max(0, a - far) : b + far] = False
    out = np.flatnonzero(outside)
    rows = np.repeat(np.arange(count), out.size)
    played = walks[:, out].ravel()
    solved = played >= 0  # frames an extended output has not solved yet play nothing
    flat = rows[solved] * frames + played[solved]
    counts = np.bincount(flat, minlength=count * frames).astype(np.float32)
    counts = counts.reshape(count, 1, frames)
    # Spread over the frames within NEAR_FRAMES: a replay a frame off is still a replay.
    sums = np.concatenate([np.zeros((count, 1, 1), np.float32), counts.cumsum(2)], 2)
    hi = np.minimum(np.arange(frames) + NEAR_FRAMES + 1, frames)
    lo = np.maximum(np.arange(frames) - NEAR_FRAMES, 0)
    return sums[:, :, hi] - sums[:, :, lo]


def _neighbours(instances: list[Instance], count: int) -> np.ndarray:
    """(N, K) indices of each instance's nearest duplicates."""
    positions = np.stack([inst.translations[0] for inst in instances])
    if len(instances) < 2:
        return np.zeros((len(instances), 0), dtype=np.int64)
    k = min(count + 1, len(instances))
    _, nearest = cKDTree(positions).query(positions, k=k)
    return np.asarray(nearest).reshape(len(instances), k)[:, 1:]


def _colour_classes(neighbours: np.ndarray, members: np.ndarray) -> list[np.ndarray]:
    """Greedy colouring of these instances: no two in a class are neighbours either way, so
    a class can move at once. (Only the instances that move are coloured: the fewer the
    classes, the fewer the searches.)"""
    inside = set(map(int, members))
    linked: dict[int, set[int]] = {n: set() for n in inside}
    for n in inside:
        for m in map(int, neighbours[n]):
            if m in inside:
                linked[n].add(m)
                linked[m].add(n)
    colour: dict[int, int] = {}
    for n in sorted(inside):
        used = {colour[m] for m in linked[n] if m in colour}
        colour[n] = next(c for c in range(len(inside) + 1) if c not in used)
    count = max(colour.values(), default=-1) + 1
    return [np.array([n for n in sorted(inside) if colour[n] == c]) for c in range(count)]


__all__ = [
    "Earlier",
    "GroupPlan",
    "Settings",
    "check_plans",
    "group_edges",
    "instance_rng",
    "plan_template",
]
