"""`compose --watch`: each settled save recomposes incrementally; errors keep it watching."""

from pxr import Gf, Usd
from stages import make_stage

from motiongraph.cli.watch import watch
from motiongraph.compose.compose_stage import compose_stage
from motiongraph.usd.dependencies import watched_files


def test_watch_recomposes_after_each_save_and_survives_a_broken_stage(tmp_path):
    file = make_stage(tmp_path, frames=90)
    out = tmp_path / "out.usda"
    compose_stage(file, out)
    good = file.read_text()
    lines: list[str] = []

    def move_key():
        stage = Usd.Stage.Open(str(file))
        stage.GetPrimAtPath("/World/Wind").GetAttribute("motionGraph:force").Set(
            Gf.Vec3f(0.2, 0, 0.7), 80
        )
        stage.Save()

    # The user's session, one step per poll: save an edit, break the file, mend it.
    steps = iter(
        [
            move_key,
            lambda: file.write_text(good.replace("def ", "dfe ", 1)),
            lambda: file.write_text(good),
        ]
    )
    waiting = {"runs": 0}

    def stop() -> bool:
        if len(lines) == waiting["runs"]:
            step = next(steps, None)
            if step is None:
                return True
            step()
            waiting["runs"] += 1
        return False

    watch(str(file), lambda: compose_stage(file, out).redone, lines.append, stop, poll=0.05)
    assert len(lines) == 3
    assert "scene.usda changed: edited:" in lines[0] and "re-synthesized" in lines[0]
    assert "error:" in lines[1] and "scene.usda" in lines[1]
    assert "edited:" in lines[2]
    assert Usd.Stage.Open(str(out)).GetEndTimeCode() == 100


def test_the_watch_list_holds_every_layer_the_stage_uses(tmp_path):
    file = make_stage(tmp_path, frames=30)
    over = tmp_path / "shot.usda"
    layer = Usd.Stage.CreateNew(str(over))
    layer.GetRootLayer().subLayerPaths.append("./scene.usda")
    layer.GetRootLayer().Save()
    assert set(watched_files(str(over))) == {str(over), str(file)}
    assert watched_files(str(tmp_path / "missing.usda")) == [str(tmp_path / "missing.usda")]


def test_ctrl_c_ends_the_watch_cleanly(tmp_path, monkeypatch, capsys):
    import motiongraph.cli.watch
    from motiongraph.cli import main

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(motiongraph.cli.watch, "watch", interrupted)
    file = make_stage(tmp_path, frames=30)
    out = tmp_path / "out.usda"
    assert main(["compose", str(file), "-o", str(out), "--watch", "-q"]) == 0
    captured = capsys.readouterr()
    assert "composed afresh" in captured.out
    assert "Ctrl-C stops" in captured.err and "stopped watching" in captured.err


def test_a_save_made_while_a_run_works_starts_another_run(tmp_path):
    file = make_stage(tmp_path, frames=30)
    good = file.read_text()
    runs: list[str] = []

    def compose() -> str:
        runs.append("run")
        if len(runs) == 1:  # the user saves again while this run works
            file.write_text(good + "\n")
        return "done"

    lines: list[str] = []
    polls = iter(range(60))

    def stop() -> bool:
        poll = next(polls, None)
        if poll == 1:
            file.write_text(good + " ")  # the first save, once watching
        return poll is None

    watch(str(file), compose, lines.append, stop, poll=0.02)
    assert len(runs) == 2 and len(lines) == 2
