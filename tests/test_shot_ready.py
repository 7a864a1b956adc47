"""Issue 15: outputs that drop into shots, and no silent surprises."""

from __future__ import annotations

import dataclasses
import json
import os
import re
import sys
from pathlib import Path

import numpy as np
import pytest
from PIL import Image
from pxr import Gf, Sdf, Usd, UsdGeom
from stages import define_template, instance_prims, make_stage

from motiongraph.analysis import analyze
from motiongraph.analysis.honoured import unhonoured
from motiongraph.cli import main
from motiongraph.compose.analyze_stage import analyze_stage
from motiongraph.compose.compose_stage import compose_stage
from motiongraph.compose.edits import Edit
from motiongraph.measure.evaluate import _notes as evaluate_notes
from motiongraph.measure.evaluate import evaluate
from motiongraph.measure.figures import FIGURES
from motiongraph.usd.read import read_template
from motiongraph.usd.scene_geometry import SceneGeometry
from motiongraph.usd.view_data import read_output_view
from motiongraph.viz import render
from motiongraph.viz import report as report_module
from motiongraph.viz.camera import frame_bounds, project
from motiongraph.viz.preview import preview
from motiongraph.viz.report import nice_ticks, plot, report

BLUE = (0.1, 0.2, 0.9)


def _template(**kwargs):
    stage = Usd.Stage.CreateInMemory()  # held while the prim is read
    return read_template(define_template(stage, frames=60, **kwargs).GetPrim())


def _colours(file) -> dict[str, np.ndarray]:
    stage = Usd.Stage.Open(str(file))
    return {
        p.GetName(): np.asarray(
            UsdGeom.PrimvarsAPI(p).GetPrimvar("displayColor").ComputeFlattened()
        )
        for p in instance_prims(stage)
    }


def test_instances_from_the_analysis_layer_look_as_from_the_stage(tmp_path):
    stage_file = make_stage(tmp_path, frames=60)
    stage = Usd.Stage.Open(str(stage_file))
    UsdGeom.Gprim(stage.GetPrimAtPath("/Templates/Sheet")).CreateDisplayColorAttr([BLUE])
    stage.Save()
    analysis = tmp_path / "analysis.usdc"
    analyze_stage(stage_file, analysis)
    compose_stage(stage_file, tmp_path / "from_stage.usda", frames=24)
    compose_stage(analysis, tmp_path / "from_analysis.usda", frames=24)

    from_stage, from_analysis = (
        _colours(tmp_path / "from_stage.usda"),
        _colours(tmp_path / "from_analysis.usda"),
    )
    assert sorted(from_stage) == sorted(from_analysis) and len(from_stage) == 4
    for name, colours in from_analysis.items():
        np.testing.assert_allclose(colours, [BLUE], rtol=1e-6)
        np.testing.assert_array_equal(colours, from_stage[name])
    composed = Usd.Stage.Open(str(tmp_path / "from_analysis.usda"))
    for prim in instance_prims(composed):
        assert not [c for c in prim.GetChildren() if c.IsA(UsdGeom.Subset)], prim.GetPath()
        assert not prim.HasAttribute("motionGraph:analysis:hash")


def test_the_group_display_is_opt_in_and_the_analysis_reads_under_either(tmp_path):
    stage_file = make_stage(tmp_path, frames=60)
    analysis = tmp_path / "analysis.usda"
    made = analyze_stage(stage_file, analysis)
    stage = Usd.Stage.Open(str(analysis))
    prim = stage.GetPrimAtPath("/Templates/Sheet")
    assert not UsdGeom.PrimvarsAPI(prim).GetPrimvar("displayColor").HasValue()
    display = prim.GetVariantSets().GetVariantSet("motionGraphDisplay")
    assert display.GetVariantNames() == ["groups", "none"]
    display.SetVariantSelection("groups")
    assert len(UsdGeom.PrimvarsAPI(prim).GetPrimvar("displayColor").Get()) == 40
    stage.GetRootLayer().Save()
    again = analyze_stage(analysis)  # selected "groups" by the TD: still reused
    assert again.reused == {"/Templates/Sheet"}
    np.testing.assert_array_equal(
        again.layers["/Templates/Sheet"].labels, made.layers["/Templates/Sheet"].labels
    )


