"""The output of `motiongraph compose IN -o OUT.usda`: a root layer over binary chunk layers.

File layout, for OUT = shot/crowd.usda::

    shot/crowd.usda                                    the root layer (text, small)
    shot/crowd.usda.motiongraph/run-1a2b3c4d5e6f/chunk_0000.usdc
    shot/crowd.usda.motiongraph/run-1a2b3c4d5e6f/chunk_0001.usdc   one binary layer per chunk

The root layer's subLayers are the chunks, then IN, all by relative paths
("./crowd.usda.motiongraph/run-1a2b3c4d5e6f/chunk_0000.usdc", "./scene.usda"), so the output
opens, moves with its folder and layers into a shot like any other layer. The data folder is
named after the root's whole file name, extension included, so two outputs in one folder
(crowd.usda, crowd.usdc) never share one; everything in it belongs to that root.

Prims: each instance is `def Mesh "<root_prim>/Instances/<instance.name>"` (root_prim is
/MotionGraph unless the caller says otherwise; instance names are unique in an output, so the
path is readable and deterministic). Every chunk layer defines the parent Scopes
/MotionGraph and /MotionGraph/Instances again; that is fine in USD, the specs of all
sublayers compose into one prim. An instance prim

- prepends an internal reference to its template prim, so topology, UVs, materials and any
  other constant data come along, and deletes MotionGraphTemplateAPI from its apiSchemas (it
  is a result, not a template: reading OUT as an input must not take its instances for
  templates);
- authors `visibility = "inherited"`, since the root layer hides the templates and the
  reference would carry that opinion;
- authors xformOp:translate (double3), xformOp:rotateY or xformOp:rotateZ (about the stage's
  up axis, float degrees, not wrapped, so that interpolation between frames turns the short
  way the synthesis meant) and xformOp:scale (float3, uniform), in that order: a template
  point p lands at translate + R_up(yaw) (scale p). Translate and rotate are time-sampled at
  every output frame when they change over the output and a default value otherwise; the
  scale is always a default;
- authors points, extent, every animated per-point attribute of the template (same type name
  and interpolation) and motionGraph:sourceFrames (custom int[]) at every output time code.

The root layer carries IN's upAxis, metersPerUnit, timeCodesPerSecond and framesPerSecond,
the output's startTimeCode and endTimeCode, defaultPrim = "MotionGraph" (so a shot can
reference the output with no prim path; the instances' references to their templates resolve
inside the referenced layer stack), customLayerData recording how it was made, an
`over` with `visibility = "invisible"` for every template and force arrow of IN, and a
`def MotionGraphForceArrow` (also invisible) for every default arrow motiongraph made, at the
arrow's own path (scene.flow.DEFAULT_ARROW_PATH), where the user can see and edit it.

Each chunk layer authors timeCodesPerSecond too: USD rescales the time samples of a sublayer
whose rate differs from the root's, and an unauthored rate counts as 24.

Atomicity: every layer is written under a temporary name in its folder and renamed when
complete (files.atomic_layer); a run as a whole is made atomic by usd/run_folder.py.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING

import numpy as np
from pxr import Gf, Sdf, Tf, Usd, UsdGeom, Vt

from motiongraph.core.errors import ParameterError, StageFileError
from motiongraph.usd.files import (
    atomic_layer,
    check_not_input,
    provenance,
    relative_path,
)
from motiongraph.usd.metadata import copy_stage_metadata
from motiongraph.usd.tokens import (
    ARROW_TYPE,
    FORCE,
    INSTANCES_SCOPE,
    RADIUS,
    ROOT_PRIM,
    SOURCE_FRAMES,
    TEMPLATE_API,
)

if TYPE_CHECKING:  # plain data classes; only their attributes are used here
    from motiongraph.core.motion import Motion
    from motiongraph.core.stage_data import ForceArrow, Keys, StageData, Template
    from motiongraph.scene.instance import Instance

ROTATE_OPS = {"Y": "xformOp:rotateY", "Z": "xformOp:rotateZ"}
TRANSLATE_OP = "xformOp:translate"
VELOCITIES = "velocities"
SCALE_OP = "xformOp:scale"

# customLayerData keys (after "motiongraph:") that write_root fills itself.
RESERVED_KEYS = frozenset(
    {"version", "contractVersion", "command", "input", "python", "inputsHash"}
)

_TYPES = Sdf.ValueTypeNames


# ---------------------------------------------------------------------------- paths


def instance_path(name: str, root_prim: str = ROOT_PRIM) -> str:
    """The prim path of the instance called `name` in the output."""
    return str(Sdf.Path(root_prim).AppendChild(INSTANCES_SCOPE).AppendChild(name))


def template_prim_types(stage: Usd.Stage, paths: Sequence[str]) -> dict[str, str]:
    """The prim type name of each template, for write_chunk's template_types (plain data)."""
    return {path: str(stage.GetPrimAtPath(path).GetTypeName()) for path in paths}


