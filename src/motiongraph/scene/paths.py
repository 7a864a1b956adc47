"""Dynamic instances travelling their routes (shared/SCHEMA.md, MotionGraphPath).

The route is the polyline through the curve's points (exact for linear BasisCurves; for
cubic curves it is the control polygon, an approximation of the drawn curve). A looping
route that does not end where it starts is closed by a last segment back to its first point,
so wrapping never jumps. Distances are 3-D lengths along the polyline.

`count` instances start evenly spaced along the route's length, instance k at k / count of
it, and all move at world speed tau(t) x the template's maxSpeed, in stage units per second
(the stage's time codes per second is the frame rate); the distance between two frames is
the trapezoid of tau over them, exact for speed keys on whole time codes. At the end of a
route that does not loop an instance stops and keeps its last position and heading.

An instance faces along the route: its yaw turns the template's forward direction (see
forward_heading) onto the horizontal direction of travel. That direction is smoothed through
the polyline's corners: at arc length s it is the chord from s - h to s + h, which is the
mean of the unit tangent over that window, so the heading turns continuously through a
corner instead of snapping; h is half of HEADING_WINDOW_SECONDS of travel at full speed (or
half a typical segment, whichever is longer).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from motiongraph.core.errors import ContractError, Problem
from motiongraph.core.stage_data import Path, Template
from motiongraph.scene.axes import (
    heading_angles,
    heading_directions,
    hold_nearest,
    horizontal_lengths,
)
from motiongraph.scene.orientation import feature_heading

# The heading averages the tangent over this much travel at full speed (maxSpeed): a corner
# of the polyline is taken over about half a second.
HEADING_WINDOW_SECONDS = 0.5
# The template's forward direction when its mean feature has no horizontal component:
# +Z for Y-up (heading 0), +Y for Z-up (heading 90); see axes.py for heading angles.
DEFAULT_FORWARD_HEADING = {"Y": 0.0, "Z": 90.0}


@dataclass(frozen=True)
class Travel:
    """The motion of a path's instances over the output frames."""

    translations: np.ndarray  # (N, L, 3) world-space positions on the route
    yaws: np.ndarray  # (N, L) degrees, continuous over time (not wrapped)
    headings: np.ndarray  # (N, L, 3) unit horizontal world-space direction of travel
    tau: np.ndarray  # (N, L) normalized speed; 0 while stopped at the end of the route


def forward_heading(template: Template, up_axis: str) -> float:
    """Heading angle (degrees) of the template's local forward: its mean feature direction
    when that has a horizontal component, else DEFAULT_FORWARD_HEADING."""
    heading = feature_heading(template, up_axis)
    return DEFAULT_FORWARD_HEADING[up_axis] if heading is None else heading


def travel(path: Path, template: Template, times: np.ndarray, fps: float, up_axis: str) -> Travel:
    """Positions, yaws, headings and speeds of path.count instances at times (L,)."""
    times = np.asarray(times, dtype=np.float64)
    route, cumulative = _polyline(path)
    total = cumulative[-1]

    tau = np.clip(np.asarray(path.speed.at(times), dtype=np.float64).reshape(len(times)), 0, 1)
    steps = 0.5 * (tau[1:] + tau[:-1]) * template.max_speed / fps
    travelled = np.concatenate([[0.0], np.cumsum(steps)])
    s = np.arange(path.count)[:, None] * (total / path.count) + travelled[None]
    if path.loop:
        s, stopped = np.mod(s, total), np.zeros(s.shape, dtype=bool)
    else:
        s, stopped = np.minimum(s, total), s >= total

    window = max(HEADING_WINDOW_SECONDS * template.max_speed, np.median(np.diff(cumulative)))
    forward = forward_heading(template, up_axis)
    half = min(0.5 * window, 0.25 * total)
    angles = _travel_headings(route, cumulative, s, half, path.loop, up_axis, forward)
    yaws = np.unwrap(angles - forward, period=360.0, axis=1)
    yaws = yaws - 360.0 * np.floor(yaws[:, :1] / 360.0)  # start in [0, 360)
    return Travel(
        translations=_point_at(route, cumulative, s),
        yaws=yaws,
        headings=heading_directions(angles, up_axis),
        tau=np.where(stopped, 0.0, tau[None]),
    )


def _polyline(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """The route's points without repeats (closed when looping) and their arc lengths."""
    route = np.asarray(path.route, dtype=np.float64)
    if path.loop and not np.allclose(route[0], route[-1]):
        route = np.concatenate([route, route[:1]])
    lengths = np.linalg.norm(np.diff(route, axis=0), axis=1)
    route = route[np.concatenate([[True], lengths > 0])]
    cumulative = np.concatenate([[0.0], np.cumsum(lengths[lengths > 0])])
    if len(route) < 2:
        raise ContractError(
            Problem(
                path.path,
                "motionGraph:curve",
                f"the route {path.curve} has length 0; its first curve needs at least two "
                "distinct points",
            )
        )
    return route, cumulative


def _point_at(route: np.ndarray, cumulative: np.ndarray, s: np.ndarray) -> np.ndarray:
    """Points (..., 3) at arc lengths s (...) along the polyline."""
    return np.stack([np.interp(s, cumulative, route[:, c]) for c in range(3)], axis=-1)


def _travel_headings(
    route: np.ndarray,
    cumulative: np.ndarray,
    s: np.ndarray,
    half_window: float,
    loop: bool,
    up_axis: str,
    fallback: float,
) -> np.ndarray:
    """Heading angles (N, L) of the smoothed direction of travel at arc lengths s (N, L)."""
    total = cumulative[-1]
    ahead, behind = s + half_window, s - half_window
    if loop:
        ahead, behind = np.mod(ahead, total), np.mod(behind, total)
    else:
        ahead, behind = np.minimum(ahead, total), np.maximum(behind, 0.0)
    chord = _point_at(route, cumulative, ahead) - _point_at(route, cumulative, behind)
    # Where the chord has no horizontal part (a hairpin, a vertical climb), fall back to the
    # segment's own tangent, then to the nearest frame that had a horizontal direction.
    segment = np.diff(route, axis=0)
    index = np.clip(np.searchsorted(cumulative, s, side="right") - 1, 0, len(segment) - 1)
    tangent = segment[index]
    tiny = 1e-9 * total
    use_chord = horizontal_lengths(chord, up_axis) > tiny
    direction = np.where(use_chord[..., None], chord, tangent)
    valid = horizontal_lengths(direction, up_axis) > tiny
    angles = hold_nearest(heading_angles(direction, up_axis), valid)
    # A route with no horizontal extent at all: face the template's own forward.
    return np.where(valid.any(axis=1)[:, None], angles, fallback)