def test_the_first_key_keeps_an_arrows_constant_at_the_stages_start(tmp_path, capsys):
    stage_file = make_stage(tmp_path, frames=60)
    edit = tmp_path / "edit.usda"
    base = [str(stage_file), "/World/Gust", "-o", str(edit)]
    assert main(["arrow", "add", *base, "--force", "0", "0", "0.8"]) == 0
    capsys.readouterr()
    assert main(["arrow", "set", *base, "--time", "60", "--force", "0", "0", "0.2"]) == 0
    lines = capsys.readouterr().out.strip().splitlines()
    assert len(lines) == 1
    assert "constant force (0, 0, 0.8) is kept as a key at time 1, the stage's start" in lines[0]
    edited = Usd.Stage.Open(str(edit))
    force = edited.GetPrimAtPath("/World/Gust").GetAttribute("motionGraph:force")
    assert force.GetTimeSamples() == [1.0, 60.0]
    np.testing.assert_allclose(force.Get(1), (0, 0, 0.8), atol=1e-6)
    np.testing.assert_allclose(force.Get(60), (0, 0, 0.2), atol=1e-6)
    # A second key finds keys already: nothing more to keep, nothing said.
    assert main(["arrow", "set", *base, "--time", "80", "--force", "0", "0", "0.4"]) == 0
    assert "kept" not in capsys.readouterr().out
    edited = Usd.Stage.Open(str(edit))
    force = edited.GetPrimAtPath("/World/Gust").GetAttribute("motionGraph:force")
    assert force.GetTimeSamples() == [1.0, 60.0, 80.0]


def test_the_edit_summary_speaks_in_time_codes():
    edit = Edit(spans={"Sheet_0000": (333, 357), "Sheet_0001": (340, 480)})
    assert "re-synthesized (time codes 334-480)" in edit.describe(1.0)
    assert "(time codes 1334-1480)" in edit.describe(1001.0)


def test_compose_and_evaluate_say_the_output_time_codes(tmp_path, capsys):
    stage_file = make_stage(tmp_path, frames=60)
    out = tmp_path / "crowd.usda"
    assert main(["compose", str(stage_file), "-o", str(out), "--frames", "24", "-q"]) == 0
    assert "4 instances x 24 frames (time codes 1-24)" in capsys.readouterr().out
    assert main(["evaluate", str(out)]) == 0
    assert "x 24 frames (time codes 1-24) at 24 fps" in capsys.readouterr().out


def _small_template_stage(tmp_path, vertex_groups: int, components: int = 0):
    """make_stage with a 12-vertex sheet asking for these settings."""
    file = make_stage(tmp_path, nu=4, nv=3, frames=60)
    stage = Usd.Stage.Open(str(file))
    prim = stage.GetPrimAtPath("/Templates/Sheet")
    prim.GetAttribute("motionGraph:vertexGroups").Set(vertex_groups)
    prim.GetAttribute("motionGraph:components").Set(components)
    stage.Save()
    return file


@pytest.mark.parametrize("asked", [4, 50])
def test_vertex_groups_not_honoured_say_what_was_used_and_inspect_shows_both(
    tmp_path, capsys, asked
):
    file = _small_template_stage(tmp_path, asked)
    assert main(["inspect", str(file), "--json"]) == 0
    captured = capsys.readouterr()
    (template,) = json.loads(captured.out)["templates"]
    used = len(template["vertexGroups"])
    assert template["vertexGroupsAsked"] == asked and used < asked
    assert template["componentsAsked"] == 0 and template["components"] > 0
    (line,) = captured.err.strip().splitlines()
    assert line.startswith(
        f"motiongraph: warning: /Templates/Sheet.motionGraph:vertexGroups = {asked} asked, "
        f"{used} used: "
    )
    assert "connected part of at least 4 vertices" in line
    assert ("at most 12 groups" in line) == (asked > 12)
    assert main(["inspect", str(file)]) == 0
    groups = f"{used} vertex group{'s' if used != 1 else ''}"
    assert f"{groups} ({asked} asked)" in capsys.readouterr().out


def test_honoured_settings_and_automatic_ones_say_nothing(tmp_path, capsys):
    assert main(["inspect", str(make_stage(tmp_path, frames=60))]) == 0
    captured = capsys.readouterr()
    assert captured.err == ""
    assert "ICA components (automatic)" in captured.out


def test_components_not_honoured_name_the_rank():
    template = _template()
    layer = analyze(template)
    asked = dataclasses.replace(template, components=layer.components + 4)
    (line,) = unhonoured(asked, layer)
    assert line.startswith(
        f"/Templates/Sheet.motionGraph:components = {layer.components + 4} asked, "
        f"{layer.components} used: "
    )
    assert unhonoured(dataclasses.replace(template, components=layer.components), layer) == []


def test_a_dynamic_template_in_a_scatter_is_an_error_naming_it(tmp_path, capsys):
    file = make_stage(tmp_path, frames=60)
    stage = Usd.Stage.Open(str(file))
    stage.GetPrimAtPath("/Templates/Sheet").GetAttribute("motionGraph:motionType").Set("dynamic")
    stage.Save()
    before = file.read_bytes()
    assert main(["compose", str(file), "-o", str(tmp_path / "out.usda"), "-q"]) == 1
    (line,) = capsys.readouterr().err.strip().splitlines()
    assert line == (
        "motiongraph: error: /World/Scatter.motionGraph:templates: targets /Templates/Sheet, "
        "whose motionType is 'dynamic'; a scatter places static templates, which answer force "
        "arrows, and a dynamic one travels a MotionGraphPath: set its motionType to 'static' or "
        "give it a path"
    )
    assert file.read_bytes() == before and not (tmp_path / "out.usda").exists()


