"""Make stages over time windows of the real clips: motion made the same way as theirs
that no figure was tuned on, to check the quality bars where the method has not been.

    python benchmarks/window_stages.py FOLDER [--windows 1:180 121:300]
    python benchmarks/quality_compose.py FOLDER/*/*.usda

For each window A:B it copies every clip of ../shared/realclips into FOLDER/wA, keeps the
time samples of frames A..B renumbered from 1, and writes both dev stages over them with
each template's feature keyed every 10 frames (and on the last) from the stage's own
feature curve over A..B, as the real stages key the recorded wind. The arrows, scatters
and scene stay as authored, so the constraint may ask for winds a window never shows:
then the best frame-by-frame choice is little better than the loop, and the share of
that gap a walk closes says little.
"""

from __future__ import annotations

import argparse
import shutil
from pathlib import Path

from pxr import Sdf, Usd

REAL = Path(__file__).resolve().parent.parent.parent / "shared" / "realclips"
STAGES = ("dev_flags", "dev_meadow")
FEATURE_STEP = 10


def sampled_paths(layer: Sdf.Layer) -> list[Sdf.Path]:
    paths = []

    def walk(spec: Sdf.PrimSpec) -> None:
        paths.extend(p.path for p in spec.properties if layer.GetNumTimeSamplesForPath(p.path))
        for child in spec.nameChildren:
            walk(child)

    for root in layer.rootPrims:
        walk(root)
    return paths


def copy_writable(source: Path, target: Path) -> None:
    """A copy the scripts may edit (the real clips are read-only)."""
    shutil.copy(source, target)
    target.chmod(0o644)


def window_clip(file: Path, first: int, last: int) -> None:
    """Keep the time samples of frames first..last, renumbered from 1."""
    layer = Sdf.Layer.FindOrOpen(str(file))
    for path in sampled_paths(layer):
        samples = {t: layer.QueryTimeSample(path, t) for t in layer.ListTimeSamplesForPath(path)}
        for t in samples:
            layer.EraseTimeSample(path, t)
        for t, value in samples.items():
            if first <= t <= last:
                layer.SetTimeSample(path, t - first + 1, value)
    layer.startTimeCode, layer.endTimeCode = 1, last - first + 1
    layer.Save()


def window_stage(folder: Path, name: str, first: int, last: int) -> Path:
    """A copy of the dev stage `name` in folder (beside its windowed clips), its template
    features keyed from their curves over first..last."""
    out = folder / f"{name}_{first}_{last}.usda"
    copy_writable(REAL / f"{name}.usda", out)
    stage = Usd.Stage.Open(str(out))
    times = list(range(first, last + 1, FEATURE_STEP))
    times += [last] if times[-1] != last else []
    for prim in stage.Traverse():
        feature = prim.GetAttribute("motionGraph:feature")
        if feature and feature.GetNumTimeSamples():
            values = [feature.Get(t) for t in times]
            feature.Clear()
            for t, value in zip(times, values, strict=True):
                feature.Set(value, t - first + 1)
    stage.GetRootLayer().Save()
    return out


def window(text: str) -> tuple[int, int]:
    first, last = (int(part) for part in text.split(":"))
    if not 1 <= first < last:
        raise argparse.ArgumentTypeError(f"{text}: a window is FIRST:LAST, 1 <= FIRST < LAST")
    return first, last


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("folder", type=Path, help="a new folder for the stages")
    parser.add_argument("--windows", nargs="+", type=window, default=[(1, 180), (121, 300)])
    args = parser.parse_args()
    for first, last in args.windows:
        folder = args.folder / f"w{first}"
        folder.mkdir(parents=True)
        for clip in sorted(REAL.glob("*.usdc")):
            copy_writable(clip, folder / clip.name)
            window_clip(folder / clip.name, first, last)
        for name in STAGES:
            print(window_stage(folder, name, first, last))


if __name__ == "__main__":
    main()
