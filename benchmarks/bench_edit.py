"""Time an incremental compose after one force keyframe edit beside a fresh compose of the
same edited stage, in the same run.

    python benchmarks/bench_edit.py [--flags 100] [--frames 480] [--rounds 3]
    python benchmarks/bench_edit.py --realclips [--rounds 1] [--blocks 48]
    python benchmarks/bench_edit.py --meadow [--rounds 1] [--blocks 48]

The field is bench_compose's (the sample flag field enlarged). Its wind arrow gets a key at
3/4 of the output holding the value it has there, so that changing its last key changes
the flow over the last quarter only. Each round composes the unedited field, changes the
last key, then times the incremental compose into that output and a fresh compose of the
edited stage into another, and puts the key back. Medians over the rounds are printed, with
seconds per phase and what the edit reused.

--realclips times the speed issue's case instead: ../shared/realclips/dev_flags.usda
composed, then `motiongraph arrow set` keys SeaBreeze's force at 400 to its value there and
at 480 to (0.3, -0.4, 0), in a layer over the stage (the curve changes after frame 400
only), and that layer is composed incrementally into the same output and afresh into
another; then the first time code whose points the edit changed is found per instance,
against a fresh compose of the unedited stage, with how many output frames each instance
replayed and how many play other source frames. --meadow does the same for issue 29's
meadow edit: BreezeWest's force keyed at 250 to (-0.6, 0.4, 0). --blocks plays every
compose in blocks of that many frames (PlaybackParams.block_frames).
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np
from bench_compose import make_field
from pxr import Gf, Usd

from motiongraph.cli.main import main as motiongraph
from motiongraph.compose.cache import PlaybackCache
from motiongraph.compose.compose_stage import compose_stage
from motiongraph.synthesis.params import PlaybackParams

ARROW = "/World/WindWest"
DEV_FLAGS = Path(__file__).resolve().parent.parent.parent / "shared/realclips/dev_flags.usda"
MEADOW = Path(__file__).resolve().parent.parent / "sample_stages/meadow/meadow.usda"


def set_last_key(file: Path, value: Gf.Vec3f) -> None:
    stage = Usd.Stage.Open(str(file))
    force = stage.GetPrimAtPath(ARROW).GetAttribute("motionGraph:force")
    force.Set(value, force.GetTimeSamples()[-1])
    stage.Save()


def hold_at(file: Path, frame: float) -> Gf.Vec3f:
    """Key the arrow's force at `frame` with the value it has there; return its last key."""
    stage = Usd.Stage.Open(str(file))
    force = stage.GetPrimAtPath(ARROW).GetAttribute("motionGraph:force")
    force.Set(force.Get(frame), frame)
    stage.Save()
    return force.Get(force.GetTimeSamples()[-1])


def timed(**kwargs):
    start = time.perf_counter()
    result = compose_stage(**kwargs)
    return time.perf_counter() - start, result


# The edits of --realclips and --meadow: a stage, an arrow, and its keys (time, force).
CASES = {
    "realclips": (DEV_FLAGS, "/World/SeaBreeze", ((400, (-0.15, 0.5, 0)), (480, (0.3, -0.4, 0)))),
    "meadow": (MEADOW, "/World/BreezeWest", ((250, (-0.6, 0.4, 0)),)),
}


def edit_layer(folder: Path, case: str) -> Path:
    """The edit of CASES[case] as `motiongraph arrow set` writes it, in folder/edit.usda."""
    stage, arrow, keys = CASES[case]
    layer = folder / "edit.usda"
    for k, (time_code, force) in enumerate(keys):
        where = ["-o", str(layer)] + (["--in-place"] if k else [])
        source = layer if k else stage
        args = ["arrow", "set", str(source), arrow, *where, "--time", str(time_code)]
        assert motiongraph([*args, "--force", *map(str, force)]) == 0
    return layer


def real_case(rounds: int, case: str, blocks: int) -> None:
    """An edit of CASES, `rounds` times: incremental and fresh, each with a cold cache
    (played in blocks of `blocks` frames, or whole where 0)."""
    stage = CASES[case][0]
    params = PlaybackParams(block_frames=blocks)
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        layer = edit_layer(folder, case)
        out, fresh = folder / "out" / "edited.usda", folder / "fresh" / "edited.usda"
        ratios = []
        for _ in range(rounds):
            compose_stage(file=stage, output=out, fresh=True, cache=PlaybackCache(params))
            incremental, result = timed(file=layer, output=out, cache=PlaybackCache(params))
            whole, anew = timed(file=layer, output=fresh, fresh=True, cache=PlaybackCache(params))
            ratios.append(incremental / whole)
            print(f"incremental {incremental:.2f} s, fresh {whole:.2f} s: {result.redone}")
            for name, run in (("incremental", result), ("fresh", anew)):
                print(f"  {name}: " + ", ".join(f"{k} {v:.2f} s" for k, v in run.seconds.items()))
        print(f"incremental / fresh: {statistics.median(ratios):.2f} (median of {rounds})")
        base = folder / "base" / "edited.usda"
        compose_stage(file=stage, output=base, fresh=True, cache=PlaybackCache(params))
        first = changed_from(base, out)
        print(
            f"first changed output frame per instance: earliest {min(first.values())}; "
            f"{sum(np.isfinite(f) for f in first.values())} of {len(first)} instances change"
        )
        replayed = [hi - lo for lo, hi in result.replayed.values()]
        sources = sources_changed(base, out)
        print(
            "output frames each instance replays: median "
            f"{statistics.median(replayed):g} (min {min(replayed)}, max {max(replayed)}), "
            f"{sum(replayed)} in all; frames whose source frames changed: median "
            f"{statistics.median(sources.values()):g} (min {min(sources.values())}, "
            f"max {max(sources.values())}), {sum(sources.values())} in all"
        )


