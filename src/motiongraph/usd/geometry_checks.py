"""The geometry motiongraph reads, checked: the USD schema attributes of templates,
regions and routes (their declared types, their values, points in range, faces into the
points), and what reading a template's clip needs (one sample of points per time code,
enough of them for its window, one point count and one topology throughout, per-point data
of the template's size, points in the stage's axes and units)."""

from __future__ import annotations

import math
from collections.abc import Iterable

import numpy as np
from pxr import Sdf, Usd, UsdGeom

from motiongraph.core.errors import Problem
from motiongraph.usd.contract import MAX_COORDINATE, check_type
from motiongraph.usd.tokens import NS, TEMPLATE_API
from motiongraph.usd.transform_checks import check_transforms

# Attributes of USD's own schemas that motiongraph reads from a template, a region or a
# route: their type is the one their schema declares, and points must be in range.
TEMPLATE_GEOMETRY = ("points", "faceVertexCounts", "faceVertexIndices")
PER_POINT = ("normals", "velocities", "accelerations")
REGION_GEOMETRY = ("points", "faceVertexCounts", "faceVertexIndices")
ROUTE_GEOMETRY = ("points", "curveVertexCounts")
# Those that must have a value (a template's points must be time-sampled: check_clip says so).
REQUIRED = ("faceVertexCounts", "faceVertexIndices", "curveVertexCounts")
PER_POINT_INTERPOLATIONS = ("vertex", "varying", "faceVarying")


def check_template(prim: Usd.Prim) -> list[Problem]:
    """A template's geometry: a point-based prim, its schema attributes, its transform at
    its first time, the axes and units its points come in."""
    if not prim.IsA(UsdGeom.PointBased):
        return [
            Problem(
                str(prim.GetPath()),
                "",
                f"{TEMPLATE_API} is applied to {prim_kind(prim)}; it needs a point-based prim "
                "such as a Mesh",
            )
        ]
    return (
        check_geometry(prim, TEMPLATE_GEOMETRY + PER_POINT, sampled=True)
        + check_transforms(prim, [Usd.TimeCode.EarliestTime()])
        + check_asset_units(prim)
    )


def prim_kind(prim: Usd.Prim) -> str:
    return f"a prim of type {prim.GetTypeName()}" if prim.GetTypeName() else "a typeless prim"


def check_geometry(
    prim: Usd.Prim, names: Iterable[str], sampled: bool, required: bool = False
) -> list[Problem]:
    """USD schema attributes motiongraph reads: their declared types, that those it needs
    have a value (every one when `required`), points in range."""
    problems = []
    definition = prim.GetPrimDefinition()
    for name in names:
        declared = definition.GetAttributeDefinition(name)
        attr = prim.GetAttribute(name)
        if not declared or not attr:
            continue
        found = check_type(attr, declared.GetTypeName())
        if (
            not found
            and (required or name in REQUIRED)
            and attr.Get(Usd.TimeCode.EarliestTime()) is None
        ):
            found = (
                f"has no value; give the {declared.GetTypeName()} the {prim.GetTypeName()} needs"
            )
        if found:
            problems.append(Problem(str(prim.GetPath()), name, found))
        elif name == "points":
            problems += _check_points(prim, attr, sampled)
    return problems


def _check_points(prim: Usd.Prim, attr: Usd.Attribute, sampled: bool) -> list[Problem]:
    times = attr.GetTimeSamples() if sampled else []
    for t in times or [Usd.TimeCode.EarliestTime()]:
        value = attr.Get(t)
        if value is None:
            continue
        points = np.asarray(value, dtype=np.float64).reshape(-1)
        at = f" at time {t:g}" if not isinstance(t, Usd.TimeCode) else ""
        finite = np.isfinite(points)
        if not finite.all():
            return [
                Problem(
                    str(prim.GetPath()),
                    "points",
                    f"holds NaN or infinite values{at}; every point must be finite",
                )
            ]
        huge = np.abs(points) > MAX_COORDINATE
        if huge.any():
            return [
                Problem(
                    str(prim.GetPath()),
                    "points",
                    f"holds {points[np.flatnonzero(huge)[0]]:g}{at}; every coordinate must lie "
                    f"within ±{MAX_COORDINATE:g} stage units",
                )
            ]
    return []


