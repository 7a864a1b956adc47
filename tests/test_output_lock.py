"""Two composes into one output at once do not interleave: the second refuses with one
line while the first runs, the result is the first run's and whole, and no lock file
stays behind; a lock file left by a killed run blocks nothing."""

from __future__ import annotations

import os
import subprocess
import sys
import time

from stages import make_stage, points_of

from motiongraph.cli import main
from motiongraph.compose.compose_stage import compose_stage
from motiongraph.compose.output_lock import lock_path, output_lock


def test_a_second_compose_into_the_same_output_refuses(tmp_path, capfd):
    file = make_stage(tmp_path, frames=90)
    out = tmp_path / "out.usda"
    lock = lock_path(out)
    first = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "motiongraph.cli",
            "compose",
            str(file),
            "-o",
            str(out),
            "-q",
            "--frames",
            "600",
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        deadline = time.monotonic() + 120
        while not os.path.exists(lock) and first.poll() is None:
            assert time.monotonic() < deadline, "the first compose never took the lock"
            time.sleep(0.02)
        assert first.poll() is None, first.communicate()
        capfd.readouterr()
        assert main(["compose", str(file), "-o", str(out), "-q"]) == 1
        _, err = capfd.readouterr()
        (line,) = err.splitlines()
        assert line == (
            f"motiongraph: error: {out}: another compose is writing it now (it holds {lock}); "
            "wait for it to finish, or choose another output"
        )
    finally:
        stdout, stderr = first.communicate(timeout=600)
    assert first.returncode == 0, stderr
    assert "x 600 frames" in stdout  # the result is the first run's
    assert not os.path.exists(lock)
    assert len(points_of(out, 600)) == 4


def test_a_lock_file_left_by_a_killed_run_blocks_nothing(tmp_path):
    file = make_stage(tmp_path, frames=90)
    out = tmp_path / "out.usda"
    with open(lock_path(out), "w") as stale:  # as kill -9 leaves it: no process holds it
        stale.write("")
    result = compose_stage(file, out)
    assert result.instances == 4
    assert not os.path.exists(lock_path(out))
    assert sorted(p.name for p in tmp_path.iterdir()) == [
        "out.usda",
        "out.usda.motiongraph",
        "scene.usda",
    ]


def test_the_lock_is_released_on_an_error_and_its_folder_removed(tmp_path):
    out = tmp_path / "new" / "out.usda"
    try:
        with output_lock(out):
            assert os.path.exists(lock_path(out))
            raise RuntimeError("stop")
    except RuntimeError:
        pass
    assert not (tmp_path / "new").exists()
    with output_lock(out):  # free again
        assert os.path.exists(lock_path(out))
