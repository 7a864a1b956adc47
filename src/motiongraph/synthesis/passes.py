"""The passes that solve and re-solve one group's walks for all a template's instances: the
first pass over a receding horizon, re-solving an edit's frames, and the global pass by
subsequence replacement (windows of a walk re-solved with the rest of it pinned)."""

from __future__ import annotations

import dataclasses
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
from motiongraph.synthesis.plans import UNSOLVED, GroupPlan, Settings
from motiongraph.synthesis.search import BLOCKED, Edges, best_walks


@dataclass(frozen=True)
class Walks:
    """Every instance's walk on one group's graph, while it is planned. Read-only: a pass
    returns new walks, so what it changes shows in its signature."""

    frames: np.ndarray  # (N, L) the template frame each plays (UNSOLVED: not solved yet)
    jumps: tuple[np.ndarray, ...]  # (N,) the output frames where a transition's target plays

    def __post_init__(self) -> None:
        self.frames.flags.writeable = False

    @staticmethod
    def of(earlier: list[GroupPlan | None], length: int) -> Walks:
        """The earlier plans' walks (UNSOLVED, with no jumps, where there is none)."""
        frames = np.full((len(earlier), length), UNSOLVED, dtype=np.int64)
        jumps = [np.zeros(0, dtype=np.int64)] * len(earlier)
        for n, plan in enumerate(earlier):
            if plan is not None:
                frames[n], jumps[n] = plan.frames, plan.jumps
        return Walks(frames, tuple(jumps))

    def replace(self, rows, frames: np.ndarray | int, jumps: list[np.ndarray]) -> Walks:
        """These walks with instances `rows` (R,) playing `frames` (R, L), or one frame
        throughout, with `jumps`."""
        if len(rows) == 0:
            return self
        new = self.frames.copy()
        new[rows] = frames
        listed = list(self.jumps)
        for n, times in zip(rows, jumps, strict=True):
            listed[n] = times
        return Walks(new, tuple(listed))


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


def first_pass(walks: Walks, members, problem: Problem, starts: np.ndarray) -> Walks:
    """Walks for these unsolved instances, by a search over a receding horizon: each
    horizon_seconds window is solved from where the walk so far ends (its last hold
    pinned), against everything the walk already played (replaying a frame costs
    repeat_penalty, so no stretch is played twice where a fresh one serves), and its first
    half is kept. Looking a whole window ahead lets a walk set out for frames it needs."""
    edges, fps = problem.edges, problem.settings.time_codes_per_second
    length = walks.frames.shape[1]
    window = max(int(problem.settings.params.horizon_seconds * fps), 2 * edges.hold + 2)
    step = window // 2
    stuck = []  # walks a window could not continue (its holds would run past the end)
    for a in range(0, length, step):
        b = min(length, a + window)
        keep = length if b == length else a + step
        walks, more = horizon(walks, members, problem, starts, a, b, keep)
        stuck += more
        members = np.setdiff1d(members, stuck)
        if keep == length:
            break
    # Those are solved over the whole output at once, as a search that sees the end does.
    if not stuck:
        return walks
    stuck = np.array(sorted(stuck))
    empty = [np.zeros(0, dtype=np.int64)] * stuck.size
    walks = walks.replace(stuck, UNSOLVED, empty)
    return horizon(walks, stuck, problem, problem.open_starts, 0, length, length, True)[0]


def horizon(
    walks: Walks, members, problem: Problem, starts, a: int, b: int, keep: int, last=False
) -> tuple[Walks, list[int]]:
    """Solve output frames [a, b) of these walks from where they are (the hold before a
    pinned) and keep [a, keep); with the walks, the instances no walk could continue
    (unless this is the last try, whose walks are kept whatever they are: check_plans
    judges them)."""
    edges, frames = problem.edges, problem.costs.features.shape[0]
    lo = max(0, a - edges.hold)
    stuck = []
    for chunk in _batches(members, b - lo, frames):
        played = walks.frames[chunk]
        costs = _window_costs(walks, chunk, problem, lo, b)
        if a == 0:
            first = starts[chunk]
        else:
            costs += problem.repeat * plays_outside(played, lo, b, frames, 0)
            pin(costs, played[:, lo:a])
            first = np.full((chunk.size, frames), BLOCKED)
            first[np.arange(chunk.size), played[:, lo]] = 0.0
        feasible: list = []
        new, new_jumps = best_walks(costs, edges, first, problem.jump_costs[chunk], feasible)
        solved = feasible[0] | last
        stuck += [int(n) for n in chunk[~solved]]  # (then solved over the whole output)
        played[:, a:keep] = new[:, a - lo : keep - lo]
        times = [new_jumps[i] + lo for i in range(chunk.size)]
        jumps = [
            np.r_[walks.jumps[n], t[(t >= a) & (t < keep)]]
            for n, t in zip(chunk, times, strict=True)
        ]
        walks = walks.replace(chunk[solved], played[solved], list_of(jumps, solved))
    return walks, stuck


