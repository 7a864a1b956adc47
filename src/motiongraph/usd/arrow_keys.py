"""Keyframe edits of force arrows from a shell: `motiongraph arrow add|set|remove`.

Edits go into an edit layer that sublayers the input stage (made when missing), or into the
stage's own root layer when the user asks for in-place edits, so an input is never written
by accident. The edit layer is the root of the stage the edits are made on, so its opinions
are the strongest; it is written whole through a temporary file.
"""

from __future__ import annotations

import contextlib
import math
import os
from collections.abc import Iterator

from pxr import Sdf, Usd, UsdGeom

from motiongraph.core.atomic import atomic_file
from motiongraph.core.errors import ContractError, ParameterError, StageFileError
from motiongraph.usd.contract import LENGTH_TOLERANCE, raise_first
from motiongraph.usd.files import check_usd_name, export_quietly, relative_path
from motiongraph.usd.metadata import copy_stage_metadata
from motiongraph.usd.read import open_stage
from motiongraph.usd.stage_checks import check_prim
from motiongraph.usd.tokens import ARROW_TYPE, FORCE, RADIUS

TRANSLATE = "xformOp:translate"
EDIT_LAYER = "motiongraph:editLayer"  # customLayerData of the layers made here


Vector = tuple[float, float, float]


def add_arrow(
    stage_file: str | os.PathLike,
    prim_path: str,
    layer_file: str | os.PathLike,
    time: float | None = None,
    position: Vector | None = None,
    force: Vector | None = None,
    radius: float | None = None,
    in_place: bool = False,
) -> str:
    """Define a new MotionGraphForceArrow at prim_path, with position and force keyed at
    `time` (or as default values without it); what is not given gets its fallback."""
    path = _prim_path(prim_path)
    _check_values(time, position, force, radius)
    with editing(stage_file, layer_file, in_place, path) as stage:
        existing = stage.GetPrimAtPath(path)
        if existing:
            raise ContractError(
                f"{path}: already exists ({_kind(existing)}); `motiongraph arrow set` edits "
                "an arrow"
            )
        define_parents(stage, path)
        prim = stage.DefinePrim(path, ARROW_TYPE)
        translate = UsdGeom.Xformable(prim).AddTranslateOp().GetAttr()
        for attr, value in ((translate, position), (prim.GetAttribute(FORCE), force)):
            if value is None:
                attr.Set((0.0, 0.0, 0.0))
            else:
                attr.Set(value, _code(time))
        prim.GetAttribute(RADIUS).Set(0.0 if radius is None else radius)
    return f"{path} added: {_changes(time, position, force, radius)}"


def set_arrow(
    stage_file: str | os.PathLike,
    prim_path: str,
    layer_file: str | os.PathLike,
    time: float | None = None,
    position: Vector | None = None,
    force: Vector | None = None,
    radius: float | None = None,
    in_place: bool = False,
) -> str:
    """Key the given values of an existing arrow at `time`, keeping its other keys; without
    `time`, each given value becomes the attribute's constant value. The radius is never
    keyed."""
    path = _prim_path(prim_path)
    _check_values(time, position, force, radius)
    with editing(stage_file, layer_file, in_place, path) as stage:
        prim = _arrow(stage, path)
        edits = []
        if position is not None:
            edits.append(("position", _translate(prim), position))
        if force is not None:
            edits.append(("force", prim.GetAttribute(FORCE), force))
        notes = []
        for name, attr, value in edits:
            if time is not None:
                kept = _set_key(attr, value, time)
                if kept is not None:
                    notes.append(
                        f"its constant {name} {_vector(kept)} is kept as a key at time "
                        f"{stage.GetStartTimeCode():g}, the stage's start"
                    )
                continue
            replaced = _set_constant(attr, value)
            if replaced:
                notes.append(f"{name} is now constant, replacing {_count(replaced, 'key')}")
        if radius is not None:
            _set_constant(prim.GetAttribute(RADIUS), radius)
    note = f" ({'; '.join(notes)})" if notes else ""
    return f"{path} {_changes(time, position, force, radius)}{note}"


