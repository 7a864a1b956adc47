"""The random numbers planning draws, drawn once per instance and group as arrays: every try
at a group's rate, and the repair of its replays, solves with the same ones.

Each instance's stream is seeded from the scene seed and its name, so results do not
depend on order or on the number of workers."""

from __future__ import annotations

import hashlib
from dataclasses import dataclass

import numpy as np

from motiongraph.synthesis.params import SynthesisParams
from motiongraph.synthesis.search import BLOCKED, Edges


@dataclass(frozen=True)
class Draws:
    """One group's random numbers for all a template's instances."""

    spread: np.ndarray  # (N, J) each instance's factor on each transition's cost
    starts: np.ndarray  # (N, F) start costs: 0 on the frame drawn to start on (on every
    # frame it may start on, where the group's border with earlier ones chooses), else BLOCKED
    open_starts: np.ndarray  # (N, F) 0 on every frame the walk may start on, else BLOCKED


def instance_rng(seed: int, name: str) -> np.random.Generator:
    digest = hashlib.sha256(name.encode()).digest()
    return np.random.default_rng([seed, int.from_bytes(digest[:8], "little")])


def group_streams(seed: int, names: list[str], groups: int) -> list[list[np.random.Generator]]:
    """[g][n]: instance n's random stream for group g."""
    spawned = [instance_rng(seed, name).spawn(groups) for name in names]
    return [[streams[g] for streams in spawned] for g in range(groups)]


def draw(
    streams: list[np.random.Generator],
    edges: Edges,
    first: np.ndarray,
    reach: float,
    coupled: bool,
    params: SynthesisParams,
) -> Draws:
    """A group's draws from each instance's stream: a log-normal spread of its transition
    costs (so that duplicates choose differently), and its start among the frames within
    `reach` of the best feature distance at the first output frame (`first`, (N, F)). A
    group whose border with earlier ones is coupled starts where its border agrees, of
    those (the search chooses)."""
    spread = np.stack(
        [np.exp(params.cost_spread * r.standard_normal(edges.sources.size)) for r in streams]
    )
    first = np.where(edges.playable, first, np.inf)
    starts = np.full(first.shape, BLOCKED)
    open_starts = np.full(first.shape, BLOCKED)
    for n, rng in enumerate(streams):
        allowed = np.flatnonzero(first[n] <= first[n].min() + reach)
        open_starts[n, allowed] = 0.0
        starts[n, allowed if coupled else rng.choice(allowed)] = 0.0
    return Draws(spread, starts, open_starts)
