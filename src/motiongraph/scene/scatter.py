"""Placement of scattered instances (shared/SCHEMA.md, MotionGraphScatter).

Each instance draws a scale uniform in scaleRange and a yaw uniform in [0, 360), then a
position uniform over the region's area (a triangle chosen by area, then a uniform point in
it) by dart throwing: a candidate is kept when its footprint overlaps no footprint placed
before. A footprint is the horizontal bounding circle, about the template's local origin, of
all its frames' points, times the instance's scale; two overlap when their horizontal
distance is less than the sum of their radii (touching is allowed).

Scatters are placed in prim-path order, each avoiding every footprint placed before it.
Within a scatter, instances go in template order, then by number, and each draws from its
own numpy Generator, seeded by the scatter's seed, the template's path and its number. So a
seed gives the same placement, and raising a count (of a scatter's last template, or of its
only one) adds instances without moving any placed before: an edit keeps what it can.
(Instance names are numbered per template over all scatters and then paths, so the same
template's instances in later scatters and paths are renamed, and planned anew.)
"""

from __future__ import annotations

import hashlib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from motiongraph.core.errors import ContractError, Problem
from motiongraph.core.stage_data import Scatter, Template
from motiongraph.scene.axes import horizontal_coordinates

if TYPE_CHECKING:
    from scipy.spatial import cKDTree

# Candidates tried for one instance before the region counts as full. They are drawn in
# batches that start small (most instances fit at the first try) and double up to BATCH.
MAX_TRIES = 2000
FIRST_BATCH = 4
BATCH = 128
# Once the region is known to be full, instances whose footprint is at least this fraction
# of one that found no room are counted as not fitting without trying (the count in the
# error message only; it keeps a hopeless request from costing MAX_TRIES per instance).
_HOPELESS_FRACTION = 0.98


@dataclass(frozen=True)
class Placement:
    """Where one scattered instance stands."""

    scatter: str  # the scatter prim's path
    template: str  # the template's path
    index: int  # its number among this scatter's instances of the template, in draw order
    position: np.ndarray  # (3,) world space, on the region
    yaw: float  # degrees in [0, 360), about the up axis
    scale: float
    radius: float  # its footprint's radius in world units (template footprint x scale)


def footprint_radius(template: Template, up_axis: str) -> float:
    """Radius of the horizontal circle about the local origin that holds every frame's points."""
    horizontal = horizontal_coordinates(template.points, up_axis)
    return float(np.sqrt(np.max(np.sum(horizontal**2, axis=-1)))) if horizontal.size else 0.0


def sample_region(
    triangles: np.ndarray,
    count: int,
    rng: np.random.Generator,
    cumulative: np.ndarray | None = None,
) -> np.ndarray:
    """count points (count, 3) uniform over the area of triangles (T, 3, 3).

    cumulative: the triangles' cumulative areas, normalized to end at 1 (region_cdf), when
    the caller samples the same region many times.
    """
    if cumulative is None:
        cumulative = region_cdf(triangles)
    chosen = np.minimum(
        np.searchsorted(cumulative, rng.random(count), side="right"), len(cumulative) - 1
    )
    u, v = rng.random((2, count))
    # Fold the unit square onto the triangle u + v <= 1: uniform barycentric coordinates.
    outside = u + v > 1
    u, v = np.where(outside, 1 - u, u), np.where(outside, 1 - v, v)
    a, b, c = (triangles[chosen, k] for k in range(3))
    return a + u[:, None] * (b - a) + v[:, None] * (c - a)


def region_cdf(triangles: np.ndarray) -> np.ndarray:
    """Cumulative triangle areas over the total: a triangle is chosen in proportion to its area."""
    cumulative = np.cumsum(triangle_areas(triangles))
    return cumulative / cumulative[-1]


def triangle_areas(triangles: np.ndarray) -> np.ndarray:
    t = np.asarray(triangles, dtype=np.float64)
    return 0.5 * np.linalg.norm(np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0]), axis=-1)


def place_scatters(
    scatters: Sequence[Scatter], templates: Mapping[str, Template], up_axis: str
) -> list[Placement]:
    """Every scattered instance of the stage, scatters in prim-path order, without overlaps.

    Raises ContractError, naming the scatter and how many instances fit, when a region
    cannot hold its counts.
    """
    radii = {path: footprint_radius(t, up_axis) for path, t in templates.items()}
    occupied = Footprints()
    placements: list[Placement] = []
    for scatter in sorted(scatters, key=lambda s: s.path):
        placements += _place_scatter(scatter, radii, occupied, up_axis)
    return placements


def _place_scatter(
    scatter: Scatter, radii: Mapping[str, float], occupied: Footprints, up_axis: str
) -> list[Placement]:
    total = int(sum(scatter.counts))
    if total == 0:
        return []
    if not triangle_areas(scatter.triangles).sum() > 0:
        raise ContractError(
            Problem(
                scatter.path,
                "",
                f"the region ({', '.join(scatter.regions)}) has no area; it needs faces to "
                "place instances on",
            )
        )
    which = np.repeat(np.arange(len(scatter.templates)), scatter.counts)
    index = np.concatenate([np.arange(c) for c in scatter.counts])
    rngs = [
        _instance_rng(scatter, scatter.templates[t], int(i))
        for t, i in zip(which, index, strict=True)
    ]
    scales = np.array([rng.uniform(*scatter.scale_range) for rng in rngs])
    yaws = np.array([rng.uniform(0.0, 360.0) for rng in rngs])
    base = np.array([radii[t] for t in scatter.templates])
    radius = base[which] * scales

    triangles = np.asarray(scatter.triangles, dtype=np.float64)
    cumulative = region_cdf(triangles)
    placed: dict[int, np.ndarray] = {}
    hopeless = np.inf  # the smallest footprint radius that found no room
    for i in range(total):
        if radius[i] >= _HOPELESS_FRACTION * hopeless:
            continue
        position = _throw(triangles, cumulative, rngs[i], occupied, radius[i], up_axis)
        if position is None:
            hopeless = min(hopeless, radius[i])
            continue
        occupied.add(horizontal_coordinates(position, up_axis), radius[i])
        placed[int(i)] = position
    if len(placed) < total:
        raise ContractError(
            Problem(scatter.path, "", _full_message(scatter, base, which, placed, total))
        )
    return [
        Placement(
            scatter=scatter.path,
            template=scatter.templates[which[i]],
            index=int(index[i]),
            position=placed[i],
            yaw=float(yaws[i]),
            scale=float(scales[i]),
            radius=float(radius[i]),
        )
        for i in range(total)  # in template order, then draw order
    ]


