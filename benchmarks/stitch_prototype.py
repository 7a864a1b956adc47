"""A frame-local playback measured against today's on the same walks (issue 29).

    python benchmarks/stitch_prototype.py [STAGE ...] [--instances 8] [--seed 0]

Default stages: ../shared/realclips/dev_flags.usda, dev_meadow.usda and the sample flag
field. Each template's first --instances instances (in name order) are planned together as
compose plans them; each is then played three ways:

- today: synthesis/playback.play played whole (mix, edge projection, four rounds of
  smoothing its corrections in time, the pop guard): a frame depends on frames up to 82
  away;
- blocks: the same, in blocks of 48 frames played alone over 12 more either end,
  crossfaded and settled (PlaybackParams.block_frames): a frame depends on its block's
  frames;
- stitch: each edge takes the edge vector of the groups it lies in (a border edge the
  weighted mean of its groups'), and one linear least-squares solve per frame finds the
  points whose edges come nearest, the vertices that never move in the clip pinned (one
  sparse factorisation per template, every frame of every instance one back-substitution);
- stitch+project: the stitch, then today's edge projection on the mixed frames (each
  frame alone).

The last two are frame-local: a frame's points depend on that frame's source frames alone,
so an edit would replay only the frames whose source frames changed.

Per template and way: pop frames and crack frames (as evaluate counts them), the largest
edge strain (how far an edge's length is outside its range in the clip, as a share of the
nearer end), the share of edge-frames over 10% strain, strain percentiles over edge-frames
of mixed frames, and milliseconds per frame.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
from scipy import sparse
from scipy.sparse.linalg import splu

from motiongraph.compose.analyze_stage import analyze_templates
from motiongraph.compose.validate import output_length
from motiongraph.core import metrics
from motiongraph.scene import design_scene
from motiongraph.synthesis.corrections import project_edges
from motiongraph.synthesis.params import PlaybackParams
from motiongraph.synthesis.plans import Settings
from motiongraph.synthesis.playback import play, timelines
from motiongraph.synthesis.rig import rig
from motiongraph.synthesis.synthesize import plan_template
from motiongraph.usd.read import open_stage, read_stage

ROOT = Path(__file__).resolve().parent.parent
REAL = ROOT.parent / "shared" / "realclips"
DEFAULT = [
    REAL / "dev_flags.usda",
    REAL / "dev_meadow.usda",
    ROOT / "sample_stages" / "flag_field" / "flag_field.usda",
]
FIXED = {"projection_relaxation": 1.0, "projection_tolerance": 0.0, "projection_passes": 60}
BLOCK, OVERLAP = 48, 12  # the blocks' frames, and the frames each is played past either end
ANCHOR = 1e-3  # pull of each free vertex toward the mixed pose (fixes what pins leave free)


class Stitcher:
    """One template's factorised least-squares system over its edges."""

    def __init__(self, edges: np.ndarray, vertices: int, movable: np.ndarray, rest: np.ndarray):
        self.edges = edges
        count = len(edges)
        rows = np.r_[np.arange(count), np.arange(count)]
        columns = np.r_[edges[:, 0], edges[:, 1]]
        values = np.r_[-np.ones(count), np.ones(count)]
        self.incidence = sparse.csr_matrix((values, (rows, columns)), shape=(count, vertices))
        self.free = np.flatnonzero(movable > 0)
        self.pinned = np.flatnonzero(movable == 0)
        self.rest = rest.astype(np.float64)  # the pinned vertices' place (they never move)
        normal = (self.incidence.T @ self.incidence).tocsc()
        normal = normal + ANCHOR * sparse.identity(vertices, format="csc")
        self.coupling = normal[self.free][:, self.pinned]
        self.solver = splu(normal[self.free][:, self.free].tocsc())

    def solve(self, vectors: np.ndarray, mixed: np.ndarray) -> np.ndarray:
        """(K, V, 3) points whose edges come nearest `vectors` (K, E, 3), near `mixed`."""
        frames, vertices = mixed.shape[:2]
        rhs = (self.incidence.T @ vectors.transpose(1, 0, 2).reshape(len(self.edges), -1)).reshape(
            vertices, frames, 3
        )
        rhs += ANCHOR * mixed.transpose(1, 0, 2)
        out = np.empty((vertices, frames, 3))
        out[self.pinned] = self.rest[self.pinned][:, None, :]
        pinned = out[self.pinned].reshape(self.pinned.size, frames * 3)
        free_rhs = rhs[self.free].reshape(self.free.size, -1) - self.coupling @ pinned
        out[self.free] = self.solver.solve(free_rhs).reshape(self.free.size, frames, 3)
        return out.transpose(1, 0, 2)


def group_poses(template, plans) -> tuple[list[np.ndarray], np.ndarray]:
    """Each group's blended pose (L, V, 3) and the mixed frames (L,)."""
    poses, mixed = [], np.zeros(plans[0].frames.size, bool)
    clip = template.points.astype(np.float64)
    for g, plan in enumerate(plans):
        source, toward, w = timelines(plan)
        source = np.minimum(source, template.frame_count - 1)
        poses.append((1 - w)[:, None, None] * clip[source] + w[:, None, None] * clip[toward])
        mixed |= w < 1
        if g:
            mixed |= plan.frames != plans[0].frames
    return poses, mixed


