"""Playback: an instance's plans turn into points (and every other animated per-point
attribute) at every output frame.

Each group plays its walk; from each transition on it crossfades its old timeline into the
new one with a smoothstep over the transition's blend frames. Where groups meet, vertices
mix the poses of the groups around them (weights diffused a few rings over the mesh), so
groups that play different frames bend into each other instead of tearing apart. A
crossfade or a mix can still shorten or stretch an edge (two poses of a flapping corner
average to a shorter edge), so on those frames a few passes of edge projection pull every
edge back inside the range of lengths it has in the source clip.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass, field
from functools import cached_property
from itertools import islice

import numpy as np
from scipy import ndimage, sparse

from motiongraph.analysis import MotionGraphLayer
from motiongraph.core.kernels import mix_into, project_frames, smooth_rows
from motiongraph.core.mesh_edges import mesh_edges, vertex_adjacency
from motiongraph.core.metrics import largest_acceleration, lengths
from motiongraph.core.motion import Motion
from motiongraph.core.stage_data import Template
from motiongraph.synthesis.masks import runs
from motiongraph.synthesis.params import PlaybackParams
from motiongraph.synthesis.plans import GroupPlan

KERNEL = np.array([1, 4, 6, 4, 1], dtype=np.float32) / 16
POSE_OVERHEAD = 512  # bytes a kept pose takes beyond its points: array header, key, dict slot


@dataclass(frozen=True)
class Rig:
    """What playback needs of a template beyond its clip, computed once per template."""

    weights: np.ndarray  # (V, G) how much each group's pose moves each vertex
    edges: np.ndarray  # (E, 2) mesh edges
    clip_shortest: np.ndarray  # (E,) each edge's shortest length in the clip
    clip_longest: np.ndarray  # (E,) and its longest
    movable: np.ndarray  # (V,) 1 for vertices that move in the clip, 0 for pinned ones
    largest_acceleration: float  # the clip's largest per-vertex acceleration
    colours: tuple[np.ndarray, ...]  # the edges in classes that share no vertex
    share: np.ndarray  # (E,) the part of an edge's correction each movable end takes
    params: PlaybackParams
    # Projected mixed poses by what they mix (_mix_keys): every duplicate that plays the same
    # mix in this process shares them, up to params.cached_poses_mb of them.
    poses: dict = field(default_factory=dict, compare=False)

    def __getstate__(self) -> dict:
        # A rig sent to a worker travels without its poses: they are this process's cache.
        return {**self.__dict__, "poses": {}}

    @property
    def pose_bytes(self) -> int:
        """The memory one kept pose takes: its float32 points, and about POSE_OVERHEAD."""
        return self.movable.size * 3 * 4 + POSE_OVERHEAD

    @property
    def pose_room(self) -> int:
        """How many more projected poses the cache may hold. (Threads playing on one rig
        may each fill it up to the cap at once: memory, not the output, can overshoot.)"""
        kept = min(self.params.cached_poses_mb * 1e6 / self.pose_bytes, sys.maxsize)
        return max(0, int(kept) - len(self.poses))

    @cached_property
    def projection(self) -> tuple[np.ndarray, ...]:
        """The edges in colour-class order, as the projection kernel reads them: their two
        ends, range (projection_slack past the clip's) and share of a correction (gathered
        once per rig)."""
        return self._projection(self.params.projection_slack)

    @cached_property
    def loose_projection(self) -> tuple[np.ndarray, ...]:
        """projection, with each range crack_slack past the clip's."""
        return self._projection(self.params.crack_slack)

    def _projection(self, slack: float) -> tuple[np.ndarray, ...]:
        order = np.concatenate([*self.colours, np.zeros(0, np.int64)]).astype(np.int64)
        return (
            np.ascontiguousarray(self.edges[order, 0], dtype=np.int64),
            np.ascontiguousarray(self.edges[order, 1], dtype=np.int64),
            np.ascontiguousarray(self.clip_shortest[order] * (1 - slack), dtype=np.float32),
            np.ascontiguousarray(self.clip_longest[order] * (1 + slack), dtype=np.float32),
            np.ascontiguousarray(self.share[order], dtype=np.float32),
        )


def rig(template: Template, layer: MotionGraphLayer, params: PlaybackParams | None = None) -> Rig:
    params = params or PlaybackParams()
    edges = mesh_edges(template)
    points = template.points
    a, b = edges[:, 0], edges[:, 1]
    clip = lengths(points[:, a] - points[:, b])
    movable = (np.ptp(points, axis=0).max(axis=1) > 0).astype(np.float32)
    movers = movable[a] + movable[b]
    return Rig(
        weights=group_weights(template, layer, params.border_rings),
        edges=edges,
        clip_shortest=clip.min(axis=0) if a.size else np.zeros(0),
        clip_longest=clip.max(axis=0) if a.size else np.zeros(0),
        movable=movable,
        largest_acceleration=largest_acceleration(points),
        colours=edge_colours(edges, template.vertex_count),
        share=np.where(movers > 0, 1.0 / np.maximum(movers, 1), 0.0).astype(np.float32),
        params=params,
    )


