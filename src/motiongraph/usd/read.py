"""Stage -> plain data. The only input code that imports pxr.

Every check of the stage contract (shared/SCHEMA.md) happens here, so the rest of the tool
can trust what it is given. A violation raises ContractError with one line that names the
prim or attribute, quotes the bad value and says what would be valid.
"""

from __future__ import annotations

import os
import re

import numpy as np
from pxr import Pcp, Sdf, Tf, Usd, UsdGeom

from motiongraph.core.errors import ContractError, StageFileError
from motiongraph.core.stage_data import (
    ForceArrow,
    Keys,
    Path,
    PerPointData,
    Scatter,
    SceneSettings,
    StageData,
    Template,
)
from motiongraph.usd.contract import check_stage, raise_first, valid_rate
from motiongraph.usd.diagnostics import diagnostic_trap, first_line
from motiongraph.usd.tokens import (
    ARROW_TYPE,
    FEATURE,
    FORCE,
    NS,
    PATH_TYPE,
    SCATTER_TYPE,
    SCENE_TYPE,
    TEMPLATE_API,
)

# A feature or force may exceed length 1 by float rounding only.
LENGTH_TOLERANCE = 1e-5
PER_POINT_INTERPOLATIONS = ("vertex", "varying", "faceVarying")


def open_stage(file: str | os.PathLike) -> Usd.Stage:
    """Open a USD file, turning every way it can fail into a one-line StageFileError."""
    file = os.fspath(file)
    if not os.path.exists(file):
        raise StageFileError(f"{file}: no such file")
    if os.path.isdir(file):
        raise StageFileError(f"{file}: is a folder; give a USD file (.usd, .usda, .usdc, .usdz)")
    if Sdf.FileFormat.FindByExtension(os.path.splitext(file)[1].lstrip(".")) is None:
        raise StageFileError(
            f"{file}: not a USD file; valid extensions are .usd, .usda, .usdc and .usdz"
        )
    # USD also prints the composition errors below as warnings; trap them so that a user sees
    # the one line we raise (other warnings are passed on when the trap closes). The trap is
    # new in recent usd-core; older ones print the warning too.
    with diagnostic_trap() as trap:
        try:
            stage = Usd.Stage.Open(file)
        except Tf.ErrorException as error:
            raise StageFileError(f"{file}: cannot be read as USD ({first_line(error)})") from None
        if stage is None:
            raise StageFileError(f"{file}: cannot be read as USD")
        for error in stage.GetCompositionErrors():
            if error.errorType in (
                Pcp.ErrorType_InvalidAssetPath,
                Pcp.ErrorType_InvalidSublayerPath,
            ):
                trap.Clear()
                raise StageFileError(f"{file}: {_composition_message(error)}")
    _check_rates(stage, file)
    return stage


def _check_rates(stage: Usd.Stage, file: str) -> None:
    """Every layer's time codes per second (or frames per second, which USD reads where
    that is not authored), before any time sample is read: USD scales a layer's samples by
    its rate against the root's, and with a zero or NaN rate never returns from listing them."""
    root = stage.GetRootLayer()
    others = [layer for layer in stage.GetUsedLayers() if layer != root]
    others.sort(key=lambda layer: layer.identifier)
    for layer in (root, *others):
        key = "timeCodesPerSecond" if layer.HasTimeCodesPerSecond() else "framesPerSecond"
        rate = layer.timeCodesPerSecond  # (framesPerSecond where unauthored, as USD reads it)
        if not valid_rate(rate):
            where = file if layer == root else layer.realPath or layer.identifier
            raise StageFileError(
                f"{where}: its {key} {rate:g} is not valid; it must be a finite number > 0"
            )


