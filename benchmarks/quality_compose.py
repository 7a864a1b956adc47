"""Measure what `compose` makes against the compose issue's quality bars, per template.

    python benchmarks/quality_compose.py STAGE [--frames N] [--seed N]

Composes STAGE into a temporary folder, reads the result back from USD and prints, per
template: pop and crack frames, constraint following (how much of the gap between a loop
from a random offset and the best frame-by-frame choice the synthesis closes), neighbour
overlap (the 4 nearest duplicates playing the same frames for more than half a second) and
self-repetition (an earlier 2-second stretch played again).
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import numpy as np
from pxr import Usd
from scipy.spatial import cKDTree

from motiongraph import metrics
from motiongraph.analysis.segment import mesh_edges
from motiongraph.compose_stage import compose_stage
from motiongraph.scene import design_scene
from motiongraph.usd.read import read_stage
from motiongraph.usd.write import instance_path


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("stage")
    parser.add_argument("--frames", type=int)
    parser.add_argument("--seed", type=int)
    args = parser.parse_args()
    data = read_stage(args.stage)
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "out.usda"
        result = compose_stage(args.stage, out, frames=args.frames, seed=args.seed)
        instances, _ = design_scene(data, result.frames, data.start_time_code)
        stage = Usd.Stage.Open(str(out))
        times = data.start_time_code + np.arange(result.frames)
        fps = data.time_codes_per_second
        print(f"{args.stage}: {result.instances} instances x {result.frames} frames")
        for path, template in data.templates.items():
            members = [inst for inst in instances if inst.template == path]
            if members:
                report(stage, template, members, times, fps)


def report(stage, template, members, times, fps) -> None:
    first = template.times[0]
    played, points = [], []
    for inst in members:
        prim = stage.GetPrimAtPath(instance_path(inst.name))
        source = prim.GetAttribute("motionGraph:sourceFrames")
        played.append(np.array([source.Get(t) for t in times], dtype=np.int64) - int(first))
        points.append(np.array([prim.GetAttribute("points").Get(t) for t in times]))
    edges = mesh_edges(template)
    pops = np.mean([metrics.pop_share(p, template.points) for p in points])
    cracks = np.mean([metrics.crack_share(p, template.points, edges) for p in points])
    features = template.features
    offsets = np.arange(0, template.frame_count, max(1, template.frame_count // 16))
    got = np.mean(
        [
            metrics.constraint_error(features, f[:, 0], i.constraint)
            for f, i in zip(played, members, strict=True)
        ]
    )
    loop = np.mean([metrics.loop_error(features, i.constraint, offsets) for i in members])
    best = np.mean([metrics.best_error(features, i.constraint) for i in members])
    closed = (loop - got) / (loop - best) if loop > best else float("nan")
    positions = np.stack([i.translations[0] for i in members])
    k = min(5, len(members))
    _, nearest = cKDTree(positions).query(positions, k=k)
    nearest = np.asarray(nearest).reshape(len(members), k)
    overlap = [
        metrics.overlap_share(played[n], played[m], int(0.5 * fps))
        for n in range(len(members))
        for m in nearest[n, 1:]
    ]
    repeats = np.mean([metrics.repeat_share(f, int(2 * fps)) for f in played])
    print(
        f"  {template.path}: {len(members)} instances; pop frames {pops:.2%}, crack frames "
        f"{cracks:.2%}; constraint error {got:.3f} (loop {loop:.3f}, best {best:.3f}: "
        f"{closed:.0%} of the gap closed); neighbour overlap {np.mean(overlap):.2%}; "
        f"self-repetition {repeats:.2%}"
    )


if __name__ == "__main__":
    main()
