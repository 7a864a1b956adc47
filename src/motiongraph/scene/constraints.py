"""Each instance's constraint curve c^(t), in its own local frame.

An instance maps a local point p to  translate + R_up(yaw) (scale p),  so a world direction
v is  R_up(-yaw) v  in its local frame; a uniform scale does not change a direction, and a
strength is a length, so it stays as it is.

- Static (scattered) instances: the flow at their position at each output time.
- Dynamic (path) instances: their heading times tau, the path's normalized speed (0 while
  stopped at the end of a route that does not loop). As they face along the route, this is
  the template's forward direction times tau.
"""

from __future__ import annotations

import numpy as np

from motiongraph.scene.axes import rotate_about_up


def to_local(vectors: np.ndarray, yaws: np.ndarray, up_axis: str) -> np.ndarray:
    """World-space directions (..., L, 3) in the local frames of instances with yaws (..., L)."""
    return rotate_about_up(vectors, -np.asarray(yaws, dtype=np.float64), up_axis)


def static_constraints(flows: np.ndarray, yaws: np.ndarray, up_axis: str) -> np.ndarray:
    """c^(t) (N, L, 3) of static instances from the flow at their positions (N, L, 3)."""
    return to_local(flows, yaws, up_axis)


def dynamic_constraints(
    headings: np.ndarray, tau: np.ndarray, yaws: np.ndarray, up_axis: str
) -> np.ndarray:
    """c^(t) (N, L, 3) of path instances from their unit world headings (N, L, 3) and tau."""
    return to_local(headings * np.asarray(tau)[..., None], yaws, up_axis)
