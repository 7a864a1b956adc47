"""Quality measures of synthesized motion, as the compose issue defines them. Pure numpy.

Every function takes plain arrays: points (L, V, 3), template frames played (L,) or
(L, G) as 0-based indices, features (F, 3), constraints (L, 3).
"""

from __future__ import annotations

import numpy as np

from motiongraph.core.kernels import replayed_frames

POP_FACTOR = 1.5  # a pop: a vertex accelerating more than 1.5x the clip's largest
CRACK_SLACK = 0.05  # a crack: an edge 5% outside the range of lengths it has in the clip
NEAR_FRAMES = 2  # "the same frame": within two frames
STILL_SHARE = 1e-4  # a vertex ranging less than this share of the clip's size stays still:
# a constant exported as floats varies by rounding (1e-7 of its size), never by this much


def lengths(vectors: np.ndarray) -> np.ndarray:
    """|v| over the last axis (einsum: several times faster than np.linalg.norm there)."""
    return np.sqrt(np.einsum("...c,...c->...", vectors, vectors))


def accelerations(points: np.ndarray) -> np.ndarray:
    """(L - 2, V) |x[t+1] - 2x[t] + x[t-1]| of each vertex."""
    return lengths(points[2:] - 2 * points[1:-1] + points[:-2])


def largest_acceleration(points: np.ndarray) -> float:
    return float(accelerations(points.astype(np.float64)).max())


def pop_share(points: np.ndarray, source: np.ndarray) -> float:
    """Share of output frames where some vertex accelerates more than POP_FACTOR times the
    largest acceleration of the source clip."""
    accel = accelerations(points.astype(np.float64)).max(axis=1)
    return float(np.mean(accel > POP_FACTOR * largest_acceleration(source)))


def edge_strains(points: np.ndarray, source: np.ndarray, edges: np.ndarray) -> np.ndarray:
    """(L, E) how far each edge's length is beyond the range of lengths it has in the
    source clip: (length - longest) / longest when longer, (shortest - length) / shortest
    when shorter, 0 inside it."""
    a, b = edges[:, 0], edges[:, 1]
    clip = lengths(source[:, a].astype(np.float64) - source[:, b])
    low, high = clip.min(axis=0), clip.max(axis=0)
    out = lengths(points[:, a].astype(np.float64) - points[:, b])
    with np.errstate(divide="ignore", invalid="ignore"):  # an edge of length 0 in the clip
        strain = np.fmax((out - high) / high, (low - out) / low)
    return np.fmax(strain, 0.0)


def edge_strain(points: np.ndarray, source: np.ndarray, edges: np.ndarray) -> np.ndarray:
    """(L,) per output frame, the largest of edge_strains (0 where there are no edges)."""
    if edges.size == 0:
        return np.zeros(len(points))
    return edge_strains(points, source, edges).max(axis=1)


def crack_share(points: np.ndarray, source: np.ndarray, edges: np.ndarray) -> float:
    """Share of output frames where some edge is more than CRACK_SLACK outside the range of
    lengths that edge has in the source clip."""
    return float(np.mean(edge_strain(points, source, edges) > CRACK_SLACK))


def source_share(points: np.ndarray, source: np.ndarray, frames: np.ndarray) -> float:
    """Share of vertex-frames whose position is that vertex's in one of the source frames the
    groups play then, as it is (to float32 rounding): not blended, mixed or corrected."""
    frames = np.atleast_2d(np.asarray(frames).T).T
    scale = float(np.abs(source).max()) or 1.0
    exact = np.zeros(points.shape[:2], dtype=bool)
    for column in frames.T:
        exact |= (np.abs(points - source[column]) <= 1e-6 * scale).all(axis=2)
    return float(exact.mean())


