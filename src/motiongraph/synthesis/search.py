"""Best walks on one group's motion graph, for many instances at once (dynamic programming).

A walk plays one template frame per output frame: its edit decision list. It either plays
on (frame f, then f + 1) or takes a transition (after frame s, play t). A transition's
crossfade starts at the frame it jumps to and lasts its blend's frames, over which the walk
plays on (its hold), so that no two crossfades overlap. A walk's cost is the sum of
per-frame costs (constraint error and penalties, given per instance, output frame and
template frame) plus each transition's cost; the search finds the cheapest walk exactly, by
a Viterbi pass over (output frame, template frame) vectorized over instances.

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
    holds: np.ndarray  # (J,) frames crossfaded, and played on, from the target

    @property
    def ends(self) -> np.ndarray:
        """The frame a transition's hold ends on."""
        return self.targets + self.holds - 1

    @property
    def hold(self) -> int:
        """The longest hold: how far one transition's crossfade reaches."""
        return int(self.holds.max(initial=1))


def make_edges(kept: np.ndarray, sources, targets, costs, blends) -> Edges:
    """Edges of a pruned graph from its transitions (after frame s, play t, blended over
    `blends` frames centred on t, as the analysis measures them).

    A crossfade shows, at each of its frames, its target's timeline more than its
    source's from its middle on; the walk records the target's frames throughout. So the
    search takes each transition half a blend early: after s - h it plays t - h, for a blend
    of 2h + 1 frames, which shows the same poses. Transitions whose hold would leave the
    kept frames are dropped, and of two that become the same jump the cheaper is kept."""
    frames = kept.size
    blends = np.asarray(blends, np.int64)
    half = blends // 2
    sources, targets = np.asarray(sources) - half, np.asarray(targets) - half
    holds = 2 * half + 1
    natural = np.full(frames, BLOCKED)
    natural[1:][kept[1:] & kept[:-1]] = 0.0
    ok = (sources >= 0) & (targets >= 0) & (targets + holds <= frames)
    ok[ok] = [bool(kept[t : t + h].all()) for t, h in zip(targets[ok], holds[ok], strict=True)]
    costs = np.asarray(costs, np.float64)
    order = np.lexsort((costs, targets, sources))
    order = order[ok[order]]
    pair = sources[order] * frames + targets[order]
    order = order[np.r_[True, pair[1:] != pair[:-1]]] if order.size else order
    order.sort()
    return Edges(natural, sources[order], targets[order], costs[order], holds[order])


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
    jumps = edges.costs[None, :] if jump_costs is None else jump_costs
    jumps = np.broadcast_to(jumps, (count, edges.sources.size))
    # Transitions sorted by the frame their hold ends on: one segment per arrival frame.
    order = np.argsort(edges.ends, kind="stable")
    sources, targets, ends = edges.sources[order], edges.targets[order], edges.ends[order]
    holds = edges.holds[order]
    costs = np.ascontiguousarray(jumps[:, order])
    starts = np.flatnonzero(np.diff(np.r_[-1, ends]))
    arrival = ends[starts]  # the distinct frames a hold ends on
    segment = np.repeat(np.arange(starts.size), np.diff(np.r_[starts, ends.size]))
    position = np.arange(ends.size)

    # Only the last (longest hold + 1) output frames of values and of diagonal running sums
    # of frame costs (the cost of a hold is one difference of those) are ever looked at
    # again: rings of them, flat per instance so one index reaches (output frame, frame).
    ring = edges.hold + 1
    value = np.empty((count, ring, frames))
    diagonal = np.zeros((count, ring, frames + 1))
    flat_value, flat_diagonal = value.reshape(count, -1), diagonal.reshape(count, -1)
    back = np.full((count, length, frames), -1, dtype=np.int16 if order.size < 32767 else np.int32)
    value[:, 0] = frame_costs[:, 0] + start_costs
    diagonal[:, 0, 1:] = frame_costs[:, 0]
    step = np.full((count, frames), BLOCKED * 2)
    for u in range(1, length):
        now, before = u % ring, (u - 1) % ring
        current, line = value[:, now], diagonal[:, now]
        line[:, 1:] = frame_costs[:, u] + diagonal[:, before, :-1]
        step[:, 1:] = value[:, before, :-1] + edges.natural[1:]
        np.add(step, frame_costs[:, u], out=current)
        if ends.size == 0:
            continue
        depart = (u - holds) % ring  # (J,) the output frame each transition leaves from
        arrive = (
            flat_value[:, depart * frames + sources]
            + costs
            + line[:, ends + 1]
            - flat_diagonal[:, depart * (frames + 1) + targets]
        )  # (N, J)
        if u < ring - 1:  # transitions whose hold is longer than the walk so far
            arrive[:, holds > u] = np.inf
        best = np.minimum.reduceat(arrive, starts, axis=1)  # (N, arrivals)
        first = np.minimum.reduceat(
            np.where(arrive == best[:, segment], position, ends.size), starts, axis=1
        )
        here = current[:, arrival]
        better = best < here
        current[:, arrival] = np.where(better, best, here)
        back[:, u, arrival] = np.where(better, order[first], back[:, u, arrival])
    return _trace(value[:, (length - 1) % ring], back, edges)


def _trace(last: np.ndarray, back: np.ndarray, edges: Edges) -> tuple[np.ndarray, list]:
    """Follow the back pointers from each instance's cheapest last frame (last: (N, F))."""
    count, length, _ = back.shape
    walks = np.zeros((count, length), dtype=np.int64)
    times = np.full(count, length - 1)
    frame = last.argmin(axis=1)
    jump_times: list[list[int]] = [[] for _ in range(count)]
    while (times >= 0).any():
        live = np.flatnonzero(times >= 0)
        u, f = times[live], frame[live]
        pointer = back[live, u, f]
        plain = pointer < 0
        walks[live[plain], u[plain]] = f[plain]
        times[live[plain]] -= 1
        frame[live[plain]] -= 1
        for n, time, j in zip(live[~plain], u[~plain], pointer[~plain], strict=True):
            first = time - edges.holds[j] + 1
            walks[n, first : time + 1] = np.arange(edges.targets[j], edges.ends[j] + 1)
            jump_times[n].append(int(first))
            times[n] = first - 1
            frame[n] = edges.sources[j]
    return walks, [np.array(sorted(t), dtype=np.int64) for t in jump_times]
