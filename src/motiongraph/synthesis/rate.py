"""Keeping a group to max_rate transitions a minute: how much dearer its transitions are
made, first from a few single walks, then by solving again with dearer ones."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from motiongraph.scene.instance import Instance
from motiongraph.synthesis.costs import FrameCosts
from motiongraph.synthesis.neighbours import nearest
from motiongraph.synthesis.plans import GroupPlan, Settings
from motiongraph.synthesis.search import BLOCKED, Edges, best_walks

RATE_SAMPLE = 8  # instances whose best walks set how dear a group's transitions are...
SOLVED_SAMPLE = 8  # ...and whose full solves then set it, where a template has at least
SAMPLED_FROM = 3 * SOLVED_SAMPLE  # this many: a try costs a share of a solve of them all
STEPS_PER_OCTAVE = 8  # a group's transitions cost 2^(k/8) times what they would
MAX_RATE_STEPS = 80  # at most 2^10 times
MAX_TRANSITION_SCALE = 2.0 ** (MAX_RATE_STEPS / STEPS_PER_OCTAVE)
BISECTIONS = 2  # tries back toward a step that ran over, where one landed well under
RATE_REPLANS = 8  # plans again at most this often to keep to the rate (a few instances
# make a coarse, uneven rate: four took up to 7 solves)

# A group's plans with its transitions this much dearer, changing these frames (N, L) alone;
# with them, those frames as an edit widened them.
Solver = Callable[[float, np.ndarray], tuple[list[GroupPlan], np.ndarray]]


@dataclass(frozen=True)
class RateSample:
    """Instances (rows, in name order) solved on their own to find a group's rate, each
    other's nearest duplicates (neighbours: (S, K) indices into rows)."""

    rows: np.ndarray
    neighbours: np.ndarray


def rate_sample(instances: list[Instance], neighbours: int) -> RateSample | None:
    """SOLVED_SAMPLE instances evenly spaced in name order, where there are SAMPLED_FROM."""
    if len(instances) < SAMPLED_FROM:
        return None
    rows = np.unique(np.linspace(0, len(instances) - 1, SOLVED_SAMPLE).round().astype(int))
    return RateSample(rows, nearest([instances[n] for n in rows], neighbours))


def sample_step(solve: Solver, step: int, active: np.ndarray, settings: Settings) -> int:
    """The step at which a sample's plans keep to the rate, solved in full (`solve`, over
    the sample's active frames) from rate_step's `step`: the global pass breaks replays
    and overlaps with transitions that rate_step's single walks do not make, so that a
    group solved at that step ran over the rate and was solved again 1-4 times."""
    scale = 2.0 ** (step / STEPS_PER_OCTAVE)
    plans, active = solve(scale, active)
    plans, _ = keep_to_rate(plans, solve, scale, active, settings)
    return int(round(STEPS_PER_OCTAVE * np.log2(plans[0].transition_scale)))


def rate_step(costs: FrameCosts, edges: Edges, settings: Settings, target: float) -> int:
    """The least step k at which the best single walks of a few of the group's instances
    (evenly spaced in name order), with every transition 2^(k/STEPS_PER_OCTAVE) times its
    cost, make at most `target` transitions a minute. Dearer transitions are how a walk
    spends them where the constraint needs them, which a longer hold is not: at one rate,
    a short hold with the costs the rate asks for follows the constraint better than a
    long hold with cheap transitions."""
    count, length = costs.constraint.shape[:2]
    chunk = np.unique(np.linspace(0, count - 1, min(count, RATE_SAMPLE)).round().astype(int))
    frame_costs = costs(chunk, 0, length)
    starts = np.zeros((chunk.size, frame_costs.shape[2]))
    starts[:, ~edges.playable] = BLOCKED
    cap = target * minutes(length, settings) * chunk.size
    jump_costs = edges.costs[None] + settings.transition_weight

    def fits(step: int) -> bool:
        transition_scale = 2.0 ** (step / STEPS_PER_OCTAVE)
        _, jumps = best_walks(frame_costs, edges, starts, jump_costs * transition_scale)
        return sum(j.size for j in jumps) <= cap

    if fits(0):
        return 0
    low, high = 0, STEPS_PER_OCTAVE  # fits(low) is False: find a high that fits, bisect
    while high < MAX_RATE_STEPS and not fits(high):
        low, high = high, high + STEPS_PER_OCTAVE
    while high - low > 1:
        middle = (low + high) // 2
        low, high = (low, middle) if fits(middle) else (middle, high)
    return high


