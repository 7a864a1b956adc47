"""Motion analysis: a template's vertex groups and per-group motion graphs. No pxr here."""

from __future__ import annotations

import hashlib
import time

import numpy as np

from motiongraph.analysis.graph import GroupGraph, MotionGraphLayer, build_graph, static_graph
from motiongraph.analysis.params import AnalysisParams
from motiongraph.analysis.segment import segment_vertices
from motiongraph.analysis.transitions import (
    blend_lengths,
    cost_matrix,
    find_candidates,
    mismatch_table,
    reaching_candidates,
)
from motiongraph.analysis.velocity import windowed_speed_matrix
from motiongraph.core.mesh_edges import vertex_adjacency
from motiongraph.core.stage_data import Template

# Bump when a change to the analysis makes earlier cached results wrong.
ANALYSIS_VERSION = 11
PROBE_VERTICES = 1500  # vertices on which blends and strain are judged
ANALYSIS_SEED = 0  # analysis is a property of the template, not of a scene's seed

__all__ = [
    "ANALYSIS_VERSION",
    "AnalysisParams",
    "GroupGraph",
    "MotionGraphLayer",
    "analyze",
    "data_hash",
]


def min_jump(window: int) -> int:
    """Jumps shorter than this are dropped: they read as hitches, not as new motion."""
    return max(2 * window + 1, 6)


def data_hash(template: Template, params: AnalysisParams | None = None) -> str:
    """A hash of everything the analysis of this template depends on."""
    digest = hashlib.sha256()
    digest.update(f"v{ANALYSIS_VERSION}:{template.window}:{template.vertex_groups}:".encode())
    if params is not None and params != AnalysisParams():  # (the defaults' hash as it was)
        digest.update(repr(params).encode())
    digest.update(f"{template.components}:".encode())
    for array in (
        template.times,
        template.points,
        template.face_vertex_counts,
        template.face_vertex_indices,
    ):
        if array is not None:
            data = np.ascontiguousarray(array)
            digest.update(f"{data.dtype.str}{data.shape}".encode())
            digest.update(data.tobytes())
    return digest.hexdigest()


def analyze(
    template: Template,
    timings: dict[str, float] | None = None,
    params: AnalysisParams | None = None,
) -> MotionGraphLayer:
    """The template's motion graph layer: vertex groups by ICA + k-means, then one pruned
    motion graph per group. `timings`, if given, receives seconds per phase."""
    params = params or AnalysisParams()
    clock = time.perf_counter()
    points = template.points
    vertex_count = points.shape[1]
    adjacency = vertex_adjacency(
        vertex_count, template.face_vertex_counts, template.face_vertex_indices, points[0]
    )
    segmentation = segment_vertices(
        windowed_speed_matrix(points, template.window),
        adjacency,
        points[0],
        vertex_groups=template.vertex_groups,
        components=template.components,
        seed=ANALYSIS_SEED,
        params=params,
    )
    # Groups play asynchronously even where they share a border (a flag's bands): playback
    # mixes the poses around it and keeps every edge in range, smoothly over time.
    labels = segmentation.labels
    segmented = time.perf_counter()
    groups = [
        group_graph(template, np.flatnonzero(labels == label), params)
        for label in range(int(labels.max()) + 1)
    ]
    if timings is not None:
        timings["segment"] = segmented - clock
        timings["graphs"] = time.perf_counter() - segmented
    return MotionGraphLayer(
        template=template.path,
        data_hash=data_hash(template, params),
        times=template.times,
        labels=labels.astype(np.int32),
        components=segmentation.components,
        groups=tuple(groups),
    )


def group_graph(template: Template, vertices: np.ndarray, params: AnalysisParams) -> GroupGraph:
    """The pruned motion graph of one vertex group (these vertices)."""
    points = template.points[:, vertices]
    frames = points.shape[0]
    if np.ptp(points, axis=0).max() == 0:
        return static_graph(vertices, frames)
    jump = min_jump(template.window)
    weights = (params.position_weight, params.velocity_weight)
    costs = cost_matrix(points, template.window, weights)  # for both kinds of jump
    candidates = find_candidates(points, template.window, jump, costs)
    candidates = candidates.cheapest(
        params.candidates_per_frame * frames, params.transitions_per_frame
    )
    # Blends are hardest where the motion is largest: on a big group, judge them on its
    # most moving vertices, which keeps the cost independent of the mesh size.
    probe = points[:, _most_moving(points, PROBE_VERTICES)]
    table = mismatch_table(probe)
    blends, _ = blend_lengths(
        probe,
        candidates.sources,
        candidates.targets,
        params.max_half_blend,
        params.acceleration_budget,
        table,
    )
    # (Edges a crossfade stretches are pulled back by playback's edge projection, and
    # what a too-short crossfade leaves of a pop is smoothed by its pop guard.)
    reach = reaching_candidates(
        points, template.window, jump, costs, params.reach_span, params.reach_rows
    )
    reach_blends, smooth = blend_lengths(
        probe, reach.sources, reach.targets, params.max_half_reach, params.reach_budget, table
    )
    extra = (reach.subset(np.flatnonzero(smooth)), reach_blends[smooth])
    return build_graph(vertices, frames, candidates, blends, extra, params)


def _most_moving(points: np.ndarray, count: int) -> np.ndarray:
    """Indices (sorted) of the `count` vertices whose positions range the most."""
    if points.shape[1] <= count:
        return np.arange(points.shape[1])
    reach = np.ptp(points, axis=0).max(axis=1)
    return np.sort(np.argsort(reach, kind="stable")[-count:])
