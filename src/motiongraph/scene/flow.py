"""The flow field of force arrows (shared/SCHEMA.md, MotionGraphForceArrow).

flow(x, t) = sum_k w_k f_k(t) / sum_k w_k,  w_k = 1 / (d_k^2 + eps),
and for an arrow with radius r > 0 also  w_k *= max(0, 1 - (d_k / r)^2)^2;
zero where every weight is zero. d_k is the (3-D) distance from x to arrow k's position at t.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from motiongraph.core.stage_data import ForceArrow, Keys

# eps keeps the weight of an arrow finite at its own position. A fixed value in squared stage
# units, not one relative to the scene's extent, so that the flow at a point never depends on
# which other points are asked about at the same time. 1e-9 moves a weight by a relative
# 1e-9 / d^2: nothing at any distance a scene uses (d > 1e-3 units, whatever the units), and
# at d = 0 the arrow's weight is 1e9, so the flow there is its own force to ~1e-9.
FLOW_EPS = 1e-9

# The arrow a stage with static templates and no arrow gets: at the world origin, reaching
# everywhere, a steady half-strength wind along +X (X is horizontal for Y-up and Z-up alike).
DEFAULT_ARROW_PATH = "/MotionGraphDefaultArrow"
DEFAULT_FORCE = (0.5, 0.0, 0.0)

# Bound the temporaries of flow_at to about this many (point, time) pairs at once.
_CHUNK_PAIRS = 1 << 21


@dataclass(frozen=True)
class DefaultForceArrow(ForceArrow):
    """An arrow motiongraph made (the stage had none), not one read from the stage: the USD
    writer writes it into the output layer, where the user can see and edit it."""


def default_arrow(path: str = DEFAULT_ARROW_PATH) -> DefaultForceArrow:
    """The default arrow: at the origin, force DEFAULT_FORCE at all times, radius 0."""
    return DefaultForceArrow(
        path=path,
        positions=Keys(np.zeros(1), np.zeros((1, 3))),
        forces=Keys(np.zeros(1), np.array([DEFAULT_FORCE], dtype=np.float64)),
        radius=0.0,
    )


def flow_at(
    arrows: Sequence[ForceArrow],
    positions: np.ndarray,
    times: np.ndarray,
    eps: float = FLOW_EPS,
) -> np.ndarray:
    """The flow at points over time: (N, L, 3).

    positions: (N, 3) points that stand still, or (N, L, 3) points at each of the L times.
    times: (L,) time codes. With no arrows the flow is zero everywhere.
    """
    times = np.atleast_1d(np.asarray(times, dtype=np.float64))
    positions = np.asarray(positions, dtype=np.float64)
    if positions.ndim == 2:
        positions = positions[:, None, :]  # broadcast over times
    n, length = positions.shape[0], times.shape[0]
    result = np.zeros((n, length, 3))
    if not arrows or n == 0:
        return result
    # Each arrow's position and force at every time, once for all points.
    where = [a.positions.at(times).reshape(length, 3) for a in arrows]
    force = [a.forces.at(times).reshape(length, 3) for a in arrows]
    chunk = max(1, _CHUNK_PAIRS // length)
    for start in range(0, n, chunk):
        x = positions[start : start + chunk]
        numerator = np.zeros((x.shape[0], length, 3))
        denominator = np.zeros((x.shape[0], length))
        for arrow, p, f in zip(arrows, where, force, strict=True):
            weight = _weights(x, p, arrow.radius, eps)
            numerator += weight[..., None] * f
            denominator += weight
        blended = numerator / np.where(denominator > 0, denominator, 1.0)[..., None]
        result[start : start + chunk] = np.where(denominator[..., None] > 0, blended, 0.0)
    return result


def _weights(x: np.ndarray, p: np.ndarray, radius: float, eps: float) -> np.ndarray:
    """Shepard weights (n, L) of one arrow at positions p (L, 3) for points x (n, 1|L, 3)."""
    d2 = np.sum((x - p) ** 2, axis=-1)
    d2 = np.broadcast_to(d2, (x.shape[0], p.shape[0]))
    weight = 1.0 / (d2 + eps)
    if radius > 0:
        # Smooth falloff: 1 at the arrow, 0 with zero slope at the radius and beyond.
        weight = weight * np.maximum(0.0, 1.0 - d2 / radius**2) ** 2
    return weight