def edge_colours(edges: np.ndarray, vertices: int) -> tuple[np.ndarray, ...]:
    """Greedy edge colouring: classes of edges no two of which share a vertex, so a class
    can be corrected at once and the classes one after another (Gauss-Seidel passes, which
    settle in a fraction of the passes that correcting every edge at once takes)."""
    used = [0] * vertices  # per vertex, a bit per colour one of its edges has
    colour = np.empty(len(edges), dtype=np.int64)
    for e, (a, b) in enumerate(edges.tolist()):
        taken = used[a] | used[b]
        c = (~taken & (taken + 1)).bit_length() - 1  # the lowest free colour
        colour[e] = c
        used[a] |= 1 << c
        used[b] |= 1 << c
    return tuple(np.flatnonzero(colour == c) for c in range(int(colour.max(initial=-1)) + 1))


def group_weights(template: Template, layer: MotionGraphLayer, rings: int) -> np.ndarray:
    """(V, G) how much each group's pose moves each vertex; rows sum to 1."""
    labels = layer.labels
    weights = np.zeros((labels.size, layer.group_count))
    weights[np.arange(labels.size), labels] = 1.0
    if layer.group_count == 1:
        return weights
    adjacency = vertex_adjacency(
        labels.size,
        template.face_vertex_counts,
        template.face_vertex_indices,
        template.points[0],
    )
    step = sparse.identity(labels.size) + adjacency
    for _ in range(rings):
        weights = np.asarray(step @ weights)
        weights /= weights.sum(axis=1, keepdims=True)
    return weights


def timelines(plan: GroupPlan) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """For each output frame: the frame blended from, the frame blended toward (the frame
    played, outside blends) and the weight of the latter. A jump's crossfade starts at the
    jump, from the frames the walk would have played on to, toward the frames it plays."""
    toward = plan.frames.copy()
    source = plan.frames.copy()
    weight = np.ones(toward.size)
    for u, blend in zip(plan.jumps, plan.blends, strict=True):
        k = np.arange(min(int(blend), toward.size - u))
        source[u + k] = plan.frames[u - 1] + 1 + k
        x = (k + 1) / (int(blend) + 1)
        weight[u + k] = x * x * (3 - 2 * x)
    return source, toward, weight


def play(
    name: str,
    template: Template,
    layer: MotionGraphLayer,
    plans: list[GroupPlan],
    rig: Rig,
    span: tuple[int, int] | None = None,
) -> Motion:
    """The instance's points, extents, other per-point data and source frames: at every
    output frame, or at output frames [lo, hi) of span (what the whole output plays there;
    an edit replays only the frames it changed)."""
    total = plans[0].frames.size
    lo, hi = span or (0, total)
    if not 0 <= lo < hi <= total:
        raise ValueError(f"span {span} is not inside the {total} output frames")
    if rig.params.block_frames:
        return _play_blocks(name, template, layer, plans, rig, lo, hi)
    margin = rig.params.span_margin
    start, stop = max(0, lo - margin), min(total, hi + margin)
    lines = [tuple(line[start:stop] for line in timelines(plan)) for plan in plans]
    motion = _play(name, template, layer, [p.frames[start:stop] for p in plans], lines, rig)
    if (start, stop) == (lo, hi):
        return motion
    keep = slice(lo - start, hi - start)
    return Motion(
        name,
        motion.points[keep],
        motion.extents[keep],
        {key: values[keep] for key, values in motion.per_point.items()},
        motion.source_frames[keep],
    )


def reach(differs: np.ndarray, params: PlaybackParams) -> tuple[int, int] | None:
    """The output frames [lo, hi) whose points may change where an instance's timelines
    differ (differs: (L,) bool), or None where they differ nowhere: span_margin around
    them, or in blocks, every block played over one of them."""
    frames = np.flatnonzero(differs)
    if frames.size == 0:
        return None
    total = differs.size
    if not params.block_frames:
        margin = params.span_margin
        return max(0, int(frames[0]) - margin), min(total, int(frames[-1]) + 1 + margin)
    played = [(a, b) for _, a, b in _blocks(total, params) if differs[a:b].any()]
    return played[0][0], played[-1][1]