def remove_arrow(
    stage_file: str | os.PathLike,
    prim_path: str,
    layer_file: str | os.PathLike,
    time: float | None = None,
    in_place: bool = False,
) -> str:
    """Remove the keys at `time` from an arrow's force and position; without `time`,
    deactivate the arrow so that it no longer counts."""
    path = _prim_path(prim_path)
    _check_time(time)
    with editing(stage_file, layer_file, in_place, path) as stage:
        prim = _arrow(stage, path)
        if time is None:
            prim.SetActive(False)
            return f"{path} deactivated"
        attrs = {"force": prim.GetAttribute(FORCE), "position": prim.GetAttribute(TRANSLATE)}
        keyed = {name: a for name, a in attrs.items() if a and time in a.GetTimeSamples()}
        if not keyed:
            keys = "; ".join(f"{name}: {_key_times(a)}" for name, a in attrs.items())
            raise ContractError(f"{path}: has no key at time {time:g} ({keys})")
        removed = [_erase_key(name, attr, time) for name, attr in keyed.items()]
    return f"{path} key at time {time:g} removed from {' and '.join(removed)}"


# ---------------------------------------------------------------------------- the edit layer


def ensure_edit_layer(stage_file: str | os.PathLike, layer_file: str | os.PathLike) -> None:
    """Make layer_file an empty edit layer over the stage when it is missing; else check that
    it is one (it sublayers the stage)."""
    stage = _edit_stage(os.fspath(stage_file), os.fspath(layer_file), in_place=False)
    if not os.path.exists(layer_file):
        with atomic_file(layer_file) as temporary:
            export_quietly(stage.GetRootLayer(), temporary, os.fspath(layer_file))


@contextlib.contextmanager
def editing(
    stage_file: str | os.PathLike, layer_file: str | os.PathLike, in_place: bool, path: Sdf.Path
) -> Iterator[Usd.Stage]:
    """The stage to edit, whose root layer is the edit layer; the layer is written to
    layer_file when the block completes with the arrow (or path) at `path` as the contract
    allows, and not at all on an error."""
    stage = _edit_stage(os.fspath(stage_file), os.fspath(layer_file), in_place)
    yield stage
    arrow = stage.GetPrimAtPath(path)
    if arrow and arrow.IsActive():  # (a deactivated arrow no longer counts)
        raise_first(check_prim(arrow))
    with atomic_file(layer_file) as temporary:
        export_quietly(stage.GetRootLayer(), temporary, os.fspath(layer_file))


def _edit_stage(stage_file: str, layer_file: str, in_place: bool) -> Usd.Stage:
    if not os.path.exists(stage_file):
        raise StageFileError(f"{stage_file}: no such file")
    check_usd_name(layer_file)
    is_stage = os.path.exists(layer_file) and _same_file(layer_file, stage_file)
    if is_stage and not in_place and _is_edit_layer(layer_file):
        return open_stage(layer_file)  # a later edit of an edit layer, given as its STAGE
    if is_stage and not in_place:
        raise ParameterError(
            f"-o {layer_file}: is STAGE itself; pass --in-place to edit it, or name a new "
            "layer for the edits"
        )
    if in_place and not is_stage:
        raise ParameterError(
            f"--in-place: edits STAGE itself, so -o must name {stage_file} (got {layer_file})"
        )
    if in_place:
        return open_stage(stage_file)
    if not os.path.exists(layer_file):
        return _new_layer_stage(open_stage(stage_file), layer_file)
    stage = open_stage(layer_file)
    layer = stage.GetRootLayer()
    if not any(_same_file(layer.ComputeAbsolutePath(p), stage_file) for p in layer.subLayerPaths):
        raise StageFileError(
            f"{layer_file}: does not sublayer {stage_file}; name a new file for -o (it is "
            f"made over {stage_file}) or a layer whose subLayers has {stage_file}"
        )
    return stage