# ---------------------------------------------------------------------------- chunks


def write_chunk(
    path: str | os.PathLike,
    *,
    instances: Sequence[Instance],
    motions: Sequence[Motion | None],
    templates: Mapping[str, Template],
    times: np.ndarray,
    up_axis: str,
    root_prim: str = ROOT_PRIM,
    time_codes_per_second: float,
    template_types: Mapping[str, str] | None = None,
    copies: Mapping[str, tuple[str, int]] | None = None,
    velocities: bool = True,
) -> int:
    """Write one chunk layer (binary .usdc) holding the prims of `instances`, atomically.

    motions[i] is the animation of instances[i] over the output time codes `times` (L,).
    copies, for an edit, maps an instance's name to (an earlier chunk layer holding its
    prim, an output frame u): its prim is copied from there, samples at time codes not in
    `times` are dropped, and its motion (None: keep the earlier one) is the animation at
    output frames u, u + 1, ... only; its transform is written anew.
    time_codes_per_second must be the input stage's (see the module docstring).
    template_types maps template paths to their prim type names (template_prim_types());
    without it a template with faces is a "Mesh", any other gets its type from the reference.
    With `velocities`, every instance gets `velocities` at every time code (point_velocities:
    what renderers blur by). Plain data only, so it runs in a worker process. Returns the
    size of the file written.
    """
    path = os.fspath(path)
    rate = float(time_codes_per_second) if velocities else None
    times = _check_times(times)
    scope = _check_chunk_arguments(instances, motions, up_axis, root_prim, time_codes_per_second)
    copies = copies or {}
    earlier = {source: _earlier_chunk(source) for source, _ in copies.values()}
    shared: dict = {}  # Vt arrays by key, shared by this chunk's samples of one value
    with atomic_layer(path) as layer:
        layer.timeCodesPerSecond = float(time_codes_per_second)
        with Sdf.ChangeBlock():
            parent = _define_scopes(layer, scope)
            for instance, motion in zip(instances, motions, strict=True):
                template = templates.get(instance.template)
                if template is None:
                    raise ValueError(f"{instance.name}: no template {instance.template} given")
                if instance.name in copies:
                    source, first = copies[instance.name]
                    _patch_instance(
                        layer,
                        earlier[source],
                        scope,
                        instance,
                        motion,
                        template,
                        times,
                        first,
                        up_axis,
                        shared,
                        rate,
                    )
                    continue
                type_name = (template_types or {}).get(instance.template)
                if type_name is None:
                    type_name = "Mesh" if template.face_vertex_counts is not None else ""
                _write_instance(
                    layer,
                    parent,
                    instance,
                    motion,
                    template,
                    type_name,
                    times,
                    up_axis,
                    shared,
                    rate,
                )
    return os.path.getsize(path)


