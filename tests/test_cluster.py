"""compose on a real Dask cluster: a `dask scheduler` and two `dask worker` processes on
127.0.0.1, started here and stopped (their whole process groups) when the module ends.

One stage of 150 small sheets (6 chunks) serves every test: composed through the cluster
it gives the values of a one-worker compose, also when a worker is killed mid-run, and
neighbours in different chunks do not play the same frames.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import distributed
import numpy as np
import pytest
from pxr import Usd, Vt
from stages import instance_prims, make_stage, points_of

from motiongraph.cli.main import main
from motiongraph.compose import cluster, phases
from motiongraph.compose.chunks import CHUNK_INSTANCES
from motiongraph.compose.compose_stage import compose_stage
from motiongraph.core import metrics
from motiongraph.core.errors import ClusterError, ParameterError
from motiongraph.synthesis.synthesize import plan_template

DASK = str(Path(sys.executable).with_name("dask"))
INSTANCES = 150
FRAMES = 100  # output frames (the scene prim's); the template has 90
SEED = 3


class Cluster:
    """A scheduler and its workers, each a process group of its own."""

    def __init__(self, folder: Path) -> None:
        self.folder = folder
        self.file = folder / "scheduler.json"
        self.processes: list[subprocess.Popen] = []
        self.workers: list[subprocess.Popen] = []
        # --port 0: the scheduler takes a free port and writes its address into the file.
        self._start("scheduler", "--host", "127.0.0.1", "--port", "0")
        while not self.file.exists():
            time.sleep(0.1)
        self.address = json.loads(self.file.read_text())["address"]

    def _start(self, *args: str) -> subprocess.Popen:
        log = open(self.folder / f"{args[0]}-{len(self.processes)}.log", "w")  # noqa: SIM115
        process = subprocess.Popen(
            [DASK, *args, "--scheduler-file", str(self.file), "--no-dashboard"],
            cwd=self.folder,
            stdout=log,
            stderr=subprocess.STDOUT,
            start_new_session=True,
        )
        log.close()
        self.processes.append(process)
        return process

    def add_worker(self) -> None:
        self.workers.append(self._start("worker", "--nthreads", "1"))
        with distributed.Client(self.address, timeout=30) as client:
            client.wait_for_workers(len(self.workers), timeout=60)

    def kill_worker(self) -> None:
        """SIGKILL one worker (nanny and worker), as a lost farm node."""
        process = self.workers.pop(0)
        os.killpg(process.pid, signal.SIGKILL)
        process.wait()

    def stop(self) -> None:
        for process in self.processes:
            if process.poll() is None:
                os.killpg(process.pid, signal.SIGKILL)
            process.wait()


@pytest.fixture(scope="module")
def dask_cluster(tmp_path_factory):
    started = Cluster(tmp_path_factory.mktemp("cluster"))
    try:
        started.add_worker()
        started.add_worker()
        yield started
    finally:
        started.stop()


@pytest.fixture(scope="module")
def sheets(tmp_path_factory):
    """(the stage of 150 sheets, its compose by one process)."""
    folder = tmp_path_factory.mktemp("sheets")
    file = make_stage(folder, frames=90)
    stage = Usd.Stage.Open(str(file))
    ground = stage.GetPrimAtPath("/World/Ground").GetAttribute("points")
    ground.Set(Vt.Vec3fArray([p * 4 for p in ground.Get()]))
    counts = stage.GetPrimAtPath("/World/Scatter").GetAttribute("motionGraph:counts")
    counts.Set(Vt.IntArray([INSTANCES]))
    stage.Save()
    one = folder / "one.usda"
    compose_stage(file, one, seed=SEED)
    return file, one


def assert_same_values(a: Path, b: Path) -> None:
    pa, pb = points_of(a, FRAMES), points_of(b, FRAMES)
    assert pa.keys() == pb.keys() and len(pa) == INSTANCES
    for name in pa:
        np.testing.assert_array_equal(pa[name], pb[name])
    chunks = sorted(Path(f"{a}.motiongraph").glob("run-*/chunk_*.usdc"))
    assert len(chunks) == INSTANCES // CHUNK_INSTANCES
    for chunk in chunks:  # the same bytes, under the same names
        other = Path(f"{b}.motiongraph") / chunk.parent.name / chunk.name
        assert chunk.read_bytes() == other.read_bytes()


def run_files(output: Path) -> list[str]:
    """Every file of the output's data folder, as paths below it."""
    folder = Path(f"{output}.motiongraph")
    return sorted(str(p.relative_to(folder)) for p in folder.rglob("*"))


