"""A stage that breaks the contract gets one line on stderr, exit status 1, no traceback.

Each test builds a good stage with tests/stages.py, breaks one thing with the pxr API and
checks that the message names the prim or attribute and says what would be valid.
"""

from __future__ import annotations

import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
from pxr import Gf, Sdf, Usd, UsdGeom, Vt
from stages import define_template, make_stage

from motiongraph.cli import main
from motiongraph.compose.analyze_stage import analyze_stage
from motiongraph.core.errors import ContractError
from motiongraph.usd.read import read_stage

SHEET = "/Templates/Sheet"
WALKER = "/Templates/Walker"


# ---------------------------------------------------------------------------- helpers


def add_path(stage: Usd.Stage) -> Usd.Prim:
    """A dynamic template walking a BasisCurves route: /World/Path."""
    walker = define_template(stage, WALKER, seed=1).GetPrim()
    walker.GetAttribute("motionGraph:motionType").Set("dynamic")
    route = UsdGeom.BasisCurves.Define(stage, "/World/Route")
    route.CreateTypeAttr(UsdGeom.Tokens.linear)
    route.CreatePointsAttr([(-5, 0, 0), (0, 0, 5), (5, 0, 0)])
    route.CreateCurveVertexCountsAttr([3])
    path = stage.DefinePrim("/World/Path", "MotionGraphPath")
    path.GetRelationship("motionGraph:curve").SetTargets([Sdf.Path("/World/Route")])
    path.GetRelationship("motionGraph:template").SetTargets([Sdf.Path(WALKER)])
    return path


def broken(
    folder: Path, edit: Callable[[Usd.Stage], None], with_path: bool = False, **kwargs
) -> Path:
    """make_stage(folder, **kwargs), optionally with a path, then `edit` it and save."""
    file = make_stage(folder, **kwargs)
    stage = Usd.Stage.Open(str(file))
    if with_path:
        add_path(stage)
    edit(stage)
    stage.GetRootLayer().Save()
    return file


def attr(stage: Usd.Stage, prim: str, name: str) -> Usd.Attribute:
    return stage.GetPrimAtPath(prim).GetAttribute(name)


def rel(stage: Usd.Stage, prim: str, name: str) -> Usd.Relationship:
    return stage.GetPrimAtPath(prim).GetRelationship(name)


def inspect_error(file: Path, capfd: pytest.CaptureFixture[str]) -> str:
    """Run `motiongraph inspect FILE` in-process; return its one error line.

    capfd (not capsys) so that USD's own C++ diagnostics, written straight to file
    descriptor 2, would show up too.
    """
    capfd.readouterr()  # drop whatever building the stage printed
    status = main(["inspect", str(file)])
    out, err = capfd.readouterr()
    assert status == 1
    assert "Traceback" not in out + err
    assert out == ""
    lines = err.splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("motiongraph: error: ")
    return lines[0]


def sheet_points(stage: Usd.Stage) -> Usd.Attribute:
    return attr(stage, SHEET, "points")


# ---------------------------------------------------------------------------- baseline


def test_the_unbroken_stages_are_valid(tmp_path):
    data = read_stage(broken(tmp_path, lambda stage: None, with_path=True))
    assert set(data.templates) == {SHEET, WALKER}
    assert len(data.paths) == 1 and len(data.scatters) == 1


# ---------------------------------------------------------------------------- templates


def test_points_not_time_sampled(tmp_path, capfd):
    def edit(stage):
        points = sheet_points(stage)
        first = points.Get(1)
        points.Clear()
        points.Set(first)

    message = inspect_error(broken(tmp_path, edit), capfd)
    assert f"{SHEET}.points" in message
    assert "is not time-sampled" in message
    assert "at least 5 frames for window 1" in message


def test_fewer_than_2n_plus_3_frames(tmp_path, capfd):
    def edit(stage):
        attr(stage, SHEET, "motionGraph:window").Set(2)

    message = inspect_error(broken(tmp_path, edit, frames=6), capfd)
    assert f"{SHEET}.points" in message
    assert "has 6 frames; window 2 needs at least 7" in message


def test_window_zero(tmp_path, capfd):
    def edit(stage):
        attr(stage, SHEET, "motionGraph:window").Set(0)

    message = inspect_error(broken(tmp_path, edit), capfd)
    assert f"{SHEET}.motionGraph:window" in message
    assert "0 is not valid; it must be an int >= 1" in message


