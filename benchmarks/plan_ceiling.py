"""How close the planned walks come to what each group's graph allows, planning only (no
playback, so it runs in seconds where quality_compose takes minutes):

    python benchmarks/plan_ceiling.py [STAGE ...] [--seed N] [--template NAME]
        [--set PARAMETER=VALUE ...]

For each template and vertex group of each STAGE (by default every sample stage and both
stages of ../shared/realclips): the gap closed by the walks compose plans, and by the best
single walk the group's graph allows with the same transition costs and hold but no
neighbours, no repeats and no border to follow (its ceiling); the group's own
self-repetition (replays of its own 2-second stretches) in both; and the planned walks'
transitions per minute. Transitions are as dear in both: the plans make them dearer than
the scene's weight to keep to SynthesisParams.max_rate. The gap is quality_compose's: the
share of the way from a loop from a random offset (evaluate's offsets) to the best frame at
every output frame. Where the
ceiling itself is under a bar, the clip and the hold, not the search, hold the figure back.
A row "all" per template gives the gap and self-repetition of the whole template, each
group weighted by its moving vertices, as quality_compose counts them. --set plans with
other SynthesisParams (say `--set repeat_penalty=0.2`), to map what one parameter trades.
"""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path

import numpy as np

from motiongraph.compose.analyze_stage import analyze_templates
from motiongraph.compose.validate import output_length
from motiongraph.core import metrics
from motiongraph.measure.figures import REPEAT_SECONDS, transitions_per_minute
from motiongraph.scene import design_scene
from motiongraph.synthesis.costs import constraint_unit, feature_distance
from motiongraph.synthesis.params import SynthesisParams
from motiongraph.synthesis.plans import Settings
from motiongraph.synthesis.search import BLOCKED, best_walks
from motiongraph.synthesis.synthesize import plan_template
from motiongraph.synthesis.tasks import group_edges
from motiongraph.usd.read import open_stage, read_stage

ROOT = Path(__file__).resolve().parent.parent
REAL = ROOT.parent / "shared" / "realclips"


def lone_walks(group, template, members, settings: Settings, transition_scale: float) -> np.ndarray:
    """(N, L) each instance's best walk on the group's graph alone, with transitions as dear
    as the plans had them."""
    constraint = np.stack([inst.constraint for inst in members])
    alpha = settings.constraint_weight / constraint_unit(template.features, constraint)
    costs = alpha * feature_distance(constraint, template.features)
    costs[:, :, ~group.kept] = BLOCKED
    edges = group_edges(group, settings)
    starts = np.zeros((len(members), template.frame_count))
    starts[:, ~edges.playable] = BLOCKED
    jump_costs = (edges.costs[None] + settings.transition_weight) * transition_scale
    walks, _ = best_walks(costs, edges, starts, jump_costs)
    return walks


def gap_closed(walks, features, members, offsets) -> float | None:
    """The share of the way from the loop to the best frame-by-frame error the walks go
    (None where every frame meets the constraint as well as the loop)."""
    loop, ours, best = (
        np.mean(
            [
                metrics.loop_error(features, i.constraint, offsets[n : n + 1])
                for n, i in enumerate(members)
            ]
        ),
        np.mean(
            [
                metrics.constraint_error(features, w, i.constraint)
                for w, i in zip(walks, members, strict=True)
            ]
        ),
        np.mean([metrics.best_error(features, i.constraint) for i in members]),
    )
    return metrics.gap_closed(float(loop), float(best), float(ours))


def _percent(value: float | None) -> str:
    return "-" if value is None else f"{value:.1%}"