def keep_to_rate(
    plans: list[GroupPlan],
    solve: Solver,
    transition_scale: float,
    active: np.ndarray,
    settings: Settings,
) -> tuple[list[GroupPlan], np.ndarray]:
    """The plans, or where they take the group over max_rate, the active frames (N, L)
    solved again by `solve` with dearer transitions; with them, the active frames as the
    tries widened them (each try starts from those the tries before it opened).

    The rest of every walk is frozen, so the steps are secant steps on the transitions
    inside the active frames (log count against log cost: the count falls about as
    cost^-slope; the first step guesses the slope), aimed at what leaves the group
    rate_headroom / 2 under max_rate. Where the last step landed
    well under the rate, it bisects back toward the one that ran over: every transition
    the rate allows and a walk leaves unspent is constraint it does not follow."""
    params = settings.params
    scale = minutes(active.shape[1], settings) * active.shape[0]
    cap, aim = params.max_rate * scale, (params.max_rate - params.rate_headroom / 2) * scale
    under = well_under(settings) * scale

    def solve_at(step: int) -> tuple[list[GroupPlan], int]:
        nonlocal active
        solved, active = solve(transition_scale * 2.0 ** (step / STEPS_PER_OCTAVE), active)
        return solved, sum(plan.jumps.size for plan in solved)

    step, slope, last, over = 0, 0.5, None, None
    # Transitions get at most MAX_RATE_STEPS steps dearer than the scene's, as rate_step
    # has them: far dearer, a jump would cost more than BLOCKED and no walk could move.
    highest = max(
        0, int(np.floor(STEPS_PER_OCTAVE * np.log2(MAX_TRANSITION_SCALE / transition_scale)))
    )
    total = sum(plan.jumps.size for plan in plans)
    for _ in range(RATE_REPLANS):
        moving = sum(int(active[n, plan.jumps].sum()) for n, plan in enumerate(plans))
        room = aim - (total - moving)
        if total <= cap or room <= 0:  # within the rate, or frozen frames alone run over
            break
        following, slope = secant(step, moving, room, last, slope)
        following = min(following, highest)
        if following <= step:  # as dear as transitions get: a short clip needs this many
            break
        last, over, step = (step, moving), step, following
        plans, total = solve_at(step)
    for _ in range(BISECTIONS):
        if over is None or step - over <= 1 or total >= under:
            break
        middle = (over + step) // 2
        closer, closer_total = solve_at(middle)
        if closer_total <= cap:
            plans, total, step = closer, closer_total, middle
        else:
            over = middle
    return plans, active


def secant(step: int, value: float, target: float, last, slope: float) -> tuple[int, float]:
    """The next step toward `target` of a value (a rate, a count of transitions) that falls
    about as cost^-slope, and the slope: measured from the last (step, value) where there
    is one (0.2 to 1), else as guessed."""
    if last is not None:
        fall = np.log2(last[1] / value) / ((step - last[0]) / STEPS_PER_OCTAVE)
        slope = float(np.clip(fall, 0.2, 1.0))
    return step + max(1, int(np.ceil(STEPS_PER_OCTAVE * np.log2(value / target) / slope))), slope


def rate(plans: list[GroupPlan], settings: Settings) -> float:
    """The plans' transitions a minute, on average."""
    length = plans[0].frames.size
    return float(np.mean([plan.jumps.size for plan in plans])) / minutes(length, settings)


def well_under(settings: Settings) -> float:
    """Transitions a minute under which a group leaves the rate well unspent."""
    return settings.params.max_rate - settings.params.rate_headroom


def minutes(length: int, settings: Settings) -> float:
    """The minutes `length` output frames last."""
    return length / settings.time_codes_per_second / 60.0
