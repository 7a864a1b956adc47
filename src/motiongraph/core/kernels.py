"""Compiled inner loops (numba), where numpy's per-call cost is the floor: plain arrays in,
plain arrays out, compiled once per machine (cache=True)."""

from __future__ import annotations

import os

import numpy as np
from numba import config, njit, prange, set_num_threads

# OpenMP's threads spin while they wait for work, by default: beside another busy process
# they take the cores it needs, and each parallel kernel waits for its slowest thread (a
# compose took twice as long beside another). Passive threads sleep at once. Set before
# numba starts its threads, at the first parallel kernel; a user's own setting stays.
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

RELAXED_UNTIL = 4.0  # project_frames over-relaxes while an edge is this many tolerances out


def use_threads(count: int) -> None:
    """Run the parallel kernels that this thread calls on `count` threads (at least one, at
    most numba's): processes computing side by side should share the cores, since more
    threads than cores slow every one of them down."""
    # (numba's config sets its attributes from the environment: the checker cannot see them)
    set_num_threads(min(max(1, count), config.NUMBA_NUM_THREADS))  # pyright: ignore[reportAttributeAccessIssue]


@njit(cache=True, nogil=True, parallel=True)
def project_frames(
    points: np.ndarray,  # (K, V, 3) float32, corrected in place
    starts: np.ndarray,  # (E,) int64 edge ends, in colour-class order...
    stops: np.ndarray,  # (E,) int64 ...and the other ends
    shortest: np.ndarray,  # (E,) float32
    longest: np.ndarray,  # (E,) float32
    share: np.ndarray,  # (E,) float32 part of a correction each movable end takes
    movable: np.ndarray,  # (V,) float32 1 where a vertex moves in the clip, else 0
    passes: int,
    tolerance: float,
    relaxation: float,  # corrections x this while an edge is far outside its range
) -> None:
    """Gauss-Seidel edge projection, frame by frame, until no edge of a frame is more than
    `tolerance` (relative) outside its range or `passes` run out. Edges of one colour class
    share no vertex, so taking them one by one in class order is the same as taking each
    class at once. Frames run on all cores.

    Over-relaxed: while some edge is more than RELAXED_UNTIL x tolerance out, each
    correction overshoots by `relaxation` (successive over-relaxation: the constraints of a
    chain of edges settle in about half the passes); then plain passes, and only a plain
    pass can end a frame, so that every edge is within tolerance when it does."""
    # Squared lengths surely inside each range, past float rounding of the square and sqrt:
    # an edge there would be corrected by exactly nothing.
    inside_low = shortest.astype(np.float64) ** 2 * (1 + 1e-5)
    inside_high = longest.astype(np.float64) ** 2 * (1 - 1e-5)
    for k in prange(points.shape[0]):  # frames are independent
        frame = points[k]
        over = np.float32(relaxation)
        for _ in range(passes):
            worst = 0.0
            for e in range(starts.size):
                i, j = starts[e], stops[e]
                dx = frame[j, 0] - frame[i, 0]
                dy = frame[j, 1] - frame[i, 1]
                dz = frame[j, 2] - frame[i, 2]
                square = dx * dx + dy * dy + dz * dz
                if inside_low[e] < square < inside_high[e]:
                    continue  # well inside its range: no correction (most edges, most passes)
                length = np.sqrt(square)
                clipped = min(max(length, shortest[e]), longest[e])
                excess = (length - clipped) / max(length, np.float32(1e-12))
                worst = max(worst, abs(excess))
                fix = excess * share[e] * over
                move_i, move_j = fix * movable[i], fix * movable[j]
                frame[i, 0] += move_i * dx
                frame[i, 1] += move_i * dy
                frame[i, 2] += move_i * dz
                frame[j, 0] -= move_j * dx
                frame[j, 1] -= move_j * dy
                frame[j, 2] -= move_j * dz
            if worst <= tolerance and over == 1:
                break
            if worst <= RELAXED_UNTIL * tolerance:
                over = np.float32(1)


def smooth_rows(values: np.ndarray, passes: int) -> np.ndarray:
    """values (L, N) float32 filtered along L by the binomial kernel (1 4 6 4 1)/16 `passes`
    times, zero beyond the ends; a new array. Each pass sums in float64 and rounds to
    float32, in scipy.ndimage.convolve1d's order, so the result is the same to the bit."""
    now = np.zeros((values.shape[0] + 4, values.shape[1]), dtype=np.float32)  # two rows of
    now[2:-2] = values  # zeros either end
    out = now.copy()
    for _ in range(passes):  # (passes loop here: inside the kernel, LLVM took 4 s on them)
        _smooth_pass(now, out)
        now, out = out, now
    return now[2:-2].copy()


