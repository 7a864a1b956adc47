"""How static instances turn about the up axis (MotionGraphTemplateAPI orientation).

- fixed: the scattered yaw, at every frame.
- alignToFlow: one yaw for the whole clip, chosen so that the template's feature direction
  (see feature_heading) points along the horizontal flow at the instance's position at the
  first output frame.
- followFlow: the same alignment at every frame, made smooth: the target yaw is unwrapped
  (no 360-degree jumps), low-pass filtered (a Gaussian of FOLLOW_SMOOTHING_SECONDS, zero
  phase so it does not lag) and limited to MAX_TURN_DEGREES_PER_SECOND.

Where the flow has no horizontal component the target is held from the nearest frame that
has one; where the feature (or the flow at every frame) has none, the scattered yaw is kept.
"""

from __future__ import annotations

import numpy as np

from motiongraph.core.errors import ContractError, Problem
from motiongraph.core.stage_data import Template
from motiongraph.scene.axes import (
    DIRECTION_TOLERANCE,
    heading_angles,
    hold_nearest,
    horizontal_lengths,
    wrap_degrees,
)

ORIENTATIONS = ("fixed", "alignToFlow", "followFlow")
# followFlow: sigma of the low-pass filter on the target yaw, in seconds (of time codes at
# the stage's rate): a quarter second smooths gust-by-gust flicker but keeps real turns.
FOLLOW_SMOOTHING_SECONDS = 0.25
# followFlow: the fastest turn, in degrees per second; per frame it is this / fps (3.75
# degrees per frame at 24 fps). A weathervane-like flag swings round 90 degrees in a second.
MAX_TURN_DEGREES_PER_SECOND = 90.0


def feature_heading(template: Template, up_axis: str) -> float | None:
    """The heading angle (degrees) of the template's feature direction, or None.

    The feature direction is the mean of the template's feature arrows over all its frames
    (each weighted by its strength, as a plain vector mean does): one direction for the
    whole clip, since synthesis may start the instance at any of its frames. None when that
    mean has no horizontal component.
    """
    mean = np.asarray(template.features, dtype=np.float64).reshape(-1, 3).mean(axis=0)
    if horizontal_lengths(mean, up_axis) <= DIRECTION_TOLERANCE:
        return None
    return float(heading_angles(mean, up_axis))


def max_turn_per_frame(fps: float) -> float:
    """followFlow's yaw limit between consecutive frames, in degrees."""
    return MAX_TURN_DEGREES_PER_SECOND / fps


def static_yaws(
    orientation: str,
    scattered: np.ndarray,
    feature: np.ndarray,
    flows: np.ndarray,
    up_axis: str,
    fps: float,
    template: str = "",
) -> np.ndarray:
    """Yaws (N, L) in degrees of N static instances of one orientation.

    scattered: (N,) their scattered yaws; feature: (N,) their templates' feature headings
    (NaN: no horizontal feature); flows: (N, L, 3) the flow at their positions at each
    output frame.
    """
    scattered = np.asarray(scattered, dtype=np.float64)
    feature = np.asarray(feature, dtype=np.float64)
    length = flows.shape[1]
    if orientation == "fixed":
        return np.broadcast_to(scattered[:, None], (len(scattered), length))
    if orientation == "alignToFlow":
        return np.broadcast_to(
            align_to_flow(scattered, feature, flows[:, 0], up_axis)[:, None],
            (len(scattered), length),
        )
    if orientation == "followFlow":
        return follow_flow(scattered, feature, flows, up_axis, fps)
    valid = ", ".join(f"'{o}'" for o in ORIENTATIONS)
    raise ContractError(
        Problem(
            template,
            "motionGraph:orientation",
            f"'{orientation}' is not a valid token; valid: {valid}",
        )
    )


def align_to_flow(
    scattered: np.ndarray, feature: np.ndarray, flow: np.ndarray, up_axis: str
) -> np.ndarray:
    """One yaw (N,) per instance that turns its feature heading onto the flow (N, 3)."""
    has_flow = horizontal_lengths(flow, up_axis) > DIRECTION_TOLERANCE
    target = heading_angles(flow, up_axis) - feature
    keep = ~has_flow | np.isnan(feature)
    return np.where(keep, scattered, wrap_degrees(np.where(keep, 0.0, target)))


def follow_flow(
    scattered: np.ndarray, feature: np.ndarray, flows: np.ndarray, up_axis: str, fps: float
) -> np.ndarray:
    """Yaws (N, L) that follow the flow (N, L, 3) smoothly; continuous, not wrapped."""
    length = flows.shape[1]
    has_flow = horizontal_lengths(flows, up_axis) > DIRECTION_TOLERANCE
    target = hold_nearest(heading_angles(flows, up_axis), has_flow)
    target = np.unwrap(target, period=360.0, axis=1)
    if length > 1:
        # Imported here: scipy.ndimage takes half a second, which validate never needs.
        from scipy.ndimage import gaussian_filter1d

        target = gaussian_filter1d(target, FOLLOW_SMOOTHING_SECONDS * fps, axis=1, mode="nearest")
    yaws = _limit_rate(target, max_turn_per_frame(fps)) - np.nan_to_num(feature)[:, None]
    # Start in [0, 360); later frames go on continuously so interpolation never spins.
    yaws = yaws - 360.0 * np.floor(yaws[:, :1] / 360.0)
    keep = ~has_flow.any(axis=1) | np.isnan(feature)
    return np.where(keep[:, None], scattered[:, None], yaws)


def _limit_rate(target: np.ndarray, step: float) -> np.ndarray:
    """Follow target (N, L) from its first frame, turning at most step degrees per frame.

    Sequential in time by nature (each frame starts from the last), so the loop runs over
    frames with every instance at once.
    """
    if target.shape[1] < 2 or np.abs(np.diff(target, axis=1)).max() <= step:
        return target  # the filtered target never turns too fast: nothing to limit
    result = np.empty_like(target)
    result[:, 0] = target[:, 0]
    for t in range(1, target.shape[1]):
        result[:, t] = result[:, t - 1] + np.clip(target[:, t] - result[:, t - 1], -step, step)
    return result