def _figures(**changed) -> dict:
    figures = {key: 0.5 for key, *_ in FIGURES}
    figures.update(changed)
    return figures


@pytest.mark.parametrize("groups", [1, 2])
def test_one_group_templates_are_not_compared_with_themselves(groups):
    method, one_group = _figures(pops=0.02), _figures(pops=0.01)
    entry = {"method": method, "loop": _figures(pops=0.9), "oneGroup": one_group}
    report = {
        "inputChanged": False,
        "input": "scene.usda",
        "templates": [{"path": "/Templates/Sheet", "vertexGroups": groups, **entry}],
        "overall": dict(entry),
    }
    notes = evaluate_notes(report)
    compared = [n for n in notes if "not better than the one-group motion graph" in n]
    if groups == 1:
        assert compared == []
        assert [n for n in notes if "one-group" in n] == [
            "/Templates/Sheet plays one vertex group, so the one-group motion graph is the "
            "method itself",
            "every template plays one vertex group, so the one-group motion graph is the "
            "method itself",
        ]
    else:  # a real comparison: it is named
        assert compared and compared[0].startswith("/Templates/Sheet pop frames 2.00%")


def test_compose_help_says_where_frames_and_seed_default_from(capsys):
    assert main(["compose", "--help"]) == 0
    text = " ".join(capsys.readouterr().out.split())
    assert "Default: the MotionGraphScene prim's motionGraph:frames" in text
    assert "Default: the MotionGraphScene prim's motionGraph:seed" in text


# ---------------------------------------------------------------------------- shots


@pytest.fixture(scope="module")
def crowd(tmp_path_factory):
    """make_stage composed to 24 frames: (its folder, the output's root layer)."""
    folder = tmp_path_factory.mktemp("crowd")
    compose_stage(make_stage(folder, frames=60), folder / "crowd.usda", frames=24)
    return folder, folder / "crowd.usda"


def test_a_shot_references_the_output_with_no_prim_path(crowd):
    folder, out = crowd
    assert Sdf.Layer.FindOrOpen(str(out)).defaultPrim == "MotionGraph"
    shot_file = folder / "shot_reference.usda"
    shot = Usd.Stage.CreateNew(str(shot_file))
    shot.DefinePrim("/Shot/BG", "Xform").GetReferences().AddReference("./crowd.usda")
    shot.Save()
    shot = Usd.Stage.Open(str(shot_file))
    assert shot.GetCompositionErrors() == []
    output = Usd.Stage.Open(str(out))
    made = {p.GetName(): p for p in instance_prims(output)}
    placed = {p.GetName(): p for p in shot.GetPrimAtPath("/Shot/BG/Instances").GetChildren()}
    assert sorted(placed) == sorted(made) and len(made) == 4
    for name, prim in placed.items():
        mesh, original = UsdGeom.Mesh(prim), UsdGeom.Mesh(made[name])
        assert UsdGeom.Imageable(prim).ComputeVisibility(1) == UsdGeom.Tokens.inherited
        for attr in ("faceVertexCounts", "faceVertexIndices"):
            assert list(prim.GetAttribute(attr).Get()) == list(made[name].GetAttribute(attr).Get())
        for t in (1, 12, 24):
            np.testing.assert_array_equal(
                np.asarray(mesh.GetPointsAttr().Get(t)), np.asarray(original.GetPointsAttr().Get(t))
            )
            assert mesh.ComputeLocalToWorldTransform(t) == original.ComputeLocalToWorldTransform(t)


def _shot_over(folder, out, name="shot.usda"):
    """A shot layer that sublayers the output and adds a camera looking at the field."""
    layer = Sdf.Layer.CreateNew(str(folder / name))
    layer.subLayerPaths.append("./" + out.name)
    layer.Save()
    stage = Usd.Stage.Open(layer)
    camera = UsdGeom.Camera.Define(stage, "/Shot/Cam")
    UsdGeom.XformCommonAPI(camera).SetTranslate((0, 6, 30))
    camera.CreateFocalLengthAttr(35)
    layer.Save()
    return folder / name