def read_stage(stage_or_file: Usd.Stage | str | os.PathLike) -> StageData:
    """Read everything motiongraph needs from an input stage, validated."""
    is_stage = isinstance(stage_or_file, Usd.Stage)
    stage = stage_or_file if is_stage else open_stage(stage_or_file)
    # Types, variability and ranges first, so nothing below meets a value of the wrong kind.
    raise_first(check_stage(stage))
    prims = list(stage.Traverse())
    templates = {str(p.GetPath()): read_template(p) for p in prims if p.HasAPI(TEMPLATE_API)}
    arrows = tuple(_read_arrow(p) for p in prims if p.GetTypeName() == ARROW_TYPE)
    paths = tuple(_read_path(p, templates) for p in prims if p.GetTypeName() == PATH_TYPE)
    scatters = tuple(_read_scatter(p, templates) for p in prims if p.GetTypeName() == SCATTER_TYPE)
    scenes = [p for p in prims if p.GetTypeName() == SCENE_TYPE]
    if len(scenes) > 1:
        names = ", ".join(str(p.GetPath()) for p in scenes)
        raise ContractError(
            f"the stage has {len(scenes)} MotionGraphScene prims ({names}); at most one is valid"
        )
    return StageData(
        file=stage.GetRootLayer().identifier,
        up_axis=str(UsdGeom.GetStageUpAxis(stage)),
        meters_per_unit=float(UsdGeom.GetStageMetersPerUnit(stage)),
        time_codes_per_second=float(stage.GetTimeCodesPerSecond()),
        start_time_code=float(stage.GetStartTimeCode()),
        end_time_code=float(stage.GetEndTimeCode()),
        templates=templates,
        arrows=arrows,
        paths=paths,
        scatters=scatters,
        settings=_read_settings(scenes[0] if scenes else None),
    )


# ---------------------------------------------------------------------------- templates


def read_template(prim: Usd.Prim) -> Template:
    """Read and validate one prim that has MotionGraphTemplateAPI applied."""
    where = str(prim.GetPath())
    if not prim.IsA(UsdGeom.PointBased):
        raise ContractError(
            f"{where}: MotionGraphTemplateAPI is applied to {_kind(prim)}; it needs a "
            "point-based prim such as a Mesh"
        )
    window = _int(prim, "window", minimum=1)
    points_attr = UsdGeom.PointBased(prim).GetPointsAttr()
    times = np.array(points_attr.GetTimeSamples(), dtype=np.float64)
    _check_frames(points_attr, times, window)
    points = _read_frames(points_attr, times)
    if points.ndim != 3 or points.shape[2] != 3:
        raise ContractError(f"{points_attr.GetPath()}: has no points")
    if not np.isfinite(points).all():
        frame = times[np.flatnonzero(~np.isfinite(points).all(axis=(1, 2)))[0]]
        raise ContractError(
            f"{points_attr.GetPath()}: holds NaN or infinite values at time {frame:g}; "
            "every point must be finite"
        )

    counts = indices = None
    if prim.IsA(UsdGeom.Mesh):
        mesh = UsdGeom.Mesh(prim)
        counts = _constant_array(mesh.GetFaceVertexCountsAttr(), np.int32)
        indices = _constant_array(mesh.GetFaceVertexIndicesAttr(), np.int32)
        if indices.size and (indices.min() < 0 or indices.max() >= points.shape[1]):
            raise ContractError(
                f"{mesh.GetFaceVertexIndicesAttr().GetPath()}: indices must lie in "
                f"[0, {points.shape[1] - 1}]"
            )
        if int(counts.sum()) != indices.size:
            raise ContractError(
                f"{mesh.GetFaceVertexCountsAttr().GetPath()}: the counts add up to "
                f"{int(counts.sum())} but faceVertexIndices has {indices.size} entries"
            )

    feature_attr = prim.GetAttribute(FEATURE)
    _check_lengths(feature_attr, "feature")
    features = np.array([feature_attr.Get(t) for t in times], dtype=np.float64)

    return Template(
        path=where,
        times=times,
        points=points,
        features=features,
        face_vertex_counts=counts,
        face_vertex_indices=indices,
        local_to_world=_matrix(UsdGeom.Xformable(prim).ComputeLocalToWorldTransform(times[0])),
        motion_type=_token(prim, "motionType"),
        vertex_groups=_int(prim, "vertexGroups", minimum=0),
        components=_int(prim, "components", minimum=0),
        window=window,
        orientation=_token(prim, "orientation"),
        max_speed=_positive_float(prim, "maxSpeed"),
        per_point=_read_per_point(prim, times, points.shape[1], indices),
    )