def pin(costs: np.ndarray, played: np.ndarray) -> None:
    """Make costs (C, W, F) allow only the frames `played` (C, P) on their first P frames."""
    pin_where(costs, np.ones(played.shape, bool), played)


def pin_where(costs: np.ndarray, pinned: np.ndarray, played: np.ndarray) -> None:
    """Make costs (C, W, F) allow only the frame `played` (C, P) where `pinned` (C, P)."""
    rows, times = np.nonzero(pinned)
    chosen = played[rows, times]
    own = costs[rows, times, chosen]
    costs[rows, times] += BLOCKED
    costs[rows, times, chosen] = own


def resolve_edits(
    walks: Walks, problem: Problem, changed, within, active, best, edited
) -> tuple[Walks, np.ndarray]:
    """Re-solve each edited walk over each stretch of its free frames. Where it cannot
    close half the gap from its earlier walk to the best frames for its changed constraint
    (its graph needs a longer run-up to get there), the margin is widened, never past the
    frames `within` (N, L): with the walks, the active frames (N, L), widened there. (A
    later group follows its border with the earlier ones more than the constraint.)"""
    costs, neighbours = problem.costs, problem.neighbours
    params = problem.settings.params
    before = costs.distance_played(walks.frames)
    judged = changed & (walks.frames >= 0)  # frames past an earlier end: nothing to compare
    retry, margin = edited.copy(), edit_margin(problem.settings)
    for widened in range(params.widenings + 1):
        for lo, hi, members in stretches(problem.free, retry):
            for part in colour_classes(neighbours, members):
                walks = replace_window(walks, part, lo, hi, problem)
        retry &= (not costs.coupled) & (
            row_mean(costs.distance_played(walks.frames), judged)
            > row_mean(best + 0.5 * (before - best), judged) + 1e-3 * costs.unit
        )
        if widened == params.widenings or not retry.any():
            break
        margin *= params.widening
        active = np.where(retry[:, None], dilate(changed, margin) & within, active)
        problem = dataclasses.replace(problem, free=free_frames(active, problem.edges.blend))
    return walks, active


def global_pass(walks: Walks, problem: Problem) -> Walks:
    """Re-solve the windows where an instance plays what a neighbour plays for more than
    overlap_seconds, or replays a repeat_seconds stretch. (The first pass already avoids
    what neighbours solved before play, so one pass is enough: a second moved no figure
    past its bar and cost as much again.) Only free frames count and change. Then re-solve
    each replay left in a window of its own, with repeats dearer, breaking_rounds times,
    and run_rounds more against every frame of the long runs it replays."""
    settings, free, neighbours = problem.settings, problem.free, problem.neighbours
    params = settings.params
    window = max(
        int(params.window_seconds * settings.time_codes_per_second), 2 * problem.edges.hold + 1
    )
    overlap = int(params.overlap_seconds * settings.time_codes_per_second)
    stretch = int(params.repeat_seconds * settings.time_codes_per_second)
    conflicts = replayed(walks.frames, stretch, problem.repeat)
    if neighbours.shape[1]:
        played = walks.frames
        same = np.abs(played[:, None, :] - played[neighbours]) <= NEAR_FRAMES  # (N, K, L)
        conflicts |= long_runs(same, overlap).any(axis=1)
    conflicts &= free
    for lo, hi, clo, chi in windows(np.any(free, axis=0), window):
        moving = np.flatnonzero(conflicts[:, clo:chi].any(axis=1))
        for members in colour_classes(neighbours, moving):
            walks = replace_window(walks, members, lo, hi, problem)
    for r in range(params.breaking_rounds + params.run_rounds):
        repeats = replayed(walks.frames, stretch, problem.repeat) & free
        whole_runs = r >= params.breaking_rounds
        for lo, hi, members in stretches(repeats, np.any(repeats, axis=1)):
            for part in colour_classes(neighbours, members):
                walks = replace_window(
                    walks, part, lo, hi, problem, params.repeat_breaking, whole_runs
                )
    return walks


