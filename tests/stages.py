"""Helpers that build tiny stages and templates for tests (plain functions; the shared
fixtures are in conftest.py)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from pxr import Gf, Sdf, Usd, UsdGeom, Vt

import motiongraph.usd  # noqa: F401  (registers the schema)
from motiongraph.core.stage_data import Template


def wave_points(nu: int = 8, nv: int = 5, frames: int = 60, seed: int = 0) -> np.ndarray:
    """A sheet waving with two incommensurate frequencies, pinned at u = 0: (F, V, 3)."""
    rng = np.random.default_rng(seed)
    u, v = np.meshgrid(np.linspace(0, 2, nu), np.linspace(0, 1, nv), indexing="ij")
    u, v = u.ravel(), v.ravel()
    t = np.arange(frames)[:, None] / 24.0
    phase = rng.uniform(0, 1)
    z = 0.3 * u * np.sin(4.6 * t + 3 * u + phase) + 0.15 * u * v * np.sin(7.4 * t + 5 * v)
    x = np.broadcast_to(u, z.shape)
    y = np.broadcast_to(v, z.shape)
    return np.stack([x, y, z], axis=2).astype(np.float32)


def grid_faces(nu: int, nv: int) -> tuple[np.ndarray, np.ndarray]:
    q = np.arange(nu * nv).reshape(nu, nv)
    quads = np.stack([q[:-1, :-1], q[1:, :-1], q[1:, 1:], q[:-1, 1:]], axis=-1).reshape(-1, 4)
    return np.full(len(quads), 4, dtype=np.int32), quads.ravel().astype(np.int32)


def define_template(
    stage: Usd.Stage,
    path: str = "/Templates/Sheet",
    nu: int = 8,
    nv: int = 5,
    frames: int = 60,
    first_time: int = 1,
    feature_keys: dict[int, tuple[float, float, float]] | None = None,
    seed: int = 0,
) -> UsdGeom.Mesh:
    mesh = UsdGeom.Mesh.Define(stage, path)
    counts, indices = grid_faces(nu, nv)
    mesh.CreateFaceVertexCountsAttr(Vt.IntArray.FromNumpy(counts))
    mesh.CreateFaceVertexIndicesAttr(Vt.IntArray.FromNumpy(indices))
    points = mesh.CreatePointsAttr()
    for f, frame in enumerate(wave_points(nu, nv, frames, seed)):
        points.Set(Vt.Vec3fArray.FromNumpy(frame), first_time + f)
    mesh.GetPrim().ApplyAPI("MotionGraphTemplateAPI")
    feature = mesh.GetPrim().GetAttribute("motionGraph:feature")
    for t, value in (feature_keys or {first_time: (0.5, 0, 0)}).items():
        feature.Set(Gf.Vec3f(*value), t)
    return mesh


def define_flight(stage: Usd.Stage, frames: int, speed: float, max_speed: float = 1.0) -> None:
    """A dynamic template /Templates/Bird and a MotionGraphPath /World/Flight of two birds
    along a straight 20-unit route /World/Route at height 1."""
    bird = define_template(stage, "/Templates/Bird", frames=frames, feature_keys={1: (0, 0, 0.5)})
    bird.GetPrim().GetAttribute("motionGraph:motionType").Set("dynamic")
    bird.GetPrim().GetAttribute("motionGraph:maxSpeed").Set(max_speed)
    route = UsdGeom.BasisCurves.Define(stage, "/World/Route")
    route.CreatePointsAttr([(0, 1, 0), (20, 1, 0)])
    route.CreateCurveVertexCountsAttr([2])
    path = stage.DefinePrim("/World/Flight", "MotionGraphPath")
    path.GetRelationship("motionGraph:curve").SetTargets(["/World/Route"])
    path.GetRelationship("motionGraph:template").SetTargets(["/Templates/Bird"])
    path.GetAttribute("motionGraph:count").Set(2)
    path.GetAttribute("motionGraph:speed").Set(speed)


def make_stage(folder: Path, name: str = "scene.usda", up_axis: str = "Y", **kwargs) -> Path:
    """A stage with one template, an arrow, a ground region, a scatter and a scene prim."""
    file = folder / name
    stage = Usd.Stage.CreateNew(str(file))
    UsdGeom.SetStageUpAxis(stage, up_axis)
    stage.SetStartTimeCode(1)
    stage.SetEndTimeCode(100)
    define_template(stage, **kwargs)
    arrow = stage.DefinePrim("/World/Wind", "MotionGraphForceArrow")
    UsdGeom.XformCommonAPI(arrow).SetTranslate((0, 0, 0))
    arrow.GetAttribute("motionGraph:force").Set(Gf.Vec3f(0.5, 0, 0), 1)
    arrow.GetAttribute("motionGraph:force").Set(Gf.Vec3f(0, 0, 0.8), 50)
    ground = UsdGeom.Mesh.Define(stage, "/World/Ground")
    if up_axis == "Y":
        ground.CreatePointsAttr([(-10, 0, -10), (10, 0, -10), (10, 0, 10), (-10, 0, 10)])
    else:
        ground.CreatePointsAttr([(-10, -10, 0), (10, -10, 0), (10, 10, 0), (-10, 10, 0)])
    ground.CreateFaceVertexCountsAttr([4])
    ground.CreateFaceVertexIndicesAttr([0, 1, 2, 3])
    scatter = stage.DefinePrim("/World/Scatter", "MotionGraphScatter")
    scatter.GetRelationship("motionGraph:region").SetTargets([Sdf.Path("/World/Ground")])
    scatter.GetRelationship("motionGraph:templates").SetTargets(
        [Sdf.Path(kwargs.get("path", "/Templates/Sheet"))]
    )
    scatter.GetAttribute("motionGraph:counts").Set(Vt.IntArray([4]))
    stage.DefinePrim("/World/Scene", "MotionGraphScene").GetAttribute("motionGraph:frames").Set(100)
    stage.GetRootLayer().Save()
    return file


def instance_prims(stage):
    scope = stage.GetPrimAtPath("/MotionGraph/Instances")
    return list(scope.GetChildren()) if scope else []


def points_of(file, frames: int = 100):
    """Each instance's points at time codes 1..frames, by name."""
    stage = Usd.Stage.Open(str(file))
    return {
        p.GetName(): np.array(
            [np.asarray(p.GetAttribute("points").Get(t)) for t in range(1, frames + 1)]
        )
        for p in instance_prims(stage)
    }


