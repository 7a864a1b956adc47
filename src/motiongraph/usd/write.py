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

Atomicity. Every layer is written under a temporary name in its folder and renamed when
complete (files.atomic_layer). A run as a whole is made atomic by versioning: OutputFiles
gives each run a fresh folder run-<inputs hash> inside the data folder (a number is
appended while an earlier run's folder of that name still exists), and the chunks go there.
The root is written last; its rename is the moment the new output replaces the old one. Until
then the previous root and its run folder are untouched, so a run that fails at any point
(its run folder is then removed) leaves the previous output exactly as it was. Once the new
root is in place, every other run folder in the data folder (the previous run's, and any left
by a run that was killed) is removed. Renaming many chunk files into fixed names was the
alternative; it has a window in which the old root points at a mix of old and new chunks.

Same inputs, same bytes. A run that had to take a numbered folder because run-<hash> held
the earlier result ends under run-<hash> all the same, so the root names the same files:
when that folder holds the same files byte for byte, it is kept as it was and the new one
goes (OutputFiles.settle, before the root is written; a root whose bytes are unchanged is
not rewritten either, so a re-run with nothing to do changes no file); otherwise, once the
new root is in place, its files are linked under run-<hash> and the root is pointed there
(each step leaves a root whose layers all exist). Chunk layers are listed last chunk first:
USD orders a prim's children from its weakest layer up, so the instances, put into chunks in
name order, compose in name order.
"""

from __future__ import annotations

import filecmp
import os
import shutil
import warnings
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING

import numpy as np
from pxr import Gf, Sdf, Tf, Usd, UsdGeom, Vt

from motiongraph.core.atomic import atomic_file
from motiongraph.core.errors import MotionGraphWarning, ParameterError, StageFileError
from motiongraph.usd.files import (
    atomic_layer,
    check_not_input,
    export_quietly,
    provenance,
    relative_path,
)
from motiongraph.usd.metadata import copy_stage_metadata
from motiongraph.usd.run_files import is_own_run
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
    from motiongraph.core.stage_data import ForceArrow, Keys, StageData, Template
    from motiongraph.scene.instance import Instance
    from motiongraph.synthesis.motion import Motion

DATA_FOLDER_SUFFIX = ".motiongraph"
RUN_PREFIX = "run-"
CHUNK_NAME = "chunk_{index:04d}.usdc"

ROTATE_OPS = {"Y": "xformOp:rotateY", "Z": "xformOp:rotateZ"}
TRANSLATE_OP = "xformOp:translate"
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


def data_folder(output: str | os.PathLike) -> str:
    """The folder beside OUT that holds its chunk layers: OUT's file name + .motiongraph."""
    output = os.path.abspath(os.fspath(output))
    return output + DATA_FOLDER_SUFFIX


def template_prim_types(stage: Usd.Stage, paths: Sequence[str]) -> dict[str, str]:
    """The prim type name of each template, for write_chunk's template_types (plain data)."""
    return {path: str(stage.GetPrimAtPath(path).GetTypeName()) for path in paths}


# ---------------------------------------------------------------------------- chunks


def write_chunk(
    path: str | os.PathLike,
    instances: Sequence[Instance],
    motions: Sequence[Motion],
    templates: Mapping[str, Template],
    times: np.ndarray,
    up_axis: str,
    root_prim: str = ROOT_PRIM,
    *,
    time_codes_per_second: float,
    template_types: Mapping[str, str] | None = None,
    copies: Mapping[str, tuple[str, int]] | None = None,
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
    Plain data only, so it runs in a worker process. Returns the size of the file written.
    """
    path = os.fspath(path)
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
                    )
                    continue
                type_name = (template_types or {}).get(instance.template)
                if type_name is None:
                    type_name = "Mesh" if template.face_vertex_counts is not None else ""
                _write_instance(
                    layer, parent, instance, motion, template, type_name, times, up_axis, shared
                )
    return os.path.getsize(path)


def _check_chunk_arguments(
    instances: Sequence[Instance],
    motions: Sequence[Motion],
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
) -> None:
    """An instance copied from an earlier chunk, with its motion replaced from frame
    `first` on and its samples cut to `times` (see write_chunk's copies)."""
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


# ---------------------------------------------------------------------------- a whole run


class OutputFiles:
    """The files of one compose run into OUT, and their clean-up (see the module docstring).

        with OutputFiles(out, stage) as files:
            paths = [files.chunk_path(i) for i in range(chunk_count)]
            ...  # write_chunk(paths[i], ...), in worker processes if you like
            write_root(out, stage, paths, ...)

    When the block ends, whether by an exception or not: if the root on disk is this run's,
    every other run folder is removed; otherwise this run's folder is removed and the
    previous output is as it was. Stop the workers before the block ends.
    """

    def __init__(self, output: str | os.PathLike, stage: Usd.Stage, run_name: str = "") -> None:
        self.output = os.path.abspath(os.fspath(output))
        self.folder = data_folder(self.output)
        self.run_folder: str | None = None
        # Named for the run's inputs, so the same inputs give the same file names; a
        # number is added only while a folder of that name is still in use, and the run
        # ends under the name all the same (settle, and __exit__).
        self.run_name = run_name or "0"
        self.own_folder = os.path.join(self.folder, RUN_PREFIX + self.run_name[:12])
        self._created: list[str] = []
        check_not_input(self.output, stage)
        inside = os.path.realpath(self.folder) + os.sep
        for layer in stage.GetUsedLayers():
            if layer.realPath and os.path.realpath(layer.realPath).startswith(inside):
                raise StageFileError(
                    f"{output}: the input stage uses {layer.realPath}, inside the output's "
                    f"data folder {self.folder}; choose another output path"
                )

    def __enter__(self) -> OutputFiles:
        self._created = _make_folders(self.folder)
        attempt = 0
        while self.run_folder is None:
            suffix = f"-{attempt}" if attempt else ""
            attempt += 1
            candidate = os.path.join(self.folder, RUN_PREFIX + self.run_name[:12] + suffix)
            try:
                os.mkdir(candidate)
            except FileExistsError:
                continue
            except OSError as error:
                self._remove_created()
                raise StageFileError(f"{candidate}: cannot be made ({error.strerror})") from None
            self.run_folder = candidate
        return self

    def settle(self, chunk_paths: Sequence[str]) -> list[str]:
        """The chunk paths for the root to name, once this run's files are all written: when
        this run took a numbered folder because its own name held the earlier result, and
        that holds the same files byte for byte, the earlier folder serves, untouched, and
        this run's goes."""
        chunk_paths = [os.fspath(path) for path in chunk_paths]
        own = self.own_folder
        if self.run_folder in (None, own) or not _same_files(self.run_folder, own):
            return chunk_paths
        _remove_tree(self.run_folder)
        self.run_folder = own
        return [os.path.join(own, os.path.basename(path)) for path in chunk_paths]

    def remove_temporaries(self) -> None:
        """Remove the temporary files (a dot before the name, see core/atomic.py) of chunk
        writes that never finished in this run's folder: a worker lost mid-write, whose task
        then ran again elsewhere. Only once every task of the run has ended."""
        for entry in os.listdir(self.run_folder):
            if entry.startswith("."):
                os.remove(os.path.join(self.run_folder, entry))

    def chunk_path(self, index: int) -> str:
        """The file of chunk number `index` in this run."""
        if self.run_folder is None:
            raise RuntimeError("OutputFiles.chunk_path is for use inside its `with` block")
        return os.path.join(self.run_folder, CHUNK_NAME.format(index=index))

    def __exit__(self, *exc_info: object) -> None:
        if self.run_folder is None:
            return
        if self.landed():
            for entry in os.listdir(self.folder):
                old = os.path.join(self.folder, entry)
                # only run folders compose made: never a user's file or folder
                if entry.startswith(RUN_PREFIX) and old != self.run_folder and is_own_run(old):
                    _remove_tree(old)
            if self.run_folder != self.own_folder:
                self._move_to_own_name()
        else:
            _remove_tree(self.run_folder)
            self._remove_created()
        self.run_folder = None

    def landed(self) -> bool:
        """Whether the root on disk at OUT is this run's: it sublayers a chunk of this run."""
        return self.run_folder is not None and self.landed_in(self.run_folder)

    def _move_to_own_name(self) -> None:
        """After the root landed on a numbered folder (the one of the run's own name held a
        different earlier result, now removed): link the files under the own name, point
        the root there, remove the numbered folder. A failure leaves the numbered run, and
        a folder of the own name that compose did not make (a user's) is never touched."""
        numbered, own = self.run_folder, self.own_folder
        if os.path.lexists(own):  # not compose's (cleanup removed its own): left as it is
            return
        try:
            os.mkdir(own)
            for entry in sorted(os.listdir(numbered)):
                link_file(os.path.join(numbered, entry), os.path.join(own, entry))
            _point_root(self.output, numbered, own)
        except (OSError, StageFileError) as error:
            warnings.warn(
                f"{own}: could not take the run's files ({error}); they stay in {numbered}",
                MotionGraphWarning,
                stacklevel=3,
            )
            if os.path.isdir(own) and not self.landed_in(own):
                _remove_tree(own)
            return
        self.run_folder = own
        _remove_tree(numbered)

    def landed_in(self, folder: str) -> bool:
        """Whether the root on disk at OUT sublayers a chunk in `folder`."""
        if not os.path.isfile(self.output):
            return False
        try:
            header = Sdf.Layer.OpenAsAnonymous(self.output, metadataOnly=True)
        except Tf.ErrorException:
            return False
        if header is None:
            return False
        base = os.path.dirname(self.output)
        inside = os.path.realpath(folder) + os.sep
        return any(
            os.path.realpath(os.path.join(base, path)).startswith(inside)
            for path in header.subLayerPaths
        )

    def _remove_created(self) -> None:
        for folder in reversed(self._created):
            if os.path.isdir(folder) and not os.listdir(folder):
                os.rmdir(folder)
        self._created = []


def earlier_run(output: str | os.PathLike) -> str | None:
    """The run folder of the result now at OUT (the folder of its chunks), or None."""
    output = os.path.abspath(os.fspath(output))
    if not os.path.isfile(output):
        return None
    try:
        header = Sdf.Layer.OpenAsAnonymous(output, metadataOnly=True)
    except Tf.ErrorException:
        return None
    inside = os.path.realpath(data_folder(output)) + os.sep
    for path in header.subLayerPaths if header else []:
        folder = os.path.dirname(os.path.realpath(os.path.join(os.path.dirname(output), path)))
        if (folder + os.sep).startswith(inside) and os.path.isdir(folder):
            return folder
    return None


def link_file(source: str, target: str) -> int:
    """An earlier run's file at target as well (a hard link where the file system has them,
    else a copy, made atomically); returns its size."""
    try:
        os.link(source, target)
    except OSError:
        with atomic_file(target) as temporary:
            shutil.copyfile(source, temporary)
    return os.path.getsize(target)


def _same_files(a: str, b: str) -> bool:
    """Whether folders a and b hold the same file names with the same bytes."""
    if not (os.path.isdir(a) and os.path.isdir(b)):
        return False
    names = sorted(os.listdir(a))
    if names != sorted(os.listdir(b)):
        return False
    for name in names:
        x, y = os.path.join(a, name), os.path.join(b, name)
        if not (os.path.isfile(x) and os.path.isfile(y)):
            return False
        if not (os.path.samefile(x, y) or filecmp.cmp(x, y, shallow=False)):
            return False
    return True


def _point_root(output: str, old: str, new: str) -> None:
    """Rewrite the root layer at output (atomically) so that its sublayers in folder old
    name the files of the same names in folder new."""
    layer = Sdf.Layer.OpenAsAnonymous(output)
    if layer is None:
        raise StageFileError(f"{output}: cannot be read back")
    base = os.path.dirname(output)
    old = os.path.realpath(old)
    paths = []
    for path in layer.subLayerPaths:
        full = os.path.realpath(os.path.join(base, path))
        if os.path.dirname(full) == old:
            path = relative_path(os.path.join(new, os.path.basename(full)), output)
        paths.append(path)
    layer.subLayerPaths = paths
    with atomic_file(output) as temporary:
        export_quietly(layer, temporary, output)


def _make_folders(folder: str) -> list[str]:
    """Make folder and its missing parents; return those made, outermost first."""
    missing = []
    current = folder
    while not os.path.isdir(current):
        missing.append(current)
        current = os.path.dirname(current)
    try:
        os.makedirs(folder, exist_ok=True)
    except OSError as error:
        raise StageFileError(f"{folder}: cannot be made ({error.strerror})") from None
    return list(reversed(missing))


def _remove_tree(folder: str) -> None:
    try:
        shutil.rmtree(folder)
    except FileNotFoundError:
        pass
    except OSError as error:
        warnings.warn(
            f"{folder}: could not be removed ({error.strerror}); the next run into this output "
            "removes it",
            MotionGraphWarning,
            stacklevel=3,
        )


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
