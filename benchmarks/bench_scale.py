"""Time `compose` of many flags on a local two-worker Dask cluster beside `--workers 2`, with
the peak memory of the client and of each worker.

    python benchmarks/bench_scale.py [--flags 400 1600 6400] [--frames 480]
        [--modes one workers cluster]

For each count it builds the flag field of bench_compose.py and runs the `motiongraph
compose` command (a process of its own, like a user's) once per mode:

- one: `--workers 1`, everything in the command's own process;
- workers: `--workers 2`, a pool of two spawned processes;
- cluster: `--scheduler tcp://...` on a `dask scheduler` and two `dask worker --nthreads 1`
  processes started for the run (not timed: a farm's cluster is up before a compose).

Peak memory is each process's VmHWM (Linux), sampled until it exits. Every output goes
before the next run (6400 flags x 480 frames is about 12 GB). After the counts, each
mode's time and largest peak are given against its first count's.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import distributed
import psutil  # a dependency of distributed
from bench_compose import make_field

BIN = Path(sys.executable).parent
MODES = {
    "one": "--workers 1",
    "workers": "--workers 2",
    "cluster": "dask scheduler + 2 workers",
}


class Peaks(threading.Thread):
    """The peak resident memory (MB) of some processes and their descendants, by pid."""

    def __init__(self, roots: list[int]) -> None:
        super().__init__(daemon=True)
        self.roots, self.peaks, self.names = roots, {}, {}
        self.done = threading.Event()

    def run(self) -> None:
        while not self.done.is_set():
            for root in self.roots:
                self._sample(root)
            time.sleep(0.2)

    def _sample(self, root: int) -> None:
        try:
            tree = [psutil.Process(root)]
            tree += tree[0].children(recursive=True)
        except psutil.NoSuchProcess:
            return
        for process in tree:
            try:
                status = Path(f"/proc/{process.pid}/status").read_text()
                line = next(x for x in status.splitlines() if x.startswith("VmHWM:"))
                self.names.setdefault(process.pid, " ".join(process.cmdline()))
            except (OSError, StopIteration, psutil.Error):
                continue
            peak = int(line.split()[1]) / 1024
            self.peaks[process.pid] = max(peak, self.peaks.get(process.pid, 0.0))

    def workers(self) -> list[float]:
        """Peaks of the processes that ran tasks: spawned children (pool workers, Dask
        workers under their nannies), not resource trackers or nannies."""
        return sorted(
            peak
            for pid, peak in self.peaks.items()
            if "spawn_main" in self.names.get(pid, "") and pid not in self.roots
        )


def compose(field: Path, out: Path, options: list[str], others: list[int]) -> dict:
    """Run the compose command; its wall time and the peaks of it and of `others`."""
    command = [str(BIN / "motiongraph"), "compose", str(field), "-o", str(out), "-q", *options]
    start = time.perf_counter()
    process = subprocess.Popen(command, stdout=subprocess.PIPE, text=True)
    peaks = Peaks([process.pid, *others])
    peaks.start()
    summary = process.communicate()[0].strip()
    seconds = time.perf_counter() - start
    peaks.done.set()
    peaks.join()
    if process.returncode:
        raise SystemExit(f"compose failed ({process.returncode}): {' '.join(command)}")
    return {
        "seconds": seconds,
        "client": peaks.peaks.get(process.pid, 0.0),
        "workers": peaks.workers(),
        "summary": summary,
    }


def start_cluster(folder: Path) -> tuple[str, list[subprocess.Popen]]:
    """A `dask scheduler` on a free port of 127.0.0.1 and two one-thread `dask worker`s."""
    file = folder / "scheduler.json"
    common = ["--scheduler-file", str(file), "--no-dashboard"]
    quiet = {"stdout": subprocess.DEVNULL, "stderr": subprocess.DEVNULL}
    scheduler = subprocess.Popen(
        [str(BIN / "dask"), "scheduler", "--host", "127.0.0.1", "--port", "0", *common],
        start_new_session=True,
        **quiet,
    )
    while not file.exists():
        time.sleep(0.1)
    processes = [scheduler]
    for _ in range(2):
        processes.append(
            subprocess.Popen(
                [str(BIN / "dask"), "worker", "--nthreads", "1", *common],
                start_new_session=True,
                **quiet,
            )
        )
    address = json.loads(file.read_text())["address"]
    with distributed.Client(address, timeout=30) as client:
        client.wait_for_workers(2, timeout=120)
    return address, processes


def stop(processes: list[subprocess.Popen]) -> None:
    for process in processes:
        if process.poll() is None:
            os.killpg(process.pid, signal.SIGTERM)
        process.wait()


def run_mode(mode: str, field: Path, out: Path, folder: Path) -> dict:
    if mode != "cluster":
        return compose(field, out, MODES[mode].split(), [])
    address, processes = start_cluster(folder)
    try:
        return compose(field, out, ["--scheduler", address], [p.pid for p in processes[1:]])
    finally:
        stop(processes)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--flags", type=int, nargs="+", default=[400, 1600, 6400])
    parser.add_argument("--frames", type=int, default=480)
    parser.add_argument("--modes", nargs="+", default=["workers", "cluster"], choices=MODES)
    args = parser.parse_args()
    runs: dict[str, list[tuple[int, float, float]]] = {}  # mode: (flags, seconds, peak MB)
    for flags in args.flags:
        with tempfile.TemporaryDirectory() as tmp:
            folder = Path(tmp)
            field = make_field(folder, flags, args.frames)
            times = {}
            for mode in args.modes:
                out = folder / mode / "field.usda"
                figures = run_mode(mode, field, out, folder)
                shutil.rmtree(out.parent)
                times[mode] = figures["seconds"]
                peak = max([figures["client"], *figures["workers"]])
                runs.setdefault(mode, []).append((flags, figures["seconds"], peak))
                workers = ", ".join(f"{peak:.0f}" for peak in figures["workers"])
                print(
                    f"{flags} flags x {args.frames} frames, {MODES[mode]}: "
                    f"{figures['seconds']:.1f} s; peak MB: client {figures['client']:.0f}, "
                    f"workers {workers}",
                    flush=True,
                )
                print(f"  {figures['summary']}", flush=True)
            for mode in sorted(set(times) - {"workers"}):
                if "workers" in times:
                    ratio = times[mode] / times["workers"]
                    print(f"  {MODES[mode]} / --workers 2: {ratio:.2f}x", flush=True)
    for mode, rows in runs.items():
        flags, seconds, peak = rows[0]
        for more, later, high in rows[1:]:
            print(
                f"{MODES[mode]}: {more} flags against {flags}: {later / seconds:.2f}x the time, "
                f"{high / peak:.2f}x the largest peak ({high:.0f} MB against {peak:.0f} MB)"
            )


if __name__ == "__main__":
    main()
