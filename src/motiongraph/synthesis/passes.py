"""The passes that solve and re-solve one group's walks for all a template's instances: the
first pass over a receding horizon, re-solving an edit's frames, and the global pass by
subsequence replacement (windows of a walk re-solved with the rest of it pinned)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from motiongraph.core.metrics import NEAR_FRAMES, long_runs, repeated_mask
from motiongraph.synthesis.costs import (
    MEMORY_ELEMENTS,
    FrameCosts,
    aligned_plays,
    plays_outside,
)
from motiongraph.synthesis.masks import dilate, free_frames, row_mean, stretches, windows
from motiongraph.synthesis.neighbours import colour_classes, neighbour_penalty
from motiongraph.synthesis.plans import UNSOLVED, Settings
from motiongraph.synthesis.search import BLOCKED, Edges, best_walks


@dataclass(frozen=True)
class Problem:
    """What re-solving a window of one group's walks needs, for all its instances."""

    costs: FrameCosts
    edges: Edges
    jump_costs: np.ndarray  # (N, J)
    neighbours: np.ndarray  # (N, K)
    settings: Settings
    open_starts: np.ndarray  # (N, F) the frames a walk may start on
    free: np.ndarray  # (N, L) the frames a walk may change
    repeat: float  # the cost of replaying a frame, per output frame


def first_pass(walks, jumps, members, problem: Problem, starts: np.ndarray) -> None:
    """Walks for these unsolved instances, by a search over a receding horizon: each
    horizon_seconds window is solved from where the walk so far ends (its last hold
    pinned), against everything the walk already played (replaying a frame costs
    repeat_penalty, so no stretch is played twice where a fresh one serves), and its first
    half is kept. Looking a whole window ahead lets a walk set out for frames it needs."""
    edges, fps = problem.edges, problem.settings.fps
    length = walks.shape[1]
    window = max(int(problem.settings.params.horizon_seconds * fps), 2 * edges.hold + 2)
    step = window // 2
    stuck = []  # walks a window could not continue (its holds would run past the end)
    for a in range(0, length, step):
        b = min(length, a + window)
        keep = length if b == length else a + step
        stuck += list(horizon(walks, jumps, members, problem, starts, a, b, keep))
        members = np.setdiff1d(members, stuck)
        if keep == length:
            break
    # Those are solved over the whole output at once, as a search that sees the end does.
    if stuck:
        stuck = np.array(sorted(stuck))
        walks[stuck] = UNSOLVED
        for n in stuck:
            jumps[n] = np.zeros(0, dtype=np.int64)
        horizon(walks, jumps, stuck, problem, problem.open_starts, 0, length, length, True)


