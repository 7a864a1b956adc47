"""Per-group motion graphs, pruned so that no walk can dead-end, and the template's motion
graph layer that holds them. Building a graph and walking it are separate steps."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import sparse
from scipy.sparse import csgraph

from motiongraph.analysis.params import AnalysisParams
from motiongraph.analysis.transitions import Candidates


@dataclass(frozen=True)
class GroupGraph:
    """One vertex group's motion graph over the template's frames (0-based indices)."""

    vertices: np.ndarray  # (Vg,) int32 vertex indices of the group
    kept: np.ndarray  # (F,) bool, frames in the strongly connected part
    sources: np.ndarray  # (T,) int32, a jump happens after this frame...
    targets: np.ndarray  # (T,) int32, ...and plays this frame next
    costs: np.ndarray  # (T,) float32, relative cost (1 = skipping one frame)
    blends: np.ndarray  # (T,) int32, frames crossfaded, odd, centred on the jump
    threshold: float  # the largest relative cost accepted
    static: bool = False  # the group does not move: any frame serves

    @property
    def frame_count(self) -> int:
        return int(self.kept.size)

    @property
    def kept_share(self) -> float:
        return float(self.kept.mean())

    @property
    def mean_out_degree(self) -> float:
        """Edges (playing on, or jumping) per kept frame."""
        kept = np.flatnonzero(self.kept)
        if kept.size == 0:
            return 0.0
        natural = int(np.count_nonzero(self.kept[kept[kept + 1 < self.kept.size] + 1]))
        return (natural + self.sources.size) / kept.size

    def successors(self) -> sparse.csr_matrix:
        """(F, F) adjacency of playable edges: natural ones and jumps."""
        return _adjacency(self.frame_count, self.sources, self.targets, self.kept)


@dataclass(frozen=True)
class MotionGraphLayer:
    """A template's analysis: its vertex groups and one motion graph per group."""

    template: str  # prim path
    data_hash: str  # of the template data and settings the analysis depends on
    times: np.ndarray  # (F,) template time codes; graph frame f is times[f]
    labels: np.ndarray  # (V,) int32 group of each vertex
    components: int  # ICA components used
    groups: tuple[GroupGraph, ...]

    @property
    def group_count(self) -> int:
        return len(self.groups)


def _adjacency(frames: int, sources, targets, kept=None) -> sparse.csr_matrix:
    rows = np.concatenate([np.arange(frames - 1), sources])
    cols = np.concatenate([np.arange(1, frames), targets])
    if kept is not None:
        ok = kept[rows] & kept[cols]
        rows, cols = rows[ok], cols[ok]
    return sparse.csr_matrix((np.ones(rows.size), (rows, cols)), shape=(frames, frames))


def _largest_strong_part(frames: int, sources, targets, extra=None) -> np.ndarray:
    if extra is not None:
        sources, targets = np.r_[sources, extra.sources], np.r_[targets, extra.targets]
    count, parts = csgraph.connected_components(
        _adjacency(frames, sources, targets), directed=True, connection="strong"
    )
    sizes = np.bincount(parts, minlength=count)
    if sizes.max() < 2:
        return np.zeros(frames, dtype=bool)
    return parts == np.argmax(sizes)


def build_graph(
    vertices: np.ndarray,
    frames: int,
    candidates: Candidates,
    blends: np.ndarray,
    extra: tuple[Candidates, np.ndarray] | None = None,
    params: AnalysisParams | None = None,
) -> GroupGraph:
    """Accept the cheapest candidates up to the threshold, more if the graph would keep too
    little of the clip, and the `extra` ones whatever they cost (jumps whose blends were
    found smooth), then prune to the largest strongly connected part.

    blends: per candidate, its blend length (and per extra candidate).
    """
    params = params or AnalysisParams()
    if extra is not None and extra[0].costs.size == 0:
        extra = None
    order = np.argsort(candidates.costs, kind="stable")
    candidates = Candidates(
        candidates.sources[order],
        candidates.targets[order],
        candidates.costs[order],
        candidates.natural_cost,
    )
    blends = blends[order]
    limit = params.relative_threshold * candidates.natural_cost
    cheap = int(np.count_nonzero(candidates.costs <= limit))
    count = _smallest_count(frames, candidates, cheap, extra and extra[0], params.min_kept_share)
    sources, targets = candidates.sources[:count], candidates.targets[:count]
    costs, blends = candidates.costs[:count], blends[:count]
    if extra is not None:
        sources, targets = np.r_[sources, extra[0].sources], np.r_[targets, extra[0].targets]
        costs, blends = np.r_[costs, extra[0].costs], np.r_[blends, extra[1]]
    kept = _largest_strong_part(frames, sources, targets)
    inside = kept[sources] & kept[targets]
    sources, targets = sources[inside], targets[inside]
    costs, blends = costs[inside], blends[inside]
    natural = candidates.natural_cost
    threshold = params.relative_threshold
    if count > cheap and natural > 0:  # raised to keep enough of the clip
        threshold = float(candidates.costs[:count].max() / natural)
    return GroupGraph(
        vertices=vertices.astype(np.int32),
        kept=kept,
        sources=sources.astype(np.int32),
        targets=targets.astype(np.int32),
        costs=(costs / natural if natural > 0 else costs).astype(np.float32),
        blends=blends.astype(np.int32),
        threshold=threshold,
    )


def _smallest_count(
    frames: int, candidates: Candidates, cheap: int, extra: Candidates | None, least: float
) -> int:
    """The fewest cheapest candidates (at least `cheap`) whose graph, with the extra ones,
    keeps `least` of the clip.

    Coverage only grows as edges are added, so a binary search finds it."""

    def share(count: int) -> float:
        kept = _largest_strong_part(
            frames, candidates.sources[:count], candidates.targets[:count], extra
        )
        return float(kept.mean())

    total = candidates.costs.size
    if share(cheap) >= least or cheap >= total:
        return cheap
    if share(total) < least:
        return total
    lo, hi = cheap, total  # share(lo) too small, share(hi) enough
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if share(mid) >= least:
            hi = mid
        else:
            lo = mid
    return hi


def static_graph(vertices: np.ndarray, frames: int) -> GroupGraph:
    """A group that does not move: play on, and loop from the last frame to the first."""
    return GroupGraph(
        vertices=vertices.astype(np.int32),
        kept=np.ones(frames, dtype=bool),
        sources=np.array([frames - 1], dtype=np.int32),
        targets=np.array([0], dtype=np.int32),
        costs=np.zeros(1, dtype=np.float32),
        blends=np.ones(1, dtype=np.int32),
        threshold=0.0,
        static=True,
    )
