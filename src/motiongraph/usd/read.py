"""Stage -> plain data. The only input code that imports pxr.

read_stage runs the stage contract's checks (stage_checks.py, shared/SCHEMA.md) first, in
one pass, and raises the first problem as a ContractError: one line that names the prim or
attribute, quotes the bad value and says what would be valid. What follows only reads
values, which those checks have passed, so the rest of the tool can trust what it is given.
"""

from __future__ import annotations

import os
import re

import numpy as np
from pxr import Pcp, Sdf, Tf, Usd, UsdGeom

from motiongraph.core.errors import Problem, StageFileError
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
from motiongraph.usd.contract import raise_first, valid_rate
from motiongraph.usd.diagnostics import diagnostic_trap, first_line
from motiongraph.usd.geometry_checks import per_point_attributes
from motiongraph.usd.stage_checks import check_stage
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
    raise_first(check_stage(stage))
    return _read_checked(stage)


def stage_problems(stage: Usd.Stage) -> tuple[list[Problem], StageData | None]:
    """Every problem of the stage with the contract (what read_stage stops at the first
    of), and the stage's data when there is none."""
    problems = check_stage(stage)
    return problems, None if problems else _read_checked(stage)


def _read_checked(stage: Usd.Stage) -> StageData:
    """The stage's data, once check_stage has found no problem with it."""
    prims = list(stage.Traverse())
    templates = {str(p.GetPath()): read_template(p) for p in prims if p.HasAPI(TEMPLATE_API)}
    arrows = tuple(_read_arrow(p) for p in prims if p.GetTypeName() == ARROW_TYPE)
    paths = tuple(_read_path(p, templates) for p in prims if p.GetTypeName() == PATH_TYPE)
    scatters = tuple(_read_scatter(p) for p in prims if p.GetTypeName() == SCATTER_TYPE)
    scenes = [p for p in prims if p.GetTypeName() == SCENE_TYPE]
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
    """Read one prim that has MotionGraphTemplateAPI applied (and has passed check_prim)."""
    points_attr = UsdGeom.PointBased(prim).GetPointsAttr()
    times = np.array(points_attr.GetTimeSamples(), dtype=np.float64)
    points = _read_frames(points_attr, times)
    counts = indices = None
    if prim.IsA(UsdGeom.Mesh):
        mesh = UsdGeom.Mesh(prim)
        counts = _first_value(mesh.GetFaceVertexCountsAttr(), np.int32)
        indices = _first_value(mesh.GetFaceVertexIndicesAttr(), np.int32)
    feature_attr = prim.GetAttribute(FEATURE)
    return Template(
        path=str(prim.GetPath()),
        times=times,
        points=points,
        features=np.array([feature_attr.Get(t) for t in times], dtype=np.float64),
        face_vertex_counts=counts,
        face_vertex_indices=indices,
        local_to_world=_matrix(UsdGeom.Xformable(prim).ComputeLocalToWorldTransform(times[0])),
        motion_type=str(_value(prim, "motionType")),
        vertex_groups=int(_value(prim, "vertexGroups")),
        components=int(_value(prim, "components")),
        window=int(_value(prim, "window")),
        orientation=str(_value(prim, "orientation")),
        max_speed=float(_value(prim, "maxSpeed")),
        per_point=_read_per_point(prim, times),
    )


def _read_frames(attr: Usd.Attribute, times: np.ndarray) -> np.ndarray:
    """Stack an array attribute's value at each time (its length does not change)."""
    return np.stack([np.asarray(attr.Get(t)) for t in times])


def _first_value(attr: Usd.Attribute, dtype: type) -> np.ndarray:
    """An attribute that does not change over time (topology)."""
    return np.asarray(attr.Get(Usd.TimeCode.EarliestTime()), dtype=dtype)