def test_preview_and_evaluate_take_a_shot_layer_over_the_output(crowd, capsys):
    folder, out = crowd
    shot = _shot_over(folder, out)
    image = folder / "shot.png"
    assert (
        main(["preview", str(shot), "-o", str(image), "--camera", "/Shot/Cam", "--frame", "12"])
        == 0
    )
    assert "4 instances" in capsys.readouterr().out and image.stat().st_size > 0
    result = preview(shot, folder / "shot_sheet.png", [1, 24], camera="/Shot/Cam")
    assert result["cameraPrim"] == "/Shot/Cam" and result["instances"] == 4
    assert main(["evaluate", str(shot), "--json"]) == 0
    through_shot = json.loads(capsys.readouterr().out)
    direct = evaluate(out)
    assert through_shot["frames"] == 24 and through_shot["timeRange"] == [1.0, 24.0]
    assert through_shot["overall"] == direct["overall"]
    assert through_shot["templates"] == direct["templates"]


def test_report_takes_a_shot_layer_over_the_output(crowd):
    folder, out = crowd
    shot = _shot_over(folder, out, "report_shot.usda")
    result = report(shot, folder / "report.html")
    assert result["templates"] == 1 and result["instances"] == 3
    assert "/Templates/Sheet" in (folder / "report.html").read_text()


def test_a_layer_that_holds_no_output_is_still_refused(tmp_path, capsys):
    stage_file = make_stage(tmp_path, frames=60)
    assert main(["evaluate", str(stage_file)]) == 1
    (line,) = capsys.readouterr().err.strip().splitlines()
    assert "must be an output of `motiongraph compose`, or a layer that sublayers one" in line


# ---------------------------------------------------------------------------- files


def _victim(folder, name="victim.usda"):
    layer = Sdf.Layer.CreateNew(str(folder / name))
    Sdf.CreatePrimInLayer(layer, "/Precious").specifier = Sdf.SpecifierDef
    layer.Save()
    return folder / name


def test_compose_refuses_to_replace_a_layer_it_did_not_write(tmp_path, capsys):
    stage_file = make_stage(tmp_path, frames=60)
    victim = _victim(tmp_path)
    before, mtime = victim.read_bytes(), victim.stat().st_mtime_ns
    args = ["compose", str(stage_file), "-o", str(victim), "--frames", "24", "-q"]
    assert main(args) == 1
    (line,) = capsys.readouterr().err.strip().splitlines()
    assert line == (
        f"motiongraph: error: {victim}: exists and is not an output of `motiongraph compose` "
        "(has no motiongraph:inputsHash in its customLayerData); choose another path, or pass "
        "--overwrite to replace it"
    )
    assert victim.read_bytes() == before and victim.stat().st_mtime_ns == mtime
    assert not (tmp_path / "victim.usda.motiongraph").exists()
    assert main(["analyze", str(stage_file), "-o", str(victim), "-q"]) == 1
    assert "not an output of `motiongraph analyze`" in capsys.readouterr().err
    assert victim.read_bytes() == before

    assert main([*args, "--overwrite"]) == 0
    replaced = Sdf.Layer.OpenAsAnonymous(str(victim))
    assert "motiongraph:inputsHash" in replaced.customLayerData
    assert not replaced.GetPrimAtPath("/Precious")
    assert main(args) == 0  # now it is compose's own output: no --overwrite needed
    composed = victim.read_bytes()
    assert main(["analyze", str(stage_file), "-o", str(victim), "-q"]) == 1  # nor analyze's
    (line,) = capsys.readouterr().err.strip().splitlines()
    assert line.startswith(f"motiongraph: error: {victim}: exists and is an output of ")
    assert line.endswith(
        "not of `motiongraph analyze`; choose another path, or pass --overwrite to replace it"
    )
    assert victim.read_bytes() == composed


def test_a_file_that_is_not_usd_is_not_replaced_either(tmp_path, capsys):
    stage_file = make_stage(tmp_path, frames=60)
    notes = tmp_path / "notes.usda"
    notes.write_text("shot notes, not a layer\n")
    assert main(["analyze", str(stage_file), "-o", str(notes), "-q"]) == 1
    (line,) = capsys.readouterr().err.strip().splitlines()
    assert "exists and is not an output of `motiongraph analyze` (cannot be read as USD)" in line
    assert notes.read_text() == "shot notes, not a layer\n"


def _two_template_stage(folder):
    """make_stage with a second template, /Templates/Banner, scattered 3 + 3."""
    file = make_stage(folder, frames=60)
    stage = Usd.Stage.Open(str(file))
    define_template(stage, "/Templates/Banner", frames=60, seed=3)
    scatter = stage.GetPrimAtPath("/World/Scatter")
    scatter.GetRelationship("motionGraph:templates").SetTargets(
        [Sdf.Path("/Templates/Sheet"), Sdf.Path("/Templates/Banner")]
    )
    scatter.GetAttribute("motionGraph:counts").Set([3, 3])
    stage.Save()
    return file


