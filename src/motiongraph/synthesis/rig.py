"""What playback needs of a template beyond its clip, made once per template and shared by
its duplicates: how each group moves each vertex, the mesh's edges and their ranges of
length in the clip, and a cache of projected mixed poses."""

from __future__ import annotations

import sys
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
from scipy import sparse

from motiongraph.analysis import MotionGraphLayer
from motiongraph.core.mesh_edges import mesh_edges, vertex_adjacency
from motiongraph.core.metrics import largest_acceleration, lengths, moving_vertices
from motiongraph.core.stage_data import Template
from motiongraph.synthesis.params import PlaybackParams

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
    movable = moving_vertices(points).astype(np.float32)  # (rounding noise stays pinned)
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
