"""A write that fails (a full disk, a quota, an I/O error) is one line naming the file and
the cause, exit 1, with none of USD's own error messages, no partial file, and the
previous output as it was.

The failure is real, made by the operating system: a subprocess limits the size of the
files it may write (RLIMIT_FSIZE, so a write past it fails with "File too large"), and,
where this machine lets the tests mount one, a tiny tmpfs fills up ("No space left on
device"). A chunk that does not read back whole after it was written (damaged here on
purpose) stops the run the same way.
"""

from __future__ import annotations

import hashlib
import os
import subprocess
import sys
import uuid
from pathlib import Path

import numpy as np
import pytest
from pxr import Usd
from stages import make_stage, points_of

from motiongraph.cli import main
from motiongraph.compose import chunks as compose_module
from motiongraph.compose.compose_stage import compose_stage
from motiongraph.usd import run_folder

LIMITED = """
import resource, signal, sys
signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # a write past the limit fails with EFBIG
resource.setrlimit(resource.RLIMIT_FSIZE, ({limit}, {limit}))
from motiongraph.cli import main
sys.exit(main(sys.argv[1:]))
"""


def snapshot(folder: Path) -> dict[str, str]:
    return {
        str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(folder.rglob("*"))
        if p.is_file()
    }


def compose_limited(args: list[str], limit: int, cwd: Path) -> subprocess.CompletedProcess:
    code = LIMITED.format(limit=limit)
    return subprocess.run(
        [sys.executable, "-c", code, *args], capture_output=True, text=True, cwd=cwd
    )


def assert_one_line(done: subprocess.CompletedProcess, *expected: str) -> None:
    assert done.returncode == 1, done.stderr
    assert done.stdout == ""
    lines = done.stderr.splitlines()
    assert len(lines) == 1, done.stderr[:2000]
    assert lines[0].startswith("motiongraph: error: ")
    assert "Traceback" not in done.stderr and "Error in" not in done.stderr
    for text in expected:
        assert text in lines[0]


def assert_whole(out: Path, before_points: dict) -> None:
    """The output opens and every instance has its points at every frame, as before."""
    after = points_of(out, 100)
    assert after.keys() == before_points.keys()
    assert all(np.array_equal(after[k], before_points[k]) for k in after)
    stage = Usd.Stage.Open(str(out))
    assert not stage.GetCompositionErrors()


@pytest.mark.parametrize("workers", ["1", "2"])
def test_a_chunk_that_cannot_be_written_keeps_the_previous_output(tmp_path, workers):
    file = make_stage(tmp_path, frames=90)
    out = tmp_path / "out.usda"
    compose_stage(file, out)
    before, points = snapshot(tmp_path), points_of(out, 100)
    # A longer output needs a chunk larger than the limit; the earlier files are smaller.
    args = ["compose", str(file), "-o", str(out), "-q", "--frames", "400", "--workers", workers]
    done = compose_limited(args, 150_000, tmp_path)
    assert_one_line(done, "chunk_0000.usdc: cannot be written (File too large)")
    assert snapshot(tmp_path) == before  # no partial or temporary file, nothing replaced
    assert_whole(out, points)


@pytest.fixture
def tiny_disk(tmp_path):
    """A 1 MB tmpfs at tmp_path/disk, when this machine lets the tests mount one."""
    disk = tmp_path / f"disk-{uuid.uuid4().hex[:6]}"
    disk.mkdir()
    mounted = subprocess.run(
        ["mount", "-t", "tmpfs", "-o", "size=1m", "tmpfs", str(disk)], capture_output=True
    )
    if mounted.returncode != 0:
        pytest.skip("cannot mount a tmpfs here (needs root and mount permission)")
    try:
        yield disk
    finally:
        subprocess.run(["umount", str(disk)], check=True)


def test_a_full_disk_is_one_line_and_keeps_the_previous_output(tmp_path, tiny_disk):
    file = make_stage(tmp_path, frames=90)
    out = tiny_disk / "out.usda"
    compose_stage(file, out)  # about 150 kB: fits
    before, points = snapshot(tiny_disk), points_of(out, 100)
    # Run files of about 1.6 MB: they do not fit.
    args = ["compose", str(file), "-o", str(out), "-q", "--frames", "4000"]
    done = subprocess.run(
        [sys.executable, "-m", "motiongraph.cli", *args], capture_output=True, text=True
    )
    assert_one_line(done, "cannot be written (No space left on device)", str(tiny_disk))
    assert snapshot(tiny_disk) == before
    assert_whole(out, points)


