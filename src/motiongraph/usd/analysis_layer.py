"""The analysis layer: each template's vertex groups and motion graphs, as USD.

The layer is an overlay on the input stage: it sublayers the input by relative path and
adds, over each template prim, a variant set motionGraphDisplay whose variant `groups` holds

- a GeomSubset per vertex group (elementType point, family motionGraph:vertexGroups, a
  partition), carrying that group's motion graph as motionGraph:analysis:* attributes;
- primvars:displayColor per vertex, one colour per group, so usdview shows the groups;
- motionGraph:analysis:hash, the hash of the template data the analysis was made from;

and whose variant `none`, the one selected, holds nothing. So composing this layer instead
of the input gives instances that look as the input's do (they reference the templates:
the debug colours and subsets would otherwise come along), and a TD who wants to see the
groups selects `groups`. The analysis is read under `groups` whatever is selected.

Frames are written as the template's time codes. Reading the layer back gives the same
MotionGraphLayer as the analysis made.
"""

from __future__ import annotations

import colorsys
import contextlib
import os
from collections.abc import Iterator

import numpy as np
from pxr import Sdf, Usd, UsdGeom, Vt

from motiongraph.analysis import GroupGraph, MotionGraphLayer
from motiongraph.usd.files import atomic_layer, check_not_input, provenance, relative_path
from motiongraph.usd.metadata import copy_stage_metadata
from motiongraph.usd.tokens import (
    ANALYSIS_HASH,
    ANALYSIS_PREFIX,
    DISPLAY_HIDDEN,
    DISPLAY_SET,
    DISPLAY_SHOWN,
    VERTEX_GROUPS,
)


def group_colors(count: int) -> np.ndarray:
    """Distinct, evenly spaced hues (golden-ratio steps), one per group."""
    hues = (np.arange(count) * 0.618034) % 1.0
    return np.array([colorsys.hsv_to_rgb(h, 0.65, 0.95) for h in hues], dtype=np.float32)


def write_analysis_layer(
    output: str | os.PathLike,
    stage: Usd.Stage,
    layers: dict[str, MotionGraphLayer],
    command: str,
) -> None:
    """Write the analysis of the stage's templates to `output`, atomically."""
    output = os.fspath(output)
    check_not_input(output, stage)
    source = stage.GetRootLayer().realPath
    with atomic_layer(output) as layer:
        layer.subLayerPaths.append(relative_path(source, output))
        copy_stage_metadata(stage, layer)
        layer.customLayerData = provenance(command, stage)
        with Sdf.ChangeBlock():
            for analysis in layers.values():
                _write_template(layer, stage.GetPrimAtPath(analysis.template), analysis)


def _write_template(layer: Sdf.Layer, prim: Usd.Prim, analysis: MotionGraphLayer) -> None:
    spec = _display_variant(Sdf.CreatePrimInLayer(layer, Sdf.Path(analysis.template)))
    _attribute(spec, ANALYSIS_HASH, Sdf.ValueTypeNames.String, analysis.data_hash)
    _attribute(spec, ANALYSIS_PREFIX + "components", Sdf.ValueTypeNames.Int, analysis.components)
    _attribute(
        spec,
        f"subsetFamily:{VERTEX_GROUPS}:familyType",
        Sdf.ValueTypeNames.Token,
        "partition",
        uniform=True,
    )

    colors = group_colors(analysis.group_count)[analysis.labels]
    color = _attribute(
        spec,
        "primvars:displayColor",
        Sdf.ValueTypeNames.Color3fArray,
        Vt.Vec3fArray.FromNumpy(colors),
    )
    color.SetInfo("interpolation", UsdGeom.Tokens.vertex)
    if prim.GetAttribute("primvars:displayColor:indices").HasAuthoredValue():
        _attribute(
            spec, "primvars:displayColor:indices", Sdf.ValueTypeNames.IntArray, Sdf.ValueBlock()
        )

    for index, group in enumerate(analysis.groups):
        _write_group(layer, spec, index, group, analysis.times)


def _write_group(
    layer: Sdf.Layer, spec: Sdf.PrimSpec, index: int, group: GroupGraph, clip_times: np.ndarray
) -> None:
    """One vertex group as a GeomSubset of the template, with its motion graph."""
    subset = Sdf.PrimSpec(spec, f"vertexGroup{index}", Sdf.SpecifierDef, "GeomSubset")
    _attribute(subset, "elementType", Sdf.ValueTypeNames.Token, "point", uniform=True)
    _attribute(subset, "familyName", Sdf.ValueTypeNames.Token, VERTEX_GROUPS, uniform=True)
    # Indices as one sample at the clip's first time code, not a default: the points
    # are time-sampled only, so at the default time the mesh has no points, and a
    # default would make the family invalid to UsdGeomSubset's validation.
    indices = _attribute(subset, "indices", Sdf.ValueTypeNames.IntArray, None)
    layer.SetTimeSample(indices.path, float(clip_times[0]), _ints(group.vertices))
    times = clip_times.astype(np.int64)
    ints, floats = Sdf.ValueTypeNames.IntArray, Sdf.ValueTypeNames.FloatArray
    for name, kind, value in (
        ("keptFrames", ints, _ints(times[group.kept])),
        ("transitionSources", ints, _ints(times[group.sources])),
        ("transitionTargets", ints, _ints(times[group.targets])),
        ("transitionCosts", floats, Vt.FloatArray.FromNumpy(group.costs.astype(np.float32))),
        ("blendFrames", ints, _ints(group.blends)),
    ):
        _attribute(subset, ANALYSIS_PREFIX + name, kind, value)
    _attribute(subset, ANALYSIS_PREFIX + "threshold", Sdf.ValueTypeNames.Float, group.threshold)
    _attribute(subset, ANALYSIS_PREFIX + "static", Sdf.ValueTypeNames.Bool, group.static)