def _blocks(total: int, params: PlaybackParams) -> list[tuple[int, int, int]]:
    """(first frame, first played, past the last played) of each block of the output."""
    block, overlap = params.block_frames, params.block_overlap
    return [
        (k, max(0, k - overlap), min(total, k + block + overlap)) for k in range(0, total, block)
    ]


def _play_blocks(name, template, layer, plans, rig: Rig, lo: int, hi: int) -> Motion:
    """play over output frames [lo, hi), in blocks: each block that reaches them is played
    alone over its frames and block_overlap past either end; where two overlap they are
    crossfaded with a smoothstep and settled (_settle)."""
    total = plans[0].frames.size
    blocks = [(k, a, b) for k, a, b in _blocks(total, rig.params) if a < hi and b > lo]
    start, stop = blocks[0][1], blocks[-1][2]
    lines = [timelines(plan) for plan in plans]
    points = np.zeros((stop - start, template.vertex_count, 3))
    weight = np.zeros(stop - start)
    covered = np.zeros(stop - start, dtype=np.int64)
    parts = []
    for k, a, b in blocks:
        cut = [tuple(line[a:b] for line in group) for group in lines]
        ends = (a > 0, b < total)  # (a block's ends inside the output: corrections go on)
        part = _play(name, template, layer, [p.frames[a:b] for p in plans], cut, rig, ends)
        w = _seam_weights(k, a, b, total, rig.params)
        points[a - start : b - start] += w[:, None, None] * part.points
        weight[a - start : b - start] += w
        covered[a - start : b - start] += 1
        parts.append((a, part))
    points = (points / weight[:, None, None]).astype(np.float32)
    if rig.edges.size:
        for lo_seam, hi_seam in runs(covered > 1):
            points[lo_seam:hi_seam] = _settle(points[lo_seam:hi_seam], rig)
    keep = slice(lo - start, hi - start)
    # Per-point data and source frames are each frame's alone: the same in every block.
    per_point = {
        key: np.concatenate([part.per_point[key][: _own(a, part, parts)] for a, part in parts])
        for key in parts[0][1].per_point
    }
    sources = np.concatenate([part.source_frames[: _own(a, part, parts)] for a, part in parts])
    points = points[keep]
    return Motion(
        name,
        points,
        _extents(points),
        {key: values[keep] for key, values in per_point.items()},
        sources[keep],
    )


def _settle(seam: np.ndarray, rig: Rig) -> np.ndarray:
    """A crossfade of two blocks' points (K, V, 3) can shorten an edge: pulled back within
    crack_slack of its range (a strict projection of each frame alone would pop), and what
    then pops smoothed, as the pop guard does; within the seam's frames."""
    settled = project_edges(seam, rig, loose=True)
    _guard_pops(settled, np.ones(len(settled), dtype=bool), rig)
    return settled


def _own(a: int, part: Motion, parts: list) -> int:
    """How many of a block's played frames (from output frame a) come before the next
    block's first played frame: the frames it gives per-point data for."""
    later = [b for b, _ in parts if b > a]
    return (later[0] - a) if later else len(part.points)


def _seam_weights(k: int, a: int, b: int, total: int, params: PlaybackParams) -> np.ndarray:
    """A block's crossfade weights over its played frames [a, b): rising over the 2 x
    overlap frames around its first frame k, falling around its last, a smoothstep."""
    block, overlap = params.block_frames, params.block_overlap
    u = np.arange(a, b) + 0.5
    rise = np.clip((u - (k - overlap)) / (2 * overlap), 0, 1) if k else np.ones(b - a)
    end = k + block
    fall = np.clip(((end + overlap) - u) / (2 * overlap), 0, 1) if end < total else 1.0
    x = np.minimum(rise, fall)
    return x * x * (3 - 2 * x)


def _extents(points: np.ndarray) -> np.ndarray:
    """(L, 2, 3) the min and max corner of the points (L, V, 3) of each frame."""
    # Per axis: numpy reduces the middle axis of (L, V, 3) several times slower.
    return np.stack(
        [
            np.stack([points[:, :, c].min(axis=1) for c in range(3)], axis=1),
            np.stack([points[:, :, c].max(axis=1) for c in range(3)], axis=1),
        ],
        axis=1,
    )