@pytest.fixture(scope="module")
def on_cluster(dask_cluster, sheets, tmp_path_factory):
    """The stage composed through the cluster, and what compose said."""
    file, _ = sheets
    out = tmp_path_factory.mktemp("on_cluster") / "crowd.usda"
    said, results = [], []
    submit = cluster.NamedTasks.submit

    def recording(self, fn, /, *args):  # what each task returns to the client
        future = submit(self, fn, *args)
        future.add_done_callback(lambda done: results.append((fn.__name__, done.result())))
        return future

    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(cluster.NamedTasks, "submit", recording)
        compose_stage(file, out, seed=SEED, scheduler=dask_cluster.address, progress=said.append)
    return out, said, results


def test_a_cluster_compose_equals_one_worker(on_cluster, sheets, dask_cluster):
    """The same values and bytes as one process, and the client is sent no played points:
    each chunk task returns the size it wrote. (One template: it is planned here.)"""
    out, said, results = on_cluster
    assert_same_values(sheets[1], out)
    assert len(results) == INSTANCES // CHUNK_INSTANCES
    assert all(name == "write_task" and isinstance(size, int) for name, size in results)
    assert (
        said[0] == f"cluster {dask_cluster.address}: 2 workers see the input and the output folder"
    )
    assert f"chunks {INSTANCES // CHUNK_INSTANCES}/6" in said[-1]


def straddling_overlaps(out: Path) -> list[float]:
    """The neighbour overlap (metrics.overlap_share, half a second) of every instance and
    each of its 4 nearest that is written in another chunk."""
    stage = Usd.Stage.Open(str(out))
    prims = instance_prims(stage)  # in name order: the order of the chunks
    chunk = np.arange(len(prims)) // CHUNK_INSTANCES
    where = np.array([p.GetAttribute("xformOp:translate").Get(1) for p in prims], np.float64)
    frames = [
        np.array([p.GetAttribute("motionGraph:sourceFrames").Get(t) for t in range(1, FRAMES + 1)])
        for p in prims
    ]
    stretch = int(0.5 * stage.GetTimeCodesPerSecond())
    distances = np.linalg.norm(where[:, None] - where[None], axis=2)
    np.fill_diagonal(distances, np.inf)
    return [
        metrics.overlap_share(frames[n], frames[m], stretch)
        for n in range(len(prims))
        for m in np.argsort(distances[n])[:4]
        if chunk[n] != chunk[m]
    ]


def test_neighbours_in_different_chunks_play_different_frames(on_cluster, sheets, monkeypatch):
    """Planning takes all instances of a template in one task, so the global pass sees
    every neighbour pair; chunk tasks only play and write the plans. Pairs that straddle a
    chunk border play no frame together, where planning each chunk alone would."""
    out = on_cluster[0]
    shares = straddling_overlaps(out)
    assert len(shares) > 100 and max(shares) == 0.0

    def per_chunk(layer, template, members, settings, earlier, progress=None):
        order = sorted(range(len(members)), key=lambda n: members[n].name)
        plans = [None] * len(members)
        for start in range(0, len(order), CHUNK_INSTANCES):
            part = order[start : start + CHUNK_INSTANCES]
            planned = plan_template(layer, template, [members[n] for n in part], settings, None)
            for n, plan in zip(part, planned, strict=True):
                plans[n] = plan
        return plans

    monkeypatch.setattr(phases, "plan_template", per_chunk)
    split = sheets[1].with_name("split.usda")
    compose_stage(sheets[0], split, seed=SEED)
    assert np.mean(straddling_overlaps(split)) > 0.01


def test_a_killed_worker_changes_nothing(dask_cluster, sheets, tmp_path):
    """A worker killed once the first chunk is written: its tasks run again on the other,
    the result is whole, the same, and no temporary file of a lost write is left."""
    file, one = sheets
    out = tmp_path / "crowd.usda"

    def progress(message: str) -> None:
        if message.startswith("chunks 1/"):
            dask_cluster.kill_worker()

    try:
        compose_stage(file, out, seed=SEED, scheduler=dask_cluster.address, progress=progress)
    finally:
        dask_cluster.add_worker()  # two again for the tests after this one
    assert len(dask_cluster.workers) == 2
    assert_same_values(one, out)
    names = [name.split("/")[-1] for name in run_files(out)]
    assert all(name.startswith(("chunk_", "run-", "state.npz")) for name in names), names


