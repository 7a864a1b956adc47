"""Tiny stages for tests, made in the test's temporary folder."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from pxr import Gf, Sdf, Usd, UsdGeom, Vt

import motiongraph  # noqa: F401  (registers the schema)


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
