"""Best walks on one group's motion graph, for many instances at once (dynamic programming).

A walk plays one template frame per output frame: its edit decision list. It either plays
on (frame f, then f + 1) or takes a transition (after frame s, play t). A transition's
crossfade starts at the frame it jumps to and lasts its blend's frames, over which the walk
plays on (its hold), so that no two crossfades overlap. A walk's cost is the sum of
per-frame costs (constraint error and penalties, given per instance, output frame and
template frame) plus each transition's cost; the search finds the cheapest walk exactly, by
a Viterbi pass over (output frame, template frame), compiled (core/kernels.walk_values)
and run instance by instance on all cores; the trace back is numpy.

Repeated subsequence replacement uses the same search: frames outside the window being
replaced are pinned to the current walk by per-frame costs, so the walk re-enters it.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np

from motiongraph.core.kernels import walk_values

BLOCKED = 1e7  # the cost of a frame a walk may not play (finite, so differences stay exact)
TRACE_REACH = 32  # output frames the trace checks for playing on at once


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
    # Transitions sorted by the frame their hold ends on: one segment per arrival frame.
    order = np.argsort(edges.ends, kind="stable")
    sources, targets, ends = edges.sources[order], edges.targets[order], edges.ends[order]
    holds = edges.holds[order]
    costs = np.broadcast_to(jumps, (count, edges.sources.size))[:, order]  # (a copy)
    starts = np.flatnonzero(np.diff(np.r_[-1, ends]))

    # value: the least cost of a walk that plays f at u; diagonal: running sums of frame
    # costs along play-on diagonals (a hold's cost is one difference of two). Both are kept
    # whole, so the trace can tell how each value was reached without back pointers.
    value = np.empty((count, length, frames))
    diagonal = np.zeros((count, length, frames + 1))
    value[:, 0] = frame_costs[:, 0] + start_costs
    diagonal[:, 0, 1:] = frame_costs[:, 0]
    search = _Search(frame_costs, value, diagonal, edges.natural, sources, targets, holds, costs)
    walk_values(
        frame_costs, value, diagonal, edges.natural, sources, targets, holds, costs, 2 * BLOCKED
    )
    if feasible is not None:
        feasible.append(value[:, -1].min(axis=1) < BLOCKED)
    return search.trace(starts, ends)


@dataclass(frozen=True)
class _Search:
    """The arrays of one search, and the two ways a value is reached (the forward pass and
    the trace compute them alike, so a value can be matched exactly)."""

    frame_costs: np.ndarray  # (N, L, F)
    value: np.ndarray  # (N, L, F)
    diagonal: np.ndarray  # (N, L, F + 1)
    natural: np.ndarray  # (F,)
    sources: np.ndarray  # (J,) in arrival order
    targets: np.ndarray
    holds: np.ndarray
    costs: np.ndarray  # (N, J)

    def arrivals(self, u: int, js: np.ndarray | None = None, row: int | None = None):
        """The cost of arriving at u through each transition (or these ones, for one row):
        the value at its source when it departs, its cost and its hold's frame costs.
        (Flat indices: one take per array is faster than indexing two axes.)"""
        count, length, frames = self.value.shape
        every = slice(None) if js is None else js
        holds, sources, targets = self.holds[every], self.sources[every], self.targets[every]
        early = u < holds.max(initial=0)  # some cannot have departed yet
        depart = np.maximum(u - holds, 0) if early else u - holds
        values, sums = self.value.reshape(count, -1), self.diagonal.reshape(count, -1)
        if row is not None:
            values, sums = values[row : row + 1], sums[row : row + 1]
        costs = self.costs[slice(None) if row is None else slice(row, row + 1), every]
        arrive = values.take(depart * frames + sources, axis=1)
        arrive += costs
        arrive += sums.take((u * (frames + 1)) + targets + holds, axis=1)
        arrive -= sums.take(depart * (frames + 1) + targets, axis=1)
        if early:
            arrive[:, holds > u] = np.inf
        return arrive if row is None else arrive[0]

    def trace(self, starts: np.ndarray, ends: np.ndarray) -> tuple[np.ndarray, list]:
        """Walk back from each instance's cheapest last frame: where the value is what
        playing on gives, the walk played on (checked TRACE_REACH frames at a time);
        elsewhere it is the first transition into that frame whose arrival gives it."""
        count, length, _ = self.value.shape
        bounds = np.r_[starts, ends.size]
        segment = {int(ends[i]): np.arange(i, j) for i, j in itertools.pairwise(bounds)}
        walks = np.zeros((count, length), dtype=np.int64)
        jump_times: list[list[int]] = [[] for _ in range(count)]
        times = np.full(count, length - 1)  # the output frame each trace is at...
        frame = self.value[:, -1].argmin(axis=1)  # ...and the template frame played there
        back = np.arange(TRACE_REACH)
        while (times >= 0).any():
            live = np.flatnonzero(times >= 0)
            u, f = times[live, None] - back, frame[live, None] - back  # (n, reach)
            us, fs, rows = np.maximum(u, 1), np.maximum(f, 1), live[:, None]
            played = (self.value[rows, us - 1, fs - 1] + self.natural[fs]) + self.frame_costs[
                rows, us, fs
            ]
            plain = (u > 0) & (f > 0) & (played == self.value[rows, us, fs])
            run = np.where(plain.all(axis=1), TRACE_REACH, plain.argmin(axis=1))
            took = back[None] < run[:, None]
            walks[np.broadcast_to(rows, u.shape)[took], u[took]] = f[took]
            times[live] -= run
            frame[live] -= run
            for n in live[run == 0]:  # not reached by playing on: a start or a transition
                time, end = int(times[n]), int(frame[n])
                walks[n, time] = end
                times[n] = time - 1
                if time == 0:
                    continue
                js = segment.get(end, np.zeros(0, dtype=np.int64))
                match = np.flatnonzero(self.arrivals(time, js, int(n)) == self.value[n, time, end])
                if match.size == 0:  # no walk gets here (a window that cannot rejoin its
                    frame[n] = max(end - 1, 0)  # pinned frames): any frames do; it is dropped
                    continue
                j = js[match[0]]
                first = time - int(self.holds[j]) + 1
                walks[n, first : time + 1] = np.arange(self.targets[j], end + 1)
                jump_times[n].append(first)
                times[n] = first - 1
                frame[n] = self.sources[j]
        return walks, [np.array(sorted(t), dtype=np.int64) for t in jump_times]
