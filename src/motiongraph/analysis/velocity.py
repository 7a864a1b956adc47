"""The windowed velocity matrix of a template (the input of segmentation)."""

from __future__ import annotations

import numpy as np


def windowed_speed_matrix(points: np.ndarray, window: int) -> np.ndarray:
    """V^[s, t] = sum_{k=-n}^{n-1} ||x[s, t+k+1] - x[s, t+k]||^2 for every vertex s.

    points: (F, V, 3). Returns (V, F - 2n): one column per frame t in [n, F - n - 1], the
    frames whose whole window lies inside the clip.
    """
    steps = np.diff(points.astype(np.float64), axis=0)  # (F-1, V, 3)
    speed2 = np.einsum("fvc,fvc->fv", steps, steps)  # (F-1, V)
    cumulative = np.concatenate([np.zeros((1, speed2.shape[1])), np.cumsum(speed2, axis=0)])
    frames = points.shape[0]
    t = np.arange(window, frames - window)
    return (cumulative[t + window] - cumulative[t - window]).T