def _play(name, template, layer, walks, lines, rig: Rig, open_ends=(False, False)) -> Motion:
    """play over the frames of the walks (G of (L,)) and their timelines; open_ends: at
    which ends the output goes on (there, corrections are smoothed as if they went on as
    they are, not faded out)."""
    weights, params = rig.weights, rig.params
    length = walks[0].size
    element_vertex = {
        "vertex": None,
        "varying": None,
        "faceVarying": template.face_vertex_indices,
    }
    points = np.zeros((length, template.vertex_count, 3), dtype=np.float32)
    extra = {
        data.name: np.zeros((length, *data.values.shape[1:]), dtype=np.float32)
        for data in template.per_point
    }
    source_frames = np.zeros((length, layer.group_count), dtype=np.int32)
    mixed = np.zeros(length, dtype=bool)  # frames that are not one source frame
    # A still group's loop (last frame -> first) blends from past the clip's end: hold.
    lines = [(np.minimum(source, template.frame_count - 1), *rest) for source, *rest in lines]
    for g, (source, toward, w) in enumerate(lines):
        mixed |= w < 1
        if g:
            mixed |= walks[g] != walks[0]
        source_frames[:, g] = layer.times[toward].astype(np.int32)
        _mix_into(points, template.points, weights[:, g], source, toward, w)
        for data in template.per_point:
            mapping = element_vertex[data.interpolation]
            element_weights = weights[:, g] if mapping is None else weights[mapping, g]
            _mix_into(extra[data.name], data.values, element_weights, source, toward, w)
    for data in template.per_point:
        if data.type_name.startswith("normal") and mixed.any():  # mixes are not unit length
            values = extra[data.name][mixed]
            size = lengths(values)[..., None]
            extra[data.name][mixed] = values / np.where(size > 0, size, 1.0)
    if mixed.any() and rig.edges.size:
        before = points.copy()
        _project_mixes(points, np.flatnonzero(mixed), lines, rig)
        # Projection corrects each frame alone, and its corrections jump from frame to
        # frame where the mixed poses fold differently: smoothed over time, they do not pop
        # but leave edges a little out of range, so they are made again from there (each
        # round's corrections smaller).
        reach = (
            4 * params.correction_passes + 1
        )  # (a filter: convolve's "same" outgrows short outputs)
        mixed = ndimage.maximum_filter1d(mixed.astype(np.uint8), reach, mode="constant") > 0
        for _ in range(params.correction_rounds):
            fixes = smooth_in_time(points - before, params.correction_passes, open_ends)
            points[:] = before + fixes
            before[mixed] = points[mixed]
            points[mixed] = project_edges(points[mixed], rig)
    if mixed.any():
        _guard_pops(points, mixed, rig)
    return Motion(name, points, _extents(points), extra, source_frames)


def _guard_pops(points: np.ndarray, mixed: np.ndarray, rig: Rig) -> None:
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


def _mix_into(out, values, element_weights, source, toward, w) -> None:
    """out += element_weights * ((1 - w) values[source] + w values[toward]), on the elements
    this group moves (values: the clip's (F, elements, ...); out: C-contiguous, as made
    here, so that its reshape is a view)."""
    support = np.flatnonzero(element_weights > 0)
    if support.size == 0:
        return
    frames, elements = values.shape[:2]
    mix_into(
        out.reshape(out.shape[0], elements, -1),
        np.ascontiguousarray(values, dtype=np.float32).reshape(frames, elements, -1),
        support.astype(np.int64),
        element_weights[support].astype(np.float32),
        np.asarray(source, dtype=np.int64),
        np.asarray(toward, dtype=np.int64),
        np.where(w < 1, 1 - w, 0).astype(np.float32),
    )


def _project_mixes(points, frames, lines, rig: Rig) -> None:
    """Project these mixed frames in place, through the rig's cache of poses: a frame's
    projection depends on its pose alone, and equal keys mix equal poses."""
    keys = _mix_keys(lines, frames)
    missing: dict[bytes, int] = {}
    for key, u in zip(keys, frames, strict=True):
        if key not in rig.poses:
            missing.setdefault(key, u)
    made = {}
    if missing:
        done = project_edges(points[list(missing.values())], rig)
        made = dict(zip(missing, done, strict=True))
    points[frames] = np.stack([made[key] if key in made else rig.poses[key] for key in keys])
    # Copies: a pose kept must not hold its whole batch in memory.
    rig.poses.update((key, pose.copy()) for key, pose in islice(made.items(), rig.pose_room))


def _mix_keys(lines, frames: np.ndarray) -> list[bytes]:
    """For each of these output frames, what its pose mixes: per group the frame played
    toward, the frame blended from (-1 outside a blend, where it takes no part) and the
    weight; as bytes, for a dict."""
    columns = []
    for source, toward, weight in lines:
        blending = weight[frames] < 1
        columns += [toward[frames], np.where(blending, source[frames], -1), weight[frames]]
    keys = np.ascontiguousarray(np.stack(columns, axis=1), dtype=np.float64)
    return keys.view(np.dtype((np.void, keys.shape[1] * 8))).ravel().tolist()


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
