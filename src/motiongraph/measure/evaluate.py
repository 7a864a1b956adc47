"""Library call behind `motiongraph evaluate`: how good an output of `compose` is, beside
two baselines computed on the same placements.

The output is read back from USD: its root layer's customLayerData gives the seed, frames
and weights the run used, its last subLayer is the input stage, from which the placements
and constraints are recomputed (design_scene is deterministic: its instance names are the
output's prims). Every instance's `points` and `motionGraph:sourceFrames` are read at every
output time code.

The figures are figures.py's.

Baselines on the same placements and constraints:

- loop: the template played in a loop from a random offset per instance (offsets from a
  numpy Generator seeded with the output's seed, drawn per template in stage order);
- oneGroup: a traditional motion graph, one vertex group: the template analysed with
  vertex_groups = 1, planned with the output's settings and played back as compose does.

Better is lower for every figure but coverage (higher), transitionsPerMinute (no
direction: it says how often the motion changes course) and the edge strains (no direction:
the loop never strains; their bar is absolute). The report's notes name every
figure on which the method does not beat a baseline; a tie at the ideal value (no pops on
either side, full coverage on both) is not a case.
"""

from __future__ import annotations

import dataclasses
import os
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from motiongraph.compose.analyze_stage import analysis_of
from motiongraph.core import metrics
from motiongraph.core.errors import ContractError
from motiongraph.core.hashing import inputs_hash
from motiongraph.core.mesh_edges import mesh_edges
from motiongraph.core.stage_data import StageData, Template
from motiongraph.measure.figures import (
    FIGURES,
    Played,
    overall_figures,
    variant_figures,
)
from motiongraph.scene import Instance, design_scene
from motiongraph.synthesis.plans import Settings
from motiongraph.synthesis.playback import play
from motiongraph.synthesis.rig import rig
from motiongraph.synthesis.synthesize import plan_template
from motiongraph.usd.output import OutputStage
from motiongraph.usd.read import read_stage
from motiongraph.usd.tokens import INSTANCES_SCOPE

VARIANTS = ("method", "loop", "oneGroup")
BASELINES = {"loop": "the loop from a random offset", "oneGroup": "the one-group motion graph"}
RECORDED = ("frames", *Settings.RECORD_KEYS)


@dataclass(frozen=True)
class ComposeOutput:
    """An output of compose, read back: what it was made from and with."""

    file: str
    reader: OutputStage
    input_file: str
    data: StageData
    instances: list[Instance]
    settings: Settings
    frames: int
    times: np.ndarray
    input_changed: bool


def read_output(output: str | os.PathLike, prim: str | None = None) -> ComposeOutput:
    """Open an output of compose (or a shot over one: where it references it, `prim`) and
    recompute its instances from its input."""
    reader = OutputStage(output, RECORDED, prim)
    file, recorded, input_file = reader.file, reader.recorded, reader.input_file
    data = read_stage(input_file)
    used = {key: recorded[f"motiongraph:{key}"] for key in RECORDED}
    frames = int(used["frames"])
    settings = Settings.from_record(used, data.time_codes_per_second)
    instances, _ = design_scene(data, frames, data.start_time_code)
    names = {inst.name for inst in instances}
    written = set(reader.instance_names)
    if names != written:
        raise ContractError(
            f"{file}: has {len(written)} instances under {reader.root}/{INSTANCES_SCOPE} but its "
            f"input {input_file} places {len(names)}"
            + (f" ({sorted(written - names)[0]} is not one of them)" if written - names else "")
            + "; the input changed since compose: compose it again"
        )
    changed = recorded.get("motiongraph:inputsHash") != inputs_hash(reader.input_files, used)
    times = data.start_time_code + np.arange(frames, dtype=np.float64)
    return ComposeOutput(
        file, reader, input_file, data, instances, settings, frames, times, changed
    )


def evaluate(
    output: str | os.PathLike | ComposeOutput, progress: Callable[[str], None] = lambda m: None
) -> dict:
    """A JSON-ready report of the output's figures per template and overall, with the same
    figures for the loop and one-group baselines, and notes where the method is not better.
    `output` is a compose output's file, or one read_output has read already. `progress`
    is told each template done, with an estimate of the time left."""
    began = time.perf_counter()
    if not isinstance(output, ComposeOutput):
        progress(f"evaluating {os.fspath(output)}: reading it")
    out = output if isinstance(output, ComposeOutput) else read_output(output)
    fps = out.data.time_codes_per_second
    rng = np.random.default_rng(out.settings.seed)
    templates, everyone = [], {variant: [] for variant in VARIANTS}
    used = [path for path in out.data.templates if any(i.template == path for i in out.instances)]
    for path, template in out.data.templates.items():
        members = [inst for inst in out.instances if inst.template == path]
        if not members:
            continue
        offsets = rng.integers(0, template.frame_count, size=len(members))
        entry, parts = _template_entry(out, template, members, offsets)
        for variant in VARIANTS:
            everyone[variant].append(parts[variant])
        templates.append(entry)
        _said_done(progress, len(templates), used, path, began)
    overall = {"instances": len(out.instances)}
    overall.update({variant: overall_figures(everyone[variant]) for variant in VARIANTS})
    report = {
        "file": out.file,
        "input": out.input_file,
        "inputChanged": out.input_changed,
        "frames": out.frames,
        "timeRange": [float(out.times[0]), float(out.times[-1])],
        "timeCodesPerSecond": fps,
        "seed": out.settings.seed,
        "constraintWeight": out.settings.constraint_weight,
        "transitionWeight": out.settings.transition_weight,
        "templates": templates,
        "overall": overall,
    }
    report["notes"] = _notes(report)
    return report


