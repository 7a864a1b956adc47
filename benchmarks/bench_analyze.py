"""Time motion analysis: a synthetic 10,000-vertex x 300-frame template and every sample
template. Prints the median of several runs per template, split into segmentation (velocity
matrix, ICA, k-means, clean-up) and graphs (cost matrices, transitions, blends, pruning).

    python benchmarks/bench_analyze.py [--repeat 3]
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

import numpy as np

from motiongraph.analysis import analyze
from motiongraph.core.stage_data import Template
from motiongraph.usd.read import read_stage

ROOT = Path(__file__).resolve().parent.parent


def synthetic_flag(columns: int = 125, rows: int = 80, frames: int = 300) -> Template:
    """A sheet pinned along one edge, waving in two travelling waves and a slow sway."""
    u, v = np.meshgrid(np.linspace(0, 2, columns), np.linspace(0, 1, rows), indexing="ij")
    u, v = u.ravel(), v.ravel()
    t = np.arange(frames)[:, None] / 24.0
    sway = 0.3 * np.sin(0.7 * t)
    z = u * (0.2 * np.sin(4.6 * t - 3 * u) + 0.08 * v * np.sin(7.4 * t - 5 * u) + sway)
    points = np.stack([np.broadcast_to(u, z.shape), np.broadcast_to(v, z.shape), z], axis=2)
    q = np.arange(columns * rows).reshape(columns, rows)
    quads = np.stack([q[:-1, :-1], q[1:, :-1], q[1:, 1:], q[:-1, 1:]], axis=-1).reshape(-1, 4)
    return Template(
        path="/Synthetic/Flag10k",
        times=np.arange(1, frames + 1, dtype=np.float64),
        points=points.astype(np.float32),
        features=np.zeros((frames, 3)),
        face_vertex_counts=np.full(len(quads), 4, dtype=np.int32),
        face_vertex_indices=quads.ravel().astype(np.int32),
        local_to_world=np.eye(4),
        motion_type="static",
        vertex_groups=0,
        components=0,
        window=1,
        orientation="alignToFlow",
        max_speed=1.0,
    )


def sample_templates() -> list[Template]:
    templates = []
    for stage in sorted((ROOT / "sample_stages").glob("*/*.usda")):
        templates.extend(read_stage(stage).templates.values())
    return templates


def measure(template: Template, repeat: int) -> None:
    runs = []
    for _ in range(repeat):
        timings: dict[str, float] = {}
        start = time.perf_counter()
        layer = analyze(template, timings)
        timings["total"] = time.perf_counter() - start
        runs.append(timings)
    median = {key: statistics.median(run[key] for run in runs) for key in runs[0]}
    transitions = sum(g.sources.size for g in layer.groups)
    print(
        f"{template.path:<24} {template.vertex_count:>6} x {template.frame_count:<4} "
        f"{median['total']:>7.2f} s  (segment {median['segment']:.2f}, graphs "
        f"{median['graphs']:.2f})  {layer.group_count} group{'s' * (layer.group_count != 1)}, "
        f"{layer.components} components, "
        f"{transitions} transitions"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3, help="runs per template (median)")
    args = parser.parse_args()
    print(f"median of {args.repeat} runs")
    print(f"{'template':<24} {'vertices x frames':>17} {'total':>9}")
    for template in [synthetic_flag(), *sample_templates()]:
        measure(template, args.repeat)


if __name__ == "__main__":
    main()
