"""`motiongraph edit` without a browser: the pen's geometry, undo and redo of the edit layer,
and a session's checked edits and recomposes."""

from __future__ import annotations

import socket
import sys

import numpy as np
import pytest
from pxr import Sdf, Usd
from stages import make_stage

from motiongraph.compose.compose_stage import compose_stage
from motiongraph.edit import pen
from motiongraph.edit.history import LayerHistory
from motiongraph.edit.session import EditSession
from motiongraph.usd.arrow_keys import add_arrow
from motiongraph.usd.view_data import read_output_view

UP = np.array([0.0, 1.0, 0.0])


def test_a_drag_meets_the_ground_along_the_camera_ray():
    camera = np.array([0.0, 10.0, 10.0])
    hit = pen.on_plane(camera, np.array([0.0, 5.0, 5.0]), 0.0, UP)
    np.testing.assert_allclose(hit, [0.0, 0.0, 0.0], atol=1e-12)
    assert pen.on_plane(camera, camera + [1.0, 0.0, 0.0], 0.0, UP) is None  # parallel
    assert pen.on_plane(camera, camera + [0.0, 1.0, 0.0], 0.0, UP) is None  # behind


def test_a_drag_draws_a_horizontal_force_of_at_most_strength_one():
    force = pen.drawn_force([0, 0, 0], [1.0, 3.0, 0.0], 2.0, UP)
    np.testing.assert_allclose(force, [0.5, 0.0, 0.0])
    long = pen.drawn_force([0, 0, 0], [0.0, 0.0, 10.0], 2.0, UP)
    np.testing.assert_allclose(long, [0.0, 0.0, 1.0])


def test_a_ring_lies_at_its_radius_about_the_arrow():
    ring = pen.ring_segments(np.array([1.0, 2.0, 3.0]), 4.0, UP)
    offsets = ring.reshape(-1, 3) - [1.0, 2.0, 3.0]
    np.testing.assert_allclose(np.linalg.norm(offsets, axis=1), 4.0)
    np.testing.assert_allclose(offsets[:, 1], 0.0, atol=1e-12)


def test_undo_and_redo_restore_the_layer_byte_for_byte(tmp_path):
    file = tmp_path / "edits.usda"
    history = LayerHistory(file)
    states = [b"#usda 1.0\n", b"#usda 1.0\n(doc = 'one')\n", b"#usda 1.0\n(doc = 'two')\n"]
    file.write_bytes(states[0])
    for n, state in enumerate(states[1:], 1):
        before = history.state()
        file.write_bytes(state)
        history.done(before, f"edit {n}")
    assert history.undo() == "edit 2" and file.read_bytes() == states[1]
    assert history.undo() == "edit 1" and file.read_bytes() == states[0]
    assert not history.can_undo
    assert history.redo() == "edit 1" and file.read_bytes() == states[1]
    before = history.state()
    file.write_bytes(b"#usda 1.0\n(doc = 'three')\n")
    history.done(before, "edit 3")
    assert not history.can_redo  # a new edit ends the redo list


@pytest.fixture
def session(tmp_path):
    stage = make_stage(tmp_path, frames=40)
    original = stage.read_bytes()
    session = EditSession(stage, tmp_path / "edits.usda", tmp_path / "out.usda")
    session.start()
    assert session.wait_idle(240), session.status
    yield session
    session.close()
    assert stage.read_bytes() == original  # STAGE is never written


_stages = []  # the stages whose prims a test holds


def _arrow(layer, path):
    _stages.append(Usd.Stage.Open(str(layer)))
    return _stages[-1].GetPrimAtPath(path)


def test_a_pen_arrow_is_keyed_in_the_layer_recomposed_and_undone(session):
    assert session.view is not None and len(session.view.instances) == 4
    first = session.view
    x, _, z = np.round(first.instances[0].points[0].mean(axis=0), 1)  # on the ground by one
    said = session.new_arrow([x, 0.0, z], [0.0, 0.0, 0.9], 20.0, 5.0)
    assert "/Arrows/Pen1 added" in said
    arrow = _arrow(session.layer, "/Arrows/Pen1")
    assert arrow.GetTypeName() == "MotionGraphForceArrow"
    assert arrow.GetAttribute("motionGraph:force").GetTimeSamples() == [20.0]
    np.testing.assert_allclose(arrow.GetAttribute("xformOp:translate").Get(20), (x, 0, z))
    assert arrow.GetAttribute("motionGraph:radius").Get() == 5.0
    assert [a.path for a in session.guides.arrows] == ["/World/Wind", "/Arrows/Pen1"]
    assert session.wait_idle(240), session.status
    assert "edited" in session.status, session.status
    assert session.view is not first
    moved = [
        not np.array_equal(a.points, b.points)
        for a, b in zip(first.instances, session.view.instances, strict=True)
    ]
    assert moved[0]  # the crowd answers the new wind where it blows
    whole = read_output_view(session.output)  # the view keeps what the edit did not replay
    for kept, read in zip(session.view.instances, whole.instances, strict=True):
        assert kept.name == read.name and np.array_equal(kept.points, read.points)

    session.key_force("/Arrows/Pen1", [0.3, 0.0, 0.0], 30.0)
    keys = _arrow(session.layer, "/Arrows/Pen1").GetAttribute("motionGraph:force")
    assert keys.GetTimeSamples() == [20.0, 30.0]
    assert session.undo().startswith("undid: /Arrows/Pen1")
    keys = _arrow(session.layer, "/Arrows/Pen1").GetAttribute("motionGraph:force")
    assert keys.GetTimeSamples() == [20.0]
    session.undo()
    assert not _arrow(session.layer, "/Arrows/Pen1")
    assert session.undo() == "nothing to undo"
    session.redo()
    assert _arrow(session.layer, "/Arrows/Pen1")
    assert session.wait_idle(240), session.status