def _check_frames(attr: Usd.Attribute, times: np.ndarray, window: int) -> None:
    needed = 2 * window + 3
    if times.size == 0:
        raise ContractError(
            f"{attr.GetPath()}: is not time-sampled; a template needs one sample of points "
            f"per time code, at least {needed} frames for window {window}"
        )
    if times.size < needed:
        raise ContractError(
            f"{attr.GetPath()}: has {times.size} frames; window {window} needs at least "
            f"{needed} (2 x window + 3)"
        )
    steps = np.diff(times)
    if not np.allclose(times, np.round(times)) or not np.allclose(steps, 1.0):
        bad = np.flatnonzero(~np.isclose(steps, 1.0))
        at = f" (after time {times[bad[0]]:g} comes {times[bad[0] + 1]:g})" if bad.size else ""
        raise ContractError(
            f"{attr.GetPath()}: samples must sit on consecutive integer time codes, one per "
            f"frame{at}{_rescaled(attr)}"
        )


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


def _read_frames(attr: Usd.Attribute, times: np.ndarray) -> np.ndarray:
    """Stack an array attribute's value at each time; its length must not change."""
    frames = [np.asarray(attr.Get(t)) for t in times]
    first = frames[0].shape
    for t, frame in zip(times, frames, strict=True):
        if frame.shape != first:
            raise ContractError(
                f"{attr.GetPath()}: has {frame.shape[0] if frame.ndim else 0} elements at time "
                f"{t:g} but {first[0] if len(first) else 0} at time {times[0]:g}; the count "
                "must stay constant over the clip"
            )
    return np.stack(frames)


def _constant_array(attr: Usd.Attribute, dtype: type) -> np.ndarray:
    """An attribute that must not change over time (topology)."""
    value = np.asarray(attr.Get(Usd.TimeCode.EarliestTime()), dtype=dtype)
    for t in attr.GetTimeSamples():
        other = np.asarray(attr.Get(t), dtype=dtype)
        if other.shape != value.shape or not np.array_equal(other, value):
            raise ContractError(
                f"{attr.GetPath()}: changes at time {t:g}; a template's topology must stay "
                "constant over the clip"
            )
    return value


def _read_per_point(
    prim: Usd.Prim, times: np.ndarray, vertex_count: int, indices: np.ndarray | None
) -> tuple[PerPointData, ...]:
    """Every animated per-point attribute other than points."""
    face_vertex_count = None if indices is None else indices.size
    sizes = {"vertex": vertex_count, "varying": vertex_count, "faceVarying": face_vertex_count}
    found: list[tuple[Usd.Attribute, str, np.ndarray | None]] = []
    based = UsdGeom.PointBased(prim)
    for attr, interpolation in (
        (based.GetNormalsAttr(), based.GetNormalsInterpolation()),
        (based.GetVelocitiesAttr(), "vertex"),
        (based.GetAccelerationsAttr(), "vertex"),
    ):
        found.append((attr, interpolation, None))
    for primvar in UsdGeom.PrimvarsAPI(prim).GetPrimvars():
        indexed = primvar.GetIndicesAttr()
        constant_indices = _constant_array(indexed, np.int32) if primvar.IsIndexed() else None
        found.append((primvar.GetAttr(), primvar.GetInterpolation(), constant_indices))

    result = []
    for attr, interpolation, primvar_indices in found:
        if interpolation not in PER_POINT_INTERPOLATIONS or attr.GetNumTimeSamples() == 0:
            continue
        values = _read_frames(attr, times)
        if primvar_indices is not None:  # flattened: playback mixes each element's value
            count = values.shape[1]
            bad = primvar_indices[(primvar_indices < 0) | (primvar_indices >= count)]
            if bad.size:
                raise ContractError(
                    f"{attr.GetPath()}:indices: has index {int(bad[0])}, and the primvar has "
                    f"{count} values; every index must lie in [0, {count - 1}]"
                )
            values = values[:, primvar_indices]
        size = sizes[interpolation]
        if size is not None and values.shape[1] != size:
            raise ContractError(
                f"{attr.GetPath()}: has {values.shape[1]} {interpolation} elements; the "
                f"template needs {size}"
            )
        result.append(
            PerPointData(
                name=attr.GetName(),
                type_name=str(attr.GetTypeName()),
                interpolation=interpolation,
                values=values,
                indexed=primvar_indices is not None,
            )
        )
    return tuple(result)


# ---------------------------------------------------------------------------- scene prims


