"""The transforms of a prim and its ancestors, checked: every xformOp computes without a
USD error and is finite, and where the prim lies stays within the contract's limits."""

from __future__ import annotations

import numpy as np
from pxr import Usd, UsdGeom

from motiongraph.core.errors import Problem
from motiongraph.usd.contract import MAX_COORDINATE
from motiongraph.usd.diagnostics import quietly


def check_transforms(
    prim: Usd.Prim, times: list | None = None, points: bool = False
) -> list[Problem]:
    """The transforms of prim and its ancestors, at `times` (default: every time sample of
    any of them): each xformOp computes without a USD error and is finite; the world-space
    origin (with `points`, every point) lies within MAX_COORDINATE."""
    chain = []
    current = prim
    while current and not current.IsPseudoRoot():
        if current.IsA(UsdGeom.Xformable):
            chain.append(current)
        current = current.GetParent()
    for holder in reversed(chain):
        ops, failure = quietly(lambda h=holder: UsdGeom.Xformable(h).GetOrderedXformOps())
        if failure:
            return [Problem(str(holder.GetPath()), "xformOpOrder", f"is not valid ({failure})")]
    if times is None:
        sampled = {t for p in chain for t in UsdGeom.Xformable(p).GetTimeSamples()}
        times = sorted(sampled) or [Usd.TimeCode.Default()]
    for holder in reversed(chain):
        ops = UsdGeom.Xformable(holder).GetOrderedXformOps()
        for op in ops:
            problem = _check_op(holder, op, times)
            if problem:
                return [problem]
    for t in times:
        matrix = np.array(UsdGeom.Xformable(prim).ComputeLocalToWorldTransform(t))
        if not np.isfinite(matrix).all():
            return [Problem(str(prim.GetPath()), "", "its world transform is not finite")]
        coordinates = matrix[3, :3]
        if points:
            local = np.asarray(prim.GetAttribute("points").Get(t), dtype=np.float64)
            coordinates = local.reshape(-1, 3) @ matrix[:3, :3] + matrix[3, :3]
        if np.abs(coordinates).max(initial=0.0) > MAX_COORDINATE:
            what = "points lie" if points else "origin lies"
            return [
                Problem(
                    str(prim.GetPath()),
                    "",
                    f"its world-space {what} beyond ±{MAX_COORDINATE:g} stage units; every "
                    "coordinate must lie within that",
                )
            ]
    return []


def _check_op(holder: Usd.Prim, op: UsdGeom.XformOp, times: list) -> Problem | None:
    name = op.GetName()
    for t in times:
        matrix, failure = quietly(lambda t=t: op.GetOpTransform(t))
        if failure:
            kind = UsdGeom.XformOp.GetOpTypeToken(op.GetOpType())
            return Problem(
                str(holder.GetPath()),
                name,
                f"is authored as {op.GetTypeName()}, which is not a value a {kind} op takes "
                f"({failure})",
            )
        if not np.isfinite(np.array(matrix)).all():
            at = "" if isinstance(t, Usd.TimeCode) else f" at time {t:g}"
            return Problem(
                str(holder.GetPath()), name, f"is not finite{at}; every value must be finite"
            )
    return None