def test_a_refused_edit_is_one_line_and_changes_nothing(session):
    before = session.history.state()
    said = session.key_force("/World/Nothing", [0.1, 0.0, 0.0], 10.0)
    assert said.startswith("error: /World/Nothing: no such prim") and "\n" not in said
    assert session.history.state() == before and not session.history.can_undo
    said = session.delete_key("/World/Wind", 7.0)
    assert said.startswith("error: /World/Wind: has no key at time 7")


def test_a_drawn_path_is_a_route_that_a_dynamic_template_walks(sample_stage, tmp_path):
    session = EditSession(
        sample_stage("bird"), tmp_path / "edits.usda", tmp_path / "out.usda", frames=48
    )
    assert session.info.walkers == ("/Templates/Bird",)
    points = [[0.0, 3.0, 0.0], [4.0, 3.0, 1.0], [8.0, 3.0, 0.0]]
    said = session.new_path(points, "/Templates/Bird", 1.0)
    assert said.startswith("/World/Paths/Pen1 added: a route of 3 points"), said
    assert len(session.guides.routes) == 2
    np.testing.assert_allclose(session.guides.routes[1], points)
    result = compose_stage(session.layer, session.output, frames=48)
    assert result.instances == 6  # the sample's five birds and the new path's one
    said = session.new_path(points[:1], "/Templates/Bird", 1.0)
    assert said.startswith("error: /World/Paths/Pen2: a route needs at least 2 points")


def test_an_edits_first_answer_is_its_replayed_walks_where_the_output_puts_them(tmp_path):
    stage = make_stage(tmp_path, frames=40)
    out = tmp_path / "out.usda"
    compose_stage(stage, out)
    before = read_output_view(out)
    layer = tmp_path / "edits.usda"
    centre = before.instances[0].points[0].mean(axis=0)
    add_arrow(
        stage,
        "/World/Gust",
        layer,
        time=30.0,
        position=tuple(map(float, centre)),
        force=(0.0, 0.0, -0.9),
        radius=6.0,
    )
    answers = []
    result = compose_stage(layer, out, first_answer=answers.append)
    assert len(answers) == 1 and set(answers[0]) == set(result.replayed) != set()
    after = {mesh.name: mesh for mesh in read_output_view(out).instances}
    for name, (first, rough) in answers[0].items():
        lo, hi = result.replayed[name]
        assert first == lo and rough.shape == (hi - lo, *after[name].points.shape[1:])
        played = after[name].points[lo:hi]
        size = np.ptp(played.reshape(-1, 3), axis=0).max()
        # The same walks: only crossfades and seam correction tell them apart.
        assert np.median(np.linalg.norm(rough - played, axis=2)) < 0.05 * size


@pytest.mark.parametrize(
    "problem, expected",
    [
        ("missing", "missing.usda: no such file"),
        ("foreign layer", "does not sublayer"),
        ("no viser", "motiongraph edit needs viser, which is not installed: pip install"),
    ],
)
def test_the_editor_refuses_bad_input_in_one_line(tmp_path, capfd, monkeypatch, problem, expected):
    from motiongraph.cli import main

    stage = make_stage(tmp_path, frames=40)
    args = ["edit", str(stage), "--no-browser", "--layer", str(tmp_path / "edits.usda")]
    if problem == "missing":
        args[1] = str(tmp_path / "missing.usda")
    elif problem == "foreign layer":
        Sdf.Layer.CreateNew(str(tmp_path / "edits.usda")).Save()
    else:
        monkeypatch.setitem(sys.modules, "viser", None)  # import viser raises ImportError
    assert main(args) == 1
    err = capfd.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("motiongraph: error: ") and expected in err[0]
    assert not (tmp_path / "edits.usda.motiongraph").exists()


def test_the_viewport_stands_z_up_stages_up(tmp_path):
    viser = pytest.importorskip("viser")
    from motiongraph.edit.viewport import Viewport

    stage = make_stage(tmp_path, up_axis="Z", frames=40)
    session = EditSession(stage, tmp_path / "edits.usda", tmp_path / "out.usda")
    server = viser.ViserServer(port=_free_port(), verbose=False)
    try:
        viewport = Viewport(session, server)
        assert tuple(server.initial_camera.up) == (0.0, 0.0, 1.0)
        assert viewport._surface_height == 0.0  # the pen's drags land on the ground plane
        compose_stage(session.layer, session.output)
        session.view = read_output_view(session.output)
        viewport.refresh()  # plays its first frame
        shown = viewport._instances[session.view.instances[0].name].vertices
        np.testing.assert_array_equal(shown, session.view.instances[0].points[0])
    finally:
        server.stop()


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_a_first_compose_that_fails_is_the_pages_status(tmp_path):
    viser = pytest.importorskip("viser")
    from motiongraph.edit.viewport import Viewport

    stage = make_stage(tmp_path, frames=40)
    (tmp_path / "out.usda").write_text("#usda 1.0\n")  # not an output of compose: refused
    session = EditSession(stage, tmp_path / "edits.usda", tmp_path / "out.usda")
    server = viser.ViserServer(port=_free_port(), verbose=False)
    try:
        viewport = Viewport(session, server)
        session.start()
        assert session.wait_idle(120)
        viewport.refresh()
        assert "error: " in viewport.status.content
        assert "out.usda: exists" in viewport.status.content
    finally:
        server.stop()
        session.close()