def _display_variant(spec: Sdf.PrimSpec) -> Sdf.PrimSpec:
    """The prim spec of the `groups` variant of a new motionGraphDisplay variant set on
    spec, with `none` (empty) selected."""
    variants = Sdf.VariantSetSpec(spec, DISPLAY_SET)
    spec.variantSetNameList.Prepend(DISPLAY_SET)
    Sdf.VariantSpec(variants, DISPLAY_HIDDEN)
    shown = Sdf.VariantSpec(variants, DISPLAY_SHOWN)
    spec.variantSelections[DISPLAY_SET] = DISPLAY_HIDDEN
    return shown.primSpec


def read_analysis(prim: Usd.Prim, times: np.ndarray, data_hash: str) -> MotionGraphLayer | None:
    """The analysis stored on a template prim, or None when there is none or it is stale."""
    with _shown(prim) as prim:
        return _read_analysis(prim, times, data_hash)


@contextlib.contextmanager
def _shown(prim: Usd.Prim) -> Iterator[Usd.Prim]:
    """The prim with its motionGraphDisplay variant `groups` selected while the block runs
    (in the stage's session layer, cleared afterwards). A layer of an earlier version,
    without the variant set, holds the analysis on the prim itself."""
    variants = prim.GetVariantSets()
    if not variants.HasVariantSet(DISPLAY_SET):
        yield prim
        return
    if variants.GetVariantSet(DISPLAY_SET).GetVariantSelection() == DISPLAY_SHOWN:
        yield prim
        return
    stage, path = prim.GetStage(), prim.GetPath()
    session = stage.GetSessionLayer()
    with Usd.EditContext(stage, session):
        variants.GetVariantSet(DISPLAY_SET).SetVariantSelection(DISPLAY_SHOWN)
    try:
        yield stage.GetPrimAtPath(path)
    finally:
        with Usd.EditContext(stage, session):
            selection = stage.GetPrimAtPath(path).GetVariantSets().GetVariantSet(DISPLAY_SET)
            selection.ClearVariantSelection()
        session.RemoveInertSceneDescription()


def _read_analysis(prim: Usd.Prim, times: np.ndarray, data_hash: str) -> MotionGraphLayer | None:
    stored = prim.GetAttribute(ANALYSIS_HASH)
    if not stored or stored.Get() != data_hash:
        return None
    subsets = [
        s for s in UsdGeom.Subset.GetGeomSubsets(UsdGeom.Imageable(prim), familyName=VERTEX_GROUPS)
    ]
    subsets.sort(key=lambda s: int(s.GetPrim().GetName().removeprefix("vertexGroup") or 0))
    frame_of = {int(t): f for f, t in enumerate(times)}
    groups = []
    vertex_count = 0
    for subset in subsets:
        p = subset.GetPrim()

        def get(name: str, p: Usd.Prim = p):
            return p.GetAttribute(ANALYSIS_PREFIX + name).Get()

        def frames(name: str) -> np.ndarray:
            return np.array([frame_of[int(t)] for t in get(name)], dtype=np.int32)

        kept = np.zeros(times.size, dtype=bool)
        kept[frames("keptFrames")] = True
        # (EarliestTime: a sample, as written now, or a default, as older layers have)
        vertices = np.asarray(
            subset.GetIndicesAttr().Get(Usd.TimeCode.EarliestTime()), dtype=np.int32
        )
        vertex_count += vertices.size
        groups.append(
            GroupGraph(
                vertices=vertices,
                kept=kept,
                sources=frames("transitionSources"),
                targets=frames("transitionTargets"),
                costs=np.asarray(get("transitionCosts"), dtype=np.float32),
                blends=np.asarray(get("blendFrames"), dtype=np.int32),
                threshold=float(get("threshold")),
                static=bool(get("static")),
            )
        )
    labels = np.zeros(vertex_count, dtype=np.int32)
    for index, group in enumerate(groups):
        labels[group.vertices] = index
    return MotionGraphLayer(
        template=str(prim.GetPath()),
        data_hash=data_hash,
        times=times,
        labels=labels,
        components=int(prim.GetAttribute(ANALYSIS_PREFIX + "components").Get()),
        groups=tuple(groups),
    )


def _attribute(spec: Sdf.PrimSpec, name: str, type_name, value, uniform: bool = False):
    variability = Sdf.VariabilityUniform if uniform else Sdf.VariabilityVarying
    attr = Sdf.AttributeSpec(spec, name, type_name, variability)
    if value is not None:
        attr.default = value
    return attr


def _ints(values: np.ndarray) -> Vt.IntArray:
    return Vt.IntArray.FromNumpy(np.ascontiguousarray(values, dtype=np.int32))
