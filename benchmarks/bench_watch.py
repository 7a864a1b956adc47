"""Time `motiongraph compose --watch` answering one arrow key moved, as its watch line says.

    python benchmarks/bench_watch.py [--flags 100] [--frames 480] [--rounds 3]

The field is bench_compose's (the sample flag field enlarged to --flags flags). Its wind
arrow gets a key at 3/4 of the output holding the value it has there; then `compose --watch`
runs in a process of its own, as a TD would start it. Each round turns the arrow's last key
a quarter and back, saving the stage each time, and reads the line the watch prints for
each save: its seconds (from the change settling to the output written) and what the edit
redid. The median of those seconds is printed; issue 29's aim is under 2 s.
"""

from __future__ import annotations

import argparse
import queue
import re
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

from bench_compose import make_field
from bench_edit import hold_at, set_last_key
from pxr import Gf

SECONDS = re.compile(r"changed: (.*) \((\d+(?:\.\d+)?) s\)$")
TIMEOUT = 900.0  # the first compose of a large field, on a busy machine


def lines_of(stream, into: queue.Queue) -> None:
    for line in stream:
        into.put(line.rstrip("\n"))
    into.put(None)


def wait_for(lines: queue.Queue, pattern: re.Pattern | str) -> re.Match:
    """The first line (from either stream) that matches, echoed as it comes."""
    deadline = time.monotonic() + TIMEOUT
    while True:
        try:
            line = lines.get(timeout=max(1.0, deadline - time.monotonic()))
        except queue.Empty:
            sys.exit(f"no line from the watch matched {pattern!r} in {TIMEOUT:g} s")
        if line is None:
            sys.exit("the watch ended before its line came")
        print(f"  | {line}", flush=True)
        found = re.search(pattern, line)
        if found:
            return found


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--flags", type=int, default=100)
    parser.add_argument("--frames", type=int, default=480)
    parser.add_argument("--rounds", type=int, default=3)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        file = make_field(folder, args.flags, args.frames)
        original = hold_at(file, 1 + 0.75 * (args.frames - 1))
        turned = Gf.Vec3f(-original[2], original[1], original[0])
        command = ["motiongraph", "compose", str(file), "-o", str(folder / "out.usda"), "--watch"]
        watch = subprocess.Popen(
            command, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, bufsize=1
        )
        lines: queue.Queue = queue.Queue()
        threading.Thread(target=lines_of, args=(watch.stdout, lines), daemon=True).start()
        try:
            wait_for(lines, "^watching ")
            seconds = []
            for _ in range(args.rounds):
                for value in (turned, original):
                    set_last_key(file, value)
                    found = wait_for(lines, SECONDS)
                    if found.group(1).startswith("error"):
                        sys.exit(f"the watch run failed: {found.group(1)}")
                    seconds.append(float(found.group(2)))
        finally:
            watch.terminate()
            watch.wait(timeout=60)
    print(
        f"watch line seconds, one arrow key moved ({args.flags} flags x {args.frames} frames): "
        f"median {statistics.median(seconds):.1f} s of {len(seconds)} "
        f"(min {min(seconds):.1f}, max {max(seconds):.1f})"
    )


if __name__ == "__main__":
    main()
