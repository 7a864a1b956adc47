"""What `motiongraph preview` draws, read from an output of compose. Plain numpy out.

Per time code: every visible instance mesh, and every other visible mesh of the stage (the
ground, the scatter regions, set dressing: the scenery), as world-space triangles (faces
fanned) with one display colour per triangle; the guide lines (each MotionGraphForceArrow
as a line along its force from its world origin, with a head, and the route of each
MotionGraphPath); the parameters of a named UsdGeom.Camera; and, for the default camera,
the world bounds of the instances over the frames rendered. Only this module of the
preview imports pxr.
"""

from __future__ import annotations

import contextlib
import dataclasses
import os
from dataclasses import dataclass

import numpy as np
from pxr import Gf, Sdf, Usd, UsdGeom

from motiongraph.core.errors import ContractError, ParameterError
from motiongraph.usd.output import OutputStage
from motiongraph.usd.tokens import ARROW_TYPE, CURVE, FORCE, INSTANCES_SCOPE, PATH_TYPE

FALLBACK_COLOUR = (0.5, 0.5, 0.5)  # mid grey, for a mesh without a usable displayColor
ARROW_COLOUR = (1.0, 0.78, 0.1)
ROUTE_COLOUR = (0.1, 0.85, 1.0)
ARROW_HEAD = 0.25  # head length, as a share of the arrow's length
# The default view frames this many instances, those nearest the field's middle: framing a
# whole field of hundreds makes each a speck, and no motion shows in a contact sheet.
READABLE_INSTANCES = 5


@dataclass(frozen=True)
class _Mesh:
    """One instance's constant topology, fanned into triangles."""

    prim: Usd.Prim
    points: Usd.Attribute
    corners: np.ndarray  # (T, 3) point indices
    faces: np.ndarray  # (T,) the face each triangle comes from
    face_vertices: np.ndarray  # (T, 3) positions in faceVertexIndices of the corners
    face_count: int
    colour: UsdGeom.Primvar | None
    colours: np.ndarray | None  # (T, 3), when the colour does not change over time


