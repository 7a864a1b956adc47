"""Stage metadata for a new layer over an input stage: one way, for every layer written."""

from __future__ import annotations

from pxr import Sdf, Usd, UsdGeom

# Layer metadata that describes the input's root layer itself, not the stage: never copied.
NOT_COPIED = frozenset(
    {"subLayers", "subLayerOffsets", "customLayerData", "documentation", "comment", "relocates"}
)


def copy_stage_metadata(stage: Usd.Stage, layer: Sdf.Layer) -> None:
    """Give `layer`, a new layer over `stage`, the stage's metadata: everything the input's
    root layer authors (defaultPrim, time codes, units, ...) but what describes that layer
    itself, and the stage's time code rate, frame rate, up axis and meters per unit, authored
    even where the input falls back to a default. (USD reads stage metadata from the root
    layer only: a layer over the input that lacked it would compose as another stage.)"""
    source = stage.GetRootLayer().pseudoRoot
    for key in sorted(set(source.ListInfoKeys()) - NOT_COPIED):
        layer.pseudoRoot.SetInfo(key, source.GetInfo(key))
    layer.timeCodesPerSecond = stage.GetTimeCodesPerSecond()
    layer.framesPerSecond = stage.GetFramesPerSecond()
    layer.pseudoRoot.SetInfo("upAxis", UsdGeom.GetStageUpAxis(stage))
    layer.pseudoRoot.SetInfo("metersPerUnit", UsdGeom.GetStageMetersPerUnit(stage))
