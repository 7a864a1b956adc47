"""Compiled inner loops (numba), where numpy's per-call cost is the floor: plain arrays in,
plain arrays out, compiled once per machine (cache=True)."""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True, nogil=True)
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
) -> None:
    """Gauss-Seidel edge projection, frame by frame, until no edge of a frame is more than
    `tolerance` (relative) outside its range or `passes` run out. Edges of one colour class
    share no vertex, so taking them one by one in class order is the same as taking each
    class at once."""
    for k in range(points.shape[0]):
        frame = points[k]
        for _ in range(passes):
            worst = 0.0
            for e in range(starts.size):
                i, j = starts[e], stops[e]
                dx = frame[j, 0] - frame[i, 0]
                dy = frame[j, 1] - frame[i, 1]
                dz = frame[j, 2] - frame[i, 2]
                length = np.sqrt(dx * dx + dy * dy + dz * dz)
                clipped = min(max(length, shortest[e]), longest[e])
                excess = (length - clipped) / max(length, np.float32(1e-12))
                worst = max(worst, abs(excess))
                fix = excess * share[e]
                move_i, move_j = fix * movable[i], fix * movable[j]
                frame[i, 0] += move_i * dx
                frame[i, 1] += move_i * dy
                frame[i, 2] += move_i * dz
                frame[j, 0] -= move_j * dx
                frame[j, 1] -= move_j * dy
                frame[j, 2] -= move_j * dz
            if worst <= tolerance:
                break
