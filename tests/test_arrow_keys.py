"""`motiongraph arrow add|set|remove`: keyframe edits of force arrows into an edit layer."""

import pytest
from pxr import Gf, Sdf, Usd, UsdGeom
from stages import make_stage

from motiongraph.cli import main
from motiongraph.compose.compose_stage import compose_stage
from motiongraph.usd.read import read_stage

WIND = "/World/Wind"  # make_stage's arrow: force keys at 1 and 50, translate (0, 0, 0)


@pytest.fixture
def scene(tmp_path):
    """The input stage, and a runner that checks every command leaves its bytes alone."""
    stage_file = make_stage(tmp_path, up_axis="Z")
    original = stage_file.read_bytes()
    layer = tmp_path / "edit.usda"

    def run(*args, output=layer):
        status = main(["arrow", args[0], str(stage_file), *args[1:], "-o", str(output)])
        assert stage_file.read_bytes() == original
        return status

    return stage_file, layer, run


def keys(file, path, name):
    stage = Usd.Stage.Open(str(file))
    attr = stage.GetPrimAtPath(path).GetAttribute(name)
    return {t: tuple(attr.Get(t)) for t in attr.GetTimeSamples()}


def value(file, path, name, time=None):
    stage = Usd.Stage.Open(str(file))
    attr = stage.GetPrimAtPath(path).GetAttribute(name)
    found = attr.Get(Usd.TimeCode.Default() if time is None else time)
    return tuple(found) if hasattr(found, "__len__") else found


def test_add_defines_an_arrow_in_a_new_layer_over_the_stage(scene, capsys):
    stage_file, layer, run = scene
    args = ["--time", "240", "--position", "1", "2", "3", "--force", "0.5", "0", "0.2"]
    assert run("add", "/Arrows/Gust", *args, "--radius", "4") == 0
    assert capsys.readouterr().out == (
        f"wrote {layer}: /Arrows/Gust added: position (1, 2, 3), force (0.5, 0, 0.2) at "
        "time 240, radius 4\n"
    )
    stage = Usd.Stage.Open(str(layer))
    assert list(stage.GetRootLayer().subLayerPaths) == ["./scene.usda"]
    assert UsdGeom.GetStageUpAxis(stage) == "Z"  # stage metadata is the root layer's
    assert (stage.GetStartTimeCode(), stage.GetEndTimeCode()) == (1, 100)
    assert stage.GetPrimAtPath("/Arrows").GetTypeName() == "Scope"
    prim = stage.GetPrimAtPath("/Arrows/Gust")
    assert prim.GetSpecifier() == Sdf.SpecifierDef
    assert prim.GetTypeName() == "MotionGraphForceArrow"
    assert list(UsdGeom.Xformable(prim).GetXformOpOrderAttr().Get()) == ["xformOp:translate"]
    assert str(prim.GetAttribute("xformOp:translate").GetTypeName()) == "double3"
    assert keys(layer, "/Arrows/Gust", "xformOp:translate") == {240: (1, 2, 3)}
    assert keys(layer, "/Arrows/Gust", "motionGraph:force") == {240: pytest.approx((0.5, 0, 0.2))}
    assert value(layer, "/Arrows/Gust", "motionGraph:radius") == 4
    assert len(read_stage(layer).arrows) == 2


def test_add_without_time_writes_defaults_and_overs_existing_parents(scene):
    _, layer, run = scene
    assert run("add", "/World/Gust", "--force", "0", "0.6", "0") == 0
    assert value(layer, "/World/Gust", "motionGraph:force") == pytest.approx((0, 0.6, 0))
    assert keys(layer, "/World/Gust", "motionGraph:force") == {}
    assert value(layer, "/World/Gust", "xformOp:translate") == (0, 0, 0)
    edits = Sdf.Layer.FindOrOpen(str(layer))
    assert edits.GetPrimAtPath("/World").specifier == Sdf.SpecifierOver


