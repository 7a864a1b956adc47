"""Plain data read from a stage: numpy arrays and dataclasses, no pxr objects.

Everything here pickles, so it can be sent to worker processes and cached.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class PerPointData:
    """An animated per-point attribute other than points, carried through synthesis."""

    name: str
    type_name: str  # the Sdf value type, e.g. "normal3f[]"
    interpolation: str  # vertex, varying or faceVarying
    values: np.ndarray  # (frames, elements, ...) one row per template frame, per element
    indexed: bool = False  # an indexed primvar's, flattened: an instance blocks its indices


@dataclass(frozen=True)
class Template:
    """A motion template: a point-based prim whose points are sampled once per frame."""

    path: str
    times: np.ndarray  # (F,) the authored time codes of points, consecutive integers
    points: np.ndarray  # (F, V, 3) float32, the template's local space
    features: np.ndarray  # (F, 3) float64, motionGraph:feature at each frame
    face_vertex_counts: np.ndarray | None  # None for point-based prims that are not meshes
    face_vertex_indices: np.ndarray | None
    local_to_world: np.ndarray  # (4, 4) row-vector convention, at the first frame
    motion_type: str
    vertex_groups: int
    components: int
    window: int
    orientation: str
    max_speed: float
    per_point: tuple[PerPointData, ...] = ()

    @property
    def frame_count(self) -> int:
        return int(self.points.shape[0])

    @property
    def vertex_count(self) -> int:
        return int(self.points.shape[1])


@dataclass(frozen=True)
class Keys:
    """A time-sampled value: times (K,) and values (K, ...); linear between keys, held
    outside them, as USD interpolates."""

    times: np.ndarray
    values: np.ndarray

    def at(self, t: np.ndarray | float) -> np.ndarray:
        t = np.asarray(t, dtype=np.float64)
        flat = self.values.reshape(len(self.times), -1)
        cols = [np.interp(t, self.times, flat[:, c]) for c in range(flat.shape[1])]
        return np.stack(cols, axis=-1).reshape(t.shape + self.values.shape[1:])


@dataclass(frozen=True)
class ForceArrow:
    path: str
    positions: Keys  # world-space origin of the prim
    forces: Keys  # world-space force vectors
    radius: float


@dataclass(frozen=True)
class Path:
    path: str
    curve: str
    route: np.ndarray  # (P, 3) world-space points of the curve's first curve
    template: str
    speed: Keys
    count: int
    loop: bool


@dataclass(frozen=True)
class Scatter:
    path: str
    regions: tuple[str, ...]
    triangles: np.ndarray  # (T, 3, 3) world-space triangles of the region's faces
    templates: tuple[str, ...]
    counts: tuple[int, ...]
    seed: int
    scale_range: tuple[float, float]


@dataclass(frozen=True)
class SceneSettings:
    path: str | None  # None when the stage has no MotionGraphScene: the schema's fallbacks
    frames: int
    constraint_weight: float
    transition_weight: float
    seed: int


@dataclass(frozen=True)
class StageData:
    """Everything motiongraph reads from an input stage."""

    file: str
    up_axis: str  # "Y" or "Z"
    meters_per_unit: float
    time_codes_per_second: float
    start_time_code: float
    end_time_code: float
    templates: dict[str, Template]
    arrows: tuple[ForceArrow, ...]
    paths: tuple[Path, ...]
    scatters: tuple[Scatter, ...]
    settings: SceneSettings