@pytest.mark.parametrize(
    ("remove", "add", "expected"),
    [
        (11, None, "after time 10 comes 12"),
        (None, 1.5, "after time 1 comes 1.5"),
    ],
    ids=["gap", "half-frame"],
)
def test_samples_not_on_consecutive_integer_times(tmp_path, capfd, remove, add, expected):
    def edit(stage):
        points = sheet_points(stage)
        if remove is not None:
            points.ClearAtTime(remove)
        if add is not None:
            points.Set(points.Get(1), add)

    message = inspect_error(broken(tmp_path, edit), capfd)
    assert f"{SHEET}.points" in message
    assert "consecutive integer time codes" in message
    assert expected in message


def test_topology_changes_over_time(tmp_path, capfd):
    def edit(stage):
        indices = UsdGeom.Mesh(stage.GetPrimAtPath(SHEET)).GetFaceVertexIndicesAttr()
        first = np.array(indices.Get())
        indices.Set(Vt.IntArray.FromNumpy(first), 1)
        indices.Set(Vt.IntArray.FromNumpy(first[::-1].copy()), 2)

    message = inspect_error(broken(tmp_path, edit), capfd)
    assert f"{SHEET}.faceVertexIndices" in message
    assert "changes at time 2" in message
    assert "topology must stay constant" in message


def test_point_count_changes_between_frames(tmp_path, capfd):
    def edit(stage):
        points = sheet_points(stage)
        points.Set(points.Get(5)[:-1], 5)

    message = inspect_error(broken(tmp_path, edit), capfd)
    assert f"{SHEET}.points" in message
    assert "has 39 elements at time 5 but 40 at time 1" in message
    assert "must stay constant" in message


@pytest.mark.parametrize("bad", [float("nan"), float("inf")], ids=["nan", "inf"])
def test_points_not_finite(tmp_path, capfd, bad):
    def edit(stage):
        points = sheet_points(stage)
        frame = np.array(points.Get(7))
        frame[3, 1] = bad
        points.Set(Vt.Vec3fArray.FromNumpy(frame), 7)

    message = inspect_error(broken(tmp_path, edit), capfd)
    assert f"{SHEET}.points" in message
    assert "NaN or infinite values at time 7" in message
    assert "every point must be finite" in message


def test_feature_longer_than_one(tmp_path, capfd):
    keys = {1: (0.5, 0, 0), 20: (0, 1.5, 0)}
    message = inspect_error(broken(tmp_path, lambda stage: None, feature_keys=keys), capfd)
    assert f"{SHEET}.motionGraph:feature" in message
    assert "at time 20 has length 1.5" in message
    assert "[0, 1]" in message


@pytest.mark.parametrize(
    ("name", "valid"),
    [
        ("motionGraph:motionType", "'static', 'dynamic'"),
        ("motionGraph:orientation", "'fixed', 'alignToFlow', 'followFlow'"),
    ],
)
def test_unknown_token(tmp_path, capfd, name, valid):
    def edit(stage):
        attr(stage, SHEET, name).Set("sideways")

    message = inspect_error(broken(tmp_path, edit), capfd)
    assert f"{SHEET}.{name}" in message
    assert "'sideways' is not a valid token" in message
    assert valid in message


@pytest.mark.parametrize(
    ("name", "value", "valid"),
    [
        ("motionGraph:vertexGroups", -1, "it must be an int >= 0"),
        ("motionGraph:components", -3, "it must be an int >= 0"),
        ("motionGraph:maxSpeed", 0.0, "it must be > 0"),
        ("motionGraph:maxSpeed", -2.0, "it must be > 0"),
    ],
)
def test_template_numbers_out_of_range(tmp_path, capfd, name, value, valid):
    def edit(stage):
        attr(stage, SHEET, name).Set(value)

    message = inspect_error(broken(tmp_path, edit), capfd)
    assert f"{SHEET}.{name}: {value:g} is not valid" in message
    assert valid in message


def test_template_api_on_an_xform(tmp_path, capfd):
    def edit(stage):
        stage.DefinePrim("/World/Thing", "Xform").ApplyAPI("MotionGraphTemplateAPI")

    message = inspect_error(broken(tmp_path, edit), capfd)
    assert "/World/Thing" in message
    assert "Xform" in message
    assert "it needs a point-based prim such as a Mesh" in message


# ---------------------------------------------------------------------------- arrows