def test_set_a_key_at_a_new_time_keeps_the_earlier_keys(scene):
    _, layer, run = scene
    assert run("set", WIND, "--time", "25", "--force", "0", "0.3", "0") == 0
    assert keys(layer, WIND, "motionGraph:force") == {
        1: (0.5, 0, 0),
        25: pytest.approx((0, 0.3, 0)),
        50: pytest.approx((0, 0, 0.8)),
    }
    # Now the layer has keys of its own: they are edited, not copied again.
    assert run("set", WIND, "--time", "1", "--force", "0.1", "0", "0") == 0
    assert run("set", WIND, "--time", "75", "--position", "0", "5", "0") == 0
    assert list(keys(layer, WIND, "motionGraph:force")) == [1, 25, 50]
    assert keys(layer, WIND, "motionGraph:force")[1] == pytest.approx((0.1, 0, 0))
    # The constant translate is kept as a key at the stage's start (time 1).
    assert keys(layer, WIND, "xformOp:translate") == {1: (0, 0, 0), 75: (0, 5, 0)}


def test_set_without_time_makes_a_constant_and_radius_is_never_keyed(scene, capsys):
    _, layer, run = scene
    assert run("set", WIND, "--force", "0", "0", "0.5", "--time", "3", "--radius", "2") == 0
    assert run("set", WIND, "--force", "0.2", "0", "0") == 0
    assert "force is now constant, replacing 3 keys" in capsys.readouterr().out
    assert keys(layer, WIND, "motionGraph:force") == {}
    for t in (1, 50, 100):
        assert value(layer, WIND, "motionGraph:force", t) == pytest.approx((0.2, 0, 0))
    assert keys(layer, WIND, "motionGraph:radius") == {}
    assert value(layer, WIND, "motionGraph:radius") == 2


def test_set_position_adds_a_translate_to_an_arrow_without_ops(scene, tmp_path, capfd):
    stage_file, layer, _ = scene
    stage = Usd.Stage.Open(str(stage_file))
    stage.DefinePrim("/World/Bare", "MotionGraphForceArrow")
    turned = UsdGeom.Xformable(stage.DefinePrim("/World/Turned", "MotionGraphForceArrow"))
    turned.AddTranslateOp().Set(Gf.Vec3d(1, 0, 0))
    turned.AddRotateZOp().Set(30.0)
    edited = tmp_path / "edited.usda"
    stage.GetRootLayer().Export(str(edited))
    args = ["--position", "0", "0", "2"]
    assert main(["arrow", "set", str(edited), "/World/Bare", *args, "-o", str(layer)]) == 0
    assert value(layer, "/World/Bare", "xformOpOrder") == ("xformOp:translate",)
    assert value(layer, "/World/Bare", "xformOp:translate") == (0, 0, 2)
    assert main(["arrow", "set", str(edited), "/World/Turned", *args, "-o", str(layer)]) == 1
    assert "/World/Turned: its xformOpOrder is" in capfd.readouterr().err


def test_remove_time_erases_exactly_that_key(scene, capsys):
    _, layer, run = scene
    assert run("set", WIND, "--time", "25", "--position", "3", "0", "0") == 0
    assert run("set", WIND, "--time", "50", "--position", "4", "0", "0") == 0
    assert run("remove", WIND, "--time", "50") == 0
    assert capsys.readouterr().out.splitlines()[-1] == (
        f"wrote {layer}: {WIND} key at time 50 removed from force and position"
    )
    assert keys(layer, WIND, "motionGraph:force") == {1: (0.5, 0, 0)}
    assert keys(layer, WIND, "xformOp:translate") == {1: (0, 0, 0), 25: (3, 0, 0)}
    # The only key left: erasing it leaves its value, rather than the input's keys.
    assert run("remove", WIND, "--time", "1") == 0
    assert keys(layer, WIND, "motionGraph:force") == {}
    assert value(layer, WIND, "motionGraph:force", 50) == (0.5, 0, 0)


def test_remove_without_time_deactivates_the_arrow(scene, capsys):
    _, layer, run = scene
    assert run("remove", WIND) == 0
    assert capsys.readouterr().out == f"wrote {layer}: {WIND} deactivated\n"
    assert not Usd.Stage.Open(str(layer)).GetPrimAtPath(WIND).IsActive()
    assert read_stage(layer).arrows == ()


