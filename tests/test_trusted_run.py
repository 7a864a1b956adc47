"""An earlier run is reused only when whole, and cleanup removes only compose's own runs.

A corrupt, truncated or foreign state.npz, or a chunk layer that fails to read, makes the
next compose compose afresh, say why in its summary, and give the points a fresh compose
gives; USD's own errors about a corrupt chunk do not reach the terminal.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from pxr import Sdf
from stages import make_stage, points_of

from motiongraph.cli import main
from motiongraph.compose.compose_stage import compose_stage

FOLDER = "out.usda.motiongraph"


@pytest.fixture
def composed(tmp_path):
    """A stage composed once into tmp_path/out.usda, and the points of that result."""
    file = make_stage(tmp_path, frames=90)
    out = tmp_path / "out.usda"
    compose_stage(file, out)
    return file, out, points_of(out, 90)


def run_folder(tmp_path):
    (folder,) = (tmp_path / FOLDER).glob("run-*")
    return folder


def recompose(capfd, file, out) -> str:
    """compose on the command line; its summary line (stderr must stay empty)."""
    capfd.readouterr()
    assert main(["compose", str(file), "-o", str(out), "-q"]) == 0
    stdout, stderr = capfd.readouterr()
    assert stderr == ""
    (line,) = stdout.splitlines()
    return line


def same_points(before, after) -> bool:
    return before.keys() == after.keys() and all(
        np.array_equal(before[k], after[k]) for k in before
    )


def truncate(path, keep=0.5):
    data = path.read_bytes()
    path.write_bytes(data[: int(len(data) * keep)])


def empty_layer(path):
    """A whole, readable crate file that is some other layer."""
    path.unlink()
    Sdf.Layer.CreateNew(str(path)).Save()


def foreign_npz(path):
    np.savez(path, weights=np.arange(4))


def old_version(path):
    with np.load(path) as data:
        arrays = {key: data[key] for key in data.files}
    header = json.loads(str(arrays.pop("header")))
    header["version"] = 1
    np.savez(path, header=np.array(json.dumps(header)), **arrays)


def chunk_outside(path):
    with np.load(path) as data:
        arrays = {key: data[key] for key in data.files}
    header = json.loads(str(arrays.pop("header")))
    header["chunks"] = ["../../scene.usda"]
    np.savez(path, header=np.array(json.dumps(header)), **arrays)


def costless_plans(path):
    with np.load(path) as data:
        arrays = {key: data[key] for key in data.files}
    header = json.loads(str(arrays.pop("header")))
    for record in header["records"].values():
        record["plans"][0]["transition_scale"] = -1.0
    np.savez(path, header=np.array(json.dumps(header)), **arrays)


@pytest.mark.parametrize(
    ("spoil", "why"),
    [
        (lambda p: p.write_bytes(b"not a state"), "state.npz is truncated or corrupt"),
        (truncate, "state.npz is truncated or corrupt"),
        (foreign_npz, "state.npz is not a motiongraph run state (no header)"),
        (old_version, "state.npz is of state version 1; this motiongraph reads"),
        (chunk_outside, "state.npz names chunk files compose does not write"),
        (costless_plans, "has plans of no transition cost"),
        (lambda p: p.unlink(), "state.npz is missing"),
    ],
    ids=["garbage", "truncated", "foreign", "old-version", "chunk-outside", "costless", "missing"],
)
def test_an_untrusted_state_composes_afresh_and_says_why(composed, tmp_path, capfd, spoil, why):
    file, out, before = composed
    spoil(run_folder(tmp_path) / "state.npz")
    line = recompose(capfd, file, out)
    assert "composed afresh (the earlier run is not reused: " in line and why in line
    assert same_points(before, points_of(out, 90))
    assert "4 kept" in recompose(capfd, file, out)  # the new run is trusted again


@pytest.mark.parametrize(
    ("spoil", "why"),
    [
        (truncate, "chunk_0000.usdc cannot be read as USD"),
        (lambda p: p.write_bytes(b""), "chunk_0000.usdc is missing or empty"),
        (empty_layer, "does not hold the instance Sheet_0000"),
    ],
    ids=["truncated", "empty", "other-layer"],
)
def test_a_chunk_that_fails_to_read_is_not_reused(composed, tmp_path, capfd, spoil, why):
    file, out, before = composed
    spoil(run_folder(tmp_path) / "chunk_0000.usdc")
    line = recompose(capfd, file, out)  # and no USD error on stderr
    assert "composed afresh (the earlier run is not reused: " in line and why in line
    assert same_points(before, points_of(out, 90))


def test_cleanup_removes_only_compose_runs(composed, tmp_path, capfd):
    file, out, before = composed
    data = tmp_path / FOLDER
    mine = data / "run-mine"  # named like a run, but holding a user's file
    mine.mkdir()
    (mine / "notes.txt").write_text("keep me")
    (data / "README").write_text("keep me too")
    crashed = data / "run-0123456789ab-1"  # what kill -9 leaves: a temporary chunk
    crashed.mkdir()
    (crashed / ".chunk_0000.usdc.0badf00d.usdc").write_bytes(b"partial")
    earlier = run_folder_names(data) - {"run-mine", crashed.name}
    assert "composed afresh (--fresh)" in _fresh(capfd, file, out)
    assert (mine / "notes.txt").read_text() == "keep me"
    assert (data / "README").read_text() == "keep me too"
    assert not crashed.exists()
    # The fresh run's bytes are the earlier run's: the earlier folder serves, untouched
    # (byte-identical reruns), and no other run folder of compose's is left.
    remaining = run_folder_names(data) - {"run-mine"}
    assert remaining == earlier and len(remaining) == 1
    assert same_points(before, points_of(out, 90))


def test_a_run_folder_holding_a_user_file_is_not_reused(composed, tmp_path, capfd):
    file, out, _ = composed
    (run_folder(tmp_path) / "notes.txt").write_text("mine")
    line = recompose(capfd, file, out)
    assert "holds files compose did not write" in line
    assert [p.name for p in (tmp_path / FOLDER).rglob("notes.txt")] == ["notes.txt"]


def run_folder_names(data) -> set[str]:
    return {p.name for p in data.iterdir() if p.is_dir()}


def _fresh(capfd, file, out) -> str:
    capfd.readouterr()
    assert main(["compose", str(file), "-o", str(out), "-q", "--fresh"]) == 0
    return capfd.readouterr().out
