"""Time `compose` on a flag field of many flags beside the ceiling: the same number of point
samples written with the bare Sdf API into .usdc chunks, in the same run.

    python benchmarks/bench_compose.py [--flags 400] [--frames 480] [--workers 1]

It copies sample_stages/flag_field into a temporary folder, enlarges the ground and asks for
--flags flags (half of each template), composes it, and prints seconds per phase, bytes
written and throughput, then the ceiling (its chunks written by --workers processes, as
compose's) and the ratio.
"""

from __future__ import annotations

import argparse
import shutil
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from multiprocessing import get_context
from pathlib import Path

import numpy as np
from pxr import Sdf, Usd, Vt

from motiongraph.compose.chunks import CHUNK_INSTANCES
from motiongraph.compose.compose_stage import compose_stage
from motiongraph.usd.read import read_stage

ROOT = Path(__file__).resolve().parent.parent


def make_field(folder: Path, flags: int, frames: int) -> Path:
    shutil.copytree(ROOT / "sample_stages" / "flag_field", folder / "flag_field")
    file = folder / "flag_field" / "flag_field.usda"
    stage = Usd.Stage.Open(str(file))
    ground = stage.GetPrimAtPath("/World/Ground").GetAttribute("points")
    side = 2.0 * np.sqrt(flags / 40)  # keep the sample's density of flags
    ground.Set(Vt.Vec3fArray.FromNumpy(np.asarray(ground.Get(), dtype=np.float32) * side))
    scatter = stage.GetPrimAtPath("/World/FlagScatter")
    scatter.GetAttribute("motionGraph:counts").Set(Vt.IntArray([flags // 2, flags - flags // 2]))
    stage.GetPrimAtPath("/World/Scene").GetAttribute("motionGraph:frames").Set(frames)
    stage.Save()
    return file


def ceiling(
    folder: Path, vertex_counts: list[int], frames: int, workers: int = 1
) -> tuple[float, int]:
    """Seconds and bytes to write these instances' points, one .usdc per chunk, the chunks
    shared among `workers` processes (started before the clock, as compose's pool)."""
    jobs = [
        (
            str(folder / f"ceiling_{index:05d}.usdc"),
            index,
            vertex_counts[index : index + CHUNK_INSTANCES],
            frames,
        )
        for index in range(0, len(vertex_counts), CHUNK_INSTANCES)
    ]
    if workers == 1:
        start = time.perf_counter()
        sizes = [write_ceiling_chunk(*job) for job in jobs]
        return time.perf_counter() - start, sum(sizes)
    with ProcessPoolExecutor(workers, mp_context=get_context("spawn")) as pool:
        list(pool.map(_warm, range(workers)))  # every process up and pxr imported
        start = time.perf_counter()
        sizes = list(pool.map(write_ceiling_chunk, *zip(*jobs, strict=True)))
        return time.perf_counter() - start, sum(sizes)


def _warm(_: int) -> None:
    time.sleep(0.5)  # long enough that the pool hands one to each process


def write_ceiling_chunk(path: str, index: int, counts: list[int], frames: int) -> int:
    rng = np.random.default_rng(index)
    layer = Sdf.Layer.CreateNew(path)
    with Sdf.ChangeBlock():
        for n, count in enumerate(counts):
            prim = Sdf.CreatePrimInLayer(layer, f"/Flag_{index + n:05d}")
            prim.specifier = Sdf.SpecifierDef
            attr = Sdf.AttributeSpec(prim, "points", Sdf.ValueTypeNames.Point3fArray)
            base = rng.standard_normal((count, 3)).astype(np.float32)
            for t in range(frames):  # unique data per frame, as synthesis makes
                layer.SetTimeSample(attr.path, t + 1, Vt.Vec3fArray.FromNumpy(base + t))
    layer.Save()
    return Path(path).stat().st_size


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--flags", type=int, default=400)
    parser.add_argument("--frames", type=int, default=480)
    parser.add_argument("--workers", type=int, default=1)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        file = make_field(folder, args.flags, args.frames)
        data = read_stage(file)
        start = time.perf_counter()
        result = compose_stage(file, folder / "out" / "field.usda", workers=args.workers)
        total = time.perf_counter() - start
        phases = ", ".join(f"{k} {v:.2f} s" for k, v in result.seconds.items())
        print(
            f"compose: {result.instances} flags x {result.frames} frames, {args.workers} "
            f"worker(s): {total:.2f} s ({phases})"
        )
        print(
            f"  {result.bytes_written / 1e6:.1f} MB in {result.layers} layers, "
            f"{result.bytes_written / 1e6 / total:.1f} MB/s"
        )
        counts = []
        for scatter in data.scatters:
            for template, count in zip(scatter.templates, scatter.counts, strict=True):
                counts += [data.templates[template].vertex_count] * count
        seconds, size = ceiling(folder, counts, result.frames, args.workers)
        print(
            f"ceiling (bare Sdf points): {seconds:.2f} s, {size / 1e6:.1f} MB, "
            f"{size / 1e6 / seconds:.1f} MB/s"
        )
        print(f"compose / ceiling: {total / seconds:.2f}x")


if __name__ == "__main__":
    main()