def test_force_longer_than_one(tmp_path, capfd):
    def edit(stage):
        attr(stage, "/World/Wind", "motionGraph:force").Set(Gf.Vec3f(0, 0, 3), 50)

    message = inspect_error(broken(tmp_path, edit), capfd)
    assert "/World/Wind.motionGraph:force" in message
    assert "at time 50 has length 3" in message
    assert "[0, 1]" in message


def test_negative_radius(tmp_path, capfd):
    def edit(stage):
        attr(stage, "/World/Wind", "motionGraph:radius").Set(-1.0)

    message = inspect_error(broken(tmp_path, edit), capfd)
    assert "/World/Wind.motionGraph:radius: -1 is not valid" in message
    assert "it must be 0 or a finite number from 1e-06 to 1e+12" in message


# ---------------------------------------------------------------------------- paths


@pytest.mark.parametrize(
    ("name", "target", "expected"),
    [
        ("motionGraph:curve", "/Nope", "targets /Nope, which does not exist on the stage"),
        ("motionGraph:curve", "/World/Ground", "it must be a BasisCurves prim"),
        ("motionGraph:template", "/Nope", "targets /Nope, which does not exist on the stage"),
        ("motionGraph:template", SHEET, "a path needs a template with motionType 'dynamic'"),
    ],
    ids=["missing-curve", "curve-not-basis-curves", "missing-template", "static-template"],
)
def test_bad_path_relationship(tmp_path, capfd, name, target, expected):
    def edit(stage):
        rel(stage, "/World/Path", name).SetTargets([Sdf.Path(target)])

    message = inspect_error(broken(tmp_path, edit, with_path=True), capfd)
    assert f"/World/Path.{name}" in message
    assert target in message
    assert expected in message


@pytest.mark.parametrize("speed", [1.5, -0.25])
def test_path_speed_key_outside_unit_range(tmp_path, capfd, speed):
    def edit(stage):
        attr(stage, "/World/Path", "motionGraph:speed").Set(0.5, 1)
        attr(stage, "/World/Path", "motionGraph:speed").Set(speed, 30)

    message = inspect_error(broken(tmp_path, edit, with_path=True), capfd)
    assert f"/World/Path.motionGraph:speed: {speed:g} at time 30 is outside [0, 1]" in message


# ---------------------------------------------------------------------------- scatters


@pytest.mark.parametrize(
    ("target", "expected"),
    [
        ("/Nope", "which does not exist on the stage"),
        ("/World/Ground", "does not have MotionGraphTemplateAPI applied"),
    ],
    ids=["missing", "not-a-template"],
)
def test_scatter_templates_bad_target(tmp_path, capfd, target, expected):
    def edit(stage):
        rel(stage, "/World/Scatter", "motionGraph:templates").SetTargets([Sdf.Path(target)])

    message = inspect_error(broken(tmp_path, edit), capfd)
    assert "/World/Scatter.motionGraph:templates" in message
    assert target in message
    assert expected in message


@pytest.mark.parametrize(
    ("counts", "expected"),
    [
        ([4, 2], "has 2 entries but motionGraph:templates has 1 target;"),
        ([], "has 0 entries but motionGraph:templates has 1 target;"),
        ([-1], "[-1] has a negative count"),
    ],
    ids=["too-many", "empty", "negative"],
)
def test_scatter_bad_counts(tmp_path, capfd, counts, expected):
    def edit(stage):
        attr(stage, "/World/Scatter", "motionGraph:counts").Set(Vt.IntArray(counts))

    message = inspect_error(broken(tmp_path, edit), capfd)
    assert "/World/Scatter.motionGraph:counts" in message
    assert expected in message


@pytest.mark.parametrize("scale", [(0, 1), (2, 1)], ids=["zero-min", "min-above-max"])
def test_scatter_bad_scale_range(tmp_path, capfd, scale):
    def edit(stage):
        attr(stage, "/World/Scatter", "motionGraph:scaleRange").Set(Gf.Vec2f(*scale))

    message = inspect_error(broken(tmp_path, edit), capfd)
    assert "/World/Scatter.motionGraph:scaleRange" in message
    assert f"({scale[0]:g}, {scale[1]:g}) is not a valid range" in message
    assert "0 < min <= max" in message


# ---------------------------------------------------------------------------- scene


