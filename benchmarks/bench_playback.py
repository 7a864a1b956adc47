"""Playback alone, on the plans of the `dev_flags` edit, for variants of PlaybackParams.

    python benchmarks/bench_playback.py [VARIANT ...] [--rounds 1]

A VARIANT is `default` or `name=value,...` of PlaybackParams fields, e.g. `block_frames=48`
or `correction_passes=3,guard_rounds=4` (default: `default block_frames=48`). It composes
../shared/realclips/dev_flags.usda, then bench_edit's --realclips edit of it incrementally
into a copy. Then, per variant and round, with a cold cache of projected poses: every
instance's edited plans played whole (what a fresh compose plays), and then only each
instance's replay span (playback.reach around the frames whose timelines the edit changed:
what the edit plays). It prints the seconds of each (medians over the rounds, the variants
run in turn in each round), their ratio, the frames replayed, the variant's reach
(span_margin; in blocks, whole blocks), and on the whole playbacks the pop frames, crack
frames and the worst instance's largest edge strain and 99th percentile, as evaluate counts
them.
"""

from __future__ import annotations

import argparse
import dataclasses
import shutil
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np
from bench_edit import CASES, edit_layer

from motiongraph.compose.compose_stage import compose_stage
from motiongraph.compose.run_state import load_state
from motiongraph.core import metrics
from motiongraph.core.mesh_edges import mesh_edges
from motiongraph.synthesis.params import PlaybackParams
from motiongraph.synthesis.playback import play, reach, timelines
from motiongraph.synthesis.rig import rig
from motiongraph.usd.read import read_stage


def variant(text: str) -> PlaybackParams:
    if text == "default":
        return PlaybackParams()
    fields = {f.name: f.type for f in dataclasses.fields(PlaybackParams)}
    values = {}
    for item in text.split(","):
        name, value = item.split("=")
        values[name] = float(value) if fields[name] in (float, "float") else int(value)
    return PlaybackParams(**values)


def edited_outputs(folder: Path) -> tuple[Path, Path, Path]:
    """The edit layer, the output before the edit and the output the edit made."""
    stage, layer = CASES["realclips"][0], edit_layer(folder, "realclips")
    before, after = folder / "before" / "out.usda", folder / "after" / "out.usda"
    compose_stage(file=stage, output=before, fresh=True)
    shutil.copytree(before.parent, after.parent)
    compose_stage(file=layer, output=after)
    return layer, before, after


def state_of(output: Path):
    (path,) = output.parent.glob(f"{output.name}.motiongraph/run-*/state.npz")
    return load_state(str(path))


def changed_timelines(old, new) -> np.ndarray:
    differs = np.zeros(new[0].frames.size, dtype=bool)
    for a, b in zip(old, new, strict=True):
        for x, y in zip(timelines(a), timelines(b), strict=True):
            differs |= x != y
    return differs


def measure(params: PlaybackParams, data, before, after, figures: bool) -> dict:
    result = {"whole": 0.0, "edit": 0.0, "replayed": 0, "pops": [], "cracks": [], "strain": []}
    for path, template in data.templates.items():
        names = sorted(n for n, record in after.records.items() if record.template == path)
        if not names:
            continue
        layer = after.analyses[path]
        edges = mesh_edges(template)
        shared = rig(template, layer, params)
        start = time.perf_counter()
        motions = [play(n, template, layer, after.records[n].plans, shared) for n in names]
        result["whole"] += time.perf_counter() - start
        shared = rig(template, layer, params)  # cold again
        start = time.perf_counter()
        for n in names:
            span = reach(changed_timelines(before.records[n].plans, after.records[n].plans), params)
            if span is not None:
                play(n, template, layer, after.records[n].plans, shared, span)
                result["replayed"] += span[1] - span[0]
        result["edit"] += time.perf_counter() - start
        if figures:
            for motion in motions:
                strain = metrics.edge_strain(motion.points, template.points, edges)
                result["pops"].append(metrics.pop_share(motion.points, template.points))
                result["cracks"].append(float(np.mean(strain > metrics.CRACK_SLACK)))
                result["strain"].append((strain.max(), np.percentile(strain, 99)))
    return result


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("variants", nargs="*", default=["default", "block_frames=48"])
    parser.add_argument("--rounds", type=int, default=1)
    args = parser.parse_args()
    variants = [(text, variant(text)) for text in args.variants]
    with tempfile.TemporaryDirectory() as tmp:
        layer, before_out, after_out = edited_outputs(Path(tmp))
        data = read_stage(str(layer))
        before, after = state_of(before_out), state_of(after_out)
        runs = {text: [] for text, _ in variants}
        for r in range(args.rounds):
            for text, params in variants:
                runs[text].append(measure(params, data, before, after, figures=r == 0))
                print(f"round {r + 1}: {text} done", flush=True)
    for text, params in variants:
        whole = statistics.median(run["whole"] for run in runs[text])
        edit = statistics.median(run["edit"] for run in runs[text])
        first = runs[text][0]
        worst = max(first["strain"], key=lambda s: s[0])
        p99 = max(s[1] for s in first["strain"])
        reaches = (
            f"blocks of {params.block_frames}"
            if params.block_frames
            else f"reach {params.span_margin} frames"
        )
        print(
            f"{text}: whole {whole:.2f} s, edit {edit:.2f} s ({edit / whole:.2f}x), "
            f"{first['replayed']} frames replayed, {reaches}; "
            f"pops {np.mean(first['pops']):.3%}, cracks {np.mean(first['cracks']):.2%}, "
            f"strain max {worst[0]:.2%}, p99 {p99:.2%}"
        )


if __name__ == "__main__":
    main()
