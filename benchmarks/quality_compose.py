"""Measure what `compose` makes against the real-motion issues' quality bars, in one table.

    python benchmarks/quality_compose.py [STAGE ...] [--seeds N ...] [--frames N] [--full]
        [--keep DIR | --outputs DIR]

Composes each STAGE (by default every sample stage and, where they are, the stages of
../shared/realclips) at each seed (by default the stage's own) into a temporary folder, runs
`motiongraph evaluate` on it (the library reads the result back from USD) and prints one
row per template and seed: its vertex groups, pop and crack (edge strain) frames, the
largest edge strain and its 99th percentile over the frames (the worst instance's), the share
of the gap between a loop from a random offset and the best frame-by-frame choice that the
method closes, self-repetition (moving vertex-frames in a replay of their own group's
earlier 2-second stretch) and whole-instance replays (every group at once), neighbour
overlap, transitions per minute per group, coverage of the clip, the longest run of output
frames on which a group plays one frame, the share of vertex-frames that show a source frame
as it is, and the same gap and self-repetition for the one-group motion graph on the same
placements. The last column names every bar a row misses. --keep DIR keeps the outputs in
DIR/<stage>_s<seed>/out.usda; --outputs DIR evaluates outputs kept there (by another version,
say) instead of composing. --full also prints evaluate's whole table per stage.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

from motiongraph.compose.compose_stage import compose_stage
from motiongraph.core import metrics
from motiongraph.measure.evaluate import evaluate, format_table

ROOT = Path(__file__).resolve().parent.parent
REAL = ROOT.parent / "shared" / "realclips"
BARS = {  # figure: (bar, "max" or "min")
    "pops": (0.0005, "max"),
    "cracks": (0.0, "max"),
    "strain": (0.10, "max"),
    "gap": (0.5, "min"),
    "repetition": (0.10, "max"),  # (the aim is 2%)
    "overlap": (0.02, "max"),
    "transitionsPerMinute": (40.0, "max"),
    "coverage": (0.30, "min"),
    "longestStill": (1, "max"),  # a walk that moves changes frame on every output frame
}


def default_stages() -> list[Path]:
    stages = sorted((ROOT / "sample_stages").glob("*/*.usda"))
    return stages + sorted(REAL.glob("dev_*.usda"))


def gap_closed(entry: dict, variant: str) -> float | None:
    """How much of the gap from the loop to the best frame-by-frame choice is closed."""
    loop, best = entry["loop"]["constraintError"], entry["bestConstraintError"]
    return metrics.gap_closed(loop, best, entry[variant]["constraintError"])


def rows_of(stage: Path, report: dict) -> list[dict]:
    rows = []
    for entry in report["templates"]:
        method, single = entry["method"], entry["oneGroup"]
        row = {
            "stage": stage.stem,
            "seed": report["seed"],
            "template": entry["path"].rsplit("/", 1)[-1],
            "groups": entry["vertexGroups"],
            "gap": gap_closed(entry, "method"),
            "gap1": gap_closed(entry, "oneGroup"),
            "repetition1": single["repetition"],
            **{key: method[key] for key in BARS if key in method},
            "strain99": method["strain99"],
            "wholeReplays": method["wholeReplays"],
            "asSource": method["asSource"],
        }
        row["misses"] = [
            key
            for key, (bar, side) in BARS.items()
            if row[key] is not None
            and (row[key] > bar + 1e-12 if side == "max" else row[key] < bar)
        ]
        rows.append(row)
    return rows


COLUMNS = (
    ("stage", "stage", "{}"),
    ("seed", "seed", "{}"),
    ("template", "template", "{}"),
    ("groups", "groups", "{}"),
    ("pops", "pops", "{:.2%}"),
    ("cracks", "cracks", "{:.2%}"),
    ("strain", "strain", "{:.1%}"),
    ("strain99", "strain p99", "{:.1%}"),
    ("gap", "gap closed", "{:.0%}"),
    ("gap1", "1-group gap", "{:.0%}"),
    ("repetition", "self-rep", "{:.1%}"),
    ("repetition1", "1-group self-rep", "{:.1%}"),
    ("wholeReplays", "whole-instance", "{:.1%}"),
    ("overlap", "overlap", "{:.2%}"),
    ("transitionsPerMinute", "trans/min", "{:.0f}"),
    ("coverage", "coverage", "{:.0%}"),
    ("longestStill", "still", "{}"),
    ("asSource", "as source", "{:.0%}"),
)


def format_rows(rows: list[dict]) -> str:
    head = "| " + " | ".join(title for _, title, _ in COLUMNS) + " | misses |"
    lines = [head, "|" + "---|" * (len(COLUMNS) + 1)]
    for row in rows:
        cells = ["-" if row[key] is None else form.format(row[key]) for key, _, form in COLUMNS]
        lines.append("| " + " | ".join(cells) + f" | {', '.join(row['misses']) or '-'} |")
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("stages", nargs="*", type=Path)
    parser.add_argument("--frames", type=int)
    parser.add_argument("--seeds", type=int, nargs="+", default=[None])
    parser.add_argument("--full", action="store_true", help="also print evaluate's tables")
    kept = parser.add_mutually_exclusive_group()
    kept.add_argument("--keep", type=Path, help="keep the outputs in this folder")
    kept.add_argument("--outputs", type=Path, help="evaluate the outputs kept in this folder")
    args = parser.parse_args()
    rows = []
    for stage in args.stages or default_stages():
        for seed in args.seeds:
            with tempfile.TemporaryDirectory() as tmp:
                folder = args.outputs or args.keep or Path(tmp)
                out = folder / f"{stage.stem}_s{'own' if seed is None else seed}" / "out.usda"
                start = time.perf_counter()
                if args.outputs is None:
                    compose_stage(stage, out, frames=args.frames, seed=seed)
                report = evaluate(out)
                print(f"{out}: evaluated in {time.perf_counter() - start:.1f} s", flush=True)
                if args.full:
                    print(format_table(report))
                rows += rows_of(stage, report)
    print()
    print(format_rows(rows))


if __name__ == "__main__":
    main()
