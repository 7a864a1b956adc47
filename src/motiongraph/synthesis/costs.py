"""What a frame costs a walk: its feature's distance from the constraint, its border's
mismatch with the groups planned before it, and replaying what the walk played before."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from motiongraph.analysis import MotionGraphLayer
from motiongraph.analysis.segment import border_mismatch
from motiongraph.core.kernels import replay_ranges
from motiongraph.core.mesh_edges import mesh_edges
from motiongraph.core.metrics import NEAR_FRAMES, group_weights, lengths
from motiongraph.core.stage_data import Template
from motiongraph.synthesis.search import BLOCKED

MEMORY_ELEMENTS = 3_000_000  # instances solved per batch: about this many cost entries
FRAME_COST_CAP = 1e3  # a frame costing more is as bad as any: a walk's cost stays under
# BLOCKED (up to 10,000 output frames), however large a stage's units make its costs
UNIT_FLOOR = 0.01  # the unit of constraint cost is at least this share of the size of the
# features and constraints: features constant up to float rounding (1e-7 of their size)
# then cost alike on every frame, as exactly constant ones do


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
        return coupled(matrix for matrix, _ in self.borders)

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


def coupled(matrices) -> bool:
    """Whether a group pays anything for its borders (border_costs' matrices) with the
    groups planned before it."""
    return any(matrix.any() for matrix in matrices)


def repeat_weights(template: Template, layer: MotionGraphLayer) -> np.ndarray:
    """(G,) the share of repeat_penalty each group pays for replaying its own frames: its
    moving vertices over the largest group's (so a group as large pays what one group of
    the whole mesh would, and a corner of a few vertices little)."""
    weights = group_weights(template.points, layer.labels, layer.group_count)
    return weights / weights.max() if weights.max() > 0 else weights


def aligned_plays(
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


def plays_outside(walks: np.ndarray, a: int, b: int, frames: int, margin: int) -> np.ndarray:
    """How often playing frame f inside [a, b) replays, within NEAR_FRAMES, what the walk
    plays at least `margin` output frames outside it (where it stays as it is): (C, 1, F),
    the same for every frame inside."""
    count, length = walks.shape
    outside = np.ones(length, dtype=bool)
    outside[max(0, a - margin) : b + margin] = False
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
