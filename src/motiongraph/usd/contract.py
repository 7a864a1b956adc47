"""Typed reading of the stage contract (shared/SCHEMA.md): every property motiongraph reads
is checked for its kind (attribute or relationship), its value type, its variability, its
shape and its range before any of it is used.

check_stage returns every problem it finds, one Problem per prim property, so that
`motiongraph validate` can list them all; read_stage raises the first as a ContractError
before it reads anything else. Values are only looked at, never converted, until their type
is known to be right: a float authored where a vector3f belongs names both types instead of
failing later in numpy.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable
from dataclasses import dataclass

import numpy as np
from pxr import Sdf, Usd, UsdGeom

from motiongraph.core.errors import ContractError, Problem
from motiongraph.usd.diagnostics import quietly
from motiongraph.usd.tokens import (
    ARROW_TYPE,
    NS,
    PATH_TYPE,
    SCATTER_TYPE,
    SCENE_TYPE,
    TEMPLATE_API,
)

# Documented limits (README, "Valid ranges"). Coordinates and scales are bounded so that
# every product the analysis and the writer take stays far inside float32; counts and
# lengths so that a typo (a count of 10^9) is an error, not a run that fills the memory.
MAX_COORDINATE = 1e9  # stage units, any point of a template, region or route
MAX_SCALE = 1e4  # motionGraph:scaleRange
MAX_WEIGHT = 1e6  # motionGraph:constraintWeight, transitionWeight
MAX_SPEED = 1e9  # motionGraph:maxSpeed, stage units per second
MIN_RADIUS, MAX_RADIUS = 1e-6, 1e12  # a radius > 0 lies in this range
MAX_COUNT = 100_000  # instances of one template in a scatter, or on one path
MAX_FRAMES = 100_000  # output length
MIN_FRAMES = 2  # one frame has no transition to search
MAX_SEED = 2**31 - 1  # USD's int
# A feature or force may exceed length 1 by float rounding only.
LENGTH_TOLERANCE = 1e-5


def raise_first(problems: list[Problem]) -> None:
    """The first problem as a one-line ContractError (saying how many more there are)."""
    if problems:
        raise ContractError(problems[0], more=len(problems) - 1)


# ---------------------------------------------------------------------------- values

# A check takes a value whose type is right and where it was found (" at time 20", or ""
# for the default) and returns None when the value is valid, else what is wrong and valid.
Check = Callable[[object, str], "str | None"]


def _is_int(value: object) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def int_range(low: int, high: int = MAX_SEED, zero: bool = False) -> Check:
    """An int in [low, high] (or 0, which chooses automatically, when `zero`)."""

    def check(value: object, at: str) -> str | None:
        if _is_int(value) and (low <= value <= high or (zero and value == 0)):
            return None
        bound = f"an int >= {low}" + (f" and <= {high}" if high < MAX_SEED else "")
        return f"{value!r}{at} is not valid; it must be {'0 or ' if zero else ''}{bound}"

    return check


def float_range(low: float, high: float, above: bool = False, zero: bool = False) -> Check:
    """A finite number in [low, high] ((low, high] when `above`; 0 as well when `zero`)."""

    def check(value: object, at: str) -> str | None:
        number = float(value)
        inside = low < number <= high if above else low <= number <= high
        if (math.isfinite(number) and inside) or (zero and number == 0):
            return None
        if zero:
            bound = f"0 or a finite number from {low:g} to {high:g}"
        else:
            bound = f"{'>' if above else '>='} {low:g} and <= {high:g}, and finite"
        return f"{_number(value)}{at} is not valid; it must be {bound}"

    return check


def unit_vector(what: str) -> Check:
    """A direction times a strength in [0, 1]: finite, length at most 1."""

    def check(value: object, at: str) -> str | None:
        vector = np.array(value, dtype=np.float64)
        where = f"the {what}{at or ' at its default'}"
        if not np.isfinite(vector).all():
            return (
                f"{where} is {_vector(vector)}, not finite; its length is the normalized "
                "strength and must lie in [0, 1]"
            )
        length = float(np.sqrt(np.sum(vector * vector)))
        if length > 1 + LENGTH_TOLERANCE:
            return (
                f"{where} has length {length:g}; its length is the normalized strength and "
                "must lie in [0, 1]"
            )
        return None

    return check


def scale_range(value: object, at: str) -> str | None:
    low, high = (float(v) for v in value)
    if all(math.isfinite(v) for v in (low, high)) and 0 < low <= high <= MAX_SCALE:
        return None
    return f"({low:g}, {high:g}){at} is not a valid range; it needs 0 < min <= max <= {MAX_SCALE:g}"


def counts(value: object, at: str) -> str | None:
    items = [int(c) for c in value]
    if any(c < 0 for c in items):
        return f"{items}{at} has a negative count; each count must be an int in [0, {MAX_COUNT}]"
    if any(c > MAX_COUNT for c in items):
        return f"{items}{at} has a count above {MAX_COUNT}; each count must be in [0, {MAX_COUNT}]"
    return None


def normalized(value: object, at: str) -> str | None:
    number = float(value)
    if math.isfinite(number) and 0 <= number <= 1:
        return None
    return f"{_number(value)}{at} is outside [0, 1]; the speed is normalized"


def anything(value: object, at: str) -> str | None:
    return None


@dataclass(frozen=True)
class Rule:
    """One contract property: its value type, whether it may be time-sampled, its range."""

    name: str
    type: Sdf.ValueTypeName | None  # None: a relationship
    sampled: bool = False
    check: Check = anything


RULES: dict[str, tuple[Rule, ...]] = {
    TEMPLATE_API: (
        Rule("feature", Sdf.ValueTypeNames.Vector3f, True, unit_vector("feature")),
        Rule("motionType", Sdf.ValueTypeNames.Token),
        Rule("vertexGroups", Sdf.ValueTypeNames.Int, check=int_range(0)),
        Rule("components", Sdf.ValueTypeNames.Int, check=int_range(0)),
        Rule("window", Sdf.ValueTypeNames.Int, check=int_range(1, MAX_FRAMES)),
        Rule("orientation", Sdf.ValueTypeNames.Token),
        Rule("maxSpeed", Sdf.ValueTypeNames.Float, check=float_range(0, MAX_SPEED, above=True)),
    ),
    ARROW_TYPE: (
        Rule("force", Sdf.ValueTypeNames.Vector3f, True, unit_vector("force")),
        Rule(
            "radius", Sdf.ValueTypeNames.Float, check=float_range(MIN_RADIUS, MAX_RADIUS, zero=True)
        ),
    ),
    PATH_TYPE: (
        Rule("curve", None),
        Rule("template", None),
        Rule("count", Sdf.ValueTypeNames.Int, check=int_range(1, MAX_COUNT)),
        Rule("speed", Sdf.ValueTypeNames.Float, True, normalized),
        Rule("loop", Sdf.ValueTypeNames.Bool),
    ),
    SCATTER_TYPE: (
        Rule("region", None),
        Rule("templates", None),
        Rule("counts", Sdf.ValueTypeNames.IntArray, check=counts),
        Rule("seed", Sdf.ValueTypeNames.Int),  # any int: placement masks it
        Rule("scaleRange", Sdf.ValueTypeNames.Float2, check=scale_range),
    ),
    SCENE_TYPE: (
        Rule("frames", Sdf.ValueTypeNames.Int, check=int_range(MIN_FRAMES, MAX_FRAMES, zero=True)),
        Rule("constraintWeight", Sdf.ValueTypeNames.Float, check=float_range(0, MAX_WEIGHT)),
        Rule("transitionWeight", Sdf.ValueTypeNames.Float, check=float_range(0, MAX_WEIGHT)),
        Rule("seed", Sdf.ValueTypeNames.Int, check=int_range(0)),
    ),
}

# Attributes of USD's own schemas that motiongraph reads from a template, a region or a
# route: their type is the one their schema declares, and points must be in range.
TEMPLATE_GEOMETRY = ("points", "faceVertexCounts", "faceVertexIndices")
PER_POINT = ("normals", "velocities", "accelerations")
REGION_GEOMETRY = ("points", "faceVertexCounts", "faceVertexIndices")
ROUTE_GEOMETRY = ("points", "curveVertexCounts")
# Those that must have a value (a template's points must be time-sampled: read.py says so).
REQUIRED = ("faceVertexCounts", "faceVertexIndices", "curveVertexCounts")


# ---------------------------------------------------------------------------- the stage


def check_stage(stage: Usd.Stage) -> list[Problem]:
    """Every problem with the types, variability, shapes and ranges of the contract's
    properties on the stage, in prim order; [] when all of them can be read."""
    problems = check_metadata(stage) + check_instanced_templates(stage)
    for prim in stage.Traverse():
        problems += check_prim(prim)
    return problems


def check_instanced_templates(stage: Usd.Stage) -> list[Problem]:
    """Templates inside an instanceable prim: compose reads and hides a template as a prim
    of its own, and an instance's descendants take no opinion of its own."""
    problems = []
    for instance in (prim for prim in stage.Traverse() if prim.IsInstance()):
        for prim in Usd.PrimRange(instance, Usd.TraverseInstanceProxies()):
            if prim.IsInstanceProxy() and prim.HasAPI(TEMPLATE_API):
                problems.append(
                    Problem(
                        str(prim.GetPath()),
                        "",
                        f"is a template inside the instance {instance.GetPath()}; make "
                        f"{instance.GetPath()} not instanceable (instanceable = false) so "
                        "that its templates are prims of their own",
                    )
                )
    return problems


