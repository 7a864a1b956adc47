"""A path drawn in the editor: a MotionGraphPath over a new linear BasisCurves route, written
into the edit layer through the same checked edit as the force arrows (arrow_keys.editing)."""

from __future__ import annotations

import os

import numpy as np
from pxr import Sdf, UsdGeom, Vt

from motiongraph.core.errors import ContractError
from motiongraph.usd.arrow_keys import define_parents, editing
from motiongraph.usd.tokens import CURVE, NS, PATH_TYPE

ROUTE = "Route"  # the path prim's child that holds its curve


def add_path(
    stage_file: str | os.PathLike,
    prim_path: str,
    layer_file: str | os.PathLike,
    points: np.ndarray,
    template: str,
    count: int = 1,
    speed: float = 0.5,
) -> str:
    """Define a MotionGraphPath at prim_path whose route is the polyline `points` (P, 3, in
    the space of prim_path's parent), walked by `count` instances of `template`."""
    path = Sdf.Path(prim_path)
    points = np.asarray(points, dtype=np.float32).reshape(-1, 3)
    if len(points) < 2:
        raise ContractError(f"{path}: a route needs at least 2 points; got {len(points)}")
    with editing(stage_file, layer_file, False, path) as stage:
        if stage.GetPrimAtPath(path):
            raise ContractError(f"{path}: already exists; choose another path")
        if not stage.GetPrimAtPath(template):
            raise ContractError(f"{path}: its template {template} is not on the stage")
        define_parents(stage, path)
        prim = stage.DefinePrim(path, PATH_TYPE)
        curve = UsdGeom.BasisCurves.Define(stage, path.AppendChild(ROUTE))
        curve.CreateTypeAttr(UsdGeom.Tokens.linear)
        curve.CreateCurveVertexCountsAttr(Vt.IntArray([len(points)]))
        curve.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(points))
        prim.CreateRelationship(CURVE).SetTargets([curve.GetPath()])
        prim.CreateRelationship(NS + "template").SetTargets([Sdf.Path(template)])
        prim.GetAttribute(NS + "count").Set(int(count))
        prim.GetAttribute(NS + "speed").Set(float(speed))
    return f"{path} added: a route of {len(points)} points for {count} {template}"