def test_ctrl_c_cancels_and_keeps_the_previous_output(dask_cluster, sheets, tmp_path):
    """SIGINT while chunks are written: exit 130, one line, and the earlier output and its
    files stay as they were (no task writes after the run's folder is removed). Sent once
    planning is done, as the chunks' tasks start: the chunks themselves take a tenth of a
    second here, which a busy machine's scheduling can outlast."""
    file, one = sheets
    out = tmp_path / "crowd.usda"
    compose_stage(file, out, seed=SEED + 1, scheduler=dask_cluster.address)
    before, root = run_files(out), out.read_bytes()
    command = [
        str(Path(sys.executable).with_name("motiongraph")),
        "compose",
        str(file),
        "-o",
        str(out),
        "--seed",
        str(SEED),
        "--scheduler",
        dask_cluster.address,
    ]
    process = subprocess.Popen(command, stderr=subprocess.PIPE, text=True)
    said = []
    for line in process.stderr:
        said.append(line)
        if ": planned " in line:
            process.send_signal(signal.SIGINT)
            break
    rest = process.stderr.read().splitlines()
    assert process.wait() == 130
    # Progress lines already on their way may come first; the one line of its own is last.
    assert rest[-1:] == ["motiongraph: aborted"], rest
    assert all(line.startswith("chunks ") for line in rest[:-1]), rest
    assert run_files(out) == before and out.read_bytes() == root


def test_a_bad_scheduler_is_one_line(sheets, tmp_path, monkeypatch, capsys):
    file, _ = sheets
    out = str(tmp_path / "out.usda")
    with pytest.raises(ParameterError, match="tcp://HOST:PORT"):
        compose_stage(file, out, scheduler="127.0.0.1:8786")
    with pytest.raises(ParameterError, match="not both"):
        compose_stage(file, out, scheduler="tcp://127.0.0.1:8786", workers=2)
    monkeypatch.setattr(cluster, "CONNECT_SECONDS", 1)
    address = "tcp://127.0.0.1:9"  # the discard port: nothing listens
    assert main(["compose", str(file), "-o", out, "--scheduler", address]) == 1
    error = capsys.readouterr().err.strip()
    assert error.startswith(f"motiongraph: error: cannot reach a Dask scheduler at {address}")
    assert "\n" not in error
    assert not os.path.exists(out)


def test_without_the_extra_compose_says_what_to_install(sheets, tmp_path, monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "distributed", None)  # import distributed fails
    file, _ = sheets
    arguments = ["compose", str(file), "-o", str(tmp_path / "out.usda"), "--scheduler", "tcp://x:1"]
    assert main(arguments) == 1
    error = capsys.readouterr().err.strip()
    assert error.endswith("pip install 'motiongraph[distributed]'") and "\n" not in error


def test_a_worker_that_does_not_share_the_files_is_named(tmp_path):
    stage = tmp_path / "scene.usda"
    stage.write_text("#usda 1.0\n")
    probe = tmp_path / ".probe"
    probe.write_text("token")
    size = stage.stat().st_size
    version = cluster.__version__
    problem = cluster.storage_problem
    assert problem(str(stage), size, str(probe), "token", version) is None
    missing = str(tmp_path / "elsewhere.usda")
    assert problem(missing, size, str(probe), "token", version) == (
        f"cannot read the input {missing} (No such file or directory)"
    )
    assert "another input" in problem(str(stage), size + 1, str(probe), "token", version)
    assert "does not see the client's files" in problem(
        str(stage), size, str(probe), "other", version
    )
    assert "runs motiongraph" in problem(str(stage), size, str(probe), "token", "0.0.0")

    class Client:  # client.run's answer: one worker fine, one not
        def run(self, function, *args):
            return {"tcp://10.0.0.2:4000": None, "tcp://10.0.0.1:4000": "cannot read x"}

    with pytest.raises(ClusterError, match=r"^worker tcp://10\.0\.0\.1:4000: cannot read x$"):
        cluster.check_shared_storage(Client(), str(stage), str(tmp_path / "out.usda"))
    assert sorted(os.listdir(tmp_path)) == [".probe", "scene.usda"]  # its probe is gone


def test_a_worker_serving_two_runs_keeps_them_apart():
    """A worker's cache keys the shared data on the run's token: a task of one run never
    plays with another run's templates or rigs."""
    from motiongraph.compose.cache import Playback, PlaybackCache

    def playback(run: str) -> Playback:
        return Playback(run, {}, {}, {}, {}, np.zeros(1), "Y", 24.0)

    cache, first = PlaybackCache(), playback("run-a")
    assert cache.playback(first) is first
    assert cache.playback(playback("run-a")) is first  # the copy holding its poses
    other = playback("run-b")
    assert cache.playback(other) is other
    again = playback("run-a")
    assert cache.playback(again) is again
