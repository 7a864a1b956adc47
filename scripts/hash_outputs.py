"""Compose every sample stage and print one SHA-256 per stage over what it composed.

    python scripts/hash_outputs.py [--frames N] [--seed N] [--workers N] [--stages a,b]
    python scripts/hash_outputs.py --file ../shared/realclips/dev_flags.usda

Each stage under sample_stages/ is composed by the `motiongraph compose` command (the
console script beside this Python) into a temporary folder; the output is opened again
through pxr and every instance's points, extent and local transform at every time code are
hashed in prim order. A second hash covers every authored attribute of the instances, so
that a change outside points shows too. Refactors that must not change results compare
this script's output before and after.
"""

from __future__ import annotations

import argparse
import hashlib
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
from pxr import Usd, UsdGeom

ROOT = Path(__file__).resolve().parent.parent
INSTANCES = "/MotionGraph/Instances"


def compose(
    stage_file: Path, output: Path, frames: int | None, seed: int | None, workers: int
) -> None:
    command = Path(sys.executable).with_name("motiongraph")
    args = [str(command), "compose", str(stage_file), "-o", str(output), "-q"]
    for option, value in (("--frames", frames), ("--seed", seed)):
        if value is not None:
            args += [option, str(value)]
    args += ["--workers", str(workers)]
    subprocess.run(args, check=True)


def _update(digest, value) -> None:
    array = np.asarray(value)
    digest.update(str(array.dtype).encode() + str(array.shape).encode())
    digest.update(np.ascontiguousarray(array).tobytes())


def hash_output(output: Path) -> tuple[str, str, int, int]:
    """(points/extent/transform hash, all-attributes hash, instances, time codes)."""
    stage = Usd.Stage.Open(str(output))
    scope = stage.GetPrimAtPath(INSTANCES)
    if not scope:
        raise SystemExit(f"{output}: has no {INSTANCES}")
    times = np.arange(stage.GetStartTimeCode(), stage.GetEndTimeCode() + 1.0)
    main, every = hashlib.sha256(), hashlib.sha256()
    prims = [prim for prim in Usd.PrimRange(scope) if prim != scope]
    for prim in prims:
        main.update(str(prim.GetPath()).encode())
        every.update(str(prim.GetPath()).encode())
        mesh = UsdGeom.Mesh(prim) if prim.IsA(UsdGeom.Mesh) else None
        xformable = UsdGeom.Xformable(prim)
        for time in times:
            if mesh is not None:
                _update(main, mesh.GetPointsAttr().Get(time))
                _update(main, mesh.GetExtentAttr().Get(time))
            if xformable:
                _update(main, xformable.GetLocalTransformation(time))
        for attribute in sorted(prim.GetAttributes(), key=lambda a: a.GetName()):
            if not attribute.HasAuthoredValue():
                continue
            every.update(attribute.GetName().encode())
            samples = attribute.GetTimeSamples()
            for time in samples or [Usd.TimeCode.Default()]:
                value = attribute.Get(time)
                try:
                    _update(every, value)
                except (TypeError, ValueError):
                    every.update(repr(value).encode())
    return main.hexdigest(), every.hexdigest(), len(prims), len(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=None)
    parser.add_argument("--seed", type=int, default=None, help="default: each stage's own")
    parser.add_argument("--workers", type=int, default=1)
    parser.add_argument("--stages", default="", help="comma-separated folder names")
    parser.add_argument("--file", action="append", default=[], help="any stage (repeatable)")
    args = parser.parse_args()
    names = [n for n in args.stages.split(",") if n]
    if not names and not args.file:
        names = sorted(p.name for p in (ROOT / "sample_stages").iterdir() if p.is_dir())
    files = [ROOT / "sample_stages" / name / f"{name}.usda" for name in names]
    files += [Path(file).resolve() for file in args.file]
    with tempfile.TemporaryDirectory() as folder:
        for stage_file in files:
            name = stage_file.stem
            output = Path(folder) / name / f"{name}.usda"
            compose(stage_file, output, args.frames, args.seed, args.workers)
            main_hash, every_hash, prims, times = hash_output(output)
            print(f"{name} prims={prims} times={times} points={main_hash} all={every_hash}")
            sys.stdout.flush()


if __name__ == "__main__":
    main()
