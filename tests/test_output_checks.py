"""Options and the output path are checked before any work: a bad -o fails at once with
one line and exit status 1, before the stage is even opened."""

from __future__ import annotations

import os

import pytest
from stages import make_stage

from motiongraph.cli import main


@pytest.fixture
def no_work(monkeypatch):
    """Fail the test if compose or analyze starts reading the stage."""

    def refuse(*args, **kwargs):
        raise AssertionError("the stage was read before the output path was checked")

    monkeypatch.setattr("motiongraph.compose.phases.open_stage", refuse)
    monkeypatch.setattr("motiongraph.compose.analyze_stage.open_stage", refuse)


def error_line(capfd, argv: list[str]) -> str:
    capfd.readouterr()
    status = main(argv)
    out, err = capfd.readouterr()
    assert status == 1
    assert out == "" and "Traceback" not in err
    lines = err.splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("motiongraph: error: ")
    return lines[0]


@pytest.mark.parametrize("command", ["compose", "analyze"])
def test_an_output_that_is_not_a_usd_file_name(tmp_path, capfd, no_work, command):
    file = make_stage(tmp_path)
    line = error_line(capfd, [command, str(file), "-o", str(tmp_path / "out.txt")])
    assert line == (
        f"motiongraph: error: {tmp_path / 'out.txt'}: not a USD file name; valid extensions "
        "are .usd, .usda and .usdc"
    )
    assert not (tmp_path / "out.txt.motiongraph").exists()


@pytest.mark.parametrize("command", ["compose", "analyze"])
def test_a_usdz_output_is_refused_before_any_work(tmp_path, capfd, no_work, command):
    """USD reads .usdz packages but makes them only of finished files, not as a layer."""
    file = make_stage(tmp_path)
    line = error_line(capfd, [command, str(file), "-o", str(tmp_path / "out.usdz")])
    assert line.startswith(f"motiongraph: error: {tmp_path / 'out.usdz'}: a .usdz package ")
    assert "valid extensions are .usd, .usda and .usdc" in line
    assert not (tmp_path / "out.usdz").exists()
    assert not (tmp_path / "out.usdz.motiongraph").exists()


@pytest.mark.parametrize("command", ["compose", "analyze"])
def test_the_input_as_output(tmp_path, capfd, no_work, command):
    file = make_stage(tmp_path)
    before = file.read_bytes()
    line = error_line(capfd, [command, str(file), "-o", str(file)])
    assert line == (
        f"motiongraph: error: {file}: is the input stage; input files are never written, "
        "choose another output path"
    )
    assert file.read_bytes() == before
    assert not (tmp_path / f"{file.name}.motiongraph").exists()


def test_an_output_in_a_folder_that_cannot_be_made(tmp_path, capfd, no_work):
    file = make_stage(tmp_path)
    blocker = tmp_path / "plain_file"
    blocker.write_text("not a folder")
    output = blocker / "out" / "out.usda"
    line = error_line(capfd, ["compose", str(file), "-o", str(output)])
    assert line == f"motiongraph: error: {output}: cannot be made, {blocker} is not a folder"


def test_an_output_that_is_a_folder(tmp_path, no_work):
    """(The command line's -o refuses a folder itself, as a usage error.)"""
    from motiongraph.compose.compose_stage import compose_stage
    from motiongraph.core.errors import StageFileError

    file = make_stage(tmp_path)
    folder = tmp_path / "taken.usda"
    os.mkdir(folder)
    with pytest.raises(StageFileError, match="is a folder; name the file to write"):
        compose_stage(file, folder)


def test_a_bad_seed_is_refused_before_work(tmp_path, no_work):
    from motiongraph.compose.compose_stage import compose_stage
    from motiongraph.core.errors import ParameterError

    file = make_stage(tmp_path)
    with pytest.raises(ParameterError, match="'seed' parameter must be an int"):
        compose_stage(file, tmp_path / "out.usda", seed="7")