def check_faces(mesh: Usd.Prim) -> Problem | None:
    """A mesh's faces: counts >= 0 that add up to the indices, indices into the points."""
    first = Usd.TimeCode.EarliestTime()
    points = len(mesh.GetAttribute("points").Get(first))
    counts = np.asarray(mesh.GetAttribute("faceVertexCounts").Get(first), dtype=np.int64)
    indices = np.asarray(mesh.GetAttribute("faceVertexIndices").Get(first), dtype=np.int64)
    where = str(mesh.GetPath())
    if counts.size and counts.min() < 0:
        return Problem(where, "faceVertexCounts", "has a negative count; counts must be >= 0")
    if int(counts.sum()) != indices.size:
        return Problem(
            where,
            "faceVertexCounts",
            f"the counts add up to {int(counts.sum())} but faceVertexIndices has "
            f"{indices.size} entries",
        )
    if indices.size and (indices.min() < 0 or indices.max() >= points):
        return Problem(where, "faceVertexIndices", f"indices must lie in [0, {max(points - 1, 0)}]")
    return None


# ---------------------------------------------------------------------------- a template's clip


def check_clip(prim: Usd.Prim) -> list[Problem]:
    """What reading a template's clip needs, once its properties are valid: each check
    runs once the one before it has passed, since it reads what that one checked."""
    points = prim.GetAttribute("points")
    times = np.array(points.GetTimeSamples(), dtype=np.float64)
    window = int(prim.GetAttribute(NS + "window").Get())
    checks = (
        lambda: _check_frames(points, times, window),
        lambda: _check_count(points, times),
        lambda: _check_topology(prim),
        lambda: check_faces(prim) if prim.IsA(UsdGeom.Mesh) else None,
        lambda: _check_per_point(prim, times),
    )
    for check in checks:
        problem = check()
        if problem:
            return [problem]
    return []


def _problem(attr: Usd.Attribute, message: str) -> Problem:
    return Problem(str(attr.GetPrimPath()), attr.GetName(), message)


def _check_frames(attr: Usd.Attribute, times: np.ndarray, window: int) -> Problem | None:
    needed = 2 * window + 3
    if times.size == 0:
        return _problem(
            attr,
            "is not time-sampled; a template needs one sample of points per time code, at "
            f"least {needed} frames for window {window}",
        )
    if times.size < needed:
        return _problem(
            attr,
            f"has {times.size} frames; window {window} needs at least {needed} (2 x window + 3)",
        )
    steps = np.diff(times)
    if not np.allclose(times, np.round(times)) or not np.allclose(steps, 1.0):
        bad = np.flatnonzero(~np.isclose(steps, 1.0))
        at = f" (after time {times[bad[0]]:g} comes {times[bad[0] + 1]:g})" if bad.size else ""
        return _problem(
            attr,
            f"samples must sit on consecutive integer time codes, one per frame{at}"
            + _rescaled(attr),
        )
    return None


def _rescaled(attr: Usd.Attribute) -> str:
    """Where USD moves the samples off the times they were authored at (from a layer of
    another rate than the stage's, or through a reference or payload with a fractional
    offset or a scale): a clause that says how (else "")."""
    stage_rate = attr.GetStage().GetTimeCodesPerSecond()
    for spec in attr.GetPropertyStack():
        layer = spec.layer
        if not layer.GetNumTimeSamplesForPath(spec.path):
            continue
        rate = layer.timeCodesPerSecond  # (framesPerSecond where unauthored, as USD reads it)
        if rate != stage_rate:
            name = layer.realPath or layer.identifier
            return (
                f"; they come from {name} at {rate:g} time codes per second, which USD "
                f"rescales to the stage's {stage_rate:g}: give both layers the same "
                "timeCodesPerSecond"
            )
        break
    node = attr.GetResolveInfo(Usd.TimeCode.EarliestTime()).GetNode()
    shift = node.mapToRoot.Evaluate().timeOffset if node else Sdf.LayerOffset()
    if shift.scale != 1 or shift.offset != round(shift.offset):
        return (
            f"; they come through a reference or payload with offset {shift.offset:g} and "
            f"scale {shift.scale:g}, which USD applies to them: give it a whole-frame offset "
            "and scale 1"
        )
    return ""


def _check_count(attr: Usd.Attribute, times: np.ndarray) -> Problem | None:
    """An array attribute read at each time of the clip keeps its length."""
    lengths = [np.asarray(attr.Get(t)).shape[:1] for t in times]
    for t, length in zip(times, lengths, strict=True):
        if length != lengths[0]:
            return _problem(
                attr,
                f"has {length[0] if length else 0} elements at time {t:g} but "
                f"{lengths[0][0] if lengths[0] else 0} at time {times[0]:g}; the count must "
                "stay constant over the clip",
            )
    return None


def _check_constant(attr: Usd.Attribute) -> Problem | None:
    """An attribute that must not change over time (topology)."""
    value = np.asarray(attr.Get(Usd.TimeCode.EarliestTime()), dtype=np.int32)
    for t in attr.GetTimeSamples():
        other = np.asarray(attr.Get(t), dtype=np.int32)
        if other.shape != value.shape or not np.array_equal(other, value):
            return _problem(
                attr,
                f"changes at time {t:g}; a template's topology must stay constant over the clip",
            )
    return None


