"""Playback: an instance's plans turn into points (and every other animated per-point
attribute) at every output frame.

Each group plays its walk; around each transition it crossfades its old timeline into the
new one with a smoothstep over the transition's blend frames. Where groups meet, vertices
mix the poses of the groups around them (weights diffused a few rings over the mesh), so
groups that play different frames bend into each other instead of tearing apart.
"""

from __future__ import annotations

import numpy as np
from scipy import sparse

from motiongraph.analysis import MotionGraphLayer
from motiongraph.analysis.segment import vertex_adjacency
from motiongraph.stage_data import Template
from motiongraph.synthesis.motion import Motion
from motiongraph.synthesis.synthesize import GroupPlan

BORDER_RINGS = 3  # rings of mesh neighbours over which adjacent groups mix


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


def timelines(
    plan: GroupPlan, blends: dict[tuple[int, int], int]
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """For each output frame: the frame blended from, the frame blended toward (the frame
    played, outside blends) and the weight of the latter."""
    toward = plan.frames.copy()
    source = plan.frames.copy()
    weight = np.ones(toward.size)
    length = toward.size
    for u in plan.jumps:
        s, t = int(plan.frames[u - 1]), int(plan.frames[u])
        half = blends.get((s, t), 1) // 2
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
    weights: np.ndarray,
) -> Motion:
    """The instance's points, extents, other per-point data and source frames."""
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
    for g, (group, plan) in enumerate(zip(layer.groups, plans, strict=True)):
        blends = {
            (int(s), int(t)): int(b)
            for s, t, b in zip(group.sources, group.targets, group.blends, strict=True)
        }
        source, toward, w = timelines(plan, blends)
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
