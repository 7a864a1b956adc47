"""What `motiongraph edit` shows, read from USD. Plain numpy out.

From an output of compose: every instance as its triangles, one display colour and its
world-space points at every output time code, and the stage's other visible meshes (the
ground, the scatter regions) as they are at the first time code. From any stage (the edit
layer, before its recompose has finished): every force arrow's world position, force and
radius at every time code and the times of its keys, and the route of every path.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np
from pxr import Gf, Sdf, Usd, UsdGeom

from motiongraph.usd.read import open_stage
from motiongraph.usd.scene_geometry import SceneGeometry, route_points
from motiongraph.usd.tokens import ARROW_TYPE, CURVE, FORCE, NS, PATH_TYPE, RADIUS, SCATTER_TYPE

TRANSLATE = "xformOp:translate"
MOTION_TYPE = NS + "motionType"
REGION = NS + "region"


@dataclass(frozen=True)
class MeshView:
    name: str
    triangles: np.ndarray  # (T, 3) point indices
    colour: tuple[float, float, float]  # linear RGB, the mean of its display colours
    points: np.ndarray  # (L, V, 3) float32 world points, one row per time code (L = 1: still)


@dataclass(frozen=True)
class ArrowView:
    path: str
    positions: np.ndarray  # (L, 3) world origin at each time code
    forces: np.ndarray  # (L, 3) world force at each time code
    radius: float
    keys: tuple[float, ...]  # the time codes its force or position is keyed at


@dataclass(frozen=True)
class OutputView:
    start: float  # the output's first time code
    time_codes_per_second: float
    up_axis: str
    instances: tuple[MeshView, ...]
    scenery: tuple[MeshView, ...]

    @property
    def frames(self) -> int:
        return self.instances[0].points.shape[0] if self.instances else 1


def read_output_view(
    output: str | os.PathLike,
    earlier: OutputView | None = None,
    changed: frozenset[str] = frozenset(),
) -> OutputView:
    """An output of compose, as the editor's viewport plays it. The instances of `earlier`
    (a view of the same output before an edit) are kept but for those named in `changed`:
    reading the points of a field of flags takes longer than an edit's recompose."""
    geometry = SceneGeometry(output)
    times = np.arange(geometry.start, geometry.end + 1.0)
    kept = {}
    if earlier is not None and earlier.frames == len(times) and earlier.start == times[0]:
        kept = {mesh.name: mesh for mesh in earlier.instances}
    instances = tuple(
        kept[mesh.prim.GetName()]
        if mesh.prim.GetName() in kept and mesh.prim.GetName() not in changed
        else _mesh_view(mesh, times)
        for mesh in geometry.instance_meshes
    )
    scenery = tuple(_mesh_view(mesh, times[:1]) for mesh in geometry.scenery_meshes)
    return OutputView(
        start=geometry.start,
        time_codes_per_second=geometry.time_codes_per_second,
        up_axis=geometry.up_axis,
        instances=instances,
        scenery=scenery,
    )


def _mesh_view(mesh, times: np.ndarray) -> MeshView:
    xformable = UsdGeom.Xformable(mesh.prim)
    moving = xformable.TransformMightBeTimeVarying()
    points = []
    for t in times:
        if moving or not points:
            matrix = np.array(xformable.ComputeLocalToWorldTransform(float(t))).reshape(4, 4)
        local = np.asarray(mesh.points.Get(float(t)), dtype=np.float64).reshape(-1, 3)
        points.append((local @ matrix[:3, :3] + matrix[3, :3]).astype(np.float32))
    colours = mesh.colours if mesh.colours is not None else np.full((1, 3), 0.5)
    return MeshView(
        name=mesh.prim.GetName(),
        triangles=np.asarray(mesh.corners, dtype=np.int32),
        colour=tuple(float(c) for c in np.mean(colours, axis=0)),
        points=np.stack(points),
    )


def read_guides(
    stage_file: str | os.PathLike, times: np.ndarray
) -> tuple[tuple[ArrowView, ...], tuple[np.ndarray, ...]]:
    """Every active force arrow of the stage at `times`, and every path's route ((P, 3)
    world points of its curve's first curve)."""
    stage = open_stage(stage_file)
    arrows, routes = [], []
    for prim in stage.Traverse():
        if prim.GetTypeName() == ARROW_TYPE:
            arrows.append(_arrow_view(prim, times))
        elif prim.GetTypeName() == PATH_TYPE:
            route = route_points(stage, prim)
            if route is not None:
                routes.append(route)
    return tuple(arrows), tuple(routes)