def test_a_full_disk_while_writing_the_state_keeps_the_previous_output(tmp_path, tiny_disk):
    """The disk fills after the chunk, while state.npz is written."""
    file = make_stage(tmp_path, frames=90)
    out = tiny_disk / "out.usda"
    compose_stage(file, out)
    run = next((tiny_disk / "out.usda.motiongraph").glob("run-*"))
    chunk, state = (os.path.getsize(run / name) for name in ("chunk_0000.usdc", "state.npz"))
    before, points = snapshot(tiny_disk), points_of(out, 100)
    free = os.statvfs(tiny_disk).f_bavail * os.statvfs(tiny_disk).f_frsize
    (tiny_disk / "filler").write_bytes(b"\0" * (free - chunk - state // 2))
    before["filler"] = snapshot(tiny_disk)["filler"]
    args = ["compose", str(file), "-o", str(out), "-q", "--fresh", "--seed", "3"]
    done = subprocess.run(
        [sys.executable, "-m", "motiongraph.cli", *args], capture_output=True, text=True
    )
    assert_one_line(done, "state.npz: cannot be written (No space left on device)")
    assert snapshot(tiny_disk) == before
    assert_whole(out, points)


@pytest.mark.parametrize("damage", ["truncated", "empty-link"])
def test_a_chunk_that_does_not_read_back_keeps_the_previous_output(
    tmp_path, monkeypatch, capfd, damage
):
    """A chunk written (or linked from the earlier run) is read back before the root is
    swapped in; one that is not whole stops the run with one line."""
    file = make_stage(tmp_path, frames=90)
    out = tmp_path / "out.usda"
    compose_stage(file, out)
    before, points = snapshot(tmp_path), points_of(out, 100)
    if damage == "truncated":
        real = compose_module.write_chunk

        def damaged(path, *args, **kwargs):
            size = real(path, *args, **kwargs)
            Path(path).write_bytes(Path(path).read_bytes()[: size // 2])
            return size

        monkeypatch.setattr(compose_module, "write_chunk", damaged)
        args, expected = ["--fresh", "--seed", "3"], "cannot be read as USD after it was written"
    else:  # an unchanged stage: the edit links its one chunk from the earlier run

        def damaged(source, target):
            Path(target).write_bytes(b"")
            return 0

        monkeypatch.setattr(compose_module, "link_file", damaged)
        args, expected = [], "missing or empty after it was written"
    capfd.readouterr()
    assert main(["compose", str(file), "-o", str(out), "-q", *args]) == 1
    _, err = capfd.readouterr()
    (line,) = err.splitlines()
    assert line.startswith("motiongraph: error: ") and "chunk_0000.usdc: " in line
    assert expected in line and line.endswith("the previous output is kept")
    assert snapshot(tmp_path) == before
    assert_whole(out, points)


def test_an_old_run_folder_that_cannot_be_removed_is_one_warning(tmp_path, monkeypatch, capfd):
    """The new output lands; the old run's folder stays, said in one line (not as Python
    shows a warning), and the next run removes it."""
    file = make_stage(tmp_path, frames=90)
    out = tmp_path / "out.usda"
    compose_stage(file, out)
    old = {p for p in (tmp_path / "out.usda.motiongraph").iterdir() if p.is_dir()}

    def refuse(folder, *args, **kwargs):
        raise PermissionError(1, "Operation not permitted", folder)

    monkeypatch.setattr(run_folder.shutil, "rmtree", refuse)
    capfd.readouterr()
    assert main(["compose", str(file), "-o", str(out), "-q", "--fresh", "--seed", "3"]) == 0
    err = capfd.readouterr().err.splitlines()
    assert len(err) >= 1 and all(line.startswith("motiongraph: warning: ") for line in err), err
    assert "could not be removed (Operation not permitted)" in err[0]
    assert old <= {p for p in (tmp_path / "out.usda.motiongraph").iterdir()}
    monkeypatch.undo()
    assert main(["compose", str(file), "-o", str(out), "-q", "--fresh", "--seed", "5"]) == 0
    assert not old & {p for p in (tmp_path / "out.usda.motiongraph").iterdir()}
