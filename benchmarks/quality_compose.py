"""Measure what `compose` makes against the compose issue's quality bars, per template.

    python benchmarks/quality_compose.py STAGE [--frames N] [--seed N]

Composes STAGE into a temporary folder and prints `motiongraph evaluate`'s table of it (the
library's motiongraph.evaluate reads the result back from USD): per template and overall,
pop and crack frames, constraint error (with how much of the gap between a loop from a
random offset and the best frame-by-frame choice the synthesis closes), transitions per
minute, coverage of the clip, neighbour overlap (the 4 nearest duplicates playing the same
frames for half a second or more) and self-repetition (an earlier 2-second stretch played
again), beside a loop from a random offset and a one-group motion graph on the same
placements.
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

from motiongraph.compose_stage import compose_stage
from motiongraph.evaluate import evaluate, format_table


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("stage")
    parser.add_argument("--frames", type=int)
    parser.add_argument("--seed", type=int)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "out.usda"
        compose_stage(args.stage, out, frames=args.frames, seed=args.seed)
        print(format_table(evaluate(out)))


if __name__ == "__main__":
    main()
