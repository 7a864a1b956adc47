"""Duplicates near each other: which they are, what playing what they play costs, and
classes of instances no two of which are neighbours (so a class can be re-solved at once)."""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree  # pyright: ignore[reportAttributeAccessIssue] (compiled)

from motiongraph.core.metrics import NEAR_FRAMES
from motiongraph.scene.instance import Instance


def nearest(instances: list[Instance], count: int) -> np.ndarray:
    """(N, K) indices of each instance's nearest duplicates."""
    positions = np.stack([inst.translations[0] for inst in instances])
    if len(instances) < 2:
        return np.zeros((len(instances), 0), dtype=np.int64)
    k = min(count + 1, len(instances))
    _, found = cKDTree(positions).query(positions, k=k)
    return np.asarray(found).reshape(len(instances), k)[:, 1:]


def neighbour_penalty(
    walks: np.ndarray, neighbours: np.ndarray, cost: float, a: int, b: int, frames: int
) -> np.ndarray:
    """(C, b - a, F): `cost` per neighbour (C, K) playing within NEAR_FRAMES of frame f at
    output frame u."""
    count = neighbours.shape[0]
    penalty = np.zeros((count, b - a, frames), dtype=np.float32)
    rows, times = np.indices((count, b - a))
    for k in range(neighbours.shape[1]):
        played = walks[neighbours[:, k], a:b]  # (C, W): one frame per row and time...
        for offset in range(-NEAR_FRAMES, NEAR_FRAMES + 1):
            near = played + offset
            inside = (near >= 0) & (near < frames)
            # ...so no index repeats within one neighbour and offset, and += is exact.
            penalty[rows[inside], times[inside], near[inside]] += cost
    return penalty


def colour_classes(neighbours: np.ndarray, members: np.ndarray) -> list[np.ndarray]:
    """Greedy colouring of these instances: no two in a class are neighbours either way, so
    a class can move at once. (Only the instances that move are coloured: the fewer the
    classes, the fewer the searches.)"""
    inside = set(map(int, members))
    linked: dict[int, set[int]] = {n: set() for n in inside}
    for n in inside:
        for m in map(int, neighbours[n]):
            if m in inside:
                linked[n].add(m)
                linked[m].add(n)
    colour: dict[int, int] = {}
    for n in sorted(inside):
        used = {colour[m] for m in linked[n] if m in colour}
        colour[n] = next(c for c in range(len(inside) + 1) if c not in used)
    count = max(colour.values(), default=-1) + 1
    return [np.array([n for n in sorted(inside) if colour[n] == c]) for c in range(count)]
