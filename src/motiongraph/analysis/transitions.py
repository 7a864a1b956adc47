"""Candidate transitions of one vertex group: where the clip can jump without a visible pop.

A transition (i -> t) means: after frame i, play frame t instead of i + 1. Its cost is
D(i + 1, t), the windowed distance between the frame it replaces and the frame it plays:

    D(p, q) = alpha * sum_{k=-n}^{n} |X[p+k] - X[q+k]|^2 / natural position cost
            + beta  * sum_{k=-n}^{n-1} |X'[p+k] - X'[q+k]|^2 / natural velocity cost

over the group's vertices, where the natural cost is the median cost of skipping one frame,
D(f, f + 1). Both terms are relative, so a threshold is a multiple of the group's own
frame-to-frame change and no user has to guess an absolute number.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from motiongraph.analysis.params import AnalysisParams
from motiongraph.core.kernels import frame_mismatches

MINIMUM_FOOTPRINT = (1, 3)  # local minima along each row: every source frame's best targets
DEFAULTS = AnalysisParams()


@dataclass(frozen=True)
class Candidates:
    """Local minima of the cost matrix, sorted by cost (cheapest first)."""

    sources: np.ndarray  # (C,) int, frame i after which the jump happens
    targets: np.ndarray  # (C,) int, frame t played next
    costs: np.ndarray  # (C,) relative cost D(i + 1, t)
    natural_cost: float  # median D(f, f + 1): the cost of skipping one frame

    def cheapest(self, count: int, per_source: int) -> Candidates:
        """The `count` cheapest, with at most `per_source` leaving any one frame."""
        order = np.argsort(self.sources, kind="stable")  # by source, cheapest first within
        first = np.searchsorted(self.sources[order], self.sources[order])
        rank = np.empty(self.sources.size, dtype=np.int64)
        rank[order] = np.arange(order.size) - first
        return self.subset(np.flatnonzero(rank < per_source)[:count])

    def subset(self, keep: np.ndarray) -> Candidates:
        return Candidates(
            self.sources[keep], self.targets[keep], self.costs[keep], self.natural_cost
        )


def squared_distances(rows: np.ndarray) -> np.ndarray:
    """All pairwise squared distances between rows, from one BLAS product."""
    norms = np.einsum("ij,ij->i", rows, rows)
    gram = rows @ rows.T
    return np.maximum(norms[:, None] + norms[None, :] - 2.0 * gram, 0.0)


def _diagonal_window(matrix: np.ndarray, lo: int, hi: int, start: int, stop: int) -> np.ndarray:
    """sum_{k=lo}^{hi} matrix[p + k, q + k] for p, q in [start, stop)."""
    size = stop - start
    out = np.zeros((size, size))
    for k in range(lo, hi + 1):  # 2n + 1 shifted slices, each a whole-matrix add
        out += matrix[start + k : start + k + size, start + k : start + k + size]
    return out


def cost_matrix(
    points: np.ndarray,
    window: int,
    weights: tuple[float, float] = (DEFAULTS.position_weight, DEFAULTS.velocity_weight),
) -> tuple[np.ndarray, float]:
    """The windowed cost D over frames [n, F - n - 1], divided by the natural costs, with
    weights (alpha, beta) on its position and velocity terms.

    points: (F, Vg, 3) the group's positions. Returns (D, natural cost) where D[a, b] is the
    cost between frames a + n and b + n.
    """
    frames = points.shape[0]
    flat = points.reshape(frames, -1).astype(np.float64)
    position = _diagonal_window(squared_distances(flat), -window, window, window, frames - window)
    velocity = _diagonal_window(
        squared_distances(np.diff(flat, axis=0)), -window, window - 1, window, frames - window
    )
    terms = []
    for matrix, weight in zip((position, velocity), weights, strict=True):
        natural = float(np.median(np.diagonal(matrix, 1)))
        terms.append(weight * matrix / natural if natural > 0 else np.zeros_like(matrix))
    cost = terms[0] + terms[1]
    natural_cost = float(np.median(np.diagonal(cost, 1))) if cost.shape[0] > 1 else 0.0
    return cost, natural_cost


def find_candidates(
    points: np.ndarray, window: int, min_jump: int, costs: tuple | None = None
) -> Candidates:
    """Every local minimum of D (in its 3 x 3 neighbourhood) that jumps at least min_jump
    frames away from where the clip would have gone. costs: cost_matrix(points, window),
    when the caller has it already."""
    cost, natural_cost = costs or cost_matrix(points, window)
    is_minimum = cost == ndimage.minimum_filter(cost, size=MINIMUM_FOOTPRINT, mode="nearest")
    # A flat neighbourhood is no minimum: it would admit every jump of a static group.
    is_minimum &= cost < ndimage.maximum_filter(cost, size=MINIMUM_FOOTPRINT, mode="nearest")
    a, b = np.nonzero(is_minimum)
    keep = np.abs(b - a) >= min_jump
    return _candidates(cost, natural_cost, a[keep], b[keep], window, points.shape[0])


def reaching_candidates(
    points: np.ndarray,
    window: int,
    min_jump: int,
    costs: tuple | None = None,
    span: int = DEFAULTS.reach_span,
    rows: int = DEFAULTS.reach_rows,
) -> Candidates:
    """The cheapest jump from each `rows` consecutive frames into each `span`-frame
    stretch of the clip.

    The local minima of D join frames of like pose, and in a clip driven by a changing
    force those are frames of like force: a walk on them alone cannot get from a calm
    stretch to a gusty one in time. These reach every part of the clip; the ones a blend of
    up to 2 * max_half_reach + 1 frames keeps smooth are worth having. D changes slowly
    along its diagonals, so neighbouring sources would find neighbouring targets: one
    candidate per tile of rows x span frames reaches more finely into the clip than one per
    source for as many candidates."""
    cost, natural_cost = costs or cost_matrix(points, window)
    size = cost.shape[0]
    offsets = np.arange(size)
    reachable = np.abs(offsets[None] - offsets[:, None]) >= min_jump
    blocks, bins = -(-size // rows), -(-size // span)
    tiles = np.full((blocks * rows, bins * span), np.inf)
    tiles[:size, :size] = np.where(reachable, cost, np.inf)
    tiles = tiles.reshape(blocks, rows, bins, span).transpose(0, 2, 1, 3)
    tiles = tiles.reshape(blocks, bins, rows * span)
    best = tiles.argmin(axis=2)  # (blocks, bins): row-major within the tile
    found = np.isfinite(np.take_along_axis(tiles, best[..., None], axis=2)[..., 0])
    block, stretch = np.nonzero(found)
    within = best[block, stretch]
    a = block * rows + within // span
    b = stretch * span + within % span
    return _candidates(cost, natural_cost, a, b, window, points.shape[0])


def _candidates(cost, natural_cost, a, b, window: int, frames: int) -> Candidates:
    """Candidates from D's indices (a replaced by b), cheapest first."""
    costs = cost[a, b]
    order = np.argsort(costs, kind="stable")
    # D index a is frame a + n, the frame replaced: the jump happens after frame a + n - 1.
    sources = a[order] + window - 1
    targets = b[order] + window
    valid = (sources >= 0) & (sources < frames - 1)
    return Candidates(
        sources=sources[valid],
        targets=targets[valid],
        costs=costs[order][valid],
        natural_cost=natural_cost,
    )