def contract_kinds(prim: Usd.Prim) -> list[str]:
    """The contract's schemas the prim has: TEMPLATE_API and/or its prim type."""
    kinds = [TEMPLATE_API] if prim.HasAPI(TEMPLATE_API) else []
    if prim.GetTypeName() in RULES:
        kinds.append(str(prim.GetTypeName()))
    return kinds


def check_prim(prim: Usd.Prim) -> list[Problem]:
    """The problems of one prim's contract properties (and of the geometry it reads)."""
    problems: list[Problem] = []
    for kind in contract_kinds(prim):
        for rule in RULES[kind]:
            problems += _check_rule(prim, rule)
        if kind == TEMPLATE_API and prim.IsA(UsdGeom.PointBased):
            problems += _check_geometry(prim, TEMPLATE_GEOMETRY + PER_POINT, sampled=True)
            problems += check_transforms(prim, [Usd.TimeCode.EarliestTime()])
            problems += _check_asset_units(prim)
        if kind == ARROW_TYPE:
            problems += check_transforms(prim)
        if kind == PATH_TYPE:
            problems += _check_targets(prim, "curve", UsdGeom.BasisCurves, ROUTE_GEOMETRY)
        if kind == SCATTER_TYPE:
            problems += _check_targets(prim, "region", UsdGeom.Mesh, REGION_GEOMETRY)
    return problems