def test_in_place_writes_into_the_stage(tmp_path):
    stage_file = make_stage(tmp_path)
    args = ["arrow", "set", str(stage_file), WIND, "--time", "25", "--force", "0", "0.3", "0"]
    assert main([*args, "-o", str(stage_file), "--in-place"]) == 0
    assert list(keys(stage_file, WIND, "motionGraph:force")) == [1, 25, 50]
    assert not (tmp_path / "edit.usda").exists()
    assert [p.name for p in tmp_path.iterdir()] == ["scene.usda"]  # no temporary left


@pytest.mark.parametrize(
    ("args", "named"),
    [
        (["add", WIND, "--force", "0.1", "0", "0"], WIND),
        (["set", "/World/Ground", "--radius", "1"], "/World/Ground: is a prim of type Mesh"),
        (["set", "/World/Nowhere", "--radius", "1"], "/World/Nowhere"),
        (["remove", "/World/Ground"], "/World/Ground: is a prim of type Mesh"),
        (["remove", WIND, "--time", "7"], f"{WIND}: has no key at time 7"),
        (["set", "World/Wind", "--radius", "1"], "PRIM_PATH"),
        (["set", WIND, "--time", "nan", "--radius", "1"], "--time"),
        (["set", WIND, "--time", "inf", "--radius", "1"], "--time"),
        (["set", WIND, "--radius", "-1"], "--radius"),
        (["set", WIND, "--force", "0.8", "0.8", "0"], "--force"),
        (["add", "/Arrows/Gust", "--position", "0", "nan", "0"], "--position"),
        (["set", WIND, "--time", "3"], "--position, --force and --radius"),
        # What the contract refuses is not written either (validate would reject it):
        (["set", WIND, "--radius", "1e-9"], f"{WIND}.motionGraph:radius: 1e-09 is not valid"),
        (["add", "/Arrows/Far", "--position", "2e9", "0", "0"], "/Arrows/Far: its world-space"),
    ],
)
def test_errors_are_one_line_naming_the_prim_or_option(scene, capfd, args, named):
    _, layer, run = scene
    assert run(*args) == 1
    out, err = capfd.readouterr()
    assert out == "" and err.count("\n") == 1, err
    assert err.startswith("motiongraph: error: ") and named in err
    assert not layer.exists()


def test_layer_errors(scene, capfd, tmp_path):
    stage_file, layer, run = scene
    assert run("set", WIND, "--radius", "1", output=stage_file) == 1
    assert "--in-place" in capfd.readouterr().err
    assert run("set", WIND, "--radius", "1", "--in-place") == 1
    assert "--in-place" in capfd.readouterr().err
    other = make_stage(tmp_path, name="other.usda")
    assert run("set", WIND, "--radius", "1", output=other) == 1
    err = capfd.readouterr().err
    assert err.count("\n") == 1 and str(other) in err and str(stage_file) in err
    package = tmp_path / "edit.usdz"  # USD writes a package only of finished files
    assert run("set", WIND, "--radius", "1", output=package) == 1
    err = capfd.readouterr().err
    assert err.count("\n") == 1 and ".usd, .usda and .usdc" in err and not package.exists()


def test_the_edited_layer_composes(scene, tmp_path):
    _, layer, run = scene
    assert run("set", WIND, "--time", "12", "--force", "0", "0.7", "0") == 0
    out = tmp_path / "out.usda"
    result = compose_stage(layer, out, frames=24)
    assert result.instances == 4 and result.frames == 24
    recorded = Sdf.Layer.FindOrOpen(str(out)).customLayerData
    assert recorded["motiongraph:input"] == str(layer)
    (arrow,) = read_stage(layer).arrows
    assert list(arrow.forces.times) == [1, 12, 50]


def test_an_edit_layer_is_the_stage_of_a_later_edit(scene, capfd):
    stage_file, layer, run = scene
    assert run("set", WIND, "--time", "10", "--force", "0.1", "0", "0") == 0
    edits = ["arrow", "set", str(layer), WIND, "-o", str(layer)]
    assert main([*edits, "--time", "20", "--force", "0", "0.2", "0"]) == 0
    assert sorted(keys(layer, WIND, "motionGraph:force")) == [1.0, 10.0, 20.0, 50.0]
    capfd.readouterr()
    # An input stage is still written only with --in-place.
    args = ["arrow", "set", str(stage_file), WIND, "-o", str(stage_file), "--radius", "1"]
    assert main(args) == 1
    assert "is STAGE itself" in capfd.readouterr().err
