"""The figures `motiongraph evaluate` gives, for what one variant plays.

Figures, per template and overall (the mean over instances, unless said otherwise):

- pops: share of frames where some vertex accelerates more than 1.5x the source clip's
  largest acceleration (metrics.pop_share);
- cracks: share of frames where some edge is more than 5% outside the range of lengths it
  has in the clip (metrics.crack_share);
- strain, strain99, strain50: per instance, the largest, 99th and 50th percentile over its
  frames of a frame's largest edge strain beyond the edge's range of lengths in the clip
  (metrics.edge_strain); the worst instance's. No direction: the loop plays source frames
  and never strains, so what counts is the bar (the largest at most 10%);
- constraintError: mean distance between the features of the frames played and the
  constraint, over the output frames and the vertex groups (every group pays for its own
  frame, as synthesis does), each group weighted by its moving vertices;
- transitionsPerMinute: per vertex group, an output frame whose source frame is not the
  previous output frame's + 1 is a transition; the count, averaged over the groups, per
  minute of output at the stage's timeCodesPerSecond;
- coverage: share of the template's frames that some group of some instance plays at least
  once (overall: of all templates' frames together);
- overlap: share of frames in which an instance and one of its 4 nearest duplicates of the
  same template play the same frames (every group within 2) for half a second or more,
  averaged over those pairs (metrics.overlap_share);
- repetition: share of moving vertex-frames in a replay of their own group: where the
  group's source frames over 2 seconds equal (every frame within 2) a 2-second stretch
  the same group played earlier, whether or not the two playings overlap, each group
  weighted by the vertices it holds that move in the clip (metrics.vertex_repeat_share):
  a group of a few vertices playing something else cannot hide the rest replaying;
- wholeReplays: share of frames in which every group at once replays an earlier 2-second
  stretch (metrics.repeat_share), the figure repetition was before;
- longestStill: the most output frames in a row that one group of one instance plays a
  single template frame (1 is a walk that always moves), the largest over the instances;
- asSource: share of vertex-frames that show a source frame as it is, not a blend or a
  correction (metrics.source_share): every crossfade softens the source's detail.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from motiongraph.core import metrics
from motiongraph.core.stage_data import Template
from motiongraph.scene import Instance

# What the figures count, fixed whatever parameters the method runs with: a replayed
# stretch this long, or a neighbour's frames played this long, is visible; the nearest
# NEIGHBOURS duplicates are the ones a viewer compares.
REPEAT_SECONDS = 2.0
OVERLAP_SECONDS = 0.5
NEIGHBOURS = 4
# key, label in the table, which way is better (None: neither), format
FIGURES = (
    ("pops", "pop frames", "lower", "{:.2%}"),
    ("cracks", "crack frames", "lower", "{:.2%}"),
    ("strain", "largest edge strain", None, "{:.2%}"),
    ("strain99", "edge strain, 99th percentile", None, "{:.2%}"),
    ("strain50", "edge strain, median", None, "{:.2%}"),
    ("constraintError", "constraint error", "lower", "{:.3f}"),
    ("transitionsPerMinute", "transitions per minute", None, "{:.1f}"),
    ("coverage", "coverage of the clip", "higher", "{:.1%}"),
    ("overlap", "neighbour overlap", "lower", "{:.2%}"),
    ("repetition", "self-repetition", "lower", "{:.2%}"),
    ("wholeReplays", "whole-instance replays", "lower", "{:.2%}"),
    ("longestStill", "longest still (frames)", "lower", "{:.0f}"),
    ("asSource", "source frames as they are", "higher", "{:.1%}"),
)
PER_INSTANCE = (
    "pops",
    "cracks",
    "constraintError",
    "transitionsPerMinute",
    "overlap",
    "repetition",
    "wholeReplays",
    "asSource",
)
# Over the instances, the largest, not the mean.
LARGEST = ("longestStill", "strain", "strain99", "strain50")


@dataclass
class Played:
    """What one variant plays for one instance: (L, G) 0-based template frames, the pop,
    crack and as-source shares of its points and (L,) each frame's largest edge strain
    (measured as they are made, then dropped), with each group's share of the moving
    vertices (which repetition weighs)."""

    frames: np.ndarray
    weights: np.ndarray
    pops: float
    cracks: float
    as_source: float
    strain: np.ndarray


def transitions_per_minute(frames: np.ndarray, fps: float) -> float:
    """Output frames whose source frame is not the previous one's + 1, per group, averaged
    over the groups, per minute of output. frames: (L,) or (L, G)."""
    frames = np.atleast_2d(np.asarray(frames).T).T
    jumps = (frames[1:] != frames[:-1] + 1).sum(axis=0).mean()
    minutes = frames.shape[0] / fps / 60.0
    return float(jumps / minutes)


def coverage(runs: list[np.ndarray], count: int) -> float:
    """Share of a template's `count` frames that some group of some run plays."""
    played = np.zeros(count, dtype=bool)
    for frames in runs:
        played[np.asarray(frames).ravel()] = True
    return float(played.mean())


