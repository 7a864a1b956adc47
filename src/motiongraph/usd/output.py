"""Reading an output of `motiongraph compose` back: its record and its instances' samples.

The file read may be the output's root layer or any layer whose layer stack holds it (a shot
layer that sublayers the output and adds a camera or lights): the record is that of the
strongest layer in the stack that has one.
"""

from __future__ import annotations

import os

import numpy as np
from pxr import Pcp, Sdf, Usd

from motiongraph.core.errors import ContractError, StageFileError
from motiongraph.usd.read import open_stage
from motiongraph.usd.tokens import INSTANCES_SCOPE, ROOT_PRIM, SOURCE_FRAMES
from motiongraph.usd.write import instance_path


class OutputStage:
    """An output of compose, open for reading. Plain data out: dicts and numpy arrays."""

    def __init__(
        self, file: str | os.PathLike, recorded_keys: tuple[str, ...], prim: str | None = None
    ) -> None:
        """`prim`: where a shot references the output (its /MotionGraph), when it does."""
        self.file = os.fspath(file)
        self._stage = open_stage(self.file)
        self.root = ROOT_PRIM if prim is None else prim  # the prim over the instances' scope
        if prim is None:
            root = output_layer(self._stage, recorded_keys)
            shift = _offset_to(self._stage.GetRootLayer(), root) or (0.0, 1.0)
        else:
            root, shift = _referenced_output(self._stage, self.file, prim, recorded_keys)
        self.root_layer = root  # the compose output's own root layer
        self.recorded = dict(root.customLayerData or {})
        missing = [key for key in recorded_keys if f"motiongraph:{key}" not in self.recorded]
        scope = self._stage.GetPrimAtPath(f"{self.root}/{INSTANCES_SCOPE}")
        if not scope or missing or not root.subLayerPaths:
            hint = " (a shot that references the output: give --prim, the prim it is under)"
            what = (
                f"no {self.root}/{INSTANCES_SCOPE}" + (hint if prim is None else "")
                if not scope
                else f"no motiongraph:{missing[0]} in the customLayerData of any layer of "
                "its layer stack"
                if missing
                else "no subLayers"
            )
            raise StageFileError(
                f"{self.file}: has {what}; it must be an output of `motiongraph compose`, or "
                "a layer that sublayers one"
            )
        self.input_file = root.ComputeAbsolutePath(root.subLayerPaths[-1])
        # The output's frame range (a shot layer over it may author its own, or none), and
        # how the shot's layer stack maps output time to its own (a sublayer offset).
        self.start = float(root.startTimeCode)
        self.end = float(root.endTimeCode)
        self.offset, self.scale = shift
        self.instance_names = frozenset(prim.GetName() for prim in scope.GetChildren())
        inputs = open_stage(self.input_file)  # held while its layers are read
        self.input_files = [layer.realPath for layer in inputs.GetUsedLayers()]

    @property
    def stage(self):
        """The output stage itself, for other readers in motiongraph.usd."""
        return self._stage

    def stage_time(self, t: float) -> float:
        """Output time t as the time of the stage read (a shot's, through its offset)."""
        return self.offset + self.scale * float(t)

    def samples(self, name: str, times: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """An instance's points (L, V, 3) and source frames (L, G) at the output times."""
        prim = self._stage.GetPrimAtPath(instance_path(name, self.root))
        points, source = prim.GetAttribute("points"), prim.GetAttribute(SOURCE_FRAMES)
        if not points or not source:
            raise ContractError(
                f"{self.file}: {prim.GetPath()} has no "
                f"{'points' if not points else SOURCE_FRAMES}; it must be an output of "
                "`motiongraph compose`"
            )
        at = [self.stage_time(t) for t in times]
        return (
            np.stack([np.asarray(points.Get(t), dtype=np.float32) for t in at]),
            np.stack([np.asarray(source.Get(t), dtype=np.int64) for t in at]),
        )


def _offset_to(layer, target, seen: frozenset = frozenset()) -> tuple[float, float] | None:
    """(offset, scale) of the sublayer offsets from `layer` down to `target`, composed:
    target time t is layer time offset + scale * t; None when target is not below it."""
    if layer == target:
        return 0.0, 1.0
    for path, shift in zip(layer.subLayerPaths, layer.subLayerOffsets, strict=True):
        child = Sdf.Layer.FindOrOpenRelativeToLayer(layer, path)
        if child is None or child.identifier in seen:
            continue
        found = _offset_to(child, target, seen | {layer.identifier})
        if found is not None:
            return shift.offset + shift.scale * found[0], shift.scale * found[1]
    return None


def _referenced_output(stage, file: str, prim: str, recorded_keys) -> tuple:
    """The output root layer that a reference (or payload) on `prim` brings in, and the
    (offset, scale) that maps its time to the stage's."""
    path = Sdf.Path(prim) if Sdf.Path.IsValidPathString(prim) else Sdf.Path()
    holder = stage.GetPrimAtPath(path) if path.IsAbsolutePath() and path.IsPrimPath() else None
    if not holder:
        raise StageFileError(
            f"--prim {prim}: {file} has no such prim; give the prim that references the output"
        )
    for arc in Usd.PrimCompositionQuery(holder).GetCompositionArcs():
        if arc.GetArcType() not in (Pcp.ArcTypeReference, Pcp.ArcTypePayload):
            continue
        node = arc.GetTargetNode()
        for layer in node.layerStack.layers:
            data = layer.customLayerData or {}
            if all(f"motiongraph:{key}" in data for key in recorded_keys):
                shift = node.mapToRoot.timeOffset
                return layer, (float(shift.offset), float(shift.scale))
    raise StageFileError(
        f"--prim {prim}: references no output of `motiongraph compose`; give the prim whose "
        "reference brings the output in"
    )


def output_layer(stage, recorded_keys: tuple[str, ...]):
    """The strongest layer of the stage's layer stack (its root layer, then its sublayers)
    whose customLayerData records every key; the root layer when none does."""
    for layer in stage.GetLayerStack(includeSessionLayers=False):
        data = layer.customLayerData or {}
        if all(f"motiongraph:{key}" in data for key in recorded_keys):
            return layer
    return stage.GetRootLayer()