def _arrow_view(prim: Usd.Prim, times: np.ndarray) -> ArrowView:
    force_attr = prim.GetAttribute(FORCE)
    xformable = UsdGeom.Xformable(prim)
    positions, forces = [], []
    for t in times:
        matrix = np.array(xformable.ComputeLocalToWorldTransform(float(t))).reshape(4, 4)
        positions.append(matrix[3, :3])
        force = force_attr.Get(float(t)) if force_attr else None
        forces.append((0.0, 0.0, 0.0) if force is None else tuple(force))
    keys = set(force_attr.GetTimeSamples()) if force_attr else set()
    translate = prim.GetAttribute(TRANSLATE)
    if translate:
        keys |= set(translate.GetTimeSamples())
    radius = prim.GetAttribute(RADIUS).Get() if prim.GetAttribute(RADIUS) else None
    return ArrowView(
        path=str(prim.GetPath()),
        positions=np.array(positions, dtype=np.float64),
        forces=np.array(forces, dtype=np.float64),
        radius=float(radius or 0.0),
        keys=tuple(sorted(float(k) for k in keys)),
    )


@dataclass(frozen=True)
class StageInfo:
    up_axis: str
    start: float
    end: float
    arrow_parent: str  # where the editor puts new arrows: under the default prim
    path_parent: str  # and new paths
    ground: tuple[np.ndarray, np.ndarray] | None  # the world box (lo, hi) of _ground_box
    walkers: tuple[str, ...]  # the dynamic templates, which a drawn path can take


def read_stage_info(stage_file: str | os.PathLike) -> StageInfo:
    stage = open_stage(stage_file)
    default = stage.GetDefaultPrim()
    box = _ground_box(stage, default)
    return StageInfo(
        up_axis=str(UsdGeom.GetStageUpAxis(stage)),
        start=float(stage.GetStartTimeCode()),
        end=float(stage.GetEndTimeCode()),
        arrow_parent=f"{default.GetPath() if default else ''}/Arrows",
        path_parent=f"{default.GetPath() if default else ''}/Paths",
        ground=None if box.IsEmpty() else (np.array(box.GetMin()), np.array(box.GetMax())),
        walkers=tuple(
            str(prim.GetPath())
            for prim in stage.Traverse()
            if prim.HasAttribute(MOTION_TYPE) and prim.GetAttribute(MOTION_TYPE).Get() == "dynamic"
        ),
    )


def _ground_box(stage: Usd.Stage, default: Usd.Prim) -> Gf.Range3d:
    """The world box of the scatter regions and the paths' routes, where the crowd stands
    and walks; of the default prim (or the stage) when it has none."""
    cache = UsdGeom.BBoxCache(stage.GetStartTimeCode(), [UsdGeom.Tokens.default_])
    grounds = []
    for prim in stage.Traverse():
        if prim.GetTypeName() in (SCATTER_TYPE, PATH_TYPE):
            rel = prim.GetRelationship(REGION if prim.GetTypeName() == SCATTER_TYPE else CURVE)
            grounds += [stage.GetPrimAtPath(t) for t in (rel.GetForwardedTargets() if rel else [])]
    box = Gf.Range3d()
    for prim in [p for p in grounds if p] or [default if default else stage.GetPseudoRoot()]:
        box.UnionWith(cache.ComputeWorldBound(prim).ComputeAlignedRange())
    return box


def to_parent_space(
    stage_file: str | os.PathLike, prim_path: str, point: np.ndarray, time: float
) -> tuple[float, float, float]:
    """A world point in the space of the parent of the prim at prim_path (of its nearest
    ancestor that exists), at `time`: the xformOp:translate that puts the prim there."""
    stage = open_stage(stage_file)
    ancestor = Sdf.Path(prim_path).GetParentPath()
    while not stage.GetPrimAtPath(ancestor):
        ancestor = ancestor.GetParentPath()
    matrix = UsdGeom.XformCache(float(time)).GetLocalToWorldTransform(stage.GetPrimAtPath(ancestor))
    inverse = np.array(matrix.GetInverse()).reshape(4, 4)
    return tuple(float(v) for v in np.asarray(point) @ inverse[:3, :3] + inverse[3, :3])


def free_prim_path(stage_file: str | os.PathLike, stem: str) -> str:
    """stem1, stem2, ...: the first that names no prim on the stage, active or not."""
    stage = open_stage(stage_file)
    n = 1
    while stage.GetPrimAtPath(f"{stem}{n}"):
        n += 1
    return f"{stem}{n}"
