"""What a path's and a scatter's relationships target, checked across prims: the targets
exist and are of the right kind, routes and regions have the geometry placement needs, the
templates' motion types suit the prim, and a scatter has one count per template.

A target that has problems of its own has been reported already: it is looked at only for
what does not depend on its values, so that one mistake gives one line, not a cascade.
"""

from __future__ import annotations

import numpy as np
from pxr import Usd, UsdGeom

from motiongraph.core.errors import Problem
from motiongraph.usd.geometry_checks import (
    REGION_GEOMETRY,
    ROUTE_GEOMETRY,
    check_faces,
    check_geometry,
    prim_kind,
)
from motiongraph.usd.tokens import NS, PATH_TYPE, SCATTER_TYPE, TEMPLATE_API
from motiongraph.usd.transform_checks import check_transforms


def check_targets(prim: Usd.Prim, templates: set[str], broken: set[str]) -> list[Problem]:
    """The problems of a path's or a scatter's targets ([] for other prims); `templates`
    are the stage's template prims, `broken` the prims with problems of their own."""
    if prim.GetTypeName() == PATH_TYPE:
        return _check_route(prim) + _listed(_check_templates(prim, templates, broken, "template"))
    if prim.GetTypeName() == SCATTER_TYPE:
        return (
            _check_regions(prim)
            + _listed(_check_templates(prim, templates, broken, "templates"))
            + _listed(_check_counts(prim))
        )
    return []


def _listed(problem: Problem | None) -> list[Problem]:
    return [problem] if problem else []


def _targets(prim: Usd.Prim, name: str) -> tuple[list[Usd.Prim], Problem | None]:
    """The prims a relationship targets: all of them, or the first problem with them (a
    path's relationships take exactly one target, a scatter's at least one)."""
    rel = prim.GetRelationship(NS + name)
    paths = rel.GetForwardedTargets() if rel else []
    where = (str(prim.GetPath()), NS + name)
    if prim.GetTypeName() == PATH_TYPE and len(paths) != 1:
        return [], Problem(*where, f"has {len(paths)} targets; it needs exactly one")
    if not paths:
        return [], Problem(*where, "has no targets; it needs at least one")
    stage = prim.GetStage()
    targets = []
    for path in paths:
        target = stage.GetPrimAtPath(path)
        if not target or not target.IsActive():
            return [], Problem(*where, f"targets {path}, which does not exist on the stage")
        targets.append(target)
    return targets, None


def _check_route(path: Usd.Prim) -> list[Problem]:
    """A path's curve: one BasisCurves prim with the geometry it reads, whose first curve
    has at least 2 points."""
    targets, problem = _targets(path, "curve")
    if problem:
        return [problem]
    (curve,) = targets
    if not curve.IsA(UsdGeom.BasisCurves):
        return [
            Problem(
                str(path.GetPath()),
                NS + "curve",
                f"targets {curve.GetPath()}, {prim_kind(curve)}; it must be a BasisCurves prim",
            )
        ]
    problems = _check_target_geometry(curve, ROUTE_GEOMETRY)
    if problems:
        return problems
    first = Usd.TimeCode.EarliestTime()
    counts = np.asarray(curve.GetAttribute("curveVertexCounts").Get(first), dtype=np.int64)
    points = len(curve.GetAttribute("points").Get(first))
    if counts.size == 0 or counts[0] < 2 or points < counts[0]:
        return [
            Problem(
                str(curve.GetPath()), "", "its first curve needs at least 2 points to be a route"
            )
        ]
    return []


def _check_regions(scatter: Usd.Prim) -> list[Problem]:
    """A scatter's regions: Mesh prims with the geometry it reads and a face at least."""
    targets, problem = _targets(scatter, "region")
    if problem:
        return [problem]
    problems = []
    for region in targets:
        if not region.IsA(UsdGeom.Mesh):
            problems.append(
                Problem(
                    str(scatter.GetPath()),
                    NS + "region",
                    f"targets {region.GetPath()}, {prim_kind(region)}; regions must be Mesh prims",
                )
            )
            continue
        found = _check_target_geometry(region, REGION_GEOMETRY)
        if not found and not _has_face(region):
            found = [Problem(str(region.GetPath()), "", "a scatter region needs at least one face")]
        problems += found
    return problems


def _check_target_geometry(target: Usd.Prim, names: tuple[str, ...]) -> list[Problem]:
    """A route's or a region's schema attributes, faces and world-space points."""
    first = Usd.TimeCode.EarliestTime()
    found = check_geometry(target, names, sampled=False, required=True)
    if not found and target.IsA(UsdGeom.Mesh):
        found = _listed(check_faces(target))
    return found or check_transforms(target, [first], points=True)


def _has_face(mesh: Usd.Prim) -> bool:
    """Whether a mesh has a face to place instances on (3 corners or more)."""
    first = Usd.TimeCode.EarliestTime()
    points = len(mesh.GetAttribute("points").Get(first))
    counts = np.asarray(mesh.GetAttribute("faceVertexCounts").Get(first), dtype=np.int64)
    return bool(points and (counts >= 3).any())


def _check_templates(
    prim: Usd.Prim, templates: set[str], broken: set[str], name: str
) -> Problem | None:
    """A path's or a scatter's templates: template prims, of the motion type it moves (a
    path: 'dynamic', following its route; a scatter: not 'dynamic', answering the arrows)."""
    targets, problem = _targets(prim, name)
    if problem:
        return problem
    where = (str(prim.GetPath()), NS + name)
    for target in targets:
        path = str(target.GetPath())
        if path in broken:
            continue  # its own problems are reported: its kind or motionType may be one
        if path not in templates:
            return Problem(
                *where,
                f"targets {path}, which does not have {TEMPLATE_API} applied; it must target "
                "motion templates",
            )
        motion = str(target.GetAttribute(NS + "motionType").Get())
        if prim.GetTypeName() == PATH_TYPE and motion != "dynamic":
            return Problem(
                *where,
                f"targets {path}, whose motionType is '{motion}'; a path needs a template "
                "with motionType 'dynamic'",
            )
        if prim.GetTypeName() == SCATTER_TYPE and motion == "dynamic":
            return Problem(
                *where,
                f"targets {path}, whose motionType is 'dynamic'; a scatter places static "
                "templates, which answer force arrows, and a dynamic one travels a "
                "MotionGraphPath: set its motionType to 'static' or give it a path",
            )
    return None


def _check_counts(scatter: Usd.Prim) -> Problem | None:
    """One count per template the scatter targets (whatever the templates are like)."""
    rel = scatter.GetRelationship(NS + "templates")
    targets = rel.GetForwardedTargets() if rel else []
    counts = scatter.GetAttribute(NS + "counts").Get() or []
    if len(counts) == len(targets):
        return None
    return Problem(
        str(scatter.GetPath()),
        NS + "counts",
        f"has {len(counts)} entries but {NS}templates has {len(targets)} "
        f"target{'s' if len(targets) != 1 else ''}; give one count per template",
    )