def group_constraint_error(
    features: np.ndarray, frames: np.ndarray, constraint: np.ndarray, weights: np.ndarray
) -> float:
    """metrics.constraint_error of each group's frames, weighted by the group's share of
    the moving vertices (as self-repetition is): a corner of a few vertices following the
    constraint cannot make the rest of the mesh look as if it did. Groups alike where
    nothing moves."""
    frames = np.atleast_2d(np.asarray(frames).T).T
    errors = [metrics.constraint_error(features, f, constraint) for f in frames.T]
    shares = weights if weights.sum() > 0 else np.ones(len(errors))
    return float(np.average(errors, weights=shares))


def nearest_duplicates(members: list[Instance]) -> list[np.ndarray]:
    """For each instance, its NEIGHBOURS nearest duplicates (by position at the first frame),
    as indices into members."""
    if len(members) < 2:
        return [np.zeros(0, dtype=np.int64) for _ in members]
    positions = np.stack([inst.translations[0] for inst in members])
    k = min(NEIGHBOURS + 1, len(members))
    _, nearest = cKDTree(positions).query(positions, k=k)
    nearest = np.asarray(nearest).reshape(len(members), k)
    return [row[row != n][: k - 1] for n, row in enumerate(nearest)]


def variant_figures(
    template: Template, members: list[Instance], runs: list[Played], fps: float
) -> tuple[dict, list[dict]]:
    """A variant's figures for one template, and per instance."""
    overlap_frames, repeat_frames = int(OVERLAP_SECONDS * fps), int(REPEAT_SECONDS * fps)
    nearest = nearest_duplicates(members)
    rows = []
    for n, (inst, run) in enumerate(zip(members, runs, strict=True)):
        pairs = [
            metrics.overlap_share(run.frames, runs[m].frames, overlap_frames) for m in nearest[n]
        ]
        rows.append(
            {
                "pops": run.pops,
                "cracks": run.cracks,
                "strain": float(run.strain.max()),
                "strain99": float(np.percentile(run.strain, 99)),
                "strain50": float(np.median(run.strain)),
                "constraintError": group_constraint_error(
                    template.features, run.frames, inst.constraint, run.weights
                ),
                "transitionsPerMinute": transitions_per_minute(run.frames, fps),
                "overlap": float(np.mean(pairs)) if pairs else None,
                "repetition": metrics.vertex_repeat_share(run.frames, run.weights, repeat_frames),
                "wholeReplays": metrics.repeat_share(run.frames, repeat_frames),
                "longestStill": metrics.longest_still(run.frames),
                "asSource": run.as_source,
            }
        )
    figures = mean_rows(rows)
    figures["coverage"] = coverage([run.frames for run in runs], template.frame_count)
    return {key: figures[key] for key, *_ in FIGURES}, rows


def mean_rows(rows: list[dict]) -> dict:
    result = {}
    for key in PER_INSTANCE:
        values = [row[key] for row in rows if row[key] is not None]
        result[key] = float(np.mean(values)) if values else None
    for key in LARGEST:
        result[key] = max((row[key] for row in rows), default=None)
    return result


def overall_figures(parts: list[tuple[int, dict, list[dict]]]) -> dict:
    """Over every instance of every template; coverage over all templates' frames."""
    figures = mean_rows([row for _, _, rows in parts for row in rows])
    total = sum(count for count, _, _ in parts)
    covered = sum(count * part["coverage"] for count, part, _ in parts)
    figures["coverage"] = covered / total if total else None
    return {key: figures[key] for key, *_ in FIGURES}
