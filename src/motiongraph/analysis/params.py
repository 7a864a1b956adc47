"""The analysis's parameters, with the defaults every figure in the README was measured
with. Plain values checked where work starts (as scikit-learn's estimators' are); a caller
who wants other ones passes its own: `analyze(template, AnalysisParams(max_groups=2))`.
They enter the analysis's cache key, so a cached layer is only reused for the same ones.
"""

from __future__ import annotations

from dataclasses import dataclass

from motiongraph.core.params import check_non_negative


@dataclass(frozen=True)
class AnalysisParams:
    # Vertex groups (analysis/segment.py)
    explained_variance: float = 0.9  # ICA components: fewest that explain this share of V^
    max_components: int = 10
    max_groups: int = 3  # automatic groups: the k in [2, max_groups] of best silhouette...
    min_silhouette: float = 0.25  # ...if it reaches this; else the template is one group
    min_group_share: float = 0.05  # smaller groups merge into a neighbour...
    min_group_vertices: int = 4  # ...and so do groups of fewer vertices than this
    smoothing_passes: int = 4  # majority smoothing of the labels over mesh neighbours
    # Transitions (analysis/transitions.py)
    position_weight: float = 1.0  # alpha of the transition cost
    velocity_weight: float = 1.0  # beta
    candidates_per_frame: int = 4  # the cheapest local minima examined, per frame of the clip
    transitions_per_frame: int = 3  # at most this many leave any one frame
    max_half_blend: int = 8  # a blend spans at most 2 * 8 + 1 frames...
    acceleration_budget: float = 1.25  # ...adding at most 1.25x the largest acceleration
    reach_rows: int = 3  # from every this many frames, the cheapest jump...
    reach_span: int = 8  # ...into each stretch this long is tried...
    max_half_reach: int = 16  # ...kept where a blend of up to 2 * 16 + 1 frames...
    reach_budget: float = 1.5  # ...adds at most 1.5x the largest acceleration
    # Graphs (analysis/graph.py)
    relative_threshold: float = 30.0  # accept jumps up to 30x the cost of skipping a frame...
    min_kept_share: float = 0.5  # ...or more, until the pruned graph keeps half the clip

    def __post_init__(self) -> None:
        check_non_negative(self)