def replace_window(
    walks: Walks,
    members,
    lo,
    hi,
    problem: Problem,
    repeat_weight: float = 1.0,
    whole_runs: bool = False,
) -> Walks:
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
    length = walks.frames.shape[1]
    # Only the free frames in the window change: search from the first to the last of them.
    free = np.flatnonzero(problem.free[members, lo:hi].any(axis=0))
    if free.size == 0:
        return walks
    lo, hi = lo + int(free[0]), lo + int(free[-1]) + 1
    a = max(0, lo - edges.hold)
    b = search_end(walks.jumps, members, hi + 2 * edges.hold, edges.hold, length)
    frames = problem.costs.features.shape[0]
    inside = np.zeros(b - a, dtype=bool)
    inside[lo - a : hi - a] = True
    for chunk in _batches(members, b - a, frames):
        played = walks.frames[chunk]
        costs = _window_costs(walks, chunk, problem, a, b)
        stretch = int(
            problem.settings.params.repeat_seconds * problem.settings.time_codes_per_second
        )
        weight = repeat_weight * problem.repeat
        costs += weight * aligned_plays(played, a, b, frames, stretch, whole_runs)
        # Pin the walk where it may not change: only its own frame is playable there.
        # (A frame not solved yet, past an earlier output's end, is free wherever it is.)
        pinned = ~(inside[None] & problem.free[chunk, a:b]) & (played[:, a:b] >= 0)
        pin_where(costs, pinned, played[:, a:b])
        if a == 0:  # a window at the start may choose another start too
            starts = problem.open_starts[chunk]
        else:
            starts = np.full((chunk.size, frames), BLOCKED)
            starts[np.arange(chunk.size), played[:, a]] = 0.0
        feasible: list = []
        new, new_jumps = best_walks(costs, edges, starts, problem.jump_costs[chunk], feasible)
        # No walk fits, or none rejoins the pinned walk: that instance keeps its old one.
        taken = feasible[0] & ~((new != played[:, a:b]) & pinned).any(axis=1)
        played[:, a:b] = new
        jumps = []
        for n, times in zip(chunk, new_jumps, strict=True):
            old = walks.jumps[n]
            kept = old[(old <= a) | (old >= b)]  # (no new one at a)
            jumps.append(np.sort(np.r_[kept, times + a]))
        walks = walks.replace(chunk[taken], played[taken], list_of(jumps, taken))
    return walks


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


def list_of(items: list, mask: np.ndarray) -> list:
    """The items where mask is true."""
    return [item for item, keep in zip(items, mask, strict=True) if keep]


def edit_margin(settings: Settings) -> int:
    """Output frames an edit re-solves beyond each end of a change, at the least."""
    return max(1, int(round(settings.params.margin_seconds * settings.time_codes_per_second)))


def _batches(members: np.ndarray, width: int, frames: int) -> list[np.ndarray]:
    """These instances in batches of about MEMORY_ELEMENTS costs over `width` output
    frames each."""
    pieces = max(1, members.size * width * frames // MEMORY_ELEMENTS + 1)
    return [chunk for chunk in np.array_split(members, pieces) if chunk.size]


def _window_costs(walks: Walks, chunk, problem: Problem, a: int, b: int) -> np.ndarray:
    """(C, b - a, F) these instances' frame costs over output frames [a, b), and playing
    what their neighbours play there."""
    cost = problem.settings.params.neighbour_penalty
    frames = problem.costs.features.shape[0]
    penalty = neighbour_penalty(walks.frames, problem.neighbours[chunk], cost, a, b, frames)
    return problem.costs(chunk, a, b) + penalty