def _new_layer_stage(input_stage: Usd.Stage, layer_file: str) -> Usd.Stage:
    """A stage over a new, not yet written layer at layer_file that sublayers the input and
    carries its stage metadata."""
    file_format = Sdf.FileFormat.FindByExtension(os.path.splitext(layer_file)[1].lstrip("."))
    source = input_stage.GetRootLayer()
    layer = Sdf.Layer.New(file_format, os.path.abspath(layer_file))
    copy_stage_metadata(input_stage, layer)
    layer.customLayerData = {EDIT_LAYER: True}
    layer.subLayerPaths.append(relative_path(source.realPath, layer_file))
    return Usd.Stage.Open(layer)


def _is_edit_layer(file: str) -> bool:
    """Whether the file is an edit layer these commands made (not an input stage)."""
    try:
        header = Sdf.Layer.OpenAsAnonymous(file, metadataOnly=True)
    except Exception:  # unreadable: opening it as a stage says why, in one line
        return False
    return bool(header is not None and (header.customLayerData or {}).get(EDIT_LAYER))


def _same_file(a: str, b: str) -> bool:
    return os.path.realpath(a) == os.path.realpath(b)


# ---------------------------------------------------------------------------- prims


def _arrow(stage: Usd.Stage, path: Sdf.Path) -> Usd.Prim:
    prim = stage.GetPrimAtPath(path)
    if not prim:
        raise ContractError(
            f"{path}: no such prim on the stage; `motiongraph arrow add` defines an arrow"
        )
    if prim.GetTypeName() != ARROW_TYPE:
        raise ContractError(f"{path}: is {_kind(prim)}, not a {ARROW_TYPE}")
    if prim.IsInstanceProxy():
        raise ContractError(f"{path}: is inside an instance; instance proxies cannot be edited")
    return prim


def define_parents(stage: Usd.Stage, path: Sdf.Path) -> None:
    """Missing parents become Scopes; existing ones get only the overs DefinePrim makes."""
    for prefix in path.GetParentPath().GetPrefixes():
        parent = stage.GetPrimAtPath(prefix)
        if parent and not parent.IsActive():
            raise ContractError(
                f"{path}: its parent {prefix} is inactive, so the prim would not count; "
                "choose another path"
            )
        if not (parent and parent.IsDefined()):
            stage.DefinePrim(prefix, "Scope")


def _translate(prim: Usd.Prim) -> Usd.Attribute:
    """The attribute --position writes: the arrow's only xform op, a translate (added when
    the arrow has no xform ops). Other stacks are left to a DCC."""
    xformable = UsdGeom.Xformable(prim)
    order = [str(op) for op in xformable.GetXformOpOrderAttr().Get() or []]
    if order == [TRANSLATE]:
        return prim.GetAttribute(TRANSLATE)
    if order:
        raise ContractError(
            f"{prim.GetPath()}: its xformOpOrder is {order}; --position edits only arrows "
            f"whose xformOpOrder is [] or ['{TRANSLATE}']"
        )
    return xformable.AddTranslateOp().GetAttr()


def _kind(prim: Usd.Prim) -> str:
    return f"a prim of type {prim.GetTypeName()}" if prim.GetTypeName() else "a typeless prim"


# ---------------------------------------------------------------------------- values


def _code(time: float | None) -> Usd.TimeCode:
    return Usd.TimeCode.Default() if time is None else Usd.TimeCode(time)


def _set_key(attr: Usd.Attribute, value, time: float) -> Vector | None:
    """Key value at time. The first key of an attribute with a constant value (authored or
    the schema's fallback) would replace that constant at every time (USD takes keys over
    a default), so the constant is keyed first at the stage's start time code; it is
    returned when so."""
    start = attr.GetStage().GetStartTimeCode()
    constant = None if attr.GetNumTimeSamples() else attr.Get()
    if constant is not None and time != start:
        attr.Set(constant, Usd.TimeCode(start))
        constant = tuple(float(v) for v in constant)
    else:
        constant = None
    _own_keys(attr)
    attr.Set(value, _code(time))
    return constant