def _instance_rng(scatter: Scatter, template: str, index: int) -> np.random.Generator:
    digest = hashlib.sha256(template.encode()).digest()
    key = int.from_bytes(digest[:8], "little")
    return np.random.default_rng([scatter.seed & 0xFFFF_FFFF_FFFF_FFFF, key, index])


def _throw(
    triangles: np.ndarray,
    cumulative: np.ndarray,
    rng: np.random.Generator,
    occupied: Footprints,
    radius: float,
    up_axis: str,
) -> np.ndarray | None:
    """The first of up to MAX_TRIES uniform candidates whose footprint is free, or None."""
    tried, batch = 0, FIRST_BATCH
    while tried < MAX_TRIES:
        candidates = sample_region(triangles, min(batch, MAX_TRIES - tried), rng, cumulative)
        free = ~occupied.overlaps(horizontal_coordinates(candidates, up_axis), radius)
        if free.any():
            return candidates[int(np.argmax(free))]
        tried, batch = tried + len(candidates), min(2 * batch, BATCH)
    return None


def _full_message(
    scatter: Scatter,
    base: np.ndarray,
    which: np.ndarray,
    placed: Mapping[int, np.ndarray],
    total: int,
) -> str:
    got = np.bincount(which[list(placed)], minlength=len(scatter.templates))
    parts = [
        f"{t}: {got[k]} of {scatter.counts[k]}, footprint radius {base[k]:.3g}"
        for k, t in enumerate(scatter.templates)
    ]
    low, high = scatter.scale_range
    scales = f"at scale 1, scales {low:g} to {high:g}" if low != high else f"x scale {low:g}"
    return (
        f"the region holds only {len(placed)} of the {total} instances asked "
        f"for ({'; '.join(parts)}; {scales}); enlarge motionGraph:region or lower "
        "motionGraph:counts"
    )


class Footprints:
    """Horizontal circles placed so far, for overlap tests of many candidates at once.

    The circles sit in KD-trees whose sizes fall by at least half from one to the next (the
    logarithmic method: a full buffer of new circles becomes a tree, merged with the trees
    no larger than it), plus a short buffer of the newest circles tested by brute force. So
    adding n circles costs O(n log^2 n) and a test looks at O(log n) trees.
    """

    BUFFER = 64

    def __init__(self) -> None:
        self._levels: list[_Level] = []
        self._new_xy: list[np.ndarray] = []
        self._new_radii: list[float] = []

    def __len__(self) -> int:
        return sum(len(level.radii) for level in self._levels) + len(self._new_radii)

    def add(self, xy: np.ndarray, radius: float) -> None:
        self._new_xy.append(np.asarray(xy, dtype=np.float64))
        self._new_radii.append(float(radius))
        if len(self._new_radii) >= self.BUFFER:
            xy, radii = np.array(self._new_xy), np.array(self._new_radii)
            while self._levels and len(self._levels[-1].radii) <= len(radii):
                smaller = self._levels.pop()
                xy, radii = (
                    np.concatenate([smaller.tree.data, xy]),
                    np.concatenate([smaller.radii, radii]),
                )
            # Imported here: scipy.spatial takes half a second, which a scene of fewer than
            # BUFFER instances (and `motiongraph validate` on it) never needs.
            from scipy.spatial import cKDTree

            self._levels.append(_Level(cKDTree(xy), radii, float(radii.max())))
            self._new_xy, self._new_radii = [], []

    def overlaps(self, xy: np.ndarray, radius: float) -> np.ndarray:
        """Whether a circle of this radius at each of xy (B, 2) overlaps a placed one: (B,)."""
        hit = np.zeros(len(xy), dtype=bool)
        for level in self._levels:
            # Every circle that overlaps lies within radius + the level's largest radius.
            near = level.tree.query_ball_point(xy, radius + level.max_radius)
            sizes = np.fromiter((len(n) for n in near), dtype=np.int64, count=len(near))
            if not sizes.any():
                continue
            i = np.repeat(np.arange(len(xy)), sizes)
            j = np.concatenate([n for n in near if n]).astype(np.int64)
            distance = np.linalg.norm(xy[i] - level.tree.data[j], axis=-1)
            hit[i[distance < radius + level.radii[j]]] = True
        if self._new_radii:
            new_xy, new_radii = np.array(self._new_xy), np.array(self._new_radii)
            distance = np.linalg.norm(xy[:, None, :] - new_xy[None], axis=-1)
            hit |= (distance < radius + new_radii).any(axis=1)
        return hit


@dataclass(frozen=True)
class _Level:
    tree: cKDTree
    radii: np.ndarray
    max_radius: float