def _files(folder, out) -> dict[str, tuple[bytes, int]]:
    """Every file of the output: relative path -> (bytes, modification time)."""
    found = [
        out,
        *sorted(p for p in (folder / (out.name + ".motiongraph")).rglob("*") if p.is_file()),
    ]
    return {str(p.relative_to(folder)): (p.read_bytes(), p.stat().st_mtime_ns) for p in found}


@pytest.fixture
def small_chunks(monkeypatch):
    """Chunks of 2 instances, so that a small stage has several."""
    import motiongraph.compose.chunks as module

    monkeypatch.setattr(module, "CHUNK_INSTANCES", 2)


def test_same_inputs_give_the_same_bytes_and_a_no_op_changes_nothing(tmp_path, small_chunks):
    stage_file = _two_template_stage(tmp_path)
    out = tmp_path / "crowd.usda"
    args = ["compose", str(stage_file), "-o", str(out), "--frames", "24", "-q"]
    assert main([*args, "--fresh"]) == 0
    first = _files(tmp_path, out)
    assert sum(name.endswith(".usdc") for name in first) == 3
    assert main([*args, "--fresh"]) == 0
    second = _files(tmp_path, out)
    assert sorted(second) == sorted(first)  # the same file names, no run-<hash>-1
    assert {k: v[0] for k, v in second.items()} == {k: v[0] for k, v in first.items()}
    assert main(args) == 0  # nothing to do
    assert _files(tmp_path, out) == second  # bytes and modification times
    leftovers = [p.name for p in tmp_path.iterdir() if p.name.startswith(".")]
    assert leftovers == []


def test_presentation_options_leave_every_byte_and_time_as_it_was(
    tmp_path, small_chunks, monkeypatch, capfd
):
    stage_file = _two_template_stage(tmp_path)
    out = tmp_path / "crowd.usda"
    args = ["compose", str(stage_file), "-o", str(out), "--frames", "24"]
    monkeypatch.setattr(sys, "argv", ["motiongraph", *args])
    assert main(args) == 0
    first = _files(tmp_path, out)
    capfd.readouterr()
    # --watch: its first run, then no watching (the loop itself is test_watch's).
    monkeypatch.setattr("motiongraph.cli.watch.watch", lambda *args, **kwargs: None)
    for extra in (["-q"], ["--fresh"], ["--fresh", "--overwrite", "-q"], ["--watch"]):
        monkeypatch.setattr(sys, "argv", ["motiongraph", *args, *extra])
        assert main([*args, *extra]) == 0
        assert _files(tmp_path, out) == first, extra  # bytes and modification times
    monkeypatch.setattr(sys, "argv", ["motiongraph", *args])
    capfd.readouterr()
    assert main(args) == 0  # nothing to do, and it says so chunk by chunk
    said = capfd.readouterr().err.splitlines()
    chunks = [line for line in said if line.startswith("chunks ")]
    assert len(chunks) == 3 and all("kept from the earlier run" in line for line in chunks)


def test_a_fresh_compose_over_a_different_result_ends_under_the_same_names(tmp_path, small_chunks):
    stage_file = _two_template_stage(tmp_path)
    out = tmp_path / "crowd.usda"
    args = ["compose", str(stage_file), "-o", str(out), "--frames", "24", "--fresh", "-q"]
    assert main(args) == 0
    first = {k: v[0] for k, v in _files(tmp_path, out).items()}
    # An earlier result under the run's own name that differs (as one left by edits would).
    (state,) = (tmp_path / "crowd.usda.motiongraph").glob("run-*/state.npz")
    state.write_bytes(state.read_bytes() + b"\0")
    assert main(args) == 0
    assert {k: v[0] for k, v in _files(tmp_path, out).items()} == first
    assert [p.name for p in (tmp_path / "crowd.usda.motiongraph").iterdir()] == [state.parent.name]


def test_instance_prims_compose_in_name_order(tmp_path, small_chunks):
    out = tmp_path / "crowd.usda"
    compose_stage(_two_template_stage(tmp_path), out, frames=24)
    stage = Usd.Stage.Open(str(out))
    names = [p.GetName() for p in instance_prims(stage)]
    assert len(names) == 6 and names == sorted(names)
    assert names[0] == "Banner_0000"


# ---------------------------------------------------------------------------- readable


