"""The pen's geometry, plain numpy: where a drag meets the ground, what force it draws, and
the lines that show an arrow and its radius.

An arrow of strength 1 is drawn `unit` long (a share of the stage's horizontal extent, as in
preview), so a drag of that length on the ground is a force of strength 1; a longer drag is
clamped to 1, the largest force the contract allows.
"""

from __future__ import annotations

import numpy as np

ARROW_SHARE = 0.12  # an arrow of strength 1 is this share of the stage's horizontal diagonal
RADIUS_SHARE = 0.25  # a new arrow reaches this share of it
RING_SEGMENTS = 64


def up_vector(up_axis: str) -> np.ndarray:
    return np.array([0.0, 0.0, 1.0]) if up_axis == "Z" else np.array([0.0, 1.0, 0.0])


def horizontal_diagonal(lo: np.ndarray, hi: np.ndarray, up: np.ndarray) -> float:
    extent = np.asarray(hi, dtype=np.float64) - np.asarray(lo, dtype=np.float64)
    extent = extent - np.dot(extent, up) * up
    return max(float(np.linalg.norm(extent)), 1e-6)


def on_plane(
    origin: np.ndarray, through: np.ndarray, height: float, up: np.ndarray
) -> np.ndarray | None:
    """Where the ray from `origin` through `through` meets the horizontal plane at `height`
    (along `up`); None when it runs parallel to it or meets it behind the origin."""
    origin = np.asarray(origin, dtype=np.float64)
    direction = np.asarray(through, dtype=np.float64) - origin
    rise = float(np.dot(direction, up))
    if abs(rise) < 1e-12:
        return None
    along = (height - float(np.dot(origin, up))) / rise
    return None if along <= 0 else origin + along * direction


def drawn_force(base: np.ndarray, tip: np.ndarray, unit: float, up: np.ndarray) -> np.ndarray:
    """The horizontal force a drag from base to tip draws: its length over `unit`, at most
    strength 1."""
    vector = np.asarray(tip, dtype=np.float64) - np.asarray(base, dtype=np.float64)
    vector = (vector - np.dot(vector, up) * up) / unit
    strength = float(np.linalg.norm(vector))
    return vector / strength if strength > 1.0 else vector


def ring_segments(centre: np.ndarray, radius: float, up: np.ndarray) -> np.ndarray:
    """(RING_SEGMENTS, 2, 3): a horizontal circle of `radius` about `centre`."""
    side = np.cross(up, [1.0, 0.0, 0.0] if abs(up[0]) < 0.9 else [0.0, 1.0, 0.0])
    side /= np.linalg.norm(side)
    other = np.cross(up, side)
    angles = np.linspace(0.0, 2.0 * np.pi, RING_SEGMENTS + 1)
    points = centre + radius * (np.cos(angles)[:, None] * side + np.sin(angles)[:, None] * other)
    return np.stack([points[:-1], points[1:]], axis=1)


def ring_handle(centre: np.ndarray, radius: float, up: np.ndarray) -> np.ndarray:
    """The point of the ring that its handle sits on (the ring's first point)."""
    return ring_segments(centre, radius, up)[0, 0]