def test_two_scene_prims(tmp_path, capfd):
    def edit(stage):
        stage.DefinePrim("/World/Scene2", "MotionGraphScene")

    message = inspect_error(broken(tmp_path, edit), capfd)
    assert "/World/Scene, /World/Scene2" in message
    assert "at most one is valid" in message


def test_no_templates_is_a_contract_error(tmp_path, capfd):
    file = tmp_path / "empty.usda"
    stage = Usd.Stage.CreateNew(str(file))
    UsdGeom.Xform.Define(stage, "/World")
    stage.GetRootLayer().Save()
    with pytest.raises(
        ContractError, match="has no motion templates; apply MotionGraphTemplateAPI"
    ):
        analyze_stage(file)
    message = inspect_error(file, capfd)
    assert str(file) in message


# ---------------------------------------------------------------------------- files


def test_file_does_not_exist(tmp_path, capfd):
    file = tmp_path / "missing.usda"
    message = inspect_error(file, capfd)
    assert f"{file}: no such file" in message


def test_text_file_named_usda(tmp_path, capfd):
    file = tmp_path / "garbage.usda"
    file.write_text("this is not USD {{{\n")
    message = inspect_error(file, capfd)
    assert f"{file}: cannot be read as USD" in message


def test_file_with_a_txt_extension(tmp_path, capfd):
    file = tmp_path / "scene.txt"
    file.write_text("#usda 1.0\n")
    message = inspect_error(file, capfd)
    assert f"{file}: not a USD file" in message
    assert ".usd, .usda, .usdc and .usdz" in message


def referencing_missing_file(folder: Path) -> Path:
    """A layer whose /A references ./missing.usda (built with Sdf: nothing composes here)."""
    file = folder / "refs.usda"
    layer = Sdf.Layer.CreateNew(str(file))
    spec = Sdf.CreatePrimInLayer(layer, "/A")
    spec.specifier = Sdf.SpecifierDef
    spec.referenceList.Prepend(Sdf.Reference("./missing.usda"))
    layer.Save()
    return file


def test_reference_to_a_missing_file(tmp_path, capfd):
    message = inspect_error(referencing_missing_file(tmp_path), capfd)
    assert "missing.usda" in message
    assert "/A: the reference to @" in message and "missing.usda" in message


def test_sublayer_that_is_missing(tmp_path, capfd):
    file = tmp_path / "layered.usda"
    layer = Sdf.Layer.CreateNew(str(file))
    layer.subLayerPaths.append("./missing.usda")
    layer.Save()
    message = inspect_error(file, capfd)
    assert "sublayer" in message
    assert "missing.usda" in message


# ---------------------------------------------------------------------------- end to end


def window_zero(folder: Path) -> Path:
    return broken(folder, lambda stage: attr(stage, SHEET, "motionGraph:window").Set(0))


def garbage(folder: Path) -> Path:
    file = folder / "garbage.usda"
    file.write_text("this is not USD {{{\n")
    return file


@pytest.mark.parametrize(
    ("build", "expected"),
    [
        (window_zero, f"{SHEET}.motionGraph:window"),
        (garbage, "cannot be read as USD"),
        (referencing_missing_file, "missing.usda"),
    ],
    ids=["contract", "garbage", "missing-reference"],
)
def test_subprocess_prints_one_line_and_exits_1(tmp_path, build, expected):
    file = build(tmp_path)
    done = subprocess.run(
        [sys.executable, "-m", "motiongraph.cli", "inspect", str(file)],
        capture_output=True,
        text=True,
        cwd=tmp_path,
    )
    assert done.returncode == 1
    assert "Traceback" not in done.stdout + done.stderr
    assert done.stdout == ""
    lines = done.stderr.splitlines()
    assert len(lines) == 1, done.stderr
    assert lines[0].startswith("motiongraph: error: ")
    assert expected in lines[0]


@pytest.mark.parametrize(
    "edit",
    [
        lambda stage: attr(stage, SHEET, "motionGraph:window").Set(0),
        lambda stage: attr(stage, "/World/Scatter", "motionGraph:counts").Set(Vt.IntArray([-1])),
    ],
    ids=["template", "scatter"],
)
def test_analyze_on_a_bad_stage_writes_nothing(tmp_path, capfd, edit):
    bad = broken(tmp_path, edit)
    inputs = sorted(p.name for p in tmp_path.iterdir())
    capfd.readouterr()
    status = main(["analyze", str(bad), "-o", str(tmp_path / "out.usdc")])
    out, err = capfd.readouterr()
    assert status == 1
    assert "Traceback" not in out + err
    assert len(err.splitlines()) == 1
    assert not (tmp_path / "out.usdc").exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == inputs