def _read_arrow(prim: Usd.Prim) -> ForceArrow:
    force_attr = prim.GetAttribute(FORCE)
    _check_lengths(force_attr, "force")
    xformable = UsdGeom.Xformable(prim)
    position_times = _xform_times(prim)
    positions = np.array(
        [_matrix(xformable.ComputeLocalToWorldTransform(_time(t)))[3, :3] for t in position_times]
    )
    return ForceArrow(
        path=str(prim.GetPath()),
        positions=Keys(_key_times(position_times), positions),
        forces=_keys(force_attr),
        radius=_float(prim, "radius", minimum=0.0),
    )


def _read_path(prim: Usd.Prim, templates: dict[str, Template]) -> Path:
    where = str(prim.GetPath())
    (curve_prim,) = _targets(prim, "curve", exactly_one=True)
    if not curve_prim.IsA(UsdGeom.BasisCurves):
        raise ContractError(
            f"{where}.{NS}curve: targets {curve_prim.GetPath()}, {_kind(curve_prim)}; it "
            "must be a BasisCurves prim"
        )
    curves = UsdGeom.BasisCurves(curve_prim)
    first = _time(Usd.TimeCode.EarliestTime())
    counts = np.asarray(curves.GetCurveVertexCountsAttr().Get(first), dtype=np.int64)
    points = np.asarray(curves.GetPointsAttr().Get(first), dtype=np.float64)
    if counts.size == 0 or counts[0] < 2 or points.shape[0] < counts[0]:
        raise ContractError(
            f"{curve_prim.GetPath()}: its first curve needs at least 2 points to be a route"
        )
    route = _to_world(points[: counts[0]], curves.ComputeLocalToWorldTransform(first))

    (template_prim,) = _targets(prim, "template", exactly_one=True)
    template = _template_target(prim, "template", template_prim, templates)
    if template.motion_type != "dynamic":
        raise ContractError(
            f"{where}.{NS}template: targets {template.path}, whose motionType is "
            f"'{template.motion_type}'; a path needs a template with motionType 'dynamic'"
        )
    speed_attr = prim.GetAttribute(NS + "speed")
    speed = _keys(speed_attr)
    if speed.values.min() < 0 or speed.values.max() > 1:
        index = np.flatnonzero((speed.values < 0) | (speed.values > 1))[0]
        at = f" at time {speed.times[index]:g}" if speed_attr.GetNumTimeSamples() else ""
        raise ContractError(
            f"{speed_attr.GetPath()}: {speed.values[index]:g}{at} is outside [0, 1]; the speed "
            "is normalized"
        )
    return Path(
        path=where,
        curve=str(curve_prim.GetPath()),
        route=route,
        template=template.path,
        speed=speed,
        count=_int(prim, "count", minimum=1),
        loop=bool(prim.GetAttribute(NS + "loop").Get()),
    )


def _read_scatter(prim: Usd.Prim, templates: dict[str, Template]) -> Scatter:
    where = str(prim.GetPath())
    regions = _targets(prim, "region")
    triangles = []
    for region in regions:
        if not region.IsA(UsdGeom.Mesh):
            raise ContractError(
                f"{where}.{NS}region: targets {region.GetPath()}, {_kind(region)}; regions "
                "must be Mesh prims"
            )
        triangles.append(_world_triangles(UsdGeom.Mesh(region)))
    targets = _targets(prim, "templates")
    placed = tuple(_template_target(prim, "templates", t, templates).path for t in targets)
    for path in placed:
        # A scattered instance stands still and answers the force arrows; a dynamic template's
        # features are headings, which only a route gives (the contract's motionType).
        if templates[path].motion_type == "dynamic":
            raise ContractError(
                f"{where}.{NS}templates: targets {path}, whose motionType is 'dynamic'; a "
                "scatter places static templates, which answer force arrows, and a dynamic one "
                "travels a MotionGraphPath: set its motionType to 'static' or give it a path"
            )

    counts_attr = prim.GetAttribute(NS + "counts")
    counts = tuple(int(c) for c in (counts_attr.Get() or []))
    if len(counts) != len(placed):
        raise ContractError(
            f"{counts_attr.GetPath()}: has {len(counts)} entries but {NS}templates has "
            f"{len(placed)} target{'s' if len(placed) != 1 else ''}; give one count per "
            "template"
        )
    if any(c < 0 for c in counts):
        raise ContractError(f"{counts_attr.GetPath()}: {list(counts)} has a negative count")
    scale_attr = prim.GetAttribute(NS + "scaleRange")
    low, high = (float(v) for v in scale_attr.Get())
    if not 0 < low <= high:
        raise ContractError(
            f"{scale_attr.GetPath()}: ({low:g}, {high:g}) is not a valid range; it needs "
            "0 < min <= max"
        )
    return Scatter(
        path=where,
        regions=tuple(str(r.GetPath()) for r in regions),
        triangles=np.concatenate(triangles),
        templates=placed,
        counts=counts,
        seed=_int(prim, "seed"),
        scale_range=(low, high),
    )


