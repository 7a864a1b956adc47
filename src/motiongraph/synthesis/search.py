"""Best walks on one group's motion graph, for many instances at once (dynamic programming).

A walk plays one template frame per output frame: its edit decision list. It either plays
on (frame f, then f + 1) or takes a transition (after frame s, play t). A transition's
crossfade starts at the frame it jumps to and lasts its blend's frames, over which the walk
plays on (its hold), so that no two crossfades overlap. A walk's cost is the sum of
per-frame costs (constraint error and penalties, given per instance, output frame and
template frame) plus each transition's cost; the search finds the cheapest walk exactly, by
a Viterbi pass over (output frame, template frame), compiled (core/kernels.walk_values)
and run instance by instance on all cores, which records how it reached each value for
the trace back.

Repeated subsequence replacement uses the same search: frames outside the window being
replaced are pinned to the current walk by per-frame costs, so the walk re-enters it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from motiongraph.core.kernels import trace_walks, walk_values

BLOCKED = 1e7  # the cost of a frame a walk may not play (finite, so differences stay exact)


@dataclass(frozen=True)
class Edges:
    """The playable part of a group's graph, as the search needs it."""

    natural: np.ndarray  # (F,) cost of reaching frame f by playing on from f - 1 (0 or BLOCKED)
    sources: np.ndarray  # (J,) transitions: after this frame...
    targets: np.ndarray  # (J,) ...play this one
    costs: np.ndarray  # (J,) transition cost
    holds: np.ndarray  # (J,) frames played on from the target before the next jump
    blends: np.ndarray  # (J,) frames crossfaded from the target on (at most the hold)
    playable: np.ndarray  # (F,) bool: frames from which a walk can go on for ever

    @property
    def ends(self) -> np.ndarray:
        """The frame a transition's hold ends on."""
        return self.targets + self.holds - 1

    @property
    def hold(self) -> int:
        """The longest hold: how far one transition constrains the walk after it."""
        return int(self.holds.max(initial=1))

    @property
    def blend(self) -> int:
        """The longest blend: how far one transition's crossfade reaches."""
        return int(self.blends.max(initial=1))


def make_edges(kept: np.ndarray, sources, targets, costs, blends, min_hold: int = 1) -> Edges:
    """Edges of a pruned graph from its transitions (after frame s, play t, blended over
    `blends` frames centred on t, as the analysis measures them).

    A crossfade shows, at each of its frames, its target's timeline more than its
    source's from its middle on; the walk records the target's frames throughout. So the
    search takes each transition half a blend early: after s - h it plays t - h, for a blend
    of 2h + 1 frames, which shows the same poses. After a jump the walk plays on for its
    blend and at least `min_hold` frames (so it makes at most one transition per min_hold
    frames). Transitions whose hold would leave the kept frames are dropped, then the frames
    from which no walk goes on for ever (holds can cut a kept frame's every way out), and of
    two transitions that become the same jump the cheaper is kept."""
    frames = kept.size
    blends = np.asarray(blends, np.int64)
    half = blends // 2
    sources, targets = np.asarray(sources) - half, np.asarray(targets) - half
    blends = 2 * half + 1
    holds = np.maximum(blends, min_hold)
    ok = (sources >= 0) & (targets >= 0) & (targets + holds <= frames)
    sources, targets, holds = sources[ok], targets[ok], holds[ok]
    blends, costs = blends[ok], np.asarray(costs)[ok]
    playable, ok = _playable(kept, sources, targets, holds)
    natural = np.full(frames, BLOCKED)
    natural[1:][playable[1:] & playable[:-1]] = 0.0
    costs = np.asarray(costs, np.float64)
    order = np.lexsort((costs, targets, sources))
    order = order[ok[order]]
    pair = sources[order] * frames + targets[order]
    order = order[np.r_[True, pair[1:] != pair[:-1]]] if order.size else order
    order.sort()
    return Edges(
        natural,
        sources[order],
        targets[order],
        costs[order],
        holds[order],
        blends[order],
        playable,
    )


def _playable(kept: np.ndarray, sources, targets, holds) -> tuple[np.ndarray, np.ndarray]:
    """The kept frames from which a walk can go on for ever (by playing on to a playable
    frame, or by a transition whose whole hold is playable), and which transitions lead
    there: removed until none is left to remove."""
    frames = kept.size
    playable = kept.copy()
    while True:
        # Prefix sums tell whether a hold [t, t + h) is playable throughout.
        sums = np.r_[0, np.cumsum(playable)]
        ok = playable[sources] & (sums[targets + holds] - sums[targets] == holds)
        way_out = np.zeros(frames, dtype=bool)
        way_out[:-1] = playable[1:]
        way_out[sources[ok]] = True
        alive = playable & way_out
        if np.array_equal(alive, playable):
            return playable, ok
        playable = alive


def best_walks(
    frame_costs: np.ndarray,
    edges: Edges,
    start_costs: np.ndarray,
    jump_costs: np.ndarray | None = None,
    feasible: list | None = None,
) -> tuple[np.ndarray, list[np.ndarray]]:
    """The cheapest walk of each instance.

    frame_costs: (N, L, F) cost of playing template frame f at output frame u.
    start_costs: (N, F) extra cost of starting on frame f (BLOCKED where not allowed).
    jump_costs: (N, J) per-instance transition costs (default: edges.costs).
    Returns the walks (N, L) of template frames and, per instance, the output frames at
    which a transition's target is played (its jump times). feasible, if given, receives
    (N,) whether each walk plays only allowed frames (costs below BLOCKED).
    """
    count, length, frames = frame_costs.shape
    jumps = edges.costs[None, :] if jump_costs is None else jump_costs
    # Transitions sorted by the frame their hold ends on.
    order = np.argsort(edges.ends, kind="stable")
    sources, targets = edges.sources[order], edges.targets[order]
    holds = edges.holds[order]
    # (A C-ordered copy: the gather's own layout varies, and each layout compiles anew.)
    costs = np.ascontiguousarray(np.broadcast_to(jumps, (count, edges.sources.size))[:, order])

    # value: the least cost of a walk that plays f at u; diagonal: running sums of frame
    # costs along play-on diagonals (a hold's cost is one difference of two); reached: the
    # way each value was reached, which the trace follows back.
    value = np.empty((count, length, frames))
    diagonal = np.zeros((count, length, frames + 1))
    reached = np.empty((count, length, frames), dtype=np.int32)
    value[:, 0] = frame_costs[:, 0] + start_costs
    diagonal[:, 0, 1:] = frame_costs[:, 0]
    walk_values(
        frame_costs,
        value,
        diagonal,
        reached,
        edges.natural,
        sources,
        targets,
        holds,
        costs,
        2 * BLOCKED,
    )
    if feasible is not None:
        feasible.append(value[:, -1].min(axis=1) < BLOCKED)
    walks = np.zeros((count, length), dtype=np.int64)
    jumped = np.zeros((count, length), dtype=bool)
    trace_walks(reached, value[:, -1].argmin(axis=1), sources, targets, holds, walks, jumped)
    return walks, [np.flatnonzero(row) for row in jumped]