def test_report_plots_have_ticks_with_labels():
    assert nice_ticks(0, 88).tolist() == [0, 20, 40, 60, 80]
    assert nice_ticks(1, 480).tolist() == [100, 200, 300, 400]
    assert nice_ticks(0.0, 1.0).tolist() == pytest.approx([0, 0.2, 0.4, 0.6, 0.8, 1.0])
    image, _ = plot([(np.arange(1, 481), np.linspace(0, 88, 480), (255, 0, 0))])
    height = image.shape[0]
    ink = (image != 255).any(axis=2)
    left = report_module.PLOT_MARGIN + report_module.LABEL_LEFT  # the plot's first column
    labels = ink[:, : left - 3 - report_module.TICK_LENGTH]  # left of the ticks
    rows = np.flatnonzero(labels.any(axis=1))
    assert labels.sum() > 40 and rows.max() - rows.min() > height // 2  # y labels, spread
    bottom = height - 1 - report_module.PLOT_MARGIN - report_module.LABEL_BOTTOM
    ticks = ink[bottom + 2 : bottom + 2 + report_module.TICK_LENGTH, left:]
    assert (ticks.any(axis=0)).sum() == 4  # x ticks at 100, 200, 300, 400
    assert ink[bottom + 2 + report_module.TICK_LENGTH :, left:].sum() > 40  # their labels


def test_pillow_is_a_dependency():
    tomllib = pytest.importorskip("tomllib")
    project = tomllib.loads((Path(__file__).parents[1] / "pyproject.toml").read_text())
    assert any(d.startswith("Pillow") for d in project["project"]["dependencies"])


@pytest.fixture(scope="module")
def field(tmp_path_factory):
    """make_stage with 16 sheets, composed to 12 frames: (its folder, the output)."""
    folder = tmp_path_factory.mktemp("field")
    file = make_stage(folder, frames=60)
    stage = Usd.Stage.Open(str(file))
    stage.GetPrimAtPath("/World/Scatter").GetAttribute("motionGraph:counts").Set([16])
    stage.Save()
    compose_stage(file, folder / "field.usda", frames=12)
    return folder, folder / "field.usda"


def _image(file) -> np.ndarray:
    return np.asarray(Image.open(file).convert("RGB"))


def _inside(camera: dict, points: np.ndarray, size) -> np.ndarray:
    xy, depth = project(camera, points)
    return (
        (depth > 0)
        & (xy[:, 0] >= 0)
        & (xy[:, 0] < size[0])
        & (xy[:, 1] >= 0)
        & (xy[:, 1] < size[1])
    )


def test_the_default_view_frames_a_readable_part_of_a_large_field(field):
    folder, out = field
    size = (320, 180)
    summary = preview(out, folder / "view.png", frames=1, size=size, guides=False)
    origins = SceneGeometry(out).instance_positions(1.0)
    assert len(origins) == 16
    flat = origins[:, [0, 2]]
    nearest = np.argsort(np.linalg.norm(flat - np.median(flat, axis=0), axis=1))[:5]
    assert _inside(summary["camera"], origins, size)[nearest].all()  # the five in the middle
    # Nearer than a view of the whole field (which made each instance a speck).
    geometry = SceneGeometry(out)
    whole = frame_bounds(*geometry.bounds(np.array([1.0])), "Y", size)
    centre = np.median(origins, axis=0)
    eye = np.asarray(summary["camera"]["position"])
    assert np.linalg.norm(eye - centre) < 0.8 * np.linalg.norm(whole.position - centre)


def test_the_ground_is_drawn_under_the_instances(field):
    folder, out = field
    size = (320, 180)
    summary = preview(out, folder / "ground.png", frames=1, size=size, guides=False)
    preview(out, folder / "bare.png", frames=1, size=size, guides=False, scenery=False)
    ground, bare = _image(folder / "ground.png"), _image(folder / "bare.png")
    u, v = np.meshgrid(np.linspace(-9.5, 9.5, 39), np.linspace(-9.5, 9.5, 39))
    points = np.stack([u.ravel(), np.zeros(u.size), v.ravel()], axis=1)  # on /World/Ground
    xy, _ = project(summary["camera"], points)
    seen = _inside(summary["camera"], points, size)
    columns, rows = xy[seen, 0].astype(int), xy[seen, 1].astype(int)
    empty = np.all(bare[rows, columns] == render.BACKGROUND, axis=-1)
    assert empty.sum() > 50  # ground in view where no instance is
    drawn = np.any(ground[rows, columns][empty] != render.BACKGROUND, axis=-1)
    assert drawn.mean() > 0.95


def test_compose_onto_its_input_says_inputs_are_never_written(tmp_path, capsys):
    stage_file = make_stage(tmp_path, frames=60)
    before = stage_file.read_bytes()
    for extra in ([], ["--overwrite"]):
        assert main(["compose", str(stage_file), "-o", str(stage_file), "-q", *extra]) == 1
        (line,) = capsys.readouterr().err.strip().splitlines()
        assert "input files are never written" in line
    assert stage_file.read_bytes() == before