def fan_triangles(counts: np.ndarray, indices: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Fan triangulation of faces: (T, 3) positions in `indices` of each triangle's corners
    and (T,) the face of each triangle. Faces with fewer than 3 vertices give none."""
    counts = np.asarray(counts, dtype=np.int64)
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]]).astype(np.int64)
    fans = np.maximum(counts - 2, 0)
    faces = np.repeat(np.arange(counts.size), fans)
    start = starts[faces]
    offset = np.arange(fans.sum()) - np.repeat(np.cumsum(fans) - fans, fans)
    corners = np.stack([start, start + offset + 1, start + offset + 2], axis=1)
    return corners.reshape(-1, 3), faces


def triangle_colours(
    interpolation: str | None,
    values: np.ndarray | None,
    corners: np.ndarray,
    faces: np.ndarray,
    face_vertices: np.ndarray,
    face_count: int,
    point_count: int,
) -> np.ndarray:
    """(T, 3) one colour per triangle from a flattened displayColor: constant, uniform (per
    face), vertex or varying (the mean of the corners') or faceVarying (the mean of the
    corners' face-vertex values). No value, or one of the wrong size, gives mid grey."""
    count = len(corners)
    values = None if values is None else np.asarray(values, dtype=np.float32).reshape(-1, 3)
    wanted = {
        "constant": 1,
        "uniform": face_count,
        "vertex": point_count,
        "varying": point_count,
        "faceVarying": int(face_vertices.max()) + 1 if count else 0,
    }
    if values is None or interpolation not in wanted or len(values) < wanted[interpolation]:
        return np.tile(np.float32(FALLBACK_COLOUR), (count, 1))
    if interpolation == "constant" or len(values) == 1:
        return np.tile(values[0], (count, 1))
    if interpolation == "uniform":
        return values[faces]
    if interpolation == "faceVarying":
        return values[face_vertices].mean(axis=1)
    return values[corners].mean(axis=1)


class SceneGeometry:
    """An output of compose, open for drawing."""

    def __init__(self, output: str | os.PathLike, prim: str | None = None) -> None:
        reader = OutputStage(output, ("seed",), prim)
        self.file = reader.file
        self._stage = reader.stage
        stage = self._stage
        self.up_axis = str(UsdGeom.GetStageUpAxis(stage))
        # In the time of the stage read: a shot's, when it sublayers the output at an offset.
        self.start, self.end = reader.stage_time(reader.start), reader.stage_time(reader.end)
        self.time_codes_per_second = float(stage.GetTimeCodesPerSecond())
        self._scope = stage.GetPrimAtPath(f"{reader.root}/{INSTANCES_SCOPE}")
        self._meshes = [
            self._mesh(prim) for prim in self._scope.GetChildren() if prim.IsA(UsdGeom.Mesh)
        ]
        self.instance_count = len(self._meshes)
        self.draw_scenery = True  # triangles() includes the stage's other meshes
        self._arrows, self._paths, self._scenery = [], [], []
        prims = iter(Usd.PrimRange(stage.GetPseudoRoot()))
        for prim in prims:
            if prim == self._scope:
                prims.PruneChildren()  # instances hold no arrows or paths
            elif prim.GetTypeName() == ARROW_TYPE:
                self._arrows.append(prim)
            elif prim.GetTypeName() == PATH_TYPE:
                self._paths.append(prim)
            elif prim.IsA(UsdGeom.Mesh):  # templates are hidden in an output: left out
                with contextlib.suppress(ContractError):  # broken scenery is not drawn
                    self._scenery.append(self._mesh(prim))

    @property
    def instance_meshes(self) -> list[_Mesh]:
        return list(self._meshes)

    @property
    def scenery_meshes(self) -> list[_Mesh]:
        """The stage's other meshes that are visible at the first time code."""
        return [
            mesh
            for mesh in self._scenery
            if UsdGeom.Imageable(mesh.prim).ComputeVisibility(self.start)
            != UsdGeom.Tokens.invisible
        ]

    # ------------------------------------------------------------------------ instances

    def _mesh(self, prim: Usd.Prim) -> _Mesh:
        mesh = UsdGeom.Mesh(prim)
        first = Usd.TimeCode.EarliestTime()
        counts = np.asarray(mesh.GetFaceVertexCountsAttr().Get(first) or [], dtype=np.int64)
        indices = np.asarray(mesh.GetFaceVertexIndicesAttr().Get(first) or [], dtype=np.int64)
        if int(counts.sum()) != indices.size or (indices.size and indices.min() < 0):
            raise ContractError(
                f"{self.file}: {prim.GetPath()} has faceVertexCounts that add up to "
                f"{int(counts.sum())} but {indices.size} faceVertexIndices; its template's "
                "topology is broken"
            )
        face_vertices, faces = fan_triangles(counts, indices)
        colour = UsdGeom.PrimvarsAPI(prim).GetPrimvar("displayColor")
        if not (colour and colour.HasValue()):
            colour = None
        varying = colour is not None and colour.ValueMightBeTimeVarying()
        result = _Mesh(
            prim=prim,
            points=mesh.GetPointsAttr(),
            corners=indices[face_vertices],
            faces=faces,
            face_vertices=face_vertices,
            face_count=counts.size,
            colour=colour,
            colours=None,
        )
        if varying:
            return result
        point_count = len(result.points.Get(first) or [])
        colours = self._colours(result, first, point_count)
        return dataclasses.replace(result, colours=colours)

    def _colours(self, mesh: _Mesh, time: Usd.TimeCode | float, point_count: int) -> np.ndarray:
        if mesh.colour is None:
            values, interpolation = None, None
        else:
            flat = mesh.colour.ComputeFlattened(time)
            values = None if flat is None else np.asarray(flat, dtype=np.float32)
            interpolation = mesh.colour.GetInterpolation()
        return triangle_colours(
            interpolation,
            values,
            mesh.corners,
            mesh.faces,
            mesh.face_vertices,
            mesh.face_count,
            point_count,
        )

    def triangles(self, time: float) -> tuple[np.ndarray, np.ndarray, int]:
        """(T, 3, 3) world-space triangles and (T, 3) display colours of every instance
        mesh visible at `time`, and how many instances they come from."""
        cache = UsdGeom.XformCache(Usd.TimeCode(time))
        triangles, colours = [], []
        scenery = self._scenery if self.draw_scenery else []
        instances = 0
        for n, mesh in enumerate([*self._meshes, *scenery]):
            if UsdGeom.Imageable(mesh.prim).ComputeVisibility(time) == UsdGeom.Tokens.invisible:
                continue
            points = np.asarray(mesh.points.Get(time), dtype=np.float64).reshape(-1, 3)
            if not len(mesh.corners):
                continue
            if mesh.corners.max() >= len(points):
                raise ContractError(
                    f"{self.file}: {mesh.prim.GetPath()} has {len(points)} points at time "
                    f"{time:g} but its faces use {int(mesh.corners.max()) + 1}"
                )
            matrix = _matrix(cache.GetLocalToWorldTransform(mesh.prim))
            world = points @ matrix[:3, :3] + matrix[3, :3]
            triangles.append(world[mesh.corners].astype(np.float32))
            colours.append(
                mesh.colours
                if mesh.colours is not None
                else self._colours(mesh, Usd.TimeCode(time), len(points))
            )
            instances += n < len(self._meshes)
        if not triangles:
            return np.zeros((0, 3, 3), np.float32), np.zeros((0, 3), np.float32), 0
        return np.concatenate(triangles), np.concatenate(colours), instances

    def instance_positions(self, time: float) -> np.ndarray:
        """(N, 3) the world origin of every instance mesh at `time` (for tests and checks)."""
        cache = UsdGeom.XformCache(Usd.TimeCode(time))
        return np.array(
            [_matrix(cache.GetLocalToWorldTransform(m.prim))[3, :3] for m in self._meshes]
        ).reshape(-1, 3)

    def bounds(self, times: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
        """The world-aligned box (lo, hi) of every visible instance over `times`, or None
        when there is none."""
        purposes = [UsdGeom.Tokens.default_, UsdGeom.Tokens.render]
        lo, hi = np.full(3, np.inf), np.full(3, -np.inf)
        for t in np.asarray(times, dtype=np.float64).ravel():
            cache = UsdGeom.BBoxCache(Usd.TimeCode(float(t)), purposes)
            box = cache.ComputeWorldBound(self._scope).ComputeAlignedRange()
            if box.IsEmpty():
                continue
            lo = np.minimum(lo, np.array(box.GetMin()))
            hi = np.maximum(hi, np.array(box.GetMax()))
        return (lo, hi) if np.all(lo <= hi) else None

    def readable_bounds(
        self, times: np.ndarray, count: int = READABLE_INSTANCES
    ) -> tuple[np.ndarray, np.ndarray] | None:
        """The box (lo, hi) over `times` of the `count` instances nearest the middle of the
        field (horizontally, at the first time): the default view, in which motion reads.
        All of them (bounds()) when there are no more than `count`."""
        times = np.asarray(times, dtype=np.float64).ravel()
        if self.instance_count <= count:
            return self.bounds(times)
        positions = self.instance_positions(float(times[0]))
        flat = np.delete(positions, 2 if self.up_axis == "Z" else 1, axis=1)
        distance = np.linalg.norm(flat - np.median(flat, axis=0), axis=1)
        nearest = np.sort(np.argsort(distance, kind="stable")[:count])
        purposes = [UsdGeom.Tokens.default_, UsdGeom.Tokens.render]
        lo, hi = np.full(3, np.inf), np.full(3, -np.inf)
        for t in times:
            cache = UsdGeom.BBoxCache(Usd.TimeCode(float(t)), purposes)
            for index in nearest:
                box = cache.ComputeWorldBound(self._meshes[index].prim).ComputeAlignedRange()
                if not box.IsEmpty():
                    lo = np.minimum(lo, np.array(box.GetMin()))
                    hi = np.maximum(hi, np.array(box.GetMax()))
        return (lo, hi) if np.all(lo <= hi) else None

    # ------------------------------------------------------------------------ guides

    def guide_lines(self, time: float, arrow_length: float) -> tuple[np.ndarray, np.ndarray]:
        """(S, 2, 3) world-space segments and (S, 3) colours: every force arrow, from its
        world origin along its force at `time` times arrow_length (stage units per unit of
        strength), with a head; and the route (first curve) of every path."""
        segments, colours = [], []
        cache = UsdGeom.XformCache(Usd.TimeCode(time))
        origins, forces = [], []
        for prim in self._arrows:
            force = prim.GetAttribute(FORCE).Get(time)
            if force is None:
                continue
            origins.append(_matrix(cache.GetLocalToWorldTransform(prim))[3, :3])
            forces.append(np.asarray(force, dtype=np.float64))
        if origins:
            arrows = arrow_segments(
                np.array(origins), np.array(forces) * arrow_length, _up(self.up_axis)
            )
            segments.append(arrows)
            colours.append(np.tile(ARROW_COLOUR, (len(arrows), 1)))
        for prim in self._paths:
            route = route_points(self._stage, prim)
            if route is not None and len(route) >= 2:
                segments.append(np.stack([route[:-1], route[1:]], axis=1))
                colours.append(np.tile(ROUTE_COLOUR, (len(route) - 1, 1)))
        if not segments:
            return np.zeros((0, 2, 3)), np.zeros((0, 3))
        return np.concatenate(segments), np.concatenate(colours).astype(np.float32)

    # ------------------------------------------------------------------------ camera

    def camera(self, path: str, time: float) -> dict:
        """The parameters of the UsdGeom.Camera at `path` at `time`, as plain data:
        cameraToWorld (4, 4; USD's row-vector convention), focalLength,
        horizontalAperture, verticalAperture, near and far."""
        prim_path = Sdf.Path(path) if Sdf.Path.IsValidPathString(path) else Sdf.Path()
        if not (prim_path.IsAbsolutePath() and prim_path.IsPrimPath()):
            raise ParameterError(
                f"The 'camera' parameter must be an absolute prim path such as /World/Cam. "
                f"Got {path!r} instead."
            )
        prim = self._stage.GetPrimAtPath(prim_path)
        if not prim:
            raise ParameterError(f"{self.file}: has no prim {path}; give a Camera prim's path")
        if not prim.IsA(UsdGeom.Camera):
            kind = f"a {prim.GetTypeName()}" if prim.GetTypeName() else "a typeless prim"
            raise ParameterError(f"{self.file}: {path} is {kind}, not a Camera; give a Camera")
        camera = UsdGeom.Camera(prim).GetCamera(Usd.TimeCode(time))
        if camera.projection != Gf.Camera.Perspective:
            raise ParameterError(
                f"{self.file}: {path} is an orthographic camera; preview renders perspective "
                "cameras only"
            )
        clipping = camera.clippingRange
        return {
            "cameraToWorld": _matrix(camera.transform),
            "focalLength": float(camera.focalLength),
            "horizontalAperture": float(camera.horizontalAperture),
            "verticalAperture": float(camera.verticalAperture),
            "near": float(clipping.min),
            "far": float(clipping.max),
        }


def arrow_segments(origins: np.ndarray, vectors: np.ndarray, up: np.ndarray) -> np.ndarray:
    """(3A, 2, 3): per arrow its shaft from origin to origin + vector and two head strokes
    spread across it, horizontally (about another axis when the vector is vertical). Arrows
    of no length give no segments."""
    origins = np.asarray(origins, dtype=np.float64).reshape(-1, 3)
    vectors = np.asarray(vectors, dtype=np.float64).reshape(-1, 3)
    length = np.linalg.norm(vectors, axis=1)
    keep = length > 1e-12
    origins, vectors, length = origins[keep], vectors[keep], length[keep]
    direction = vectors / length[:, None] if len(length) else vectors
    side = np.cross(direction, up)
    vertical = np.linalg.norm(side, axis=1) < 1e-6
    side[vertical] = np.cross(direction[vertical], np.roll(up, 1))
    side /= np.maximum(np.linalg.norm(side, axis=1), 1e-12)[:, None]
    tip = origins + vectors
    back = tip - ARROW_HEAD * vectors
    spread = (0.5 * ARROW_HEAD * length)[:, None] * side
    shaft = np.stack([origins, tip], axis=1)
    left = np.stack([tip, back + spread], axis=1)
    right = np.stack([tip, back - spread], axis=1)
    return np.concatenate([shaft, left, right])


def route_points(stage: Usd.Stage, prim: Usd.Prim) -> np.ndarray | None:
    """(P, 3) world points of the first curve of a MotionGraphPath's curve (the route compose
    followed: read._read_path), or None when it has none of at least 2 points."""
    rel = prim.GetRelationship(CURVE)
    targets = rel.GetForwardedTargets() if rel else []
    curve = stage.GetPrimAtPath(targets[0]) if targets else None
    if not curve or not curve.IsA(UsdGeom.BasisCurves):
        return None
    curves = UsdGeom.BasisCurves(curve)
    first = Usd.TimeCode.EarliestTime()
    counts = np.asarray(curves.GetCurveVertexCountsAttr().Get(first) or [], dtype=np.int64)
    points = np.asarray(curves.GetPointsAttr().Get(first) or [], dtype=np.float64)
    if not counts.size or counts[0] < 2 or points.shape[0] < counts[0]:
        return None
    matrix = _matrix(curves.ComputeLocalToWorldTransform(first))
    return points[: counts[0]].reshape(-1, 3) @ matrix[:3, :3] + matrix[3, :3]


def _up(axis: str) -> np.ndarray:
    return np.array([0.0, 0.0, 1.0]) if axis == "Z" else np.array([0.0, 1.0, 0.0])


def _matrix(matrix) -> np.ndarray:
    return np.array(matrix, dtype=np.float64).reshape(4, 4)