def same_frames(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(L,) whether two instances play the same frames (every group within NEAR_FRAMES)."""
    a, b = np.atleast_2d(a.T).T, np.atleast_2d(b.T).T
    return np.all(np.abs(a - b) <= NEAR_FRAMES, axis=1)


def long_runs(mask: np.ndarray, stretch: int) -> np.ndarray:
    """(..., L) where `mask` is true for at least `stretch` frames in a row, along the last
    axis."""
    if stretch <= 1:
        return mask.astype(bool)
    length = mask.shape[-1]
    counts = np.cumsum(np.concatenate([np.zeros(mask.shape[:-1] + (1,)), mask], -1), -1)
    full = counts[..., stretch:] - counts[..., :-stretch] == stretch  # window [v, v + s)
    starts = np.cumsum(np.concatenate([np.zeros(mask.shape[:-1] + (1,)), full], -1), -1)
    u = np.arange(length)
    lo, hi = np.clip(u - stretch + 1, 0, full.shape[-1]), np.clip(u + 1, 0, full.shape[-1])
    return (starts[..., hi] - starts[..., lo]) > 0


def overlap_share(a: np.ndarray, b: np.ndarray, stretch: int) -> float:
    """Share of output frames in which two instances play the same frames for at least
    `stretch` frames in a row (a short coincidence is not visible)."""
    return float(long_runs(same_frames(a, b), stretch).mean())


def repeated_mask(frames: np.ndarray, stretch: int) -> np.ndarray:
    """(L,) the output frames that lie in a `stretch`-long run that replays, frame for frame
    (every group within NEAR_FRAMES, as for neighbours), a run the instance played earlier:
    whether or not the two playings overlap (a short cycle played twice at once is the most
    visible repeat). The earlier run starts more than NEAR_FRAMES before, so playing on is
    never a replay of itself."""
    frames = np.ascontiguousarray(np.atleast_2d(np.asarray(frames).T).T, dtype=np.int64)
    return replayed_frames(frames, stretch, NEAR_FRAMES)


def repeat_share(frames: np.ndarray, stretch: int) -> float:
    """Share of output frames in a repeat of an earlier `stretch`-long run (repeated_mask)
    of every group at once: the instance as a whole replays (whole-instance replays)."""
    return float(repeated_mask(frames, stretch).mean())


def moving_vertices(points: np.ndarray) -> np.ndarray:
    """(V,) bool: the vertices of a clip (F, V, 3) whose positions range more than
    STILL_SHARE of the clip's size (rounding noise of a pinned vertex is not motion)."""
    reach = np.ptp(points, axis=0).max(axis=1)
    size = float(np.ptp(points.reshape(-1, 3), axis=0).max()) if points.size else 0.0
    return reach > STILL_SHARE * size


def group_weights(points: np.ndarray, labels: np.ndarray, groups: int) -> np.ndarray:
    """(G,) each vertex group's share of the clip's moving vertices (labels (V,): the group
    whose frames a vertex follows); all 0 where nothing moves."""
    moving = moving_vertices(points)
    counts = np.bincount(labels[moving], minlength=groups)[:groups].astype(np.float64)
    return counts / max(counts.sum(), 1.0)


def group_repeated(frames: np.ndarray, stretch: int) -> np.ndarray:
    """(L, G) each group's own replays: where its frames over a `stretch`-long run replay,
    within NEAR_FRAMES, a run that group played earlier (repeated_mask, group by group)."""
    frames = np.atleast_2d(np.asarray(frames).T).T
    return np.stack([repeated_mask(column, stretch) for column in frames.T], axis=1)


def vertex_repeat_share(frames: np.ndarray, weights: np.ndarray, stretch: int) -> float:
    """Share of moving vertex-frames in a replay of their own group's earlier
    `stretch`-long run: each group's replayed frames weighted by its moving vertices, so a
    small group playing something else cannot hide the rest of the mesh replaying."""
    return float(group_repeated(frames, stretch).mean(axis=0) @ weights)


def longest_still(frames: np.ndarray) -> int:
    """The most output frames in a row on which one group plays one template frame (1 for
    every walk that moves: playing on and jumping both change the frame)."""
    frames = np.atleast_2d(np.asarray(frames).T).T
    longest = 1 if len(frames) else 0
    for column in frames.T:
        change = np.flatnonzero(np.r_[True, column[1:] != column[:-1], True])
        longest = max(longest, int(np.diff(change).max()))
    return longest


def constraint_error(features: np.ndarray, frames: np.ndarray, constraint: np.ndarray) -> float:
    """Mean distance between the played frames' features and the constraint."""
    return float(np.linalg.norm(features[frames] - constraint, axis=1).mean())


def loop_error(features: np.ndarray, constraint: np.ndarray, offsets: np.ndarray) -> float:
    """The same for the clip looped from each of `offsets`, averaged: what studios do."""
    length, count = constraint.shape[0], features.shape[0]
    return float(
        np.mean(
            [
                constraint_error(features, (np.arange(length) + o) % count, constraint)
                for o in offsets
            ]
        )
    )


GAP_FLOOR = 1e-3  # a gap from the loop to the best under this share of the loop's error is
# rounding (constraints every frame meets): nothing to close


def gap_closed(loop: float, best: float, ours: float) -> float | None:
    """The share of the way from the loop's constraint error to the best frame-by-frame
    one that `ours` goes; None where there is no gap to close."""
    if loop - best <= GAP_FLOOR * loop:
        return None
    return (loop - ours) / (loop - best)


def best_error(features: np.ndarray, constraint: np.ndarray) -> float:
    """The same for the best frame at every output frame, transitions free."""
    distance = np.linalg.norm(constraint[:, None] - features[None], axis=2)
    return float(distance.min(axis=1).mean())