def _read_settings(prim: Usd.Prim | None) -> SceneSettings:
    if prim is None:
        definition = Usd.SchemaRegistry().FindConcretePrimDefinition(SCENE_TYPE)

        def fallback(name: str):
            return definition.GetAttributeFallbackValue(NS + name)

        return SceneSettings(
            path=None,
            frames=int(fallback("frames")),
            constraint_weight=float(fallback("constraintWeight")),
            transition_weight=float(fallback("transitionWeight")),
            seed=int(fallback("seed")),
        )
    return SceneSettings(
        path=str(prim.GetPath()),
        frames=_int(prim, "frames", minimum=0),
        constraint_weight=_float(prim, "constraintWeight", minimum=0.0),
        transition_weight=_float(prim, "transitionWeight", minimum=0.0),
        seed=_int(prim, "seed"),
    )


# ---------------------------------------------------------------------------- helpers


def _value(prim: Usd.Prim, name: str):
    attr = prim.GetAttribute(NS + name)
    value = attr.Get(Usd.TimeCode.EarliestTime()) if attr else None
    if value is None:
        raise ContractError(
            f"{prim.GetPath()}.{NS}{name}: has no value; is the motionGraph schema plugin "
            "registered (import motiongraph, or PXR_PLUGINPATH_NAME)?"
        )
    return attr, value


def _int(prim: Usd.Prim, name: str, minimum: int | None = None) -> int:
    attr, value = _value(prim, name)
    if minimum is not None and value < minimum:
        raise ContractError(
            f"{attr.GetPath()}: {value} is not valid; it must be an int >= {minimum}"
        )
    return int(value)


def _float(prim: Usd.Prim, name: str, minimum: float | None = None) -> float:
    attr, value = _value(prim, name)
    if not np.isfinite(value) or (minimum is not None and value < minimum):
        raise ContractError(f"{attr.GetPath()}: {value:g} is not valid; it must be >= {minimum:g}")
    return float(value)


def _positive_float(prim: Usd.Prim, name: str) -> float:
    attr, value = _value(prim, name)
    if not np.isfinite(value) or value <= 0:
        raise ContractError(f"{attr.GetPath()}: {value:g} is not valid; it must be > 0")
    return float(value)


def _token(prim: Usd.Prim, name: str) -> str:
    attr, value = _value(prim, name)
    allowed = list(attr.GetMetadata("allowedTokens") or [])
    if allowed and value not in allowed:
        raise ContractError(
            f"{attr.GetPath()}: '{value}' is not a valid token; valid: "
            + ", ".join(f"'{a}'" for a in allowed)
        )
    return str(value)


def _check_lengths(attr: Usd.Attribute, what: str) -> None:
    """A feature or force is a direction times a strength in [0, 1]."""
    for t in [Usd.TimeCode.Default(), *attr.GetTimeSamples()]:
        value = attr.Get(t)
        if value is None:
            continue
        length = float(np.linalg.norm(np.asarray(value, dtype=np.float64)))
        if not np.isfinite(length) or length > 1 + LENGTH_TOLERANCE:
            at = "its default" if isinstance(t, Usd.TimeCode) else f"time {t:g}"
            raise ContractError(
                f"{attr.GetPath()}: the {what} at {at} has length {length:g}; its length is "
                "the normalized strength and must lie in [0, 1]"
            )


def _keys(attr: Usd.Attribute) -> Keys:
    """An attribute's time samples as Keys; an unsampled one is a single constant key."""
    times = list(attr.GetTimeSamples()) or [Usd.TimeCode.Default()]
    values = np.array([attr.Get(t) for t in times], dtype=np.float64)
    return Keys(_key_times(times), values)