# ---------------------------------------------------------------------------- time codes


def rated(folder: Path, root_rate: float, inner_rate: float | None = None) -> Path:
    """A root layer at root_rate time codes per second over make_stage's stage (inner.usda,
    at inner_rate, or unauthored: 24), which USD rescales by their ratio."""
    inner = make_stage(folder, name="inner.usda")
    if inner_rate is not None:
        layer = Sdf.Layer.FindOrOpen(str(inner))
        layer.timeCodesPerSecond = inner_rate
        layer.Save()
    root = Sdf.Layer.CreateNew(str(folder / "root.usda"))
    root.subLayerPaths.append("./inner.usda")
    root.timeCodesPerSecond = root_rate
    root.Save()
    return folder / "root.usda"


@pytest.mark.parametrize(
    ("root_rate", "inner_rate", "expected"),
    [
        (0.0, None, "root.usda: its timeCodesPerSecond 0 is not valid"),
        (float("nan"), None, "root.usda: its timeCodesPerSecond nan is not valid"),
        (24.0, 0.0, "inner.usda: its timeCodesPerSecond 0 is not valid"),
    ],
    ids=["zero", "nan", "zero-in-a-sublayer"],
)
def test_a_rate_usd_cannot_scale_by_is_one_line(tmp_path, root_rate, inner_rate, expected):
    """USD never returns from listing time samples it must scale by a zero or NaN rate: the
    rate is refused first (in a process of its own, so that a hang fails the test)."""
    file = rated(tmp_path, root_rate, inner_rate)
    for command in ("inspect", "validate"):
        done = subprocess.run(
            [sys.executable, "-m", "motiongraph.cli", command, str(file)],
            capture_output=True,
            text=True,
            timeout=120,
        )
        assert done.returncode == 1, done.stderr
        assert "Traceback" not in done.stdout + done.stderr
        assert expected in done.stdout + done.stderr
        assert "a finite number > 0" in done.stdout + done.stderr


def test_samples_a_rate_apart_say_which_layer_they_come_from(tmp_path, capfd):
    message = inspect_error(rated(tmp_path, 48.0), capfd)
    assert f"{SHEET}.points: samples must sit on consecutive integer time codes" in message
    assert "inner.usda at 24 time codes per second, which USD rescales to the stage's 48" in (
        message
    )


def test_a_template_inside_an_instance(tmp_path, capfd):
    """The templates come from a library layer through an instanceable prim: each is an
    instance proxy, which compose can neither read as a prim of its own nor hide."""
    library = make_stage(tmp_path, name="library.usda")
    file = tmp_path / "shot.usda"
    stage = Usd.Stage.CreateNew(str(file))
    stage.GetRootLayer().subLayerPaths.append("./library.usda")
    templates = stage.OverridePrim("/Templates")
    templates.GetReferences().AddReference(library.name, "/Templates")
    templates.SetInstanceable(True)
    stage.Save()
    message = inspect_error(file, capfd)
    assert message.endswith(
        f"{SHEET}: is a template inside the instance /Templates; make /Templates not "
        "instanceable (instanceable = false) so that its templates are prims of their own"
    )


def test_samples_a_reference_offset_moves_off_whole_frames_say_so(tmp_path, capfd):
    def edit(stage):
        define_template(stage, "/Library/Sheet")
        moved = stage.DefinePrim("/Templates/Moved")
        moved.GetReferences().AddInternalReference("/Library/Sheet", Sdf.LayerOffset(0.5))
        rel(stage, "/World/Scatter", "motionGraph:templates").SetTargets(["/Templates/Moved"])

    message = inspect_error(broken(tmp_path, edit), capfd)
    assert "/Templates/Moved.points: samples must sit on consecutive integer time codes" in (
        message
    )
    assert "through a reference or payload with offset 0.5 and scale 1" in message


def test_a_syntax_error_names_its_line_not_the_parser(tmp_path, capfd):
    file = make_stage(tmp_path, frames=30)
    file.write_text(file.read_text().replace("def ", "dfe ", 1))
    assert main(["validate", str(file)]) == 1
    said = capfd.readouterr()
    text = said.out + said.err
    assert "a syntax error at line " in text and ", near 'dfe " in text
    assert "pxrInternal" not in text and "pegtl" not in text.lower()