@njit(cache=True, nogil=True)  # at memory speed on one thread: threads do not help
def _smooth_pass(now: np.ndarray, out: np.ndarray) -> None:
    """One pass of smooth_rows: out's rows 2..L+1 from now's (both (L + 4, N))."""
    for t in range(2, now.shape[0] - 2):
        for j in range(now.shape[1]):
            centre = np.float64(now[t, j]) * 0.375
            outer = np.float64(now[t - 2, j]) + np.float64(now[t + 2, j])
            inner = np.float64(now[t - 1, j]) + np.float64(now[t + 1, j])
            out[t, j] = np.float32(centre + outer * 0.0625 + inner * 0.25)


@njit(cache=True, nogil=True)
def mix_into(
    out: np.ndarray,  # (L, N, C) float32, added to in place
    values: np.ndarray,  # (F, N, C) float32 the clip's values
    support: np.ndarray,  # (S,) int64 the elements the group moves...
    weights: np.ndarray,  # (S,) float32 ...and how much
    source: np.ndarray,  # (L,) int64 the frame blended from...
    toward: np.ndarray,  # (L,) int64 ...the frame blended toward...
    fade: np.ndarray,  # (L,) float32 ...and the part of the former (0 outside blends)
) -> None:
    """out[t, support] += weights * values[toward[t], support], plus fade[t] * weights *
    (values[source[t], support] - values[toward[t], support]) inside a blend: one pass,
    no gathered copies."""
    for t in range(out.shape[0]):
        to, frm, f = toward[t], source[t], fade[t]
        for s in range(support.size):
            n, w = support[s], weights[s]
            for c in range(out.shape[2]):
                played = w * values[to, n, c]
                if f > 0:
                    played += f * (w * (values[frm, n, c] - values[to, n, c]))
                out[t, n, c] += played


@njit(cache=True, nogil=True, parallel=True)
def frame_mismatches(
    points: np.ndarray,  # (F, V, 3) float32
    steps: np.ndarray,  # (F - 1, V, 3) float32 frame-to-frame steps
) -> tuple[np.ndarray, np.ndarray]:
    """(F - 1, F - 1) the largest distance, over the vertices, between the positions of
    frames a and b, and between their steps (frames 0..F - 2, where both have a step).
    Symmetric: each pair is measured once."""
    size, vertices = steps.shape[0], steps.shape[1]
    position = np.zeros((size, size))
    velocity = np.zeros((size, size))
    for a in prange(size):
        for b in range(a + 1, size):
            largest_move, largest_step = 0.0, 0.0
            for v in range(vertices):
                dx = points[b, v, 0] - points[a, v, 0]
                dy = points[b, v, 1] - points[a, v, 1]
                dz = points[b, v, 2] - points[a, v, 2]
                largest_move = max(largest_move, dx * dx + dy * dy + dz * dz)
                dx = steps[b, v, 0] - steps[a, v, 0]
                dy = steps[b, v, 1] - steps[a, v, 1]
                dz = steps[b, v, 2] - steps[a, v, 2]
                largest_step = max(largest_step, dx * dx + dy * dy + dz * dz)
            position[a, b] = position[b, a] = np.sqrt(largest_move)
            velocity[a, b] = velocity[b, a] = np.sqrt(largest_step)
    return position, velocity


@njit(cache=True, nogil=True)
def replayed_frames(frames: np.ndarray, stretch: int, near: int) -> np.ndarray:
    """(L,) the frames of frames (L, G) that lie in a `stretch`-long run replaying, every
    group within `near`, the run played some shift > near frames before."""
    length, groups = frames.shape
    marks = np.zeros(length + 1, dtype=np.int64)
    for shift in range(near + 1, length - stretch + 1):
        run = 0
        for u in range(shift, length):
            same = True
            for g in range(groups):
                if abs(frames[u, g] - frames[u - shift, g]) > near:
                    same = False
                    break
            run = run + 1 if same else 0
            if run >= stretch:  # [u - stretch + 1, u] replays: mark it
                marks[u - run + 1 if run == stretch else u] += 1
                marks[u + 1] -= 1
    out = np.zeros(length, dtype=np.bool_)
    total = 0
    for u in range(length):
        total += marks[u]
        out[u] = total > 0
    return out