def _check_chunk_arguments(
    instances: Sequence[Instance],
    motions: Sequence[Motion | None],
    up_axis: str,
    root_prim: str,
    time_codes_per_second: float,
) -> Sdf.Path:
    """write_chunk's arguments checked; returns the path of the instances' scope."""
    if up_axis not in ROTATE_OPS:
        raise ParameterError(
            f"The 'up_axis' parameter must be 'Y' or 'Z'. Got {up_axis!r} instead."
        )
    if not (np.isfinite(time_codes_per_second) and time_codes_per_second > 0):
        raise ParameterError(
            "The 'time_codes_per_second' parameter must be a number > 0. "
            f"Got {time_codes_per_second!r} instead."
        )
    if len(instances) != len(motions):
        raise ValueError(f"{len(instances)} instances but {len(motions)} motions; give one each")
    root = Sdf.Path(root_prim) if Sdf.Path.IsValidPathString(root_prim) else Sdf.Path()
    if not (root.IsAbsolutePath() and root.IsPrimPath()):
        raise ParameterError(
            f"The 'root_prim' parameter must be an absolute prim path. Got {root_prim!r} instead."
        )
    names = [instance.name for instance in instances]
    if len(set(names)) != len(names):
        raise ValueError("instance names must be unique in a chunk")
    return root.AppendChild(INSTANCES_SCOPE)


def _earlier_chunk(source: str) -> Sdf.Layer:
    """An earlier run's chunk, read as it is on disk (anonymous: never from a cache)."""
    try:
        layer = Sdf.Layer.OpenAsAnonymous(source)
    except Tf.ErrorException:
        layer = None
    if layer is None:
        raise StageFileError(
            f"{source}: the earlier result's chunk cannot be read; compose with --fresh"
        )
    return layer


def _patch_instance(
    layer: Sdf.Layer,
    earlier: Sdf.Layer,
    scope: Sdf.Path,
    instance: Instance,
    motion: Motion | None,
    template: Template,
    times: np.ndarray,
    first: int,
    up_axis: str,
    shared: dict,
    rate: float | None,
) -> None:
    """An instance copied from an earlier chunk, with its motion replaced from frame
    `first` on and its samples cut to `times` (see write_chunk's copies); with a rate, its
    velocities where the new points change them (a frame either side of the new ones)."""
    path = scope.AppendChild(instance.name)
    if not earlier.GetPrimAtPath(path) or not Sdf.CopySpec(earlier, path, layer, path):
        raise StageFileError(f"{earlier.identifier}: has no prim {path} to copy")
    spec = layer.GetPrimAtPath(path)
    stamps = [float(t) for t in times]
    _write_transform(layer, spec, instance, stamps, up_axis)
    if motion is not None:
        count = motion.points.shape[0]
        if first < 0 or first + count > len(stamps) or motion.name != instance.name:
            raise ValueError(f"{instance.name}: its motion does not fit output frames {first} on")
        window = stamps[first : first + count]
        properties = spec.properties
        _write_motion(layer, properties.get, window, motion, template, shared)
        if rate is not None:
            _patch_velocities(layer, spec, stamps, first, count, rate)
    wanted = set(stamps)
    for attr in spec.attributes:
        samples = layer.ListTimeSamplesForPath(attr.path)
        if len(samples) == len(stamps) and samples[0] == stamps[0] and samples[-1] == stamps[-1]:
            continue  # the output's times as they were
        for t in samples:
            if t not in wanted:
                layer.EraseTimeSample(attr.path, t)


def _define_scopes(layer: Sdf.Layer, path: Sdf.Path) -> Sdf.PrimSpec:
    """`def Scope` for path and each of its ancestors."""
    spec = Sdf.CreatePrimInLayer(layer, path)
    for prefix in path.GetPrefixes():
        parent = layer.GetPrimAtPath(prefix)
        parent.specifier = Sdf.SpecifierDef
        parent.typeName = "Scope"
    return spec


