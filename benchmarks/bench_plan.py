"""Time planning alone (plan_template per template, no playback or writing) on a stage,
with how many solves each group took:

    python benchmarks/bench_plan.py [STAGE] [--rounds 3] [--template NAME]

STAGE defaults to ../shared/realclips/dev_flags.usda. The analysis is made once, before the
clock starts. Prints, per template, the median seconds over the rounds and the solves of
the last round (a full solve of every instance, and a solve of the rate sample alone).
To compare two versions, run this under each in turn (PYTHONPATH=OTHER/src) and take the
ratio of the medians.
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

from motiongraph.compose.analyze_stage import analyze_templates
from motiongraph.compose.validate import output_length
from motiongraph.scene import design_scene
from motiongraph.synthesis import synthesize
from motiongraph.synthesis.plans import Settings
from motiongraph.usd.read import open_stage, read_stage

DEV_FLAGS = Path(__file__).resolve().parent.parent.parent / "shared/realclips/dev_flags.usda"
SOLVE = synthesize.solve_group


def counting_solves(counts: dict[int, int]):
    """synthesize.solve_group, counting its calls by how many instances each solved."""

    def counted(task, transition_scale, active):
        size = len(task.earlier)
        counts[size] = counts.get(size, 0) + 1
        return SOLVE(task, transition_scale, active)

    return counted


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("stage", nargs="?", type=Path, default=DEV_FLAGS)
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--template", help="time this template (its prim's name) alone")
    args = parser.parse_args()
    stage = open_stage(str(args.stage))
    data = read_stage(stage)
    layers, _, _ = analyze_templates(stage, data, lambda message: None)
    instances, _ = design_scene(data, output_length(data), data.start_time_code)
    scene = data.settings
    settings = Settings(
        scene.constraint_weight, scene.transition_weight, scene.seed, data.time_codes_per_second
    )
    for path, template in data.templates.items():
        members = [inst for inst in instances if inst.template == path]
        if not members or args.template not in (None, path.rsplit("/", 1)[-1]):
            continue
        seconds, counts = [], {}
        for _ in range(args.rounds):
            counts = {}
            synthesize.solve_group = counting_solves(counts)
            began = time.perf_counter()
            synthesize.plan_template(layers[path], template, members, settings)
            seconds.append(time.perf_counter() - began)
        solves = ", ".join(f"{n} of {size} instances" for size, n in sorted(counts.items()))
        print(
            f"{path}: {len(members)} instances, {layers[path].group_count} groups: "
            f"{statistics.median(seconds):.2f} s (median of {args.rounds}; "
            f"{min(seconds):.2f}-{max(seconds):.2f}); solves: {solves}",
            flush=True,
        )


if __name__ == "__main__":
    main()
