"""Playback: an instance's plans turn into points (and every other animated per-point
attribute) at every output frame.

Each group plays its walk; around each transition it crossfades its old timeline into the
new one with a smoothstep over the transition's blend frames. Where groups meet, vertices
mix the poses of the groups around them (weights diffused a few rings over the mesh), so
groups that play different frames bend into each other instead of tearing apart. A
crossfade or a mix can still shorten or stretch an edge (two poses of a flapping corner
average to a shorter edge), so on those frames a few passes of edge projection pull every
edge back inside the range of lengths it has in the source clip.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import sparse

from motiongraph.analysis import MotionGraphLayer
from motiongraph.analysis.segment import vertex_adjacency
from motiongraph.stage_data import Template
from motiongraph.synthesis.motion import Motion
from motiongraph.synthesis.synthesize import GroupPlan

BORDER_RINGS = 3  # rings of mesh neighbours over which adjacent groups mix
PROJECTION_PASSES = 8  # Jacobi passes of edge-length projection on blended frames


@dataclass(frozen=True)
class Rig:
    """What playback needs of a template beyond its clip, computed once per template."""

    weights: np.ndarray  # (V, G) how much each group's pose moves each vertex
    edges: np.ndarray  # (E, 2) mesh edges
    shortest: np.ndarray  # (E,) each edge's shortest length in the clip
    longest: np.ndarray  # (E,) and its longest
    movable: np.ndarray  # (V,) 1 for vertices that move in the clip, 0 for pinned ones


def rig(template: Template, layer: MotionGraphLayer) -> Rig:
    edges = np.zeros((0, 2), dtype=np.int64)
    if template.face_vertex_counts is not None:
        adjacency = vertex_adjacency(
            template.vertex_count,
            template.face_vertex_counts,
            template.face_vertex_indices,
            template.points[0],
        )
        upper = sparse.triu(adjacency, k=1).tocoo()
        edges = np.stack([upper.row, upper.col], axis=1).astype(np.int64)
    points = template.points
    lengths = np.linalg.norm(points[:, edges[:, 0]] - points[:, edges[:, 1]], axis=2)
    movable = (np.ptp(points, axis=0).max(axis=1) > 0).astype(np.float32)
    return Rig(
        group_weights(template, layer),
        edges,
        lengths.min(axis=0) if edges.size else np.zeros(0),
        lengths.max(axis=0) if edges.size else np.zeros(0),
        movable,
    )


def group_weights(template: Template, layer: MotionGraphLayer) -> np.ndarray:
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
    for _ in range(BORDER_RINGS):
        weights = step @ weights
        weights /= weights.sum(axis=1, keepdims=True)
    return weights


def timelines(plan: GroupPlan) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """For each output frame: the frame blended from, the frame blended toward (the frame
    played, outside blends) and the weight of the latter."""
    toward = plan.frames.copy()
    source = plan.frames.copy()
    weight = np.ones(toward.size)
    length = toward.size
    for u, blend in zip(plan.jumps, plan.blends, strict=True):
        s, t = int(plan.frames[u - 1]), int(plan.frames[u])
        half = int(blend) // 2
        k = np.arange(-half, half + 1)
        keep = (u + k >= 0) & (u + k < length)
        k = k[keep]
        source[u + k] = s + 1 + k
        toward[u + k] = t + k
        x = (k + half + 1) / (2 * half + 2)
        weight[u + k] = x * x * (3 - 2 * x)
    return source, toward, weight


def play(
    name: str,
    template: Template,
    layer: MotionGraphLayer,
    plans: list[GroupPlan],
    rig: Rig,
) -> Motion:
    """The instance's points, extents, other per-point data and source frames."""
    weights = rig.weights
    length = plans[0].frames.size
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
    for g, plan in enumerate(plans):
        source, toward, w = timelines(plan)
        mixed |= w < 1
        if g:
            mixed |= plan.frames != plans[0].frames
        source_frames[:, g] = layer.times[toward].astype(np.int32)
        _mix_into(points, template.points, weights[:, g], source, toward, w)
        for data in template.per_point:
            mapping = element_vertex[data.interpolation]
            element_weights = weights[:, g] if mapping is None else weights[mapping, g]
            _mix_into(extra[data.name], data.values, element_weights, source, toward, w)
    for data in template.per_point:
        if data.type_name.startswith("normal"):
            lengths = np.linalg.norm(extra[data.name], axis=-1, keepdims=True)
            extra[data.name] /= np.where(lengths > 0, lengths, 1.0)
    if mixed.any() and rig.edges.size:
        points[mixed] = project_edges(points[mixed], rig)
    extents = np.stack([points.min(axis=1), points.max(axis=1)], axis=1)
    return Motion(name, points, extents, extra, source_frames)


def _mix_into(out, values, element_weights, source, toward, w) -> None:
    """out += element_weights * ((1 - w) values[source] + w values[toward]), on the elements
    this group moves; only frames inside a blend pay for the second timeline."""
    support = np.flatnonzero(element_weights > 0)
    if support.size == 0:
        return
    trailing = (1,) * (values.ndim - 2)
    ew = element_weights[support].astype(np.float32).reshape((1, -1) + trailing)
    local = values[:, support]  # (F, S, ...): gather the group's elements once
    whole = support.size == out.shape[1] and np.all(ew == 1)
    played = local[toward] if whole else ew * local[toward]
    blending = np.flatnonzero(w < 1)
    if blending.size:
        fade = (1 - w[blending]).astype(np.float32).reshape((-1, 1) + trailing)
        played[blending] += fade * (ew * (local[source[blending]] - local[toward[blending]]))
    if whole:
        out += played
    else:
        out[:, support] += played


def project_edges(points: np.ndarray, rig: Rig) -> np.ndarray:
    """Move vertices so that every edge's length lies within its range in the source clip:
    Jacobi passes, each edge correcting both ends (pinned vertices stay), for (K, V, 3)."""
    a, b = rig.edges[:, 0], rig.edges[:, 1]
    count = points.shape[1]
    edge = np.arange(a.size)
    ends = sparse.csr_matrix(  # +1 at an edge's first vertex, -1 at its second
        (np.r_[np.ones(a.size), -np.ones(b.size)], (np.r_[a, b], np.r_[edge, edge])),
        shape=(count, a.size),
    )
    share = rig.movable[a] + rig.movable[b]
    share = np.where(share > 0, 1.0 / np.maximum(share, 1), 0.0)
    moved = np.moveaxis(points.astype(np.float64), 1, 0).reshape(count, -1)  # (V, K*3)
    frames = points.shape[0]
    for _ in range(PROJECTION_PASSES):
        p = moved.reshape(count, frames, 3)
        d = p[b] - p[a]  # (E, K, 3)
        length = np.linalg.norm(d, axis=2)
        target = np.clip(length, rig.shortest[:, None], rig.longest[:, None])
        excess = np.where(length > 0, (length - target) / np.maximum(length, 1e-12), 0.0)
        if np.abs(excess).max() < 1e-4:
            break
        fix = (excess * share[:, None])[:, :, None] * d  # pull a toward b, b toward a
        moved += (ends @ fix.reshape(a.size, -1)) * rig.movable[:, None]
    return np.moveaxis(moved.reshape(count, frames, 3), 0, 1).astype(np.float32)