def _read_per_point(prim: Usd.Prim, times: np.ndarray) -> tuple[PerPointData, ...]:
    """Every animated per-point attribute other than points."""
    result = []
    for attr, interpolation, indices in per_point_attributes(prim):
        values = _read_frames(attr, times)
        if indices is not None:  # flattened: playback mixes each element's value
            values = values[:, _first_value(indices, np.int32)]
        result.append(
            PerPointData(
                name=attr.GetName(),
                type_name=str(attr.GetTypeName()),
                interpolation=interpolation,
                values=values,
                indexed=indices is not None,
            )
        )
    return tuple(result)


# ---------------------------------------------------------------------------- scene prims


def _read_arrow(prim: Usd.Prim) -> ForceArrow:
    xformable = UsdGeom.Xformable(prim)
    position_times = _xform_times(prim)
    positions = np.array(
        [_matrix(xformable.ComputeLocalToWorldTransform(_time(t)))[3, :3] for t in position_times]
    )
    return ForceArrow(
        path=str(prim.GetPath()),
        positions=Keys(_key_times(position_times), positions),
        forces=_keys(prim.GetAttribute(FORCE)),
        radius=float(_value(prim, "radius")),
    )


def _read_path(prim: Usd.Prim, templates: dict[str, Template]) -> Path:
    (curve_prim,) = _targets(prim, "curve")
    curves = UsdGeom.BasisCurves(curve_prim)
    first = _time(Usd.TimeCode.EarliestTime())
    counts = np.asarray(curves.GetCurveVertexCountsAttr().Get(first), dtype=np.int64)
    points = np.asarray(curves.GetPointsAttr().Get(first), dtype=np.float64)
    route = _to_world(points[: counts[0]], curves.ComputeLocalToWorldTransform(first))
    (template_prim,) = _targets(prim, "template")
    return Path(
        path=str(prim.GetPath()),
        curve=str(curve_prim.GetPath()),
        route=route,
        template=templates[str(template_prim.GetPath())].path,
        speed=_keys(prim.GetAttribute(NS + "speed")),
        count=int(_value(prim, "count")),
        loop=bool(prim.GetAttribute(NS + "loop").Get()),
    )


def _read_scatter(prim: Usd.Prim) -> Scatter:
    regions = _targets(prim, "region")
    low, high = (float(v) for v in _value(prim, "scaleRange"))
    return Scatter(
        path=str(prim.GetPath()),
        regions=tuple(str(r.GetPath()) for r in regions),
        triangles=np.concatenate([_world_triangles(UsdGeom.Mesh(r)) for r in regions]),
        templates=tuple(str(t.GetPath()) for t in _targets(prim, "templates")),
        counts=tuple(int(c) for c in _value(prim, "counts")),
        seed=int(_value(prim, "seed")),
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
        frames=int(_value(prim, "frames")),
        constraint_weight=float(_value(prim, "constraintWeight")),
        transition_weight=float(_value(prim, "transitionWeight")),
        seed=int(_value(prim, "seed")),
    )


# ---------------------------------------------------------------------------- helpers


def _value(prim: Usd.Prim, name: str):
    """A contract attribute's value (check_stage has seen that it has one)."""
    return prim.GetAttribute(NS + name).Get(Usd.TimeCode.EarliestTime())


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


def _targets(prim: Usd.Prim, name: str) -> list[Usd.Prim]:
    """The prims a relationship targets (check_stage has seen that they exist)."""
    stage = prim.GetStage()
    return [stage.GetPrimAtPath(p) for p in prim.GetRelationship(NS + name).GetForwardedTargets()]


def _world_triangles(mesh: UsdGeom.Mesh) -> np.ndarray:
    """A mesh's faces as world-space triangles (fan triangulation), at its first time."""
    first = _time(Usd.TimeCode.EarliestTime())
    points = np.asarray(mesh.GetPointsAttr().Get(first), dtype=np.float64)
    counts = np.asarray(mesh.GetFaceVertexCountsAttr().Get(first), dtype=np.int64)
    indices = np.asarray(mesh.GetFaceVertexIndicesAttr().Get(first), dtype=np.int64)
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
