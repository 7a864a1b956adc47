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

from itertools import islice

import numpy as np

from motiongraph.analysis import MotionGraphLayer
from motiongraph.core.kernels import mix_into
from motiongraph.core.metrics import lengths
from motiongraph.core.motion import Motion
from motiongraph.core.stage_data import Template
from motiongraph.synthesis.corrections import guard_pops, project_edges, smooth_corrections
from motiongraph.synthesis.masks import dilate, runs
from motiongraph.synthesis.params import PlaybackParams
from motiongraph.synthesis.plans import GroupPlan
from motiongraph.synthesis.rig import Rig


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
    guard_pops(settled, np.ones(len(settled), dtype=bool), rig)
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
        mixed = dilate(mixed[None], 2 * params.correction_passes)[0]
        smooth_corrections(points, before, mixed, rig, open_ends)
    if mixed.any():
        guard_pops(points, mixed, rig)
    return Motion(name, points, _extents(points), extra, source_frames)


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