def check_metadata(stage: Usd.Stage) -> list[Problem]:
    """The stage metadata the contract uses: rate, time range, up axis, units."""
    where = stage.GetRootLayer().identifier
    problems = []

    def bad(key: str, message: str) -> None:
        problems.append(Problem(where, "", f"its {key} {message}"))

    rate = stage.GetTimeCodesPerSecond()
    if not valid_rate(rate):
        bad("timeCodesPerSecond", f"{rate:g} is not valid; it must be a finite number > 0")
    for key, value in (
        ("startTimeCode", stage.GetStartTimeCode()),
        ("endTimeCode", stage.GetEndTimeCode()),
    ):
        if not math.isfinite(value) or abs(value) > MAX_COORDINATE:
            bad(key, f"{value:g} is not valid; it must be a finite time code")
    up = stage.GetMetadata("upAxis") if stage.HasAuthoredMetadata("upAxis") else "Y"
    if up not in ("Y", "Z"):
        bad("upAxis", f"{up!r} is not valid; it must be 'Y' or 'Z'")
    if stage.HasAuthoredMetadata("metersPerUnit"):
        meters = stage.GetMetadata("metersPerUnit")
        if not (isinstance(meters, float) and math.isfinite(meters) and meters > 0):
            bad("metersPerUnit", f"{meters!r} is not valid; it must be a finite number > 0")
    return problems


def valid_rate(rate: float) -> bool:
    """A time codes (or frames) per second USD can scale time samples by."""
    return math.isfinite(rate) and rate > 0


def check_length(length: int, prim: str, property: str = "") -> None:
    """The output length compose would use (from --frames, the scene prim's property or the
    stage's time range) is in the valid range."""
    if not MIN_FRAMES <= length <= MAX_FRAMES:
        raise ContractError(
            Problem(
                prim,
                property,
                f"gives an output of {length} frames; it must be in [{MIN_FRAMES}, "
                f"{MAX_FRAMES}] (set motionGraph:frames on a MotionGraphScene, or the "
                "stage's startTimeCode and endTimeCode)",
            )
        )


# ---------------------------------------------------------------------------- one property


def _check_rule(prim: Usd.Prim, rule: Rule) -> list[Problem]:
    name = NS + rule.name
    wrong_kind = _authored_kind(prim, name, want_attribute=rule.type is not None)
    if wrong_kind:
        return [Problem(str(prim.GetPath()), name, wrong_kind)]
    if rule.type is None:
        return []
    attr = prim.GetAttribute(name)
    found = _check_type(attr, rule.type)
    if found:
        return [Problem(str(prim.GetPath()), name, found)]
    times = attr.GetTimeSamples()
    if times and not rule.sampled:
        return [
            Problem(
                str(prim.GetPath()),
                name,
                f"is time-sampled ({len(times)} samples); it is uniform: give one value "
                "without timeSamples",
            )
        ]
    if rule.type == Sdf.ValueTypeNames.Token:
        return _check_token(prim, attr)
    for t in [Usd.TimeCode.Default(), *times]:
        value = attr.Get(t)
        if value is None:
            if isinstance(t, Usd.TimeCode) and times:
                continue  # only samples authored
            return [Problem(str(prim.GetPath()), name, _no_value())]
        message = rule.check(value, "" if isinstance(t, Usd.TimeCode) else f" at time {t:g}")
        if message:
            return [Problem(str(prim.GetPath()), name, message)]
    return []