def _template_entry(
    out: ComposeOutput, template: Template, members: list[Instance], offsets: np.ndarray
) -> tuple[dict, dict]:
    """One template's report entry, and per variant (template frames, figures, per-instance
    rows) for the overall figures."""
    layer = analysis_of(template)  # as compose made it: the groups' vertices
    weights = metrics.group_weights(template.points, layer.labels, layer.group_count)
    whole = metrics.group_weights(template.points, np.zeros_like(layer.labels), 1)
    played = {
        "method": [_read_played(out, inst, template, weights) for inst in members],
        "loop": _loop(template, offsets, out.frames, whole),
        "oneGroup": _one_group(template, members, out.settings, whole),
    }
    entry = {
        "path": template.path,
        "instances": len(members),
        "vertexGroups": int(played["method"][0].frames.shape[1]),
        "templateFrames": template.frame_count,
        "bestConstraintError": float(
            np.mean([metrics.best_error(template.features, i.constraint) for i in members])
        ),
    }
    parts, rows, fps = {}, {}, out.data.time_codes_per_second
    for variant, runs in played.items():
        figures, rows[variant] = variant_figures(template, members, runs, fps)
        entry[variant] = figures
        parts[variant] = (template.frame_count, figures, rows[variant])
    entry["perInstance"] = [
        {
            "name": inst.name,
            "loopOffset": int(offsets[n]),
            **{variant: rows[variant][n] for variant in VARIANTS},
        }
        for n, inst in enumerate(members)
    ]
    return entry, parts


def _said_done(progress, done: int, used: list[str], path: str, began: float) -> None:
    seconds = time.perf_counter() - began
    left = seconds / done * (len(used) - done)
    about = f"; about {left:.0f} s left" if done < len(used) else ""
    progress(f"evaluated {done}/{len(used)} templates ({path}, {seconds:.1f} s{about})")


# ---------------------------------------------------------------------------- variants


def _read_played(
    out: ComposeOutput, inst: Instance, template: Template, weights: np.ndarray
) -> Played:
    points, source = out.reader.samples(inst.name, out.times)
    frames = source.reshape(len(out.times), -1) - int(template.times[0])
    if points.shape[1:] != template.points.shape[1:]:
        raise ContractError(
            f"{out.file}: {inst.name} has {points.shape[1]} points but {template.path} has "
            f"{template.vertex_count}; the input changed since compose: compose it again"
        )
    if frames.size == 0 or frames.min() < 0 or frames.max() >= template.frame_count:
        raise ContractError(
            f"{out.file}: {inst.name} plays time codes outside {template.path}'s frames "
            f"{template.times[0]:g}..{template.times[-1]:g}"
        )
    if frames.shape[1] != weights.size:
        raise ContractError(
            f"{out.file}: {inst.name} plays {frames.shape[1]} vertex groups but its template "
            f"{template.path} is analysed into {weights.size}; the input changed since "
            "compose: compose it again"
        )
    return _played(frames, points, template, weights)


def _played(
    frames: np.ndarray, points: np.ndarray, template: Template, weights: np.ndarray
) -> Played:
    """weights: each group's share of the moving vertices (made once per template)."""
    strain = metrics.edge_strain(points, template.points, mesh_edges(template))
    return Played(
        weights=weights,
        frames=frames,
        pops=metrics.pop_share(points, template.points),
        cracks=float(np.mean(strain > metrics.CRACK_SLACK)),
        as_source=metrics.source_share(points, template.points, frames),
        strain=strain,
    )


def loop_frames(offset: int, length: int, count: int) -> np.ndarray:
    """(L,) the template frames a loop of `count` frames plays from `offset`."""
    return (np.arange(length) + int(offset)) % count


def _loop(template: Template, offsets: np.ndarray, length: int, whole: np.ndarray) -> list[Played]:
    runs = []
    for offset in offsets:
        frames = loop_frames(offset, length, template.frame_count)
        runs.append(_played(frames[:, None], template.points[frames], template, whole))
    return runs


