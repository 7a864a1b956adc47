"""What playback does to the frames it mixes: edge projection pulls every edge back into the
range of lengths it has in the clip, its corrections are smoothed over time, and the pop
guard smooths what still accelerates too hard."""

from __future__ import annotations

import numpy as np

from motiongraph.core.kernels import project_frames, smooth_rows
from motiongraph.core.metrics import lengths
from motiongraph.synthesis.masks import dilate, runs
from motiongraph.synthesis.rig import Rig

KERNEL = np.array([1, 4, 6, 4, 1], dtype=np.float32) / 16


def smooth_corrections(points, before, mixed, rig: Rig, open_ends) -> None:
    """Projection corrects each frame alone, and its corrections jump from frame to frame
    where the mixed poses fold differently: smoothed over time, they do not pop but leave
    edges a little out of range, so they are made again from there, each round's
    corrections smaller (in place; before: the points as mixed, then as each round left
    them before its projection). After correction_rounds over the whole output, rounds go
    on only around the frames whose last correction still jumps by more than
    correction_settled x the clip's largest acceleration (where it would pop); every other
    frame keeps its last correction as it is."""
    params = rig.params
    settled = params.correction_settled * rig.largest_acceleration
    spans, passes = [(0, len(points))], params.correction_passes
    for done in range(params.correction_rounds + params.settling_rounds):
        changed = np.zeros(len(points), dtype=bool)
        for a, b in spans:
            ends = (open_ends[0] and a == 0, open_ends[1] and b == len(points))
            fixes = smooth_in_time(points[a:b] - before[a:b], passes, ends)
            points[a:b] = before[a:b] + fixes
            changed[a:b] = True
        projected = np.flatnonzero(changed & mixed)
        before[projected] = points[projected]
        points[projected] = project_edges(points[projected], rig)
        if done + 1 < params.correction_rounds:
            continue
        jumps = np.zeros(len(points), dtype=bool)
        moved = np.abs(points[projected] - before[projected])
        jumps[projected] = moved.max(axis=(1, 2), initial=0.0) > settled
        # Only the jumps' corrections are smoothed on: elsewhere what is left to smooth is
        # nothing, so the next round changes only the frames its smoothing reaches.
        before[~jumps] = points[~jumps]
        passes = params.settling_passes
        spans = runs(dilate(jumps[None], 2 * passes)[0])  # (what a round's smoothing reaches)
        if not spans:
            return


def guard_pops(points: np.ndarray, mixed: np.ndarray, rig: Rig) -> None:
    """Smooth what still pops next to the mixed frames, in place. Smoothing may bend an
    edge out of range again, and pulling it back may pop again: a few rounds, each on the
    frames around what the last one changed, ending with every edge within crack_slack
    of its range."""
    # Three frames in a row that play on from one source frame move as the clip does:
    # a pop can only be next to a mixed frame.
    near = np.flatnonzero(np.convolve(mixed, np.ones(3), mode="same") > 0)
    smoothed = smooth_pops(points, rig, near)
    for done in range(rig.params.guard_rounds + 1):
        if smoothed.size == 0 or rig.edges.size == 0:
            break
        # Pulled back only as far as crack_slack: a pop shows, an edge a little past
        # its range does not.
        points[smoothed] = project_edges(points[smoothed], rig, loose=True)
        if done == rig.params.guard_rounds:
            break
        # Projection moved only those frames: only accelerations next to them changed.
        # (Over the whole array, not a slice of it, whose ends would be clamped: a span
        # plays what the whole output plays.)
        moved = np.unique(smoothed[:, None] + np.arange(-1, 2))
        smoothed = smooth_pops(points, rig, moved)


def project_edges(points: np.ndarray, rig: Rig, loose: bool = False) -> np.ndarray:
    """Move vertices so that every edge's length lies within its range in the source clip
    (projection_slack inside the crack limit; loose: crack_slack, to within the smaller
    crack_tolerance, so that no edge stops past the limit): passes over each frame until
    it no longer breaks it, each correcting one colour class of edges after another, each
    edge both its ends (pinned vertices stay). points: (K, V, 3); returns a corrected copy.
    Only the strict projection over-relaxes: the pop guard's loose one moves a few frames a
    little, where overshooting would only move them more."""
    out = np.array(points, dtype=np.float32, order="C")  # (a copy: points stay apart)
    starts, stops, shortest, longest, share = rig.loose_projection if loose else rig.projection
    project_frames(
        out,
        starts,
        stops,
        shortest,
        longest,
        share,
        rig.movable,
        rig.params.projection_passes,
        rig.params.crack_tolerance if loose else rig.params.projection_tolerance,
        1.0 if loose else rig.params.projection_relaxation,
    )
    return out


def smooth_in_time(values: np.ndarray, passes: int, open_ends=(False, False)) -> np.ndarray:
    """values (L, ...) float32 filtered along time by the binomial KERNEL `passes` times
    (zero beyond the ends: a correction fades in and out; beyond an open end, as the
    values are at that end)."""
    reach = 2 * passes  # (the kernel's reach: past it, what lies beyond an end is unseen)
    lo, hi = (reach if open_ends[0] else 0), (reach if open_ends[1] else 0)
    if lo or hi:
        values = np.concatenate(
            [np.repeat(values[:1], lo, axis=0), values, np.repeat(values[-1:], hi, axis=0)]
        )
    flat = np.ascontiguousarray(values, dtype=np.float32).reshape(len(values), -1)
    smoothed = smooth_rows(flat, passes).reshape(values.shape)
    return smoothed[lo : len(smoothed) - hi]


def smooth_pops(points: np.ndarray, rig: Rig, frames: np.ndarray | None = None):
    """Where a vertex still accelerates harder than pop_guard x the clip's largest (a blend
    between timelines that move apart fast), smooth its path over the frames around, in
    place: a local binomial filter, a few passes at most. frames: the only output frames
    that may pop (default: all). Returns the frames it changed."""
    limit = rig.params.pop_guard * rig.largest_acceleration
    length = len(points)
    centres = np.arange(1, length - 1) if frames is None else frames
    centres = centres[(centres > 0) & (centres < length - 1)]
    changed = []
    for _ in range(rig.params.pop_passes):
        if centres.size == 0:
            break
        step = points[centres + 1] - 2 * points[centres] + points[centres - 1]
        rows, vertices = np.nonzero(lengths(step) > limit)  # (C, V) accelerations
        if rows.size == 0:
            break
        centre = centres[rows]
        changed.append(centre)
        around = np.clip(centre[:, None] + np.arange(-2, 3), 0, length - 1)  # (P, 5)
        window = points[around, vertices[:, None]]  # (P, 5, 3)
        points[centre, vertices] = (KERNEL[None, :, None] * window).sum(axis=1)
        # Only accelerations next to a changed frame changed: every other was in bounds.
        centres = np.unique(np.clip(centre[:, None] + np.arange(-1, 2), 1, length - 2))
    return np.unique(np.concatenate(changed)) if changed else np.zeros(0, dtype=np.int64)
