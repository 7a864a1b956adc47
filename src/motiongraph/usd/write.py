"""The chunk layers of `motiongraph compose IN -o OUT.usda`: each instance's prim, points,
per-point attributes, source frames and transform at every output time code, in one binary
layer per chunk under the root's data folder. The root layer is write_root.py's. The file
layout and prim conventions are in docs/ARCHITECTURE.md ("The output on disk").
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np
from pxr import Gf, Sdf, Tf, Usd, UsdGeom, Vt

from motiongraph.core.errors import ParameterError, StageFileError
from motiongraph.usd.files import atomic_layer
from motiongraph.usd.tokens import INSTANCES_SCOPE, ROOT_PRIM, SOURCE_FRAMES, TEMPLATE_API

if TYPE_CHECKING:  # plain data classes; only their attributes are used here
    from motiongraph.core.motion import Motion
    from motiongraph.core.stage_data import Template
    from motiongraph.scene.instance import Instance

ROTATE_OPS = {"Y": "xformOp:rotateY", "Z": "xformOp:rotateZ"}
TRANSLATE_OP = "xformOp:translate"
VELOCITIES = "velocities"
SCALE_OP = "xformOp:scale"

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
    times = check_times(times)
    scope = _check_chunk_arguments(instances, motions, up_axis, root_prim, time_codes_per_second)
    copies = copies or {}
    earlier = {source: _earlier_chunk(source) for source, _ in copies.values()}
    with atomic_layer(path) as layer:
        layer.timeCodesPerSecond = float(time_codes_per_second)
        chunk = _Chunk(layer, [float(t) for t in times], up_axis, rate)
        with Sdf.ChangeBlock():
            parent = _define_scopes(layer, scope)
            for instance, motion in zip(instances, motions, strict=True):
                template = templates.get(instance.template)
                if template is None:
                    raise ValueError(f"{instance.name}: no template {instance.template} given")
                if instance.name in copies:
                    source, first = copies[instance.name]
                    old = earlier[source]
                    _patch_instance(chunk, old, scope, instance, motion, template, first)
                    continue
                type_name = (template_types or {}).get(instance.template)
                if type_name is None:
                    type_name = "Mesh" if template.face_vertex_counts is not None else ""
                _write_instance(chunk, parent, instance, motion, template, type_name)
    return os.path.getsize(path)


@dataclass(frozen=True)
class _Chunk:
    """The chunk layer being written, and what every instance in it is written with."""

    layer: Sdf.Layer
    stamps: list[float]  # the output's time codes
    up_axis: str
    rate: float | None  # time codes per second, where velocities are written
    shared: dict = field(default_factory=dict)  # Vt arrays by key, shared by equal samples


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
    chunk: _Chunk,
    earlier: Sdf.Layer,
    scope: Sdf.Path,
    instance: Instance,
    motion: Motion | None,
    template: Template,
    first: int,
) -> None:
    """An instance copied from an earlier chunk, with its motion replaced from frame
    `first` on and its samples cut to `times` (see write_chunk's copies); with a rate, its
    velocities where the new points change them (a frame either side of the new ones)."""
    layer, stamps, rate = chunk.layer, chunk.stamps, chunk.rate
    path = scope.AppendChild(instance.name)
    if not earlier.GetPrimAtPath(path) or not Sdf.CopySpec(earlier, path, layer, path):
        raise StageFileError(f"{earlier.identifier}: has no prim {path} to copy")
    spec = layer.GetPrimAtPath(path)
    _write_transform(layer, spec, instance, stamps, chunk.up_axis)
    if motion is not None:
        count = motion.points.shape[0]
        if first < 0 or first + count > len(stamps) or motion.name != instance.name:
            raise ValueError(f"{instance.name}: its motion does not fit output frames {first} on")
        window = stamps[first : first + count]
        properties = spec.properties
        _write_motion(layer, properties.get, window, motion, template, chunk.shared)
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
    chunk: _Chunk,
    parent: Sdf.PrimSpec,
    instance: Instance,
    motion: Motion,
    template: Template,
    type_name: str,
) -> None:
    layer, stamps, shared = chunk.layer, chunk.stamps, chunk.shared
    _check_instance(instance, motion, template, len(stamps))
    if not Sdf.Path.IsValidIdentifier(instance.name):
        raise ValueError(f"{instance.name!r} is not a valid prim name")
    spec = Sdf.PrimSpec(parent, instance.name, Sdf.SpecifierDef, type_name)
    spec.referenceList.Prepend(Sdf.Reference(primPath=Sdf.Path(instance.template)))
    api = Sdf.TokenListOp()
    api.deletedItems = [TEMPLATE_API]
    spec.SetInfo("apiSchemas", api)
    attribute_spec(spec, "visibility", _TYPES.Token).default = UsdGeom.Tokens.inherited
    _write_transform(layer, spec, instance, stamps, chunk.up_axis)

    # The animation, one sample per output time code.
    attributes = {
        "points": attribute_spec(spec, "points", _TYPES.Point3fArray),
        "extent": attribute_spec(spec, "extent", _TYPES.Float3Array),
    }
    for data in template.per_point:
        value_type = Sdf.ValueTypeNames.Find(data.type_name)
        attr = attributes[data.name] = attribute_spec(spec, data.name, value_type)
        if data.name.startswith("primvars:") or data.name == "normals":
            attr.SetInfo("interpolation", data.interpolation)
        if data.indexed:  # its values are per element here: the template's indices must not
            # apply to them through the reference (a blocked indices attribute un-indexes it)
            attribute_spec(spec, f"{data.name}:indices", _TYPES.IntArray).default = Sdf.ValueBlock()
    attributes[SOURCE_FRAMES] = attribute_spec(spec, SOURCE_FRAMES, _TYPES.IntArray, custom=True)
    _write_motion(layer, attributes.get, stamps, motion, template, shared)
    if chunk.rate is not None:  # (over the template's own velocities, mixed: these fit)
        attr = attributes.get(VELOCITIES) or attribute_spec(spec, VELOCITIES, _TYPES.Vector3fArray)
        values = point_velocities(motion.points, chunk.rate)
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
    attr = spec.properties.get(VELOCITIES) or attribute_spec(spec, VELOCITIES, _TYPES.Vector3fArray)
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
    translate = attribute_spec(spec, TRANSLATE_OP, _TYPES.Double3)
    if np.ptp(translations, axis=0).max() > 0:
        for t, row in zip(stamps, translations.tolist(), strict=True):
            layer.SetTimeSample(translate.path, t, Gf.Vec3d(*row))
    else:
        translate.default = Gf.Vec3d(*translations[0].tolist())
    yaws = np.asarray(instance.yaws, dtype=np.float64)
    rotate = attribute_spec(spec, rotate_op, _TYPES.Float)
    if np.ptp(yaws) > 0:
        for t, yaw in zip(stamps, yaws.tolist(), strict=True):
            layer.SetTimeSample(rotate.path, t, yaw)
    else:
        rotate.default = float(yaws[0])
    scale = float(instance.scale)
    attribute_spec(spec, SCALE_OP, _TYPES.Float3).default = Gf.Vec3f(scale, scale, scale)
    order = attribute_spec(spec, "xformOpOrder", _TYPES.TokenArray, uniform=True)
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


# ---------------------------------------------------------------------------- helpers


def check_times(times: np.ndarray) -> np.ndarray:
    times = np.asarray(times, dtype=np.float64)
    if times.ndim != 1 or times.size == 0 or not np.isfinite(times).all():
        raise ValueError(f"times must be a non-empty 1-D array of finite time codes; got {times}")
    if times.size > 1 and not (np.diff(times) > 0).all():
        raise ValueError("times must increase")
    return times


def attribute_spec(
    spec: Sdf.PrimSpec,
    name: str,
    type_name: Sdf.ValueTypeName,
    uniform: bool = False,
    custom: bool = False,
) -> Sdf.AttributeSpec:
    variability = Sdf.VariabilityUniform if uniform else Sdf.VariabilityVarying
    return Sdf.AttributeSpec(spec, name, type_name, variability, custom)