@njit(cache=True, nogil=True)
def replay_ranges(
    walk: np.ndarray,  # (L,) int64 template frames (negative: not solved)
    stretch: int,
    near: int,
    a: int,  # the output frames [a, a + W) marked
    low: np.ndarray,  # (L,) int64 first template frame marked for each output frame...
    high: np.ndarray,  # (L,) int64 ...and last
    diff: np.ndarray,  # (W, F + 1) float32 added to: +1 at a range's start, -1 past its end
) -> None:
    """For every pair of output frames (v, v - s) in step in a `stretch`-long replay (as
    replayed_frames finds them, every shift s > near), mark at v the range of frames
    low..high of v - s, and at v - s those of v: the frames that keep the replay in step
    there. Ranges are clipped to the F frames; frames outside [a, a + W) are not marked."""
    length, width, frames = walk.size, diff.shape[0], diff.shape[1] - 1
    for shift in range(near + 1, length - stretch + 1):
        run = 0
        for u in range(shift, length):
            earlier = walk[u - shift]
            if walk[u] >= 0 and earlier >= 0 and abs(walk[u] - earlier) <= near:
                run += 1
            else:
                run = 0
            if run < stretch:
                continue
            for v in range(u - stretch + 1 if run == stretch else u, u + 1):
                for t, other in ((v - a, v - shift), (v - shift - a, v)):
                    if 0 <= t < width:
                        diff[t, min(max(low[other], 0), frames)] += 1
                        diff[t, min(max(high[other] + 1, 0), frames)] -= 1


@njit(cache=True, nogil=True, parallel=True)
def walk_values(
    frame_costs: np.ndarray,  # (N, L, F) cost of playing frame f at output frame u
    value: np.ndarray,  # (N, L, F) float64 least cost of a walk playing f at u; row 0 given
    diagonal: np.ndarray,  # (N, L, F + 1) float64 running sums along play-on; row 0 given
    reached: np.ndarray,  # (N, L, F) int32 out: the transition into f at u, or -1: played on
    natural: np.ndarray,  # (F,) cost of reaching f by playing on
    sources: np.ndarray,  # (J,) int64 transitions, in the order of the frame their hold ends on
    targets: np.ndarray,  # (J,) int64
    holds: np.ndarray,  # (J,) int64
    costs: np.ndarray,  # (N, J) float64 per instance
    blocked: float,  # the cost of frame 0 being reached by playing on
) -> None:
    """The search's forward pass (see synthesis/search.py), instance by instance on all
    cores. A value is reached by playing on unless a transition is strictly cheaper, and
    then by the first cheapest one."""
    count, length, frames = frame_costs.shape
    for n in prange(count):
        for u in range(1, length):
            for f in range(frames):
                diagonal[n, u, f + 1] = frame_costs[n, u, f] + diagonal[n, u - 1, f]
                reached[n, u, f] = -1
            value[n, u, 0] = blocked + frame_costs[n, u, 0]
            for f in range(1, frames):
                value[n, u, f] = (value[n, u - 1, f - 1] + natural[f]) + frame_costs[n, u, f]
            for j in range(sources.size):
                depart = u - holds[j]
                if depart < 0:
                    continue  # it cannot have departed yet
                end = targets[j] + holds[j] - 1
                arrive = value[n, depart, sources[j]] + costs[n, j]
                arrive += diagonal[n, u, end + 1]
                arrive -= diagonal[n, depart, targets[j]]
                if arrive < value[n, u, end]:
                    value[n, u, end] = arrive
                    reached[n, u, end] = j


@njit(cache=True, nogil=True)
def trace_walks(
    reached: np.ndarray,  # (N, L, F) int32 walk_values' way into each frame
    last: np.ndarray,  # (N,) int64 the frame each walk ends on
    sources: np.ndarray,  # (J,) int64, as walk_values had them
    targets: np.ndarray,  # (J,) int64
    holds: np.ndarray,  # (J,) int64
    walks: np.ndarray,  # (N, L) int64 out: the frame each walk plays
    jumped: np.ndarray,  # (N, L) bool out: where a transition's target is played
) -> None:
    """Walk back from each last frame along the ways walk_values recorded."""
    count, length = walks.shape
    for n in range(count):
        u, f = length - 1, last[n]
        while u >= 0:
            j = reached[n, u, f] if u > 0 else -1
            if j < 0:  # played on (onto frame 0 only where nothing reaches it: it holds)
                walks[n, u] = f
                u -= 1
                f = max(f - 1, 0)
                continue
            first = u - holds[j] + 1
            for k in range(first, u + 1):
                walks[n, k] = targets[j] + k - first
            jumped[n, first] = True
            u = first - 1
            f = sources[j]