def stitch_play(template, plans, weights, stitcher: Stitcher) -> tuple[np.ndarray, np.ndarray]:
    poses, mixed = group_poses(template, plans)
    a, b = stitcher.edges[:, 0], stitcher.edges[:, 1]
    edge_weights = (weights[a] + weights[b]) / 2  # (E, G)
    vectors = sum(edge_weights[None, :, g, None] * (p[:, b] - p[:, a]) for g, p in enumerate(poses))
    mix = sum(weights[None, :, g, None] * p for g, p in enumerate(poses))
    return stitcher.solve(vectors, mix).astype(np.float32), mixed


def figures(points, template, edges, mixed) -> dict:
    s = metrics.edge_strains(points, template.points, edges)  # (L, E)
    part = s[mixed] if mixed.any() else s[:1] * 0
    return {
        "pops": metrics.pop_share(points, template.points),
        "cracks": metrics.crack_share(points, template.points, edges),
        "largest": float(s.max()),
        "over10": float((s > 0.10).mean()),
        "p99": float(np.percentile(part, 99)),
        "p999": float(np.percentile(part, 99.9)),
    }


def template_rows(file: Path, count: int, seed: int | None) -> list[str]:
    stage = open_stage(str(file))
    data = read_stage(stage)
    layers, _, _ = analyze_templates(stage, data, lambda message: None)
    instances, _ = design_scene(data, output_length(data), data.start_time_code)
    scene = data.settings
    fps = data.time_codes_per_second
    settings = Settings(
        scene.constraint_weight, scene.transition_weight, scene.seed if seed is None else seed, fps
    )
    rows = []
    for path, template in data.templates.items():
        members = sorted((i for i in instances if i.template == path), key=lambda i: i.name)
        members = members[:count]
        if not members or template.face_vertex_counts is None:
            continue
        layer = layers[path]
        planned = plan_template(layer, template, members, settings)
        shared = rig(template, layer, PlaybackParams(block_frames=0))
        in_blocks = rig(template, layer, PlaybackParams(block_frames=BLOCK, block_overlap=OVERLAP))
        stitcher = Stitcher(shared.edges, template.vertex_count, shared.movable, template.points[0])
        fixed = rig(template, layer, PlaybackParams(block_frames=0, **FIXED))
        totals = {
            key: [] for key in ("today", "blocks", "stitch", "stitch+project", "stitch+fixed")
        }
        seconds = {key: 0.0 for key in totals}
        frames = 0
        for inst, plans in zip(members, planned, strict=True):
            start = time.perf_counter()
            today = play(inst.name, template, layer, plans, shared).points
            seconds["today"] += time.perf_counter() - start
            start = time.perf_counter()
            blocks = play(inst.name, template, layer, plans, in_blocks).points
            seconds["blocks"] += time.perf_counter() - start
            start = time.perf_counter()
            stitched, mixed = stitch_play(template, plans, shared.weights, stitcher)
            seconds["stitch"] += time.perf_counter() - start
            start = time.perf_counter()
            projected = stitched.copy()
            if mixed.any():
                projected[mixed] = project_edges(stitched[mixed], shared)
            seconds["stitch+project"] += time.perf_counter() - start  # (plus the stitch's)
            start = time.perf_counter()
            steady = stitched.copy()
            if mixed.any():
                steady[mixed] = project_edges(stitched[mixed], fixed)
            seconds["stitch+fixed"] += time.perf_counter() - start
            frames += len(today)
            for key, points in (
                ("today", today),
                ("blocks", blocks),
                ("stitch", stitched),
                ("stitch+project", projected),
                ("stitch+fixed", steady),
            ):
                totals[key].append(figures(points, template, shared.edges, mixed))
        for key, runs in totals.items():
            mean = {k: np.mean([r[k] for r in runs]) for k in runs[0]}
            largest = max(r["largest"] for r in runs)
            cost = seconds[key] + (seconds["stitch"] if key.startswith("stitch+") else 0.0)
            rows.append(
                f"| {file.stem} | {path.rsplit('/', 1)[-1]} | {layer.group_count} | {key} "
                f"| {mean['pops']:.2%} | {mean['cracks']:.2%} | {largest:.1%} "
                f"| {mean['over10']:.3%} | {mean['p99']:.2%} | {mean['p999']:.2%} "
                f"| {1e3 * cost / frames:.2f} |"
            )
            print(rows[-1], flush=True)
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("stages", nargs="*", type=Path, default=DEFAULT)
    parser.add_argument("--instances", type=int, default=8)
    parser.add_argument("--seed", type=int, default=None, help="default: each stage's own")
    args = parser.parse_args()
    print(
        "| stage | template | groups | playback | pop frames | crack frames | largest strain "
        "| edge-frames over 10% | strain p99 | strain p99.9 | ms a frame |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for file in args.stages:
        template_rows(file, args.instances, args.seed)


if __name__ == "__main__":
    main()
