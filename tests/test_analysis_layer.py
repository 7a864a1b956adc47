"""`motiongraph analyze` writes the analysis as a USD layer that reads back and is reused."""

import json
import os

import numpy as np
from pxr import Usd, UsdGeom
from stages import make_stage

from motiongraph.cli import main
from motiongraph.compose.analyze_stage import analyze_stage


def test_layer_round_trips_the_analysis(tmp_path):
    stage_file = make_stage(tmp_path, frames=90)
    out = tmp_path / "analysis.usdc"
    first = analyze_stage(stage_file, out)
    again = analyze_stage(out)
    assert again.reused == {"/Templates/Sheet"}
    a, b = first.layers["/Templates/Sheet"], again.layers["/Templates/Sheet"]
    np.testing.assert_array_equal(a.labels, b.labels)
    assert a.data_hash == b.data_hash and a.components == b.components
    for ga, gb in zip(a.groups, b.groups, strict=True):
        for field in ("vertices", "kept", "sources", "targets", "blends"):
            np.testing.assert_array_equal(getattr(ga, field), getattr(gb, field))
        np.testing.assert_allclose(ga.costs, gb.costs, rtol=1e-6)
        assert ga.threshold == np.float32(gb.threshold)


def test_layer_shows_groups_in_usdview_terms(tmp_path):
    out = tmp_path / "analysis.usdc"
    analyze_stage(make_stage(tmp_path, frames=90), out)
    stage = Usd.Stage.Open(str(out))
    prim = stage.GetPrimAtPath("/Templates/Sheet")
    display = prim.GetVariantSets().GetVariantSet("motionGraphDisplay")
    assert display.GetVariantSelection() == "none"  # the debug display is opted into
    display.SetVariantSelection("groups")
    imageable = UsdGeom.Imageable(prim)
    subsets = UsdGeom.Subset.GetGeomSubsets(imageable, familyName="motionGraph:vertexGroups")
    assert subsets and all(s.GetElementTypeAttr().Get() == "point" for s in subsets)
    # A partition: every vertex in exactly one group, from the clip's first time code (the
    # points exist only at time codes, and so do the indices).
    first = prim.GetAttribute("points").GetTimeSamples()[0]
    indices = np.concatenate([np.asarray(s.GetIndicesAttr().Get(first)) for s in subsets])
    np.testing.assert_array_equal(np.sort(indices), np.arange(40))
    family = UsdGeom.Subset.GetFamilyType(imageable, "motionGraph:vertexGroups")
    assert family == UsdGeom.Tokens.partition
    valid, reason = UsdGeom.Subset.ValidateFamily(
        imageable, UsdGeom.Tokens.point, "motionGraph:vertexGroups"
    )
    assert valid, reason
    colors = UsdGeom.PrimvarsAPI(prim).GetPrimvar("displayColor")
    assert colors.GetInterpolation() == "vertex" and len(colors.Get()) == 40
    layer = stage.GetRootLayer()
    assert layer.subLayerPaths[0] == "./scene.usda"
    assert layer.customLayerData["motiongraph:contractVersion"] == 1
    assert UsdGeom.GetStageUpAxis(stage) == "Y"


def test_stale_analysis_is_recomputed(tmp_path):
    stage_file = make_stage(tmp_path, frames=90)
    out = tmp_path / "analysis.usdc"
    analyze_stage(stage_file, out)
    stage = Usd.Stage.Open(str(stage_file))
    stage.GetPrimAtPath("/Templates/Sheet").GetAttribute("motionGraph:window").Set(2)
    stage.Save()
    assert analyze_stage(out).reused == frozenset()


def test_cli_analyze_then_inspect_json(tmp_path, capsys):
    stage_file = make_stage(tmp_path, frames=90)
    out = tmp_path / "analysis.usdc"
    assert main(["analyze", str(stage_file), "-o", str(out), "--quiet"]) == 0
    assert "wrote" in capsys.readouterr().out
    assert main(["inspect", str(out), "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    (template,) = report["templates"]
    assert template["analysis"] == "stored"
    assert template["vertices"] == 40 and template["frames"] == 90
    assert sum(g["vertices"] for g in template["vertexGroups"]) == 40
    assert report["scatters"][0]["counts"] == [4]
    assert report["arrows"][0]["forceKeys"] == {"count": 2, "first": 1.0, "last": 50.0}


def test_cli_inspect_text(tmp_path, capsys):
    assert main(["inspect", str(make_stage(tmp_path, frames=90))]) == 0
    text = capsys.readouterr().out
    assert "template /Templates/Sheet" in text and "transitions" in text


def test_analyze_refuses_to_write_over_its_input(tmp_path, capsys):
    stage_file = make_stage(tmp_path, frames=90)
    before = stage_file.read_bytes()
    assert main(["analyze", str(stage_file), "-o", str(stage_file)]) == 1
    assert "input files are never written" in capsys.readouterr().err
    assert stage_file.read_bytes() == before


def test_rerun_replaces_the_output_and_leaves_no_temporary_files(tmp_path):
    stage_file = make_stage(tmp_path, frames=90)
    out = tmp_path / "analysis.usdc"
    assert main(["analyze", str(stage_file), "-o", str(out), "-q"]) == 0
    assert main(["analyze", str(stage_file), "-o", str(out), "-q"]) == 0
    assert sorted(os.listdir(tmp_path)) == ["analysis.usdc", "scene.usda"]


def test_a_failed_write_leaves_nothing_behind(tmp_path):
    from motiongraph.usd.files import atomic_layer

    existing = tmp_path / "kept.usda"
    existing.write_text("#usda 1.0\n")
    for output in (existing, tmp_path / "new" / "made.usdc"):
        try:
            with atomic_layer(str(output)) as layer:
                layer.comment = "half written"
                raise RuntimeError("the run fails here")
        except RuntimeError:
            pass
    assert existing.read_text() == "#usda 1.0\n"
    assert sorted(os.listdir(tmp_path)) == ["kept.usda"]


def test_output_folder_is_made_when_missing(tmp_path):
    out = tmp_path / "out" / "analysis.usda"
    analyze_stage(make_stage(tmp_path, frames=90), out)
    assert out.exists()
    assert Usd.Stage.Open(str(out)).GetPrimAtPath("/Templates/Sheet")