def _set_constant(attr: Usd.Attribute, value) -> int:
    """Make value the attribute's only value; return how many keys it replaces. Keys in the
    edit layer would hide its default, so they go; a default there hides weaker keys."""
    replaced = len(attr.GetTimeSamples())
    attr.Clear()
    attr.Set(value)
    return replaced


def _erase_key(name: str, attr: Usd.Attribute, time: float) -> str:
    """Erase one key; erasing the only one leaves its value as the constant value, as a DCC
    does, rather than letting weaker keys show through."""
    if attr.GetTimeSamples() == [time]:
        _set_constant(attr, attr.Get(time))
        return f"{name} (its only key: now constant)"
    _own_keys(attr)
    attr.ClearAtTime(time)
    return name


def _own_keys(attr: Usd.Attribute) -> None:
    """Copy the composed keys into the edit layer when it has none of its own: USD takes
    every key from the strongest layer that has any, so a lone key there would hide the
    others."""
    layer = attr.GetStage().GetEditTarget().GetLayer()
    if layer.GetNumTimeSamplesForPath(attr.GetPath()):
        return
    # Read them all first: the first key copied already changes what the others resolve to.
    keys = [(t, attr.Get(t)) for t in attr.GetTimeSamples()]
    for t, value in keys:
        attr.Set(value, Usd.TimeCode(t))


def _key_times(attr: Usd.Attribute) -> str:
    times = attr.GetTimeSamples() if attr else []
    return f"keys at {', '.join(f'{t:g}' for t in times)}" if times else "no keys"


# ---------------------------------------------------------------------------- checks, text


def _prim_path(text: str) -> Sdf.Path:
    if Sdf.Path.IsValidPathString(text):
        path = Sdf.Path(text)
        if path.IsAbsolutePath() and path.IsPrimPath():
            return path
    raise ParameterError(f"PRIM_PATH: '{text}' is not an absolute prim path such as /Arrows/Gust")


def _check_time(time: float | None) -> None:
    if time is not None and not math.isfinite(time):
        raise ParameterError(f"--time: {time:g} is not valid; it must be a finite time code")


def _check_values(
    time: float | None, position: Vector | None, force: Vector | None, radius: float | None
) -> None:
    _check_time(time)
    if position is None and force is None and radius is None:
        raise ParameterError("give at least one of --position, --force and --radius")
    for option, vector in (("--position", position), ("--force", force)):
        if vector is not None and not all(math.isfinite(v) for v in vector):
            raise ParameterError(f"{option}: {_vector(vector)} is not valid; it must be finite")
    if force is not None and math.hypot(*force) > 1 + LENGTH_TOLERANCE:
        raise ParameterError(
            f"--force: {_vector(force)} has length {math.hypot(*force):g}; its length is the "
            "strength and must lie in [0, 1]"
        )
    if radius is not None and not (math.isfinite(radius) and radius >= 0):
        raise ParameterError(f"--radius: {radius:g} is not valid; it must be >= 0")


def _changes(time, position, force, radius) -> str:
    """What add or set wrote, e.g. "position (1, 0, 2), force (0.5, 0, 0) at time 240"."""
    given = (("position", position), ("force", force))
    parts = [f"{name} {_vector(v)}" for name, v in given if v is not None]
    if parts and time is not None:
        parts[-1] += f" at time {time:g}"
    if radius is not None:
        parts.append(f"radius {radius:g}")
    return ", ".join(parts)


def _vector(v: Vector) -> str:
    return "(" + ", ".join(f"{c:g}" for c in v) + ")"


def _count(n: int, noun: str) -> str:
    return f"{n} {noun}{'s' if n != 1 else ''}"
