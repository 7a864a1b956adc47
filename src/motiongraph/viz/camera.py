"""Cameras for previews: the default framing of a box from the stage's front, a look-at
camera, a UsdGeom.Camera's parameters, and projection of world points to the image.

Conventions are USD's: points are row vectors (p_world = p_camera @ camera_to_world), a
camera looks down its -Z axis with +Y up, and its focal length and horizontal aperture (in
the same unit, usually mm) set the field of view across the image width; pixels are square.
Image coordinates are x to the right and y down, in pixels.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

ELEVATION = 35.0  # degrees the default camera looks down
FOCAL_LENGTH = 35.0  # default camera, mm
HORIZONTAL_APERTURE = 36.0  # default camera, mm: about 54 degrees across
FRAME_MARGIN = 0.92  # share of the half-width the default camera's framing may use


@dataclass(frozen=True)
class Camera:
    """A perspective camera and the image it makes."""

    camera_to_world: np.ndarray  # (4, 4), row-vector convention
    focal_length: float
    horizontal_aperture: float
    width: int
    height: int
    near: float

    @property
    def position(self) -> np.ndarray:
        return np.asarray(self.camera_to_world, dtype=np.float64)[3, :3]

    @property
    def world_to_camera(self) -> np.ndarray:
        return np.linalg.inv(np.asarray(self.camera_to_world, dtype=np.float64))

    @property
    def pixels_per_unit(self) -> float:
        """Image pixels per unit of x / depth in camera space."""
        return self.focal_length / self.horizontal_aperture * self.width

    def to_dict(self) -> dict:
        """A plain, JSON-ready description (Camera.from_dict reads it back)."""
        return {
            "cameraToWorld": np.asarray(self.camera_to_world, dtype=np.float64).tolist(),
            "position": self.position.tolist(),
            "focalLength": float(self.focal_length),
            "horizontalAperture": float(self.horizontal_aperture),
            "size": [int(self.width), int(self.height)],
            "near": float(self.near),
        }

    @classmethod
    def from_dict(cls, data: Mapping) -> Camera:
        width, height = data["size"]
        return cls(
            camera_to_world=np.asarray(data["cameraToWorld"], dtype=np.float64).reshape(4, 4),
            focal_length=float(data["focalLength"]),
            horizontal_aperture=float(data["horizontalAperture"]),
            width=int(width),
            height=int(height),
            near=float(data["near"]),
        )


def up_vector(up_axis: str) -> np.ndarray:
    return np.array([0.0, 0.0, 1.0]) if up_axis == "Z" else np.array([0.0, 1.0, 0.0])


def front_vector(up_axis: str) -> np.ndarray:
    """The horizontal direction from the scene toward its conventional front view: +Z for
    a Y-up stage, -Y for a Z-up one (in both, +X is to the right)."""
    return np.array([0.0, -1.0, 0.0]) if up_axis == "Z" else np.array([0.0, 0.0, 1.0])


def key_light(up_axis: str) -> np.ndarray:
    """The unit direction toward the fixed key light: above, in front and to the left."""
    light = 0.8 * up_vector(up_axis) + 0.5 * front_vector(up_axis) - 0.35 * np.eye(3)[0]
    return light / np.linalg.norm(light)


def look_at(
    eye: np.ndarray,
    target: np.ndarray,
    up: np.ndarray,
    size: tuple[int, int],
    focal_length: float = FOCAL_LENGTH,
    horizontal_aperture: float = HORIZONTAL_APERTURE,
    near: float | None = None,
) -> Camera:
    """A camera at `eye` looking at `target`, `up` up."""
    eye, target = np.asarray(eye, dtype=np.float64), np.asarray(target, dtype=np.float64)
    forward = target - eye
    distance = float(np.linalg.norm(forward))
    if distance == 0:
        raise ValueError("a camera cannot look at its own position")
    forward /= distance
    right = np.cross(forward, up)
    if np.linalg.norm(right) < 1e-9:  # looking straight along up
        right = np.cross(forward, np.roll(up, 1))
    right /= np.linalg.norm(right)
    true_up = np.cross(right, forward)
    matrix = np.eye(4)
    matrix[0, :3], matrix[1, :3], matrix[2, :3], matrix[3, :3] = right, true_up, -forward, eye
    return Camera(
        matrix,
        float(focal_length),
        float(horizontal_aperture),
        int(size[0]),
        int(size[1]),
        float(near if near is not None else 1e-3 * distance),
    )


def frame_bounds(
    lo: np.ndarray,
    hi: np.ndarray,
    up_axis: str,
    size: tuple[int, int],
    elevation: float = ELEVATION,
    focal_length: float = FOCAL_LENGTH,
    horizontal_aperture: float = HORIZONTAL_APERTURE,
) -> Camera:
    """The default camera: from the front side the up axis implies, looking down at
    `elevation` degrees toward the box (lo, hi), placed so that the box's corners fill the
    picture (up to FRAME_MARGIN) and are centred in it, across and up-down."""
    lo, hi = np.asarray(lo, dtype=np.float64), np.asarray(hi, dtype=np.float64)
    centre = (lo + hi) / 2
    extent = max(float(np.max(hi - lo)), 1e-6)
    half = np.maximum((hi - lo) / 2, 1e-3 * extent)
    up, front = up_vector(up_axis), front_vector(up_axis)
    angle = np.radians(elevation)
    forward = -(np.cos(angle) * front + np.sin(angle) * up)
    right = np.cross(forward, up)
    right /= np.linalg.norm(right)
    cam_up = np.cross(right, forward)
    signs = np.array(np.meshgrid([-1, 1], [-1, 1], [-1, 1], indexing="ij")).reshape(3, -1).T
    corners = signs * half  # relative to the centre
    x, y, z = corners @ right, corners @ cam_up, corners @ forward
    # The eye (ex, ey, ez) in this frame: a corner at depth d = z - ez is in the picture
    # when |x - ex| <= tan_x d and |y - ey| <= tan_y d. Per axis, the eye farthest forward
    # that keeps every corner in is where the constraints of both sides meet.
    tan_x = horizontal_aperture / 2 / focal_length * FRAME_MARGIN
    tan_y = tan_x * size[1] / size[0]
    eye_xyz = []
    for u, tan in ((x, tan_x), (y, tan_y)):
        a, b = np.min(z - u / tan), np.min(z + u / tan)
        eye_xyz.append((tan * (b - a) / 2, (a + b) / 2))
    (ex, ez_x), (ey, ez_y) = eye_xyz
    ez = min(ez_x, ez_y, float(np.min(z)) - 1e-3 * extent)
    eye = centre + ex * right + ey * cam_up + ez * forward
    matrix = np.eye(4)
    matrix[0, :3], matrix[1, :3], matrix[2, :3], matrix[3, :3] = right, cam_up, -forward, eye
    near = 0.5 * float(np.min(z - ez))
    return Camera(matrix, focal_length, horizontal_aperture, int(size[0]), int(size[1]), near)


def camera_from_prim(parameters: Mapping, size: tuple[int, int]) -> Camera:
    """A Camera from a UsdGeom.Camera's parameters (scene_geometry.SceneGeometry.camera)."""
    matrix = np.asarray(parameters["cameraToWorld"], dtype=np.float64).reshape(4, 4)
    # Take out any scale in the camera's transform: only its position and axes matter.
    axes = matrix[:3, :3] / np.linalg.norm(matrix[:3, :3], axis=1, keepdims=True)
    clean = np.eye(4)
    clean[:3, :3], clean[3, :3] = axes, matrix[3, :3]
    return Camera(
        clean,
        float(parameters["focalLength"]),
        float(parameters["horizontalAperture"]),
        int(size[0]),
        int(size[1]),
        float(max(parameters.get("near", 1e-3), 1e-6)),
    )


def to_camera(camera: Camera, points: np.ndarray) -> np.ndarray:
    """(N, 3) world points in camera space (the camera looks down -Z)."""
    matrix = camera.world_to_camera
    points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    return points @ matrix[:3, :3] + matrix[3, :3]


def project(camera: Camera | Mapping, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(N, 2) image coordinates (x right, y down, in pixels) of world points and (N,) their
    depth in front of the camera; points behind the camera (depth <= 0) get NaN."""
    if not isinstance(camera, Camera):
        camera = Camera.from_dict(camera)
    local = to_camera(camera, points)
    depth = -local[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        inverse = np.where(depth > 0, 1.0 / depth, np.nan)
    scale = camera.pixels_per_unit
    xy = np.stack(
        [
            camera.width / 2 + local[:, 0] * inverse * scale,
            camera.height / 2 - local[:, 1] * inverse * scale,
        ],
        axis=1,
    )
    return xy, depth