def _write_instance(
    layer: Sdf.Layer,
    parent: Sdf.PrimSpec,
    instance: Instance,
    motion: Motion,
    template: Template,
    type_name: str,
    times: np.ndarray,
    up_axis: str,
    shared: dict,
    rate: float | None,
) -> None:
    _check_instance(instance, motion, template, times.size)
    if not Sdf.Path.IsValidIdentifier(instance.name):
        raise ValueError(f"{instance.name!r} is not a valid prim name")
    spec = Sdf.PrimSpec(parent, instance.name, Sdf.SpecifierDef, type_name)
    spec.referenceList.Prepend(Sdf.Reference(primPath=Sdf.Path(instance.template)))
    api = Sdf.TokenListOp()
    api.deletedItems = [TEMPLATE_API]
    spec.SetInfo("apiSchemas", api)
    _attribute(spec, "visibility", _TYPES.Token).default = UsdGeom.Tokens.inherited
    stamps = [float(t) for t in times]
    _write_transform(layer, spec, instance, stamps, up_axis)

    # The animation, one sample per output time code.
    attributes = {
        "points": _attribute(spec, "points", _TYPES.Point3fArray),
        "extent": _attribute(spec, "extent", _TYPES.Float3Array),
    }
    for data in template.per_point:
        value_type = Sdf.ValueTypeNames.Find(data.type_name)
        attr = attributes[data.name] = _attribute(spec, data.name, value_type)
        if data.name.startswith("primvars:") or data.name == "normals":
            attr.SetInfo("interpolation", data.interpolation)
        if data.indexed:  # its values are per element here: the template's indices must not
            # apply to them through the reference (a blocked indices attribute un-indexes it)
            _attribute(spec, f"{data.name}:indices", _TYPES.IntArray).default = Sdf.ValueBlock()
    attributes[SOURCE_FRAMES] = _attribute(spec, SOURCE_FRAMES, _TYPES.IntArray, custom=True)
    _write_motion(layer, attributes.get, stamps, motion, template, shared)
    if rate is not None:  # (over the template's own velocities, mixed: these fit the points)
        attr = attributes.get(VELOCITIES) or _attribute(spec, VELOCITIES, _TYPES.Vector3fArray)
        values = point_velocities(motion.points, rate)
        _samples(layer, attr, stamps, values, [None] * len(stamps), shared)


def point_velocities(points: np.ndarray, rate: float) -> np.ndarray:
    """(L, V, 3) points per second of points (L, V, 3) one time code apart: central
    differences, one-sided at the ends (USD's velocities, which renderers blur by)."""
    if len(points) < 2:
        return np.zeros_like(points, dtype=np.float32)
    return (np.gradient(np.asarray(points, dtype=np.float64), axis=0) * rate).astype(np.float32)


def _patch_velocities(layer, spec, stamps: list[float], first: int, count: int, rate: float):
    """The velocities of output frames [first - 1, first + count]: those the points written
    at [first, first + count) change, from the points now in the layer either side."""
    lo, hi = max(0, first - 1), min(len(stamps), first + count + 1)
    a, b = max(0, lo - 1), min(len(stamps), hi + 1)
    points = spec.properties["points"].path
    block = np.stack([np.asarray(layer.QueryTimeSample(points, stamps[k])) for k in range(a, b)])
    values = point_velocities(block, rate)[lo - a : hi - a]
    attr = spec.properties.get(VELOCITIES) or _attribute(spec, VELOCITIES, _TYPES.Vector3fArray)
    _samples(layer, attr, stamps[lo:hi], values, [None] * (hi - lo), {})


def _write_motion(layer, attribute, stamps, motion: Motion, template: Template, arrays: dict):
    """A motion's samples at stamps, into the attributes that attribute(name) gives.

    Samples of the same value share one Vt array (arrays: the chunk's, by key), which
    SetTimeSample takes several times faster than a new one: per-point data at the output
    frames that play one template frame as it is (most frames outside blends), and every
    extent and source frames value (a few numbers each, which repeat)."""
    played = _played_frames(motion.source_frames, template.times)
    clips = [("points", motion.points, template.points)]
    clips += [(d.name, motion.per_point[d.name], d.values) for d in template.per_point]
    for name, values, clip in clips:
        same = played >= 0
        same[same] = (values[same] == clip[played[same]]).all(axis=tuple(range(1, values.ndim)))
        keys = [
            (template.path, name, f) if ok else None
            for f, ok in zip(played.tolist(), same, strict=True)
        ]
        _samples(layer, attribute(name), stamps, values, keys, arrays)
    for name, values in (("extent", motion.extents), (SOURCE_FRAMES, motion.source_frames)):
        values = np.ascontiguousarray(values, dtype=np.int32 if name == SOURCE_FRAMES else None)
        keys = [(name, frame.tobytes()) for frame in values]
        _samples(layer, attribute(name), stamps, values, keys, arrays)


