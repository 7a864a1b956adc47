"""Ctrl-C at any moment of a compose with two workers, sent as a terminal sends it (SIGINT
to the whole foreground process group): exit status 130 and one line, from the main
process only; no process of the run left behind; the earlier output as it was.

The moments are seeded and spread over a whole compose, from the moment Python has set its
SIGINT handler (a Ctrl-C before that ends the process by the signal's default action,
silently, before any code of ours runs); a run the signal reaches only after it finished
ends as usual, with the same output."""

from __future__ import annotations

import hashlib
import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from pxr import Sdf, Usd, Vt
from stages import define_template, make_stage

from motiongraph.cli import main
from motiongraph.compose import compose_stage

TRIES = 5


def two_template_stage(folder: Path) -> Path:
    """The small test stage with a second template and 60 instances: both templates are
    planned in the workers, and the three chunks written there."""
    file = make_stage(folder, frames=90)
    stage = Usd.Stage.Open(str(file))
    define_template(stage, "/Templates/Other", frames=90, seed=1)
    ground = stage.GetPrimAtPath("/World/Ground").GetAttribute("points")
    ground.Set([(-30, 0, -30), (30, 0, -30), (30, 0, 30), (-30, 0, 30)])
    scatter = stage.GetPrimAtPath("/World/Scatter")
    templates = [Sdf.Path("/Templates/Sheet"), Sdf.Path("/Templates/Other")]
    scatter.GetRelationship("motionGraph:templates").SetTargets(templates)
    scatter.GetAttribute("motionGraph:counts").Set(Vt.IntArray([30, 30]))
    stage.GetRootLayer().Save()
    return file


def snapshot(folder: Path) -> dict[str, str]:
    return {
        str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(folder.rglob("*"))
        if p.is_file()
    }


def python_started(run: subprocess.Popen) -> None:
    """Once the run's Python has set its SIGINT handler (or the run has ended)."""
    while run.poll() is None:
        with open(f"/proc/{run.pid}/status") as status:
            caught = next(line for line in status if line.startswith("SigCgt:"))
        if int(caught.split()[1], 16) & 1 << (signal.SIGINT - 1):
            return
        time.sleep(0.001)


def group_left(pgid: int, wait: float = 30.0) -> str:
    """'' once no process of the group is left (a zombie too: init reaps the resource
    tracker, which outlives the run by a moment), else what ps shows of it."""
    deadline = time.monotonic() + wait
    while time.monotonic() < deadline:
        try:
            os.killpg(pgid, 0)
        except ProcessLookupError:
            return ""
        time.sleep(0.05)
    ps = ["ps", "-o", "pid,ppid,stat,args", "-g", str(pgid)]
    return subprocess.run(ps, capture_output=True, text=True).stdout


def test_ctrl_c_at_random_moments_leaves_the_output_and_no_process(tmp_path):
    out = tmp_path / "out" / "out.usda"
    file = two_template_stage(tmp_path)
    # Each run composes afresh the same way, so a run that lands writes the same bytes.
    args = ["compose", str(file), "-o", str(out), "-q", "--fresh", "--frames", "120"]
    args += ["--workers", "2"]
    # Both entries: the console script and python -m.
    entries = [
        [str(Path(sys.executable).with_name("motiongraph"))],
        [sys.executable, "-m", "motiongraph.cli"],
    ]
    started = time.monotonic()
    subprocess.run([*entries[0], *args], check=True, capture_output=True)
    length = time.monotonic() - started  # only to spread the moments over a run
    before = snapshot(out.parent)
    rng = random.Random(14)
    # From when Python is up: two while the commands, numpy and USD load, the others
    # anywhere in the run.
    delays = [rng.uniform(0.1, 0.4) for _ in range(2)]
    delays += [rng.uniform(0.4, length) for _ in range(TRIES - 2)]
    codes, groups = [], []
    for index, delay in enumerate(delays):
        run = subprocess.Popen(
            [*entries[index % 2], *args],
            start_new_session=True,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        python_started(run)
        time.sleep(delay)
        os.killpg(run.pid, signal.SIGINT)
        stdout, stderr = run.communicate(timeout=300)
        codes.append(run.returncode)
        groups.append(run.pid)
        assert "Traceback" not in stderr, stderr[-3000:]
        if run.returncode == 0:  # done before the signal came
            assert stderr == "" and stdout.startswith(f"wrote {out}")
        else:
            # Under `python -m`, CPython dies by SIGINT instead once a KeyboardInterrupt has
            # passed through code that exec() runs from a string (as dataclasses make methods),
            # caught or not: pymain_run_module's flag. A shell shows 130 either way.
            codes_ok = (130, -signal.SIGINT) if index % 2 else (130,)
            assert run.returncode in codes_ok, (run.returncode, stderr)
            assert (stdout, stderr) == ("", "motiongraph: aborted\n")
        assert snapshot(out.parent) == before, f"the output changed after a Ctrl-C at {delay:.2f} s"
    assert 130 in codes
    for delay, pgid in zip(delays, groups, strict=True):
        assert group_left(pgid) == "", f"left running after a Ctrl-C at {delay:.2f} s"


def interrupted_import(*args, **kwargs):
    """As a pybind11 module whose import a Ctrl-C interrupted fails."""
    try:
        raise KeyboardInterrupt
    except KeyboardInterrupt as error:
        raise ImportError("initialization failed") from error


def interrupted(*args, **kwargs):
    raise KeyboardInterrupt


@pytest.mark.parametrize("compose", [interrupted, interrupted_import])
def test_a_ctrl_c_or_an_error_it_caused_is_one_line(tmp_path, monkeypatch, capsys, compose):
    monkeypatch.setattr(compose_stage, "compose_stage", compose)
    assert main(["compose", str(tmp_path / "in.usda"), "-o", str(tmp_path / "out.usda")]) == 130
    assert capsys.readouterr() == ("", "motiongraph: aborted\n")