def horizon(walks, jumps, members, problem: Problem, starts, a: int, b: int, keep: int, last=False):
    """Solve output frames [a, b) of these walks from where they are (the hold before a
    pinned) and keep [a, keep); returns the instances no walk could continue (unless this
    is the last try, whose walks are kept whatever they are: check_plans judges them)."""
    edges, frames = problem.edges, problem.costs.features.shape[0]
    lo = max(0, a - edges.hold)
    pieces = max(1, members.size * (b - lo) * frames // MEMORY_ELEMENTS + 1)
    stuck = []
    for chunk in np.array_split(members, pieces):
        if chunk.size == 0:
            continue
        costs = problem.costs(chunk, lo, b)
        costs += _neighbour_penalty(walks, chunk, problem, lo, b)
        if a == 0:
            first = starts[chunk]
        else:
            costs += problem.repeat * plays_outside(walks[chunk], lo, b, frames, 0)
            pin(costs, walks[chunk, lo:a])
            first = np.full((chunk.size, frames), BLOCKED)
            first[np.arange(chunk.size), walks[chunk, lo]] = 0.0
        feasible: list = []
        new, new_jumps = best_walks(costs, edges, first, problem.jump_costs[chunk], feasible)
        for i, n in enumerate(chunk):
            if not feasible[0][i] and not last:
                stuck.append(int(n))  # (then solved over the whole output, from any start)
                continue
            walks[n, a:keep] = new[i, a - lo : keep - lo]
            times = new_jumps[i] + lo
            jumps[n] = np.r_[jumps[n], times[(times >= a) & (times < keep)]]
    return stuck


def pin(costs: np.ndarray, played: np.ndarray) -> None:
    """Make costs (C, W, F) allow only the frames `played` (C, P) on their first P frames."""
    rows, times = np.indices(played.shape)
    own = costs[rows, times, played]
    costs[:, : played.shape[1]] += BLOCKED
    costs[rows, times, played] = own


def resolve_edits(walks, jumps, problem: Problem, changed, active, best, edited) -> None:
    """Re-solve each edited walk over each stretch of its free frames. Where it cannot
    close half the gap from its earlier walk to the best frames for its changed constraint
    (its graph needs a longer run-up to get there), the margin is widened. (A later group
    follows its border with the earlier ones more than the constraint.)"""
    costs, free, neighbours = problem.costs, problem.free, problem.neighbours
    params = problem.settings.params
    before = costs.distance_played(walks)
    judged = changed & (walks >= 0)  # frames past an earlier end have nothing to compare
    retry, margin = edited.copy(), edit_margin(problem.settings)
    for widened in range(params.widenings + 1):
        for lo, hi, members in stretches(free, retry):
            for part in colour_classes(neighbours, members):
                replace_window(walks, jumps, part, lo, hi, problem)
        retry &= (not costs.coupled) & (
            row_mean(costs.distance_played(walks), judged)
            > row_mean(best + 0.5 * (before - best), judged) + 1e-3 * costs.unit
        )
        if widened == params.widenings or not retry.any():
            break
        margin *= params.widening
        active[retry] = dilate(changed[retry], margin)
        free[retry] = free_frames(active[retry], problem.edges.blend)


def global_pass(walks, jumps, problem: Problem) -> None:
    """Re-solve the windows where an instance plays what a neighbour plays for more than
    overlap_seconds, or replays a repeat_seconds stretch. (The first pass already avoids
    what neighbours solved before play, so one pass is enough: a second moved no figure
    past its bar and cost as much again.) Only free frames count and change. Then re-solve
    each replay left in a window of its own, with repeats dearer, breaking_rounds times,
    and run_rounds more against every frame of the long runs it replays."""
    settings, free, neighbours = problem.settings, problem.free, problem.neighbours
    params = settings.params
    window = max(int(params.window_seconds * settings.fps), 2 * problem.edges.hold + 1)
    overlap = int(params.overlap_seconds * settings.fps)
    stretch = int(params.repeat_seconds * settings.fps)
    conflicts = replayed(walks, stretch, problem.repeat)
    if neighbours.shape[1]:
        same = np.abs(walks[:, None, :] - walks[neighbours]) <= NEAR_FRAMES  # (N, K, L)
        conflicts |= long_runs(same, overlap).any(axis=1)
    conflicts &= free
    for lo, hi, clo, chi in windows(free.any(axis=0), window):
        moving = np.flatnonzero(conflicts[:, clo:chi].any(axis=1))
        for members in colour_classes(neighbours, moving):
            replace_window(walks, jumps, members, lo, hi, problem)
    for r in range(params.breaking_rounds + params.run_rounds):
        repeats = replayed(walks, stretch, problem.repeat) & free
        whole_runs = r >= params.breaking_rounds
        for lo, hi, members in stretches(repeats, repeats.any(axis=1)):
            for part in colour_classes(neighbours, members):
                replace_window(
                    walks, jumps, part, lo, hi, problem, params.repeat_breaking, whole_runs
                )


def replace_window(
    walks,
    jumps,
    members,
    lo,
    hi,
    problem: Problem,
    repeat_weight: float = 1.0,
    whole_runs: bool = False,
) -> None:
    """Re-solve output frames [lo, hi) of these instances with the rest of their walks
    pinned (and, inside the window, the frames that are not free), against what their
    neighbours play and the replays their own walks make now (each frame that keeps one in
    step costs repeat_weight x the group's repeat cost: aligned_plays). A window at the
    start of the output may also move the walk's first frame, within open_starts.

    A hold before the window keeps new transitions clear of the blends of old ones; two
    holds after it let the new walk rejoin through an old transition there, and the search
    ends past any old transition's hold it would cut (a walk can only be seen to arrive
    through a transition where its hold ends)."""
    edges = problem.edges
    length = walks.shape[1]
    # Only the free frames in the window change: search from the first to the last of them.
    free = np.flatnonzero(problem.free[members, lo:hi].any(axis=0))
    if free.size == 0:
        return
    lo, hi = lo + int(free[0]), lo + int(free[-1]) + 1
    a = max(0, lo - edges.hold)
    b = search_end(jumps, members, hi + 2 * edges.hold, edges.hold, length)
    frames = problem.costs.features.shape[0]
    pieces = max(1, members.size * (b - a) * frames // MEMORY_ELEMENTS + 1)
    inside = np.zeros(b - a, dtype=bool)
    inside[lo - a : hi - a] = True
    for chunk in np.array_split(members, pieces):
        if chunk.size == 0:
            continue
        costs = problem.costs(chunk, a, b)
        costs += _neighbour_penalty(walks, chunk, problem, a, b)
        stretch = int(problem.settings.params.repeat_seconds * problem.settings.fps)
        weight = repeat_weight * problem.repeat
        costs += weight * aligned_plays(walks[chunk], a, b, frames, stretch, whole_runs)
        # Pin the walk where it may not change: only its own frame is playable there.
        # (A frame not solved yet, past an earlier output's end, is free wherever it is.)
        pinned = ~(inside[None] & problem.free[chunk, a:b]) & (walks[chunk, a:b] >= 0)
        rows, times = np.nonzero(pinned)
        played = walks[chunk][rows, times + a]
        own = costs[rows, times, played]
        costs[rows, times] += BLOCKED
        costs[rows, times, played] = own
        if a == 0:  # a window at the start may choose another start too
            starts = problem.open_starts[chunk]
        else:
            starts = np.full((chunk.size, frames), BLOCKED)
            starts[np.arange(chunk.size), walks[chunk, a]] = 0.0
        feasible: list = []
        new, new_jumps = best_walks(costs, edges, starts, problem.jump_costs[chunk], feasible)
        for i, n in enumerate(chunk):
            if not feasible[0][i] or (new[i, pinned[i]] != walks[n, a:b][pinned[i]]).any():
                continue  # no walk fits, or none rejoins the pinned walk: keep the old one
            walks[n, a:b] = new[i]
            kept = jumps[n][(jumps[n] <= a) | (jumps[n] >= b)]  # (no new one at a)
            jumps[n] = np.sort(np.r_[kept, new_jumps[i] + a])


def search_end(jumps, members, b: int, hold: int, length: int) -> int:
    """b, or later: past the holds (at most `hold` frames from their jump) of the old
    transitions of these instances that run across b. (One look: a hold that runs across
    the new end keeps that instance's old walk, as any window it cannot rejoin does.)"""
    across = np.concatenate([jumps[n][(jumps[n] > b - hold) & (jumps[n] < b)] for n in members])
    return min(length, int(across.max()) + hold if across.size else b)


def replayed(walks: np.ndarray, stretch: int, weight: float) -> np.ndarray:
    """(N, L) the frames where a walk replays a stretch of its own (none where replaying
    costs nothing: nothing to re-solve)."""
    if weight == 0:
        return np.zeros(walks.shape, dtype=bool)
    return np.stack([repeated_mask(walk, stretch) for walk in walks])


def edit_margin(settings: Settings) -> int:
    """Output frames an edit re-solves beyond each end of a change, at the least."""
    return max(1, int(round(settings.params.margin_seconds * settings.fps)))


def _neighbour_penalty(walks, chunk, problem: Problem, a: int, b: int) -> np.ndarray:
    cost = problem.settings.params.neighbour_penalty
    frames = problem.costs.features.shape[0]
    return neighbour_penalty(walks, problem.neighbours[chunk], cost, a, b, frames)