def _played_frames(source_frames: np.ndarray, template_times: np.ndarray) -> np.ndarray:
    """(L,) the template frame every group plays at each output frame, or -1 where the
    groups play different ones."""
    codes = source_frames[:, 0]
    index = np.clip(np.searchsorted(template_times, codes), 0, template_times.size - 1)
    one = (source_frames == codes[:, None]).all(axis=1) & (template_times[index] == codes)
    return np.where(one, index, -1)


def _write_transform(
    layer: Sdf.Layer, spec: Sdf.PrimSpec, instance: Instance, stamps: list[float], up_axis: str
) -> None:
    """translate, rotate about up, uniform scale (replacing any earlier ones)."""
    rotate_op = ROTATE_OPS[up_axis]
    for name in (TRANSLATE_OP, rotate_op, SCALE_OP, "xformOpOrder"):
        if name in spec.properties:
            spec.RemoveProperty(spec.properties[name])
    translations = np.asarray(instance.translations, dtype=np.float64)
    translate = _attribute(spec, TRANSLATE_OP, _TYPES.Double3)
    if np.ptp(translations, axis=0).max() > 0:
        for t, row in zip(stamps, translations.tolist(), strict=True):
            layer.SetTimeSample(translate.path, t, Gf.Vec3d(*row))
    else:
        translate.default = Gf.Vec3d(*translations[0].tolist())
    yaws = np.asarray(instance.yaws, dtype=np.float64)
    rotate = _attribute(spec, rotate_op, _TYPES.Float)
    if np.ptp(yaws) > 0:
        for t, yaw in zip(stamps, yaws.tolist(), strict=True):
            layer.SetTimeSample(rotate.path, t, yaw)
    else:
        rotate.default = float(yaws[0])
    scale = float(instance.scale)
    _attribute(spec, SCALE_OP, _TYPES.Float3).default = Gf.Vec3f(scale, scale, scale)
    order = _attribute(spec, "xformOpOrder", _TYPES.TokenArray, uniform=True)
    order.default = Vt.TokenArray([TRANSLATE_OP, rotate_op, SCALE_OP])


def _samples(
    layer: Sdf.Layer,
    attr: Sdf.AttributeSpec,
    stamps: list[float],
    values: np.ndarray,
    keys: list,
    arrays: dict,
) -> None:
    """values[i] at stamps[i], converted to the attribute's array type straight from numpy.
    Samples whose keys[i] is not None share the Vt array stored under it in arrays (the
    same key must mean the same value)."""
    array_type = attr.typeName.type.pythonClass
    dtype = np.asarray(array_type()).dtype
    values = np.ascontiguousarray(values, dtype=dtype)
    path = attr.path
    convert = array_type.FromNumpy
    for t, frame, key in zip(stamps, values, keys, strict=True):
        if key is None:
            array = convert(frame)
        else:
            array = arrays.get(key)
            if array is None:
                array = arrays[key] = convert(frame)
        layer.SetTimeSample(path, t, array)