def template_row(name, template, layer, planned, members, offsets, fps) -> str:
    """The template's gap and self-repetition, groups weighted by their moving vertices."""
    weights = metrics.group_weights(template.points, layer.labels, layer.group_count)
    stretch = int(REPEAT_SECONDS * fps)
    loop = np.mean(
        [
            metrics.loop_error(template.features, i.constraint, offsets[n : n + 1])
            for n, i in enumerate(members)
        ]
    )
    best = np.mean([metrics.best_error(template.features, i.constraint) for i in members])
    ours = np.mean(
        [
            np.average(
                [
                    metrics.constraint_error(template.features, p.frames, i.constraint)
                    for p in plans
                ],
                weights=weights if weights.sum() > 0 else None,
            )
            for plans, i in zip(planned, members, strict=True)
        ]
    )
    repeats = np.mean(
        [
            metrics.vertex_repeat_share(np.stack([p.frames for p in plans], 1), weights, stretch)
            for plans in planned
        ]
    )
    rate = np.mean([transitions_per_minute(p.frames, fps) for plans in planned for p in plans])
    closed = metrics.gap_closed(float(loop), float(best), float(ours))
    return f"| {name} | all | {_percent(closed)} | | {repeats:.1%} | | {rate:.0f} |"


def stage_rows(file: Path, seed: int | None, only: str | None, params: SynthesisParams):
    stage = open_stage(str(file))
    data = read_stage(stage)
    layers, _, _ = analyze_templates(stage, data, lambda message: None)
    instances, _ = design_scene(data, output_length(data), data.start_time_code)
    fps, scene = data.time_codes_per_second, data.settings
    seed = scene.seed if seed is None else seed
    settings = Settings(scene.constraint_weight, scene.transition_weight, seed, fps, params)
    rng = np.random.default_rng(settings.seed)  # the loop offsets evaluate draws
    rows = []
    for path, template in data.templates.items():
        members = [inst for inst in instances if inst.template == path]
        if not members:
            continue
        offsets = rng.integers(0, template.frame_count, size=len(members))
        name = path.rsplit("/", 1)[-1]
        if only is not None and name != only:
            continue
        planned = plan_template(layers[path], template, members, settings)
        for g, group in enumerate(layers[path].groups):
            walks = np.stack([plans[g].frames for plans in planned])
            lone = lone_walks(group, template, members, settings, planned[0][g].transition_scale)
            closed = gap_closed(walks, template.features, members, offsets)
            ceiling = gap_closed(lone, template.features, members, offsets)
            stretch = int(REPEAT_SECONDS * fps)
            rows.append(
                f"| {file.stem} | {path.rsplit('/', 1)[-1]} | {g} "
                f"| {_percent(closed)} | {_percent(ceiling)} "
                f"| {np.mean([metrics.repeat_share(w, stretch) for w in walks]):.1%} "
                f"| {np.mean([metrics.repeat_share(w, stretch) for w in lone]):.1%} "
                f"| {np.mean([transitions_per_minute(w, fps) for w in walks]):.0f} |"
            )
        row = template_row(name, template, layers[path], planned, members, offsets, fps)
        rows.append(f"| {file.stem} {row}")
    return rows


def parameters(assignments: list[str]) -> SynthesisParams:
    """SynthesisParams with NAME=VALUE assignments (as the field's type)."""
    fields = {f.name: f for f in dataclasses.fields(SynthesisParams)}
    values = {}
    for assignment in assignments:
        name, _, value = assignment.partition("=")
        if name not in fields or not value:
            raise SystemExit(f"--set {assignment}: give NAME=VALUE, NAME one of {sorted(fields)}")
        values[name] = type(getattr(SynthesisParams(), name))(value)
    return SynthesisParams(**values)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("stages", nargs="*", type=Path)
    parser.add_argument("--seed", type=int, help="the scene's seed, by default the stage's")
    parser.add_argument("--template", help="only this template (its prim's name)")
    parser.add_argument("--set", action="append", default=[], metavar="PARAMETER=VALUE")
    args = parser.parse_args()
    params = parameters(args.set)
    stages = args.stages or sorted((ROOT / "sample_stages").glob("*/*.usda")) + sorted(
        REAL.glob("dev_*.usda")
    )
    print(
        "| stage | template | group | gap closed | single-walk ceiling | self-rep "
        "| ceiling's self-rep | trans/min |"
    )
    print("|---|---|---|---|---|---|---|---|")
    for file in stages:
        for row in stage_rows(file, args.seed, args.template, params):
            print(row, flush=True)


if __name__ == "__main__":
    main()
