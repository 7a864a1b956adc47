"""Time `motiongraph compose` alone and beside busy processes, as on a shared farm node or a
workstation that runs a DCC: the slowdown is what other work costs a compose.

    python benchmarks/bench_contention.py [STAGE] [--busy 1] [--rounds 3]

STAGE defaults to the meadow sample stage. Each round composes it afresh alone, then again
while `--busy` processes each spin one core; the compose is the `motiongraph` command, a
process of its own like a user's, and its environment is this one's (so OMP_WAIT_POLICY,
NUMBA_NUM_THREADS and the like can be compared). Medians over the rounds are printed, with
the slowdown: the time beside the busy processes over the time alone, round by round.
"""

from __future__ import annotations

import argparse
import multiprocessing
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
MOTIONGRAPH = Path(sys.executable).parent / "motiongraph"


def spin() -> None:
    while True:
        pass


def compose(stage: Path, output: Path) -> float:
    start = time.perf_counter()
    command = [str(MOTIONGRAPH), "compose", str(stage), "-o", str(output), "--fresh", "-q"]
    subprocess.run(command, check=True, stdout=subprocess.DEVNULL)
    return time.perf_counter() - start


def beside_busy(stage: Path, output: Path, busy: int) -> float:
    spinners = [multiprocessing.Process(target=spin, daemon=True) for _ in range(busy)]
    for process in spinners:
        process.start()
    try:
        return compose(stage, output)
    finally:
        for process in spinners:
            process.terminate()
            process.join()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument(
        "stage", nargs="?", type=Path, default=ROOT / "sample_stages/meadow/meadow.usda"
    )
    parser.add_argument("--busy", type=int, default=1, help="processes that each spin a core")
    parser.add_argument("--rounds", type=int, default=3)
    args = parser.parse_args()
    alone, beside = [], []
    with tempfile.TemporaryDirectory() as tmp:
        output = Path(tmp) / "out" / "composed.usda"
        compose(args.stage, output)  # compiles the kernels, if this machine has not yet
        for _ in range(args.rounds):
            alone.append(compose(args.stage, output))
            beside.append(beside_busy(args.stage, output, args.busy))
            print(f"alone {alone[-1]:.2f} s, beside {args.busy} busy: {beside[-1]:.2f} s")
    slowdown = statistics.median(b / a for a, b in zip(alone, beside, strict=True))
    print(
        f"{args.stage.name}: alone {statistics.median(alone):.2f} s, beside {args.busy} busy "
        f"process(es) {statistics.median(beside):.2f} s; slowdown {slowdown:.2f}x "
        f"(medians of {args.rounds})"
    )


if __name__ == "__main__":
    main()