def _check_token(prim: Usd.Prim, attr: Usd.Attribute) -> list[Problem]:
    value = attr.Get()
    allowed = list(attr.GetMetadata("allowedTokens") or [])
    if value is None:
        return [Problem(str(prim.GetPath()), attr.GetName(), _no_value())]
    if allowed and value not in allowed:
        valid = ", ".join(f"'{a}'" for a in allowed)
        return [
            Problem(
                str(prim.GetPath()),
                attr.GetName(),
                f"'{value}' is not a valid token; valid: {valid}",
            )
        ]
    return []


def _authored_kind(prim: Usd.Prim, name: str, want_attribute: bool) -> str | None:
    """A relationship authored where the contract has an attribute, or the other way
    round (USD then silently reads the schema's fallback, or nothing)."""
    wanted, other = (
        (Sdf.AttributeSpec, "a relationship")
        if want_attribute
        else (Sdf.RelationshipSpec, "an attribute")
    )
    for spec in prim.GetPrimStack():
        prop = spec.properties.get(name)
        if prop is not None and not isinstance(prop, wanted):
            should = "an attribute" if want_attribute else "a relationship (rel)"
            return f"is authored as {other} in @{spec.layer.identifier}@; it must be {should}"
    return None


def _check_type(attr: Usd.Attribute, expected: Sdf.ValueTypeName) -> str | None:
    """The value type of every authored opinion must be the contract's (a role such as
    vector3f for float3 may differ: the values are the same)."""
    for spec in attr.GetPropertyStack(Usd.TimeCode.EarliestTime()):
        if not isinstance(spec, Sdf.AttributeSpec):
            return (
                f"is authored as a relationship in @{spec.layer.identifier}@; it must be an "
                f"attribute of type {expected}"
            )
        found = spec.typeName
        if found.type != expected.type:
            return (
                f"is authored as {found} in @{spec.layer.identifier}@; its type must be {expected}"
            )
    return None


def _check_geometry(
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
        found = _check_type(attr, declared.GetTypeName())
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


def _check_targets(
    prim: Usd.Prim, name: str, schema: type, geometry: tuple[str, ...]
) -> list[Problem]:
    """The geometry of the prims a relationship targets, when they are of the right kind
    (a wrong or missing target is read.py's to report)."""
    rel = prim.GetRelationship(NS + name)
    if not rel or _authored_kind(prim, NS + name, want_attribute=False):
        return []  # not a relationship: its rule has said so
    problems = []
    stage = prim.GetStage()
    for path in rel.GetForwardedTargets():
        target = stage.GetPrimAtPath(path)
        if target and target.IsActive() and target.IsA(schema):
            found = _check_geometry(target, geometry, sampled=False, required=True)
            if not found and schema is UsdGeom.Mesh:
                found = _check_faces(target)
            if not found:
                found = check_transforms(target, [Usd.TimeCode.EarliestTime()], points=True)
            problems += found
    return problems


def _check_faces(mesh: Usd.Prim) -> list[Problem]:
    """A region's faces: counts >= 0 that add up to the indices, indices into the points."""
    first = Usd.TimeCode.EarliestTime()
    points = len(mesh.GetAttribute("points").Get(first))
    counts = np.asarray(mesh.GetAttribute("faceVertexCounts").Get(first), dtype=np.int64)
    indices = np.asarray(mesh.GetAttribute("faceVertexIndices").Get(first), dtype=np.int64)
    where = str(mesh.GetPath())
    if counts.size and counts.min() < 0:
        return [Problem(where, "faceVertexCounts", "has a negative count; counts must be >= 0")]
    if int(counts.sum()) != indices.size:
        return [
            Problem(
                where,
                "faceVertexCounts",
                f"the counts add up to {int(counts.sum())} but faceVertexIndices has "
                f"{indices.size} entries",
            )
        ]
    if indices.size and (indices.min() < 0 or indices.max() >= points):
        return [
            Problem(where, "faceVertexIndices", f"indices must lie in [0, {max(points - 1, 0)}]")
        ]
    return []


def _no_value() -> str:
    return (
        "has no value; is the motionGraph schema plugin registered (import motiongraph, or "
        "PXR_PLUGINPATH_NAME)?"
    )


def _number(value: object) -> str:
    return f"{value:g}" if isinstance(value, float) else repr(value)


def _vector(vector: np.ndarray) -> str:
    return "(" + ", ".join(f"{v:g}" for v in vector.tolist()) + ")"


# ---------------------------------------------------------------------------- transforms


def _check_asset_units(prim: Usd.Prim) -> list[Problem]:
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
