"""Library call behind `motiongraph analyze`: read a stage, analyse its templates (reusing
an analysis stored on the stage when it is current) and optionally write the layer."""

from __future__ import annotations

import os
import time
import warnings
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

from motiongraph.analysis import MotionGraphLayer, analyze, data_hash
from motiongraph.analysis.honoured import unhonoured
from motiongraph.compose import analysis_cache
from motiongraph.core.errors import ContractError, MotionGraphWarning
from motiongraph.core.stage_data import StageData, Template
from motiongraph.usd.analysis_layer import read_analysis, write_analysis_layer
from motiongraph.usd.files import check_output_path, check_replaceable
from motiongraph.usd.read import open_stage, read_stage

if TYPE_CHECKING:
    from pxr.Usd import Stage  # pyright: ignore[reportAttributeAccessIssue] (pxr: no stubs)


@dataclass(frozen=True)
class StageAnalysis:
    data: StageData
    layers: dict[str, MotionGraphLayer]  # template path -> its analysis
    reused: frozenset[str]  # templates whose stored analysis was current
    cached: frozenset[str]  # templates whose analysis came from the user's cache
    seconds: float


def analyze_stage(
    file: str | os.PathLike,
    output: str | os.PathLike | None = None,
    command: str = "",
    progress: Callable[[str], None] = lambda message: None,
    overwrite: bool = False,
    use_cache: bool = True,
) -> StageAnalysis:
    """Analyse every template of the stage; write the analysis layer to `output` if given
    (an existing file there that motiongraph did not write only with overwrite=True)."""
    start = time.perf_counter()
    if output is not None:
        check_output_path(os.fspath(output), os.fspath(file))
        # (A compose root records the hash of its inputs: never replaced by a typo.)
        check_replaceable(
            os.fspath(output), "analyze", ("version",), overwrite, os.fspath(file), ("inputsHash",)
        )
    stage = open_stage(file)
    data = read_stage(stage)
    if not data.templates:
        raise ContractError(
            f"{file}: has no motion templates; apply MotionGraphTemplateAPI to a Mesh whose "
            "points are time-sampled"
        )
    layers, reused, cached = analyze_templates(stage, data, progress, use_cache=use_cache)
    if output is not None:
        write_analysis_layer(output, stage, layers, command)
    return StageAnalysis(data, layers, reused, cached, time.perf_counter() - start)


def analyze_templates(
    stage: Stage,
    data: StageData,
    progress: Callable[[str], None],
    known: dict[str, MotionGraphLayer] | None = None,
    use_cache: bool = True,
) -> tuple[dict[str, MotionGraphLayer], frozenset[str], frozenset[str]]:
    """Each template's analysis: a known one (an earlier run's) or the one stored on the
    stage when current, else one from the user's cache (analysis_cache.py), else computed
    (and cached). Also the templates whose analysis was reused, and those of them whose
    analysis came from the cache."""
    layers: dict[str, MotionGraphLayer] = {}
    reused, cached = set(), set()
    for path, template in data.templates.items():
        current = data_hash(template)
        stored = (known or {}).get(path)
        if stored is None or stored.data_hash != current:
            stored = read_analysis(stage.GetPrimAtPath(path), template.times, current)
        if stored is None and use_cache:
            stored = analysis_cache.load(path, current)
            if stored is not None:
                cached.add(path)
        if stored is not None:
            layers[path] = stored
            reused.add(path)
            where = "from the cache" if path in cached else "is current"
            progress(f"{path}: analysis {where}, reused")
        else:
            began = time.perf_counter()
            layers[path] = _made(template, use_cache)  # (the cache was looked in above)
            progress(
                f"{path}: {template.vertex_count} vertices x {template.frame_count} frames -> "
                f"{_groups(layers[path].group_count)} in {time.perf_counter() - began:.2f} s"
            )
        for line in unhonoured(template, layers[path]):
            warnings.warn(line, MotionGraphWarning, stacklevel=2)
    return layers, frozenset(reused), frozenset(cached)


def analysis_of(
    template: Template, known: MotionGraphLayer | None = None, use_cache: bool = True
) -> MotionGraphLayer:
    """The template's analysis: `known` while it is current, else the cache's, else made
    (and cached)."""
    current = data_hash(template)
    if known is not None and known.data_hash == current:
        return known
    found = analysis_cache.load(template.path, current) if use_cache else None
    return found if found is not None else _made(template, use_cache)


def _made(template: Template, use_cache: bool) -> MotionGraphLayer:
    """The template's analysis made anew, and kept in the cache."""
    layer = analyze(template)
    if use_cache:
        analysis_cache.store(layer)
    return layer


def _groups(count: int) -> str:
    return f"{count} vertex group{'' if count == 1 else 's'}"