def test_the_first_key_of_an_unauthored_force_keeps_its_fallback(tmp_path, capsys):
    stage_file = make_stage(tmp_path, frames=60)
    stage = Usd.Stage.Open(str(stage_file))
    stage.DefinePrim("/World/Calm", "MotionGraphForceArrow")  # no force authored: (0, 0, 0)
    stage.Save()
    edit = tmp_path / "edit.usda"
    args = ["arrow", "set", str(stage_file), "/World/Calm", "-o", str(edit), "--time", "30"]
    assert main([*args, "--force", "0.3", "0", "0"]) == 0
    assert "constant force (0, 0, 0) is kept as a key at time 1" in capsys.readouterr().out
    edited = Usd.Stage.Open(str(edit))
    force = edited.GetPrimAtPath("/World/Calm").GetAttribute("motionGraph:force")
    assert force.GetTimeSamples() == [1.0, 30.0]
    # A first key at the start itself replaces the constant there: nothing to keep.
    other = tmp_path / "other.usda"
    start = ["arrow", "set", str(stage_file), "/World/Calm", "-o", str(other), "--time", "1"]
    assert main([*start, "--force", "0.3", "0", "0"]) == 0
    assert "kept" not in capsys.readouterr().out


def test_a_second_stage_with_an_analysed_template_reuses_its_analysis(tmp_path, analysis_cache):
    one, two = tmp_path / "one", tmp_path / "two"
    one.mkdir(), two.mkdir()
    first = compose_stage(make_stage(one, frames=40), one / "out.usda")
    assert first.cached == () and len(list(analysis_cache.rglob("*.npz"))) == 1
    said = []
    second = compose_stage(make_stage(two, frames=40), two / "out.usda", progress=said.append)
    assert second.cached == ("/Templates/Sheet",)
    assert "reused the analysis of /Templates/Sheet from the cache" in second.summary("out")
    assert "/Templates/Sheet: analysis from the cache, reused" in said
    # The same result as an analysis made anew.
    third = compose_stage(
        make_stage(tmp_path, frames=40), tmp_path / "out.usda", analysis_cache=False
    )
    assert third.cached == ()
    cached = read_output_view(two / "out.usda").instances
    made = read_output_view(tmp_path / "out.usda").instances
    for a, b in zip(cached, made, strict=True):
        np.testing.assert_array_equal(a.points, b.points)


def test_the_cache_keeps_to_its_bound_dropping_the_least_recently_used(
    tmp_path, analysis_cache, monkeypatch
):
    from motiongraph.compose import analysis_cache as module

    stage = make_stage(tmp_path, frames=40)
    compose_stage(stage, tmp_path / "out.usda")
    (kept,) = list(analysis_cache.rglob("*.npz"))
    old = kept.with_name("0" * 64 + ".npz")
    old.write_bytes(kept.read_bytes())
    os.utime(old, (1, 1))  # used long ago
    monkeypatch.setattr(module, "MAX_BYTES", kept.stat().st_size + 1)
    module._bound(str(kept.parent))
    assert kept.exists() and not old.exists()
    kept.write_bytes(b"not an npz")  # a broken entry is recomputed, not an error
    assert compose_stage(stage, tmp_path / "again.usda").cached == ()


@pytest.mark.parametrize(
    "sample, up, meters, said",
    [
        ("flag_field", "Z", 1.0, "upAxis 'Y', and the stage is upAxis 'Z'"),
        ("meadow", "Z", 1.0, "metersPerUnit 0.01, and the stage is metersPerUnit 1"),
        ("meadow", "Y", 0.01, "upAxis 'Z', and the stage is upAxis 'Y'"),
    ],
)
def test_an_asset_in_other_axes_or_units_is_one_line_naming_both(
    sample_stage, tmp_path, capfd, sample, up, meters, said
):
    """Its points would be used as authored: flags flat on the ground, plants a hundredth
    of their size. Until compose converts them, it refuses, and validate agrees."""
    source = Usd.Stage.Open(str(sample_stage(sample)))
    stage = Usd.Stage.CreateNew(str(tmp_path / "shot.usda"))
    UsdGeom.SetStageUpAxis(stage, up)
    UsdGeom.SetStageMetersPerUnit(stage, meters)
    stage.SetTimeCodesPerSecond(source.GetTimeCodesPerSecond())
    templates = stage.DefinePrim("/Templates")
    assets = sample_stage(sample).parent / "templates.usdc"
    templates.GetReferences().AddReference(str(assets), "/Templates")
    stage.GetRootLayer().Save()
    assert main(["validate", str(tmp_path / "shot.usda")]) == 1
    assert said in capfd.readouterr().out
    assert main(["compose", str(tmp_path / "shot.usda"), "-o", str(tmp_path / "out.usda")]) == 1
    err = capfd.readouterr().err.strip().splitlines()
    assert len(err) == 1 and said in err[0] and "templates.usdc" in err[0]