def _key_times(times: list) -> np.ndarray:
    if len(times) == 1 and isinstance(times[0], Usd.TimeCode):
        return np.zeros(1)
    return np.array(times, dtype=np.float64)


def _xform_times(prim: Usd.Prim) -> list:
    """The time samples of every transform that moves the prim's origin."""
    times: set[float] = set()
    while prim and not prim.IsPseudoRoot():
        if prim.IsA(UsdGeom.Xformable):
            times.update(UsdGeom.Xformable(prim).GetTimeSamples())
        prim = prim.GetParent()
    return sorted(times) or [Usd.TimeCode.Default()]


def _time(t) -> Usd.TimeCode:
    return t if isinstance(t, Usd.TimeCode) else Usd.TimeCode(t)


def _targets(prim: Usd.Prim, name: str, exactly_one: bool = False) -> list[Usd.Prim]:
    rel = prim.GetRelationship(NS + name)
    paths = rel.GetForwardedTargets() if rel else []
    where = f"{prim.GetPath()}.{NS}{name}"
    if exactly_one and len(paths) != 1:
        raise ContractError(f"{where}: has {len(paths)} targets; it needs exactly one")
    if not paths:
        raise ContractError(f"{where}: has no targets; it needs at least one")
    stage = prim.GetStage()
    result = []
    for path in paths:
        target = stage.GetPrimAtPath(path)
        if not target or not target.IsActive():
            raise ContractError(f"{where}: targets {path}, which does not exist on the stage")
        result.append(target)
    return result


def _template_target(
    prim: Usd.Prim, name: str, target: Usd.Prim, templates: dict[str, Template]
) -> Template:
    template = templates.get(str(target.GetPath()))
    if template is None:
        raise ContractError(
            f"{prim.GetPath()}.{NS}{name}: targets {target.GetPath()}, which does not have "
            f"{TEMPLATE_API} applied; it must target motion templates"
        )
    return template


def _world_triangles(mesh: UsdGeom.Mesh) -> np.ndarray:
    """A mesh's faces as world-space triangles (fan triangulation), at its first time."""
    first = _time(Usd.TimeCode.EarliestTime())
    points = np.asarray(mesh.GetPointsAttr().Get(first), dtype=np.float64)
    counts = np.asarray(mesh.GetFaceVertexCountsAttr().Get(first), dtype=np.int64)
    indices = np.asarray(mesh.GetFaceVertexIndicesAttr().Get(first), dtype=np.int64)
    if points.size == 0 or counts.size == 0 or (counts >= 3).sum() == 0:
        raise ContractError(f"{mesh.GetPath()}: a scatter region needs at least one face")
    world = _to_world(points, mesh.ComputeLocalToWorldTransform(first))
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
    fans = np.maximum(counts - 2, 0)
    face_start = np.repeat(starts, fans)
    offset = np.arange(fans.sum()) - np.repeat(np.cumsum(fans) - fans, fans)
    corners = np.stack([face_start, face_start + offset + 1, face_start + offset + 2], axis=1)
    return world[indices[corners]]


def _to_world(points: np.ndarray, matrix) -> np.ndarray:
    m = _matrix(matrix)
    return points @ m[:3, :3] + m[3, :3]


def _matrix(matrix) -> np.ndarray:
    return np.array(matrix, dtype=np.float64).reshape(4, 4)


def _composition_message(error: object) -> str:
    """A missing reference or sublayer, said in terms of what to fix."""
    text = first_line(error)
    found = re.search(r"Could not open asset @(.+?)@ for (\w+) introduced by @.*?@<(.*?)>", text)
    if found:
        asset, arc, prim = found.groups()
        return (
            f"{prim}: the {arc} to @{asset}@ cannot be opened; fix the asset path or remove "
            f"the {arc}"
        )
    found = re.search(r"Could not load sublayer @(.+?)@ of layer @(.+?)@", text)
    if found:
        return (
            f"the sublayer @{found.group(1)}@ of {found.group(2)} cannot be opened; fix the "
            "path in subLayers or remove it"
        )
    return text


def _kind(prim: Usd.Prim) -> str:
    return f"a prim of type {prim.GetTypeName()}" if prim.GetTypeName() else "a typeless prim"