def _check_instance(instance: Instance, motion: Motion, template: Template, length: int) -> None:
    where = instance.name
    if motion.name != instance.name:
        raise ValueError(f"{where}: its motion is named {motion.name!r}; give them in one order")
    expected = {
        "translations": (np.shape(instance.translations), (length, 3)),
        "yaws": (np.shape(instance.yaws), (length,)),
        "points": (np.shape(motion.points), (length, template.vertex_count, 3)),
        "extents": (np.shape(motion.extents), (length, 2, 3)),
    }
    for name, (shape, wanted) in expected.items():
        if shape != wanted:
            raise ValueError(f"{where}: {name} has shape {shape}; expected {wanted}")
    frames = np.shape(motion.source_frames)
    if len(frames) != 2 or frames[0] != length:
        raise ValueError(f"{where}: source_frames has shape {frames}; expected ({length}, groups)")
    wanted_names = {data.name for data in template.per_point}
    if set(motion.per_point) != wanted_names:
        raise ValueError(
            f"{where}: per-point attributes {sorted(motion.per_point)} do not match its "
            f"template's {sorted(wanted_names)}"
        )
    for data in template.per_point:
        shape = np.shape(motion.per_point[data.name])
        if shape[:1] != (length,) or shape[1:] != data.values.shape[1:]:
            raise ValueError(
                f"{where}: {data.name} has shape {shape}; expected "
                f"{(length, *data.values.shape[1:])}"
            )


# ---------------------------------------------------------------------------- root


def write_root(
    output: str | os.PathLike,
    *,
    stage: Usd.Stage,
    chunk_paths: Sequence[str | os.PathLike],
    data: StageData,
    times: np.ndarray,
    default_arrows: Sequence[ForceArrow],
    settings: Mapping[str, object],
    command: str,
    inputs_hash: str,
) -> None:
    """Write the root layer OUT over the chunk layers and the input stage, atomically.

    settings are the values the run used (they must include "seed"); each is recorded in
    customLayerData as "motiongraph:<key>", with the command and "motiongraph:inputsHash".
    Write the chunks first: each must exist and have the input's timeCodesPerSecond.
    """
    output = os.fspath(output)
    chunk_paths = [os.fspath(path) for path in chunk_paths]
    times = _check_times(times)
    if "seed" not in settings:
        raise ValueError("settings must include the 'seed' the run used")
    reserved = sorted(RESERVED_KEYS.intersection(settings))
    if reserved:
        raise ValueError(f"settings may not use the keys {reserved}; provenance writes them")
    check_not_input(output, stage)
    source = stage.GetRootLayer().realPath
    if not source:
        raise StageFileError("the input stage has no file; an output layers over a saved stage")
    rate = float(stage.GetTimeCodesPerSecond())
    for chunk in chunk_paths:
        check_not_input(chunk, stage)
        _check_chunk(chunk, rate)
    with atomic_layer(output) as layer:
        # Last chunk first, so the instances compose in name order (see the module doc).
        ordered = [*reversed(chunk_paths), source]
        layer.subLayerPaths = [relative_path(path, output) for path in ordered]
        copy_stage_metadata(stage, layer)
        # The instances' root, not the input's default prim: a shot references the output
        # with no prim path.
        layer.defaultPrim = Sdf.Path(ROOT_PRIM).name
        layer.startTimeCode = float(times[0])  # the output's range, not the input's
        layer.endTimeCode = float(times[-1])
        layer.customLayerData = provenance(
            command, stage, inputsHash=inputs_hash, **_plain_settings(settings)
        )
        with Sdf.ChangeBlock():
            for path in [*data.templates, *(arrow.path for arrow in data.arrows)]:
                spec = Sdf.CreatePrimInLayer(layer, Sdf.Path(path))
                _attribute(spec, "visibility", _TYPES.Token).default = UsdGeom.Tokens.invisible
            for arrow in default_arrows:
                _write_arrow(layer, stage, arrow)


def _check_chunk(chunk: str, rate: float) -> None:
    if not os.path.isfile(chunk):
        raise StageFileError(f"{chunk}: no such chunk layer; write the chunks before the root")
    header = Sdf.Layer.OpenAsAnonymous(chunk, metadataOnly=True)
    if header is None:
        raise StageFileError(f"{chunk}: cannot be read as USD")
    chunk_rate = header.timeCodesPerSecond if header.HasTimeCodesPerSecond() else 24.0
    if chunk_rate != rate:
        raise ValueError(
            f"{chunk}: has timeCodesPerSecond {chunk_rate:g} but the input has {rate:g}; USD "
            "would rescale its samples"
        )


