"""Best walks on one group's motion graph, for many instances at once (dynamic programming).

A walk plays one template frame per output frame. It either plays on (frame f, then f + 1)
or takes a transition (after frame s, play t). After a transition it plays on for `hold`
frames, so that no two transitions' blends overlap. A walk's cost is the sum of per-frame
costs (constraint error and penalties, given per instance, output frame and template frame)
plus each transition's cost; the search finds the cheapest walk exactly, by a Viterbi pass
over (output frame, template frame) vectorized over instances.

Repeated subsequence replacement uses the same search: frames outside the window being
replaced are pinned to the current walk by per-frame costs, so the walk re-enters it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

BLOCKED = 1e7  # the cost of a frame a walk may not play (finite, so differences stay exact)


@dataclass(frozen=True)
class Edges:
    """The playable part of a group's graph, as the search needs it."""

    natural: np.ndarray  # (F,) cost of reaching frame f by playing on from f - 1 (0 or BLOCKED)
    sources: np.ndarray  # (J,) transitions: after this frame...
    targets: np.ndarray  # (J,) ...play this one
    costs: np.ndarray  # (J,) transition cost
    hold: int  # frames played on after each transition

    @property
    def ends(self) -> np.ndarray:
        """The frame a transition's hold ends on."""
        return self.targets + self.hold - 1


def make_edges(kept: np.ndarray, sources, targets, costs, blends) -> Edges:
    """Edges of a pruned graph; transitions whose hold would leave the graph are dropped."""
    frames = kept.size
    half = int(np.max(blends, initial=1)) // 2
    hold = 2 * half + 1
    natural = np.full(frames, BLOCKED)
    natural[1:][kept[1:] & kept[:-1]] = 0.0
    ok = targets + hold <= frames
    ok[ok] = [bool(kept[t : t + hold].all()) for t in targets[ok]]
    return Edges(natural, sources[ok], targets[ok], np.asarray(costs, np.float64)[ok], hold)


def best_walks(
    frame_costs: np.ndarray,
    edges: Edges,
    start_costs: np.ndarray,
    jump_costs: np.ndarray | None = None,
) -> tuple[np.ndarray, list[np.ndarray]]:
    """The cheapest walk of each instance.

    frame_costs: (N, L, F) cost of playing template frame f at output frame u.
    start_costs: (N, F) extra cost of starting on frame f (BLOCKED where not allowed).
    jump_costs: (N, J) per-instance transition costs (default: edges.costs).
    Returns the walks (N, L) of template frames and, per instance, the output frames at
    which a transition's target is played (its jump times).
    """
    count, length, frames = frame_costs.shape
    hold = edges.hold
    jumps = edges.costs[None, :] if jump_costs is None else jump_costs
    jumps = np.broadcast_to(jumps, (count, edges.sources.size))
    # Transitions sorted by the frame their hold ends on: one segment per arrival frame.
    order = np.argsort(edges.ends, kind="stable")
    sources, targets, ends = edges.sources[order], edges.targets[order], edges.ends[order]
    costs = np.ascontiguousarray(jumps[:, order])
    starts = np.flatnonzero(np.diff(np.r_[-1, ends]))
    arrival = ends[starts]  # the distinct frames a hold ends on
    segment = np.repeat(np.arange(starts.size), np.diff(np.r_[starts, ends.size]))
    position = np.arange(ends.size)

    # Only the last hold + 1 output frames of values and of diagonal running sums of frame
    # costs (the cost of a hold is one difference of those) are ever looked at again.
    ring = hold + 1
    value = np.empty((ring, count, frames))
    diagonal = np.zeros((ring, count, frames + 1))
    back = np.full((count, length, frames), -1, dtype=np.int16 if order.size < 32767 else np.int32)
    value[0] = frame_costs[:, 0] + start_costs
    diagonal[0, :, 1:] = frame_costs[:, 0]
    step = np.full((count, frames), BLOCKED * 2)
    for u in range(1, length):
        now, before = u % ring, (u - 1) % ring
        diagonal[now, :, 1:] = frame_costs[:, u] + diagonal[before, :, :-1]
        step[:, 1:] = value[before, :, :-1] + edges.natural[1:]
        value[now] = step + frame_costs[:, u]
        if u < hold or ends.size == 0:
            continue
        depart = (u - hold) % ring
        arrive = (
            value[depart][:, sources]
            + costs
            + diagonal[now][:, ends + 1]
            - diagonal[depart][:, targets]
        )  # (N, J)
        best = np.minimum.reduceat(arrive, starts, axis=1)  # (N, arrivals)
        first = np.minimum.reduceat(
            np.where(arrive == best[:, segment], position, ends.size), starts, axis=1
        )
        current = value[now][:, arrival]
        better = best < current
        value[now][:, arrival] = np.where(better, best, current)
        back[:, u, arrival] = np.where(better, order[first], back[:, u, arrival])
    return _trace(value[(length - 1) % ring], back, edges)


def _trace(last: np.ndarray, back: np.ndarray, edges: Edges) -> tuple[np.ndarray, list]:
    """Follow the back pointers from each instance's cheapest last frame (last: (N, F))."""
    count, length, _ = back.shape
    hold = edges.hold
    walks = np.zeros((count, length), dtype=np.int64)
    times = np.full(count, length - 1)
    frame = last.argmin(axis=1)
    jump_times: list[list[int]] = [[] for _ in range(count)]
    offsets = np.arange(hold)
    while (times >= 0).any():
        live = np.flatnonzero(times >= 0)
        u, f = times[live], frame[live]
        pointer = back[live, u, f]
        plain = pointer < 0
        walks[live[plain], u[plain]] = f[plain]
        times[live[plain]] -= 1
        frame[live[plain]] -= 1
        jumped = np.flatnonzero(~plain)
        if jumped.size:
            n, j = live[jumped], pointer[jumped]
            first = u[jumped] - hold + 1
            walks[n[:, None], first[:, None] + offsets] = edges.targets[j][:, None] + offsets
            for instance, time in zip(n, first, strict=True):
                jump_times[instance].append(int(time))
            times[n] = first - 1
            frame[n] = edges.sources[j]
    return walks, [np.array(sorted(t), dtype=np.int64) for t in jump_times]