def _one_group(
    template: Template, members: list[Instance], settings: Settings, whole: np.ndarray
) -> list[Played]:
    single = dataclasses.replace(template, vertex_groups=1)
    layer = analysis_of(single)
    plans = plan_template(layer, single, members, settings)
    shared = rig(single, layer)
    runs = []
    for inst, plan in zip(members, plans, strict=True):
        motion = play(inst.name, single, layer, plan, shared)
        frames = motion.source_frames.astype(np.int64) - int(template.times[0])
        runs.append(_played(frames, motion.points, template, whole))
    return runs


# ---------------------------------------------------------------------------- figures


def _shown(value: float, form: str) -> float:
    """The value as the table prints it (in the value's own units)."""
    text = form.format(value)
    return float(text.rstrip("%")) / 100 if text.endswith("%") else float(text)


def _notes(report: dict) -> list[str]:
    """One line per template (or overall) and figure on which the method does not beat a
    baseline. Where the method plays one vertex group the one-group baseline is the method
    itself (an edited output may differ from it a little), so one line says so instead."""
    notes = []
    if report["inputChanged"]:
        notes.append(
            f"the input {report['input']} changed since compose; placements and constraints "
            "are those of the input as it is now"
        )
    entries = [(t["path"], t, t["vertexGroups"]) for t in report["templates"]]
    groups = {t["vertexGroups"] for t in report["templates"]}
    entries.append(("overall", report["overall"], 1 if groups == {1} else None))
    for name, entry, groups in entries:
        for baseline, label in BASELINES.items():
            if baseline == "oneGroup" and groups == 1:
                same = all(entry["method"][key] == entry[baseline][key] for key, *_ in FIGURES)
                who = "every template plays" if name == "overall" else f"{name} plays"
                notes.append(
                    f"{who} one vertex group, so the one-group motion graph is the method "
                    "itself" + (" (same figures)" if same else "")
                )
                continue
            for key, title, better, form in FIGURES:
                ours, theirs = entry["method"][key], entry[baseline][key]
                if better is None or ours is None or theirs is None:
                    continue
                # Compare what the table shows: a difference below its precision is a tie.
                ours, theirs = _shown(ours, form), _shown(theirs, form)
                ideal = 0.0 if better == "lower" else 1.0
                beats = ours < theirs if better == "lower" else ours > theirs
                if beats or ours == theirs == ideal:
                    continue
                notes.append(
                    f"{name} {title} {form.format(ours)} is not better than {label}'s "
                    f"{form.format(theirs)}"
                )
    return notes


# ---------------------------------------------------------------------------- text


def sections(report: dict) -> list[tuple[str, dict]]:
    """(title, figures) per template, then overall: the parts every view of a report has."""
    parts = [
        (
            f"{t['path']}: {t['instances']} instances, {t['vertexGroups']} vertex group"
            f"{'s' if t['vertexGroups'] != 1 else ''}, {t['templateFrames']} template frames",
            t,
        )
        for t in report["templates"]
    ]
    return [*parts, (f"overall: {report['overall']['instances']} instances", report["overall"])]


def format_table(report: dict) -> str:
    """The report as text: a table per template and overall, then the notes."""
    lines = [
        f"{report['file']}: {report['overall']['instances']} instances x {report['frames']} "
        f"frames (time codes {report['timeRange'][0]:g}-{report['timeRange'][1]:g}) at "
        f"{report['timeCodesPerSecond']:g} fps, seed {report['seed']} "
        f"(input {report['input']})"
    ]
    width = max(len(title) for _, title, *_ in FIGURES)
    header = f"  {'':<{width}}  {'method':>9}  {'loop':>9}  {'one group':>9}"
    for title_line, entry in sections(report):
        lines += ["", title_line, header]
        for key, title, _, form in FIGURES:
            cells = ["-" if entry[v][key] is None else form.format(entry[v][key]) for v in VARIANTS]
            lines.append(f"  {title:<{width}}  " + "  ".join(f"{c:>9}" for c in cells))
        if "bestConstraintError" in entry:
            lines.append(_gap_line(entry))
    lines.append("")
    lines.append(
        "lower is better, except for coverage (higher); transitions per minute and edge strain "
        "have no better side"
    )
    lines += [f"note: {note}" for note in report["notes"]]
    return "\n".join(lines)


def _gap_line(entry: dict) -> str:
    best, loop = entry["bestConstraintError"], entry["loop"]["constraintError"]
    closed = metrics.gap_closed(loop, best, entry["method"]["constraintError"])
    line = f"  best frame-by-frame constraint error {best:.3f}"
    if closed is None:
        return line + "; every frame meets the constraint as well as the loop: no gap to close"
    return line + f"; the method closes {closed:.0%} of the gap from the loop"