def turning_stage(tmp_path, orientation, circling=True):
    """Eight sheets under one arrow that turns from +X to +Z halfway through 160 frames.
    With `circling`, the sheet bends toward its feature, which circles the horizontal plane
    over its 240-frame clip, and flaps with a period of 8 frames, so frames of like feature
    look alike; otherwise it waves with a constant feature along +X."""
    file = make_stage(tmp_path, frames=240)
    stage = Usd.Stage.Open(str(file))
    template = stage.GetPrimAtPath("/Templates/Sheet")
    if circling:
        points, angles = bending_sheet(240)
        attr = template.GetAttribute("points")
        feature = template.GetAttribute("motionGraph:feature")
        feature.Clear()
        for f in range(240):
            attr.Set(Vt.Vec3fArray.FromNumpy(points[f]), f + 1)
            feature.Set(Gf.Vec3f(0.6 * np.cos(angles[f]), 0, 0.6 * np.sin(angles[f])), f + 1)
    template.GetAttribute("motionGraph:orientation").Set(orientation)
    force = stage.GetPrimAtPath("/World/Wind").GetAttribute("motionGraph:force")
    force.Clear()
    for t, value in {1: (0.6, 0, 0), 75: (0.6, 0, 0), 85: (0, 0, 0.6), 160: (0, 0, 0.6)}.items():
        force.Set(Gf.Vec3f(*value), t)
    stage.GetPrimAtPath("/World/Scatter").GetAttribute("motionGraph:counts").Set(Vt.IntArray([8]))
    stage.GetPrimAtPath("/World/Scene").GetAttribute("motionGraph:frames").Set(160)
    stage.Save()
    return file


def bending_sheet(frames):
    u, v = np.meshgrid(np.linspace(0, 1, 8), np.linspace(0, 1, 5), indexing="ij")
    u, v = u.ravel(), v.ravel()
    f = np.arange(frames)[:, None]
    angles = 2 * np.pi * np.arange(frames) / frames
    bend = 0.5 * u * u
    flap = 0.08 * u * np.sin(2 * np.pi * f / 8 + 2 * u)
    x = u + bend * np.cos(angles)[:, None]
    z = bend * np.sin(angles)[:, None] + flap
    y = np.broadcast_to(v, x.shape)
    return np.stack([x, y, z], axis=2).astype(np.float32), angles


def played_features(out, data, instances):
    stage = Usd.Stage.Open(str(out))
    template = data.templates["/Templates/Sheet"]
    result = {}
    for inst in instances:
        prim = stage.GetPrimAtPath(f"/MotionGraph/Instances/{inst.name}")
        frames = [prim.GetAttribute("motionGraph:sourceFrames").Get(t)[0] for t in range(1, 161)]
        result[inst.name] = template.features[np.asarray(frames) - 1]
    return result


def template(points, counts=None, indices=None, **settings) -> Template:
    """A Template made directly (no stage): frames from time code 1, features zero."""
    frames = points.shape[0]
    values = dict(vertex_groups=0, components=0, window=1)
    values.update(settings)
    return Template(
        path="/T",
        times=np.arange(1, frames + 1, dtype=np.float64),
        points=points.astype(np.float32),
        features=np.zeros((frames, 3)),
        face_vertex_counts=counts,
        face_vertex_indices=indices,
        local_to_world=np.eye(4),
        motion_type="static",
        orientation="alignToFlow",
        max_speed=1.0,
        **values,
    )