def blend_lengths(
    points: np.ndarray,
    sources: np.ndarray,
    targets: np.ndarray,
    longest: int = DEFAULTS.max_half_blend,
    budget: float = DEFAULTS.acceleration_budget,
    table: tuple[np.ndarray, np.ndarray] | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Frames of crossfade (odd, centred on the jump) for each transition, and whether it
    keeps under the budget. table: mismatch_table(points), when the caller has it.

    The blend mixes the old timeline (i + 1 + u) into the new one (t + u), u in [-h, h],
    with a smoothstep weight over 2h + 2 steps. The acceleration it adds is about
    6 |d| / L^2 + 3 |d'| / L, where d is the mismatch between the timelines before and after
    the jump (the pre- and post-playing costs) and L = 2h + 2. h is the shortest half-width
    that keeps this under `budget` times the group's largest source acceleration,
    so a close match blends briefly and a looser one over more frames. Where no h up to
    `longest` (or the room the clip's ends leave) keeps under it, the blend is the longest
    there is room for, and playback's pop guard smooths what is left.
    """
    frames = points.shape[0]
    pts = points.astype(np.float32)
    steps = np.diff(pts, axis=0)
    accel = _largest_norm(steps[1:] - steps[:-1])
    budget = budget * max(float(accel.max()), 1e-12)
    old = sources + 1
    room = np.minimum.reduce([old, targets, frames - 1 - old, frames - 1 - targets])
    room = np.clip(room - 1, 0, longest)  # leave a frame for the velocity mismatch

    # Largest mismatch of position and of velocity at each offset u, over the vertices.
    offsets = np.arange(-longest, longest + 1, dtype=np.int64)
    position_table, velocity_table = table or mismatch_table(points)
    a = np.clip(old[:, None] + offsets, 0, frames - 2)
    b = np.clip(targets[:, None] + offsets, 0, frames - 2)
    position, velocity = position_table[a, b], velocity_table[a, b]

    half = np.full(sources.size, -1)
    smooth = np.zeros(sources.size, dtype=bool)
    for h in range(longest + 1):
        span = slice(longest - h, longest + h + 1)
        steps = 2 * h + 2
        added = (
            6 * position[:, span].max(axis=1) / steps**2 + 3 * velocity[:, span].max(axis=1) / steps
        )
        fits = (half < 0) & ((added <= budget) | (h >= room))
        smooth |= (half < 0) & (added <= budget) & (h <= room)
        half[fits] = h
    half[half < 0] = room[half < 0]
    return (2 * np.minimum(half, room) + 1).astype(np.int32), smooth


def mismatch_table(points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """For every pair of frames (but the last), the largest distance over the vertices
    between their positions and between their frame-to-frame steps: what blend_lengths
    looks up (a clip has fewer pairs of frames than its jumps have frames blended)."""
    pts = np.ascontiguousarray(points, dtype=np.float32)
    return frame_mismatches(pts, np.ascontiguousarray(np.diff(pts, axis=0)))


def _largest_norm(vectors: np.ndarray) -> np.ndarray:
    """max over vertices of |v|, for (..., V, 3) arrays."""
    return np.sqrt(np.einsum("...vc,...vc->...v", vectors, vectors).max(axis=-1))
