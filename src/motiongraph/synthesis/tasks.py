"""What planning a template's instances shares (Planning), and what planning one of its
groups needs (GroupTask): the group's graph as the search walks it, its random numbers,
its frame costs against the groups planned before it, and what an edit keeps."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from motiongraph.analysis import GroupGraph, MotionGraphLayer
from motiongraph.core.stage_data import Template
from motiongraph.scene.instance import Instance
from motiongraph.synthesis.costs import (
    FrameCosts,
    border_costs,
    constraint_unit,
    coupled,
    feature_distance,
    repeat_weights,
)
from motiongraph.synthesis.draws import Draws, draw, group_streams
from motiongraph.synthesis.neighbours import nearest
from motiongraph.synthesis.plans import GroupPlan, Settings
from motiongraph.synthesis.rate import RateSample, rate_sample
from motiongraph.synthesis.search import Edges, make_edges


@dataclass(frozen=True)
class Planning:
    """What planning one template's instances shares, whatever an edit keeps."""

    layer: MotionGraphLayer
    template: Template
    instances: list[Instance]  # in name order
    settings: Settings
    edges: list[Edges]  # each group's graph as the search walks it
    draws: list[Draws]  # each group's random numbers
    constraint: np.ndarray  # (N, L, 3)
    neighbours: np.ndarray  # (N, K)
    borders: dict[tuple[int, int], tuple[np.ndarray, int]]  # border_costs
    unit: float  # constraint_unit
    repeat_weights: np.ndarray  # (G,) each group's share of replaying a frame (costs.py)
    sample: RateSample | None  # the instances whose full solves set each group's rate


def planning(layer, template, instances: list[Instance], settings: Settings) -> Planning:
    """What planning these instances (in name order) shares."""
    constraint = np.stack([inst.constraint for inst in instances])
    params = settings.params
    edges = [group_edges(group, settings) for group in layer.groups]
    borders = border_costs(template, layer, params.coupling_weight)
    unit = constraint_unit(template.features, constraint)
    first = feature_distance(constraint[:, :1], template.features)[:, 0]  # (N, F)
    streams = group_streams(settings.seed, [inst.name for inst in instances], len(edges))
    draws = [
        draw(streams[g], edges[g], first, params.start_tolerance * unit, pays, params)
        for g, pays in enumerate(_coupled(borders, len(edges)))
    ]
    return Planning(
        layer,
        template,
        instances,
        settings,
        edges,
        draws,
        constraint,
        nearest(instances, params.neighbours),
        borders,
        unit,
        repeat_weights(template, layer),
        rate_sample(instances, params.neighbours),
    )


def _coupled(borders, groups: int) -> list[bool]:
    """Whether each group pays for its border with a group planned before it."""
    return [coupled(borders[g, h][0] for h in range(g) if (g, h) in borders) for g in range(groups)]


def group_task(
    planning: Planning,
    g: int,
    walks: list[np.ndarray],
    earlier,
    changed,
    within,
    repeat_penalty: float,
) -> GroupTask:
    """Group g's task, against the walks (N, L) of the groups planned before it, replaying
    a frame costing repeat_penalty times the group's weight, changing frames `within`
    (N, L) alone."""
    settings, borders = planning.settings, planning.borders
    group = planning.layer.groups[g]
    costs = FrameCosts(
        planning.constraint,
        planning.template.features,
        group.kept,
        settings.constraint_weight / planning.unit,
        planning.unit,
        [(borders[g, h][0], walks[h]) for h in range(g) if (g, h) in borders],
    )
    return GroupTask(
        planning.edges[g],
        planning.draws[g],
        costs,
        planning.neighbours,
        settings,
        earlier,
        changed,
        within,
        repeat_penalty * float(planning.repeat_weights[g]),
        planning.sample,
    )


@dataclass(frozen=True)
class GroupTask:
    """What planning one group needs for all a template's instances, whatever its
    transitions cost."""

    edges: Edges
    draws: Draws
    costs: FrameCosts
    neighbours: np.ndarray  # (N, K)
    settings: Settings
    earlier: list[GroupPlan | None]  # an edit's plans (None: an instance planned anew)
    changed: np.ndarray  # (N, L) bool: the frames whose constraint an edit changed
    within: np.ndarray  # (N, L) bool: the frames it may change at all
    repeat: float  # the cost of replaying a frame, per output frame
    sample: RateSample | None = None

    def subset(self, sample: RateSample) -> GroupTask:
        """This task for the sample's instances alone, each other's neighbours."""
        rows, costs, draws = sample.rows, self.costs, self.draws
        return GroupTask(
            self.edges,
            Draws(draws.spread[rows], draws.starts[rows], draws.open_starts[rows]),
            dataclasses.replace(
                costs,
                constraint=costs.constraint[rows],
                borders=[(matrix, played[rows]) for matrix, played in costs.borders],
            ),
            sample.neighbours,
            self.settings,
            [self.earlier[n] for n in rows],
            self.changed[rows],
            self.within[rows],
            self.repeat,
        )

    @cached_property
    def best(self) -> np.ndarray:
        """(N, L) the least feature distance at the frames whose constraint an edit changed
        (0 elsewhere), which its re-solves are judged against: made once, for every rate
        step."""
        best = np.zeros(self.changed.shape)
        frames = np.flatnonzero(self.changed.any(axis=0))
        best[:, frames] = self.costs.best_distance(frames)
        return best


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


def _min_hold(settings: Settings, frames: int) -> int:
    """Output frames a walk plays on after each transition, at the least (at most a quarter
    of a short clip, whose graph would otherwise have too few ways on)."""
    return max(
        1,
        min(int(round(settings.params.play_seconds * settings.time_codes_per_second)), frames // 4),
    )
