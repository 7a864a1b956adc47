"""The stage's up axis, the horizontal plane and yaw: turns about the up axis.

Yaw is in degrees, positive by the right-hand rule about the up axis. A horizontal direction
has a heading angle measured in the horizontal plane from axis `a` towards axis `b`, where
(a, b, up) is right-handed, so that turning by a yaw adds the yaw to the heading angle:

- Y-up: a = +Z, b = +X (heading 0 is +Z, heading 90 is +X), as USD's rotateY turns +Z to +X.
- Z-up: a = +X, b = +Y (heading 0 is +X, heading 90 is +Y), as USD's rotateZ turns +X to +Y.
"""

from __future__ import annotations

import numpy as np

from motiongraph.core.errors import ParameterError

UP_INDEX = {"Y": 1, "Z": 2}
# (a, b): the horizontal axes with a x b = up, so a turn by +90 degrees takes a to b.
HORIZONTAL_INDICES = {"Y": (2, 0), "Z": (0, 1)}
# Below this horizontal length a force, flow or feature (normalized, length <= 1) is taken
# to have no horizontal direction: far below any strength a user keys.
DIRECTION_TOLERANCE = 1e-6


def check_up_axis(up_axis: str) -> None:
    if up_axis not in UP_INDEX:
        raise ParameterError(
            f"The 'up_axis' parameter must be 'Y' or 'Z'. Got {up_axis!r} instead."
        )


def horizontal_coordinates(vectors: np.ndarray, up_axis: str) -> np.ndarray:
    """The (a, b) coordinates of vectors (..., 3) in the horizontal plane: (..., 2)."""
    a, b = HORIZONTAL_INDICES[up_axis]
    return np.asarray(vectors, dtype=np.float64)[..., [a, b]]


def heading_angles(vectors: np.ndarray, up_axis: str) -> np.ndarray:
    """Heading angle in degrees of the horizontal part of vectors (..., 3): (...)."""
    ab = horizontal_coordinates(vectors, up_axis)
    return np.degrees(np.arctan2(ab[..., 1], ab[..., 0]))


def horizontal_lengths(vectors: np.ndarray, up_axis: str) -> np.ndarray:
    return np.linalg.norm(horizontal_coordinates(vectors, up_axis), axis=-1)


def heading_directions(angles: np.ndarray, up_axis: str) -> np.ndarray:
    """Unit horizontal vectors (..., 3) at heading angles (...) in degrees."""
    angles = np.radians(np.asarray(angles, dtype=np.float64))
    a, b = HORIZONTAL_INDICES[up_axis]
    result = np.zeros(angles.shape + (3,))
    result[..., a] = np.cos(angles)
    result[..., b] = np.sin(angles)
    return result


def rotate_about_up(vectors: np.ndarray, yaws: np.ndarray, up_axis: str) -> np.ndarray:
    """Turn vectors (..., 3) by yaws (...) degrees about the up axis (right-hand rule).

    yaws broadcast against the vectors' leading dimensions; the up component is unchanged.
    """
    vectors = np.asarray(vectors, dtype=np.float64)
    theta = np.radians(np.asarray(yaws, dtype=np.float64))
    cos, sin = np.cos(theta), np.sin(theta)
    a, b = HORIZONTAL_INDICES[up_axis]
    va, vb = vectors[..., a], vectors[..., b]
    shape = np.broadcast_shapes(vectors.shape, theta.shape + (3,))
    result = np.array(np.broadcast_to(vectors, shape))
    result[..., a] = va * cos - vb * sin
    result[..., b] = va * sin + vb * cos
    return result


def wrap_degrees(angles: np.ndarray) -> np.ndarray:
    """Angles into [0, 360)."""
    wrapped = np.mod(angles, 360.0)
    return np.where(wrapped >= 360.0, 0.0, wrapped)  # mod can round up to exactly 360


def hold_nearest(values: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """Replace the invalid entries of each row (N, L) by the nearest earlier valid one, or by
    the first valid one before any; rows with none valid become 0."""
    length = values.shape[1]
    last = np.maximum.accumulate(np.where(valid, np.arange(length), -1), axis=1)
    first = np.argmax(valid, axis=1)
    source = np.where(last >= 0, last, first[:, None])
    filled = np.take_along_axis(values, source, axis=1)
    return np.where(valid.any(axis=1)[:, None], filled, 0.0)