def changed_from(before: Path, after: Path) -> dict[str, float]:
    """Per instance, the first time code whose points differ between two outputs (inf where
    none does)."""
    old, new = Usd.Stage.Open(str(before)), Usd.Stage.Open(str(after))
    first = {}
    for prim in Usd.PrimRange(new.GetPrimAtPath("/MotionGraph/Instances")):
        a = prim.GetAttribute("points")
        times = a.GetTimeSamples() if prim.GetTypeName() == "Mesh" else []
        if len(times) < 2:  # not an instance's mesh
            continue
        b = old.GetPrimAtPath(prim.GetPath()).GetAttribute("points")
        first[str(prim.GetPath())] = next(
            (t for t in times if np.asarray(a.Get(t)).tobytes() != np.asarray(b.Get(t)).tobytes()),
            float("inf"),
        )
    return first


def sources_changed(before: Path, after: Path) -> dict[str, int]:
    """Per instance, how many output frames play other source frames (any group) in the two
    outputs."""
    old, new = Usd.Stage.Open(str(before)), Usd.Stage.Open(str(after))
    counts = {}
    for prim in new.GetPrimAtPath("/MotionGraph/Instances").GetChildren():
        a = prim.GetAttribute("motionGraph:sourceFrames")
        b = old.GetPrimAtPath(prim.GetPath()).GetAttribute("motionGraph:sourceFrames")
        if not a or not b:
            continue
        counts[prim.GetName()] = sum(
            np.asarray(a.Get(t)).tobytes() != np.asarray(b.Get(t)).tobytes()
            for t in a.GetTimeSamples()
        )
    return counts


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--flags", type=int, default=100)
    parser.add_argument("--frames", type=int, default=480)
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--realclips", action="store_true", help="the dev_flags edit instead")
    parser.add_argument("--meadow", action="store_true", help="the sample meadow's edit instead")
    parser.add_argument("--blocks", type=int, default=0, help="PlaybackParams.block_frames")
    args = parser.parse_args()
    if args.realclips or args.meadow:
        real_case(args.rounds, "meadow" if args.meadow else "realclips", args.blocks)
        return
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        file = make_field(folder, args.flags, args.frames)
        original = hold_at(file, 1 + 0.75 * (args.frames - 1))
        edited = Gf.Vec3f(-original[2], original[1], original[0])  # a quarter turn
        out, fresh = folder / "out" / "field.usda", folder / "fresh" / "field.usda"
        names = ("incremental cold", "incremental warm", "fresh cold", "fresh warm")
        times: dict[str, list[float]] = {name: [] for name in names}
        results = {}
        cache = PlaybackCache()  # rigs and their projected poses, as --watch keeps them
        for _ in range(args.rounds):
            for kind in ("cold", "warm"):
                set_last_key(file, original)
                compose_stage(file=file, output=out, fresh=True, cache=cache)
                set_last_key(file, edited)
                if kind == "cold":
                    cache = PlaybackCache()
                name = f"incremental {kind}"
                seconds, results[name] = timed(file=file, output=out, cache=cache)
                times[name].append(seconds)
            cache = PlaybackCache()
            for kind in ("cold", "warm"):  # the second fresh compose finds the first's cache
                name = f"fresh {kind}"
                seconds, results[name] = timed(file=file, output=fresh, fresh=True, cache=cache)
                times[name].append(seconds)
        for name, result in results.items():
            phases = ", ".join(f"{k} {v:.2f} s" for k, v in result.seconds.items())
            print(
                f"{name}: median {statistics.median(times[name]):.2f} s of {len(times[name])} "
                f"({phases}; last round)"
            )
        print(f"  the edit: {results['incremental cold'].redone}")
        for kind in ("cold", "warm"):
            pairs = zip(times[f"incremental {kind}"], times[f"fresh {kind}"], strict=True)
            ratio = statistics.median(a / b for a, b in pairs)
            print(f"incremental / fresh, {kind}: {ratio:.2f} (median of per-round ratios)")


if __name__ == "__main__":
    main()