def _check_topology(prim: Usd.Prim) -> Problem | None:
    if not prim.IsA(UsdGeom.Mesh):
        return None
    mesh = UsdGeom.Mesh(prim)
    return _check_constant(mesh.GetFaceVertexCountsAttr()) or _check_constant(
        mesh.GetFaceVertexIndicesAttr()
    )


def per_point_attributes(prim: Usd.Prim) -> list[tuple[Usd.Attribute, str, Usd.Attribute | None]]:
    """The animated per-point attributes of a template other than points: (attribute, its
    interpolation, its indices for an indexed primvar, else None)."""
    based = UsdGeom.PointBased(prim)
    found = [
        (based.GetNormalsAttr(), based.GetNormalsInterpolation(), None),
        (based.GetVelocitiesAttr(), "vertex", None),
        (based.GetAccelerationsAttr(), "vertex", None),
    ]
    for primvar in UsdGeom.PrimvarsAPI(prim).GetPrimvars():
        indices = primvar.GetIndicesAttr() if primvar.IsIndexed() else None
        found.append((primvar.GetAttr(), primvar.GetInterpolation(), indices))
    return [
        (attr, interpolation, indices)
        for attr, interpolation, indices in found
        if interpolation in PER_POINT_INTERPOLATIONS and attr.GetNumTimeSamples()
    ]


def _check_per_point(prim: Usd.Prim, times: np.ndarray) -> Problem | None:
    """Each per-point attribute: one length over the clip, constant indices into its
    values, as many elements (once indexed) as its interpolation gives the template."""
    first = Usd.TimeCode.EarliestTime()
    points = len(prim.GetAttribute("points").Get(times[0]))
    indices = prim.GetAttribute("faceVertexIndices") if prim.IsA(UsdGeom.Mesh) else None
    faces = len(indices.Get(first)) if indices else None
    sizes = {"vertex": points, "varying": points, "faceVarying": faces}
    for attr, interpolation, primvar_indices in per_point_attributes(prim):
        problem = _check_count(attr, times)
        if not problem and primvar_indices:
            problem = _check_constant(primvar_indices)
        if problem:
            return problem
        count = len(attr.Get(times[0]))
        size = count
        if primvar_indices:
            index = np.asarray(primvar_indices.Get(first), dtype=np.int32)
            bad = index[(index < 0) | (index >= count)]
            if bad.size:
                return _problem(
                    primvar_indices,
                    f"has index {int(bad[0])}, and the primvar has {count} values; every "
                    f"index must lie in [0, {count - 1}]",
                )
            size = index.size
        wanted = sizes[interpolation]
        if wanted is not None and size != wanted:
            return _problem(
                attr, f"has {size} {interpolation} elements; the template needs {wanted}"
            )
    return None


# ---------------------------------------------------------------------------- axes and units


def check_asset_units(prim: Usd.Prim) -> list[Problem]:
    """A template's points are used as authored, in the stage's axes and units: the layer
    they come from (a referenced asset) must not author another upAxis or metersPerUnit.
    (Converting them is not done yet; a silent mismatch lays flags flat or shrinks plants
    a hundredfold.)"""
    points = prim.GetAttribute("points")
    layer = (
        next(
            (
                spec.layer
                for spec in points.GetPropertyStack()
                if spec.layer.GetNumTimeSamplesForPath(spec.path)
            ),
            None,
        )
        if points
        else None
    )
    stage = prim.GetStage()
    if layer is None or layer == stage.GetRootLayer():
        return []
    name = layer.realPath or layer.identifier
    problems = []
    info = layer.pseudoRoot
    up = str(UsdGeom.GetStageUpAxis(stage))
    if info.HasInfo("upAxis") and str(info.GetInfo("upAxis")) != up:
        problems.append(
            Problem(
                str(prim.GetPath()),
                "points",
                f"come from {name}, which is upAxis {str(info.GetInfo('upAxis'))!r}, and the "
                f"stage is upAxis {up!r}; export the asset {up}-up, or author the stage "
                f"{str(info.GetInfo('upAxis'))}-up",
            )
        )
    meters = float(UsdGeom.GetStageMetersPerUnit(stage))
    if info.HasInfo("metersPerUnit"):
        theirs = float(info.GetInfo("metersPerUnit"))
        if not math.isclose(theirs, meters, rel_tol=1e-6):
            problems.append(
                Problem(
                    str(prim.GetPath()),
                    "points",
                    f"come from {name}, which is metersPerUnit {theirs:g}, and the stage is "
                    f"metersPerUnit {meters:g}; export the asset in the stage's unit (its "
                    f"points x {theirs / meters:g}), or author the stage in the asset's",
                )
            )
    return problems