def _write_arrow(layer: Sdf.Layer, stage: Usd.Stage, arrow: ForceArrow) -> None:
    """A default arrow: def MotionGraphForceArrow at its path, invisible, with def Scope
    parents where the input has no prim. Its positions are written as the translate."""
    path = Sdf.Path(arrow.path)
    if not path.IsAbsolutePath() or not path.IsPrimPath():
        raise ValueError(f"{arrow.path!r} is not an absolute prim path")
    spec = Sdf.CreatePrimInLayer(layer, path)
    for prefix in path.GetPrefixes()[:-1]:
        if not stage.GetPrimAtPath(prefix):
            parent = layer.GetPrimAtPath(prefix)
            parent.specifier = Sdf.SpecifierDef
            parent.typeName = parent.typeName or "Scope"
    spec.specifier = Sdf.SpecifierDef
    spec.typeName = ARROW_TYPE
    _attribute(spec, "visibility", _TYPES.Token).default = UsdGeom.Tokens.invisible
    _keys(layer, _attribute(spec, TRANSLATE_OP, _TYPES.Double3), arrow.positions, Gf.Vec3d)
    order = _attribute(spec, "xformOpOrder", _TYPES.TokenArray, uniform=True)
    order.default = Vt.TokenArray([TRANSLATE_OP])
    _keys(layer, _attribute(spec, FORCE, _TYPES.Vector3f), arrow.forces, Gf.Vec3f)
    _attribute(spec, RADIUS, _TYPES.Float).default = float(arrow.radius)


def _keys(layer: Sdf.Layer, attr: Sdf.AttributeSpec, keys: Keys, kind: type) -> None:
    """A single key as the default value, several as time samples."""
    values = np.asarray(keys.values, dtype=np.float64).reshape(len(keys.times), 3).tolist()
    if len(values) == 1:
        attr.default = kind(*values[0])
        return
    for t, value in zip(np.asarray(keys.times, dtype=np.float64).tolist(), values, strict=True):
        layer.SetTimeSample(attr.path, t, kind(*value))


def _plain_settings(settings: Mapping[str, object]) -> dict[str, object]:
    """Settings as values customLayerData can hold; None values are left out."""
    result = {}
    for key, value in settings.items():
        plain = _plain(value)
        if plain is not None:
            result[str(key)] = plain
    return result


def _plain(value: object) -> object:
    if value is None or isinstance(value, bool | int | float | str):
        return value
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, Mapping):
        return {str(k): v for k, v in ((k, _plain(v)) for k, v in value.items()) if v is not None}
    if isinstance(value, list | tuple | np.ndarray):
        items = [_plain(v) for v in np.asarray(value, dtype=object).ravel().tolist()]
        kinds = {type(v) for v in items}
        for allowed, array in (
            ({bool}, Vt.BoolArray),
            ({int}, Vt.IntArray),
            ({int, float}, Vt.DoubleArray),
            ({str}, Vt.StringArray),
        ):
            if kinds <= allowed:
                return array(items)
    return str(value)


# ---------------------------------------------------------------------------- helpers


def _check_times(times: np.ndarray) -> np.ndarray:
    times = np.asarray(times, dtype=np.float64)
    if times.ndim != 1 or times.size == 0 or not np.isfinite(times).all():
        raise ValueError(f"times must be a non-empty 1-D array of finite time codes; got {times}")
    if times.size > 1 and not (np.diff(times) > 0).all():
        raise ValueError("times must increase")
    return times


def _attribute(
    spec: Sdf.PrimSpec,
    name: str,
    type_name: Sdf.ValueTypeName,
    uniform: bool = False,
    custom: bool = False,
) -> Sdf.AttributeSpec:
    variability = Sdf.VariabilityUniform if uniform else Sdf.VariabilityVarying
    return Sdf.AttributeSpec(spec, name, type_name, variability, custom)
