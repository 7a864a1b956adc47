"""The root layer of `motiongraph compose IN -o OUT.usda`, over the chunk layers (write.py).

The root layer carries IN's upAxis, metersPerUnit, timeCodesPerSecond and framesPerSecond,
the output's startTimeCode and endTimeCode, defaultPrim = "MotionGraph" (so a shot can
reference the output with no prim path; the instances' references to their templates resolve
inside the referenced layer stack), customLayerData recording how it was made, an
`over` with `visibility = "invisible"` for every template and force arrow of IN, and a
`def MotionGraphForceArrow` (also invisible) for every default arrow motiongraph made, at the
arrow's own path (scene.flow.DEFAULT_ARROW_PATH), where the user can see and edit it.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING

import numpy as np
from pxr import Gf, Sdf, Usd, UsdGeom, Vt

from motiongraph.core.errors import StageFileError
from motiongraph.usd.files import atomic_layer, check_not_input, provenance, relative_path
from motiongraph.usd.metadata import copy_stage_metadata
from motiongraph.usd.tokens import ARROW_TYPE, FORCE, RADIUS, ROOT_PRIM
from motiongraph.usd.write import TRANSLATE_OP, attribute_spec, check_times

if TYPE_CHECKING:  # plain data classes; only their attributes are used here
    from motiongraph.core.stage_data import ForceArrow, Keys, StageData

# customLayerData keys (after "motiongraph:") that write_root fills itself.
RESERVED_KEYS = frozenset(
    {"version", "contractVersion", "command", "input", "python", "inputsHash"}
)

_TYPES = Sdf.ValueTypeNames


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
    times = check_times(times)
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
                attribute_spec(spec, "visibility", _TYPES.Token).default = UsdGeom.Tokens.invisible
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
    attribute_spec(spec, "visibility", _TYPES.Token).default = UsdGeom.Tokens.invisible
    _keys(layer, attribute_spec(spec, TRANSLATE_OP, _TYPES.Double3), arrow.positions, Gf.Vec3d)
    order = attribute_spec(spec, "xformOpOrder", _TYPES.TokenArray, uniform=True)
    order.default = Vt.TokenArray([TRANSLATE_OP])
    _keys(layer, attribute_spec(spec, FORCE, _TYPES.Vector3f), arrow.forces, Gf.Vec3f)
    attribute_spec(spec, RADIUS, _TYPES.Float).default = float(arrow.radius)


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