def test_a_shot_at_an_offset_previews_and_evaluates_in_its_own_time(crowd, capsys):
    folder, out = crowd
    shot = folder / "shot_offset.usda"
    layer = Sdf.Layer.CreateNew(str(shot))
    layer.subLayerPaths.append("./crowd.usda")
    layer.subLayerOffsets[0] = Sdf.LayerOffset(100.0)
    layer.Save()
    assert main(["preview", str(shot), "-o", str(folder / "at_112.png"), "--frame", "112"]) == 0
    assert main(["preview", str(out), "-o", str(folder / "at_12.png"), "--frame", "12"]) == 0
    through, direct = (np.asarray(Image.open(folder / f)) for f in ("at_112.png", "at_12.png"))
    assert np.array_equal(through, direct)
    assert main(["preview", str(shot), "-o", str(folder / "x.png"), "--frame", "12"]) == 1
    assert "101..124" in capsys.readouterr().err  # the shot's own range
    assert evaluate(shot)["templates"] == evaluate(out)["templates"]
    pages = [folder / "through.html", folder / "direct.html"]
    report(shot, pages[0])
    report(out, pages[1])
    through, direct = (re.findall(r"<img[^>]*>", page.read_text()) for page in pages)
    assert through == direct and len(through) > 5  # its preview frames too


def _velocity_misfit(file) -> float:
    """The largest gap, over instances and frames but the first and last, between an
    instance's velocities and the central difference of its points, over its top speed."""
    stage = Usd.Stage.Open(str(file))
    rate = stage.GetTimeCodesPerSecond()
    worst = 0.0
    for prim in instance_prims(stage):
        times = prim.GetAttribute("points").GetTimeSamples()
        assert prim.GetAttribute("velocities").GetTimeSamples() == times
        points = np.array([prim.GetAttribute("points").Get(t) for t in times], np.float64)
        velocities = np.array([prim.GetAttribute("velocities").Get(t) for t in times])
        central = (points[2:] - points[:-2]) / 2 * rate
        top = np.linalg.norm(central, axis=2).max()
        gap = np.linalg.norm(velocities[1:-1] - central, axis=2).max()
        worst = max(worst, gap / top)
    return worst


def test_every_instance_has_velocities_that_fit_its_points_after_an_edit_too(tmp_path, capfd):
    stage_file = make_stage(tmp_path, frames=60)
    out = tmp_path / "out.usda"
    compose_stage(stage_file, out)
    assert _velocity_misfit(out) < 0.01
    stage = Usd.Stage.Open(str(stage_file))
    stage.GetPrimAtPath("/World/Wind").GetAttribute("motionGraph:force").Set(
        Gf.Vec3f(0.1, 0, -0.7), 70
    )
    stage.Save()
    edited = compose_stage(stage_file, out)
    assert edited.replayed and "re-synthesized" in edited.redone
    assert _velocity_misfit(out) < 0.01  # the replayed frames and the ones either side
    # Without them: none, and the change composes afresh.
    args = ["compose", str(stage_file), "-o", str(out), "--no-velocities"]
    assert main(args) == 0
    assert "velocities changed (True -> False)" in capfd.readouterr().out
    composed = Usd.Stage.Open(str(out))
    assert not any(
        p.GetAttribute("velocities").HasAuthoredValue() for p in instance_prims(composed)
    )


def test_a_shot_that_references_the_output_is_read_under_its_prim(crowd, capsys):
    folder, out = crowd
    shot_file = folder / "shot_bg.usda"
    shot = Usd.Stage.CreateNew(str(shot_file))
    bg = shot.DefinePrim("/Shot/BG", "Xform")
    bg.GetReferences().AddReference(Sdf.Reference("./crowd.usda", layerOffset=Sdf.LayerOffset(50)))
    shot.Save()
    image = folder / "bg_62.png"
    plain = ["--no-guides", "--no-scenery"]  # (the input's ground is not referenced in)
    args = ["preview", str(shot_file), "-o", str(image), "--frame", "62", *plain]
    assert main(args) == 1
    assert "give --prim" in capsys.readouterr().err
    assert main([*args, "--prim", "/Shot/BG"]) == 0
    direct = ["preview", str(out), "-o", str(folder / "at_12b.png"), "--frame", "12"]
    assert main([*direct, *plain]) == 0
    a, b = (np.asarray(Image.open(folder / f)) for f in ("bg_62.png", "at_12b.png"))
    assert np.array_equal(a, b) and (a != a[0, 0]).any(axis=2).sum() > 100  # the crowd drawn
    capsys.readouterr()
    assert main(["evaluate", str(shot_file), "--prim", "/Shot/BG", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["templates"] == evaluate(out)["templates"]
    assert main(["evaluate", str(shot_file), "--prim", "/Shot/Nothing"]) == 1
    assert "--prim /Shot/Nothing: " in capsys.readouterr().err
