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


def crack_share(points: np.ndarray, source: np.ndarray, edges: np.ndarray) -> float:
    """Share of output frames where some edge is more than CRACK_SLACK outside the range of
    lengths that edge has in the source clip."""
    if edges.size == 0:
        return 0.0
    a, b = edges[:, 0], edges[:, 1]
    clip = lengths(source[:, a].astype(np.float64) - source[:, b])
    low, high = clip.min(axis=0) * (1 - CRACK_SLACK), clip.max(axis=0) * (1 + CRACK_SLACK)
    out = lengths(points[:, a].astype(np.float64) - points[:, b])
    return float(np.mean(((out < low) | (out > high)).any(axis=1)))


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
    return (np.abs(a - b) <= NEAR_FRAMES).all(axis=1)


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
    """Share of output frames in a repeat of an earlier `stretch`-long run (repeated_mask)."""
    return float(repeated_mask(frames, stretch).mean())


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


def best_error(features: np.ndarray, constraint: np.ndarray) -> float:
    """The same for the best frame at every output frame, transitions free."""
    distance = np.linalg.norm(constraint[:, None] - features[None], axis=2)
    return float(distance.min(axis=1).mean())
