"""`motiongraph compose` end to end on a small stage."""

import os

import numpy as np
from pxr import Usd, UsdGeom
from stages import make_stage

from motiongraph.cli import main
from motiongraph.compose_stage import compose_stage


def instance_prims(stage):
    scope = stage.GetPrimAtPath("/MotionGraph/Instances")
    return list(scope.GetChildren()) if scope else []


def points_of(file):
    stage = Usd.Stage.Open(str(file))
    return {
        p.GetName(): np.array([np.asarray(p.GetAttribute("points").Get(t)) for t in range(1, 101)])
        for p in instance_prims(stage)
    }


def test_output_opens_with_every_frame_and_hidden_templates(tmp_path):
    out = tmp_path / "out" / "crowd.usda"
    result = compose_stage(make_stage(tmp_path, frames=90), out)
    assert result.instances == 4 and result.frames == 100
    stage = Usd.Stage.Open(str(out))
    assert (stage.GetStartTimeCode(), stage.GetEndTimeCode()) == (1, 100)
    prims = instance_prims(stage)
    assert len(prims) == 4
    template = stage.GetPrimAtPath("/Templates/Sheet")
    assert UsdGeom.Imageable(template).ComputeVisibility() == UsdGeom.Tokens.invisible
    for prim in prims:
        assert UsdGeom.Imageable(prim).ComputeVisibility() == UsdGeom.Tokens.inherited
        mesh = UsdGeom.Mesh(prim)
        assert len(mesh.GetFaceVertexCountsAttr().Get()) == 28  # through the reference
        for name in ("points", "extent", "motionGraph:sourceFrames"):
            samples = prim.GetAttribute(name).GetTimeSamples()
            assert samples == list(np.arange(1.0, 101.0)), name
        for t in (1, 50, 100):
            points = np.asarray(mesh.GetPointsAttr().Get(t))
            lo, hi = np.asarray(mesh.GetExtentAttr().Get(t))
            assert np.all(points >= lo - 1e-6) and np.all(points <= hi + 1e-6)
            frames = np.asarray(prim.GetAttribute("motionGraph:sourceFrames").Get(t))
            assert np.all((frames >= 1) & (frames <= 90))


def test_same_seed_same_values_with_one_and_two_workers(tmp_path):
    stage_file = make_stage(tmp_path, frames=90)
    one, two = tmp_path / "one.usda", tmp_path / "two.usda"
    compose_stage(stage_file, one, seed=3, workers=1)
    compose_stage(stage_file, two, seed=3, workers=2)
    a, b = points_of(one), points_of(two)
    assert a.keys() == b.keys()
    for name in a:
        np.testing.assert_array_equal(a[name], b[name])
    compose_stage(stage_file, tmp_path / "other.usda", seed=4)
    other = points_of(tmp_path / "other.usda")
    assert any(not np.array_equal(a[n], other[n]) for n in a)


def test_rerun_replaces_the_output_cleanly(tmp_path):
    stage_file = make_stage(tmp_path, frames=90)
    out = tmp_path / "crowd.usda"
    assert main(["compose", str(stage_file), "-o", str(out), "-q", "--seed", "1"]) == 0
    assert main(["compose", str(stage_file), "-o", str(out), "-q", "--seed", "2"]) == 0
    runs = os.listdir(tmp_path / "crowd.usda.motiongraph")
    assert len(runs) == 1
    stage = Usd.Stage.Open(str(out))
    assert stage.GetRootLayer().customLayerData["motiongraph:seed"] == 2


def test_cli_summary_and_bad_options(tmp_path, capsys):
    stage_file = make_stage(tmp_path, frames=90)
    out = tmp_path / "crowd.usda"
    assert main(["compose", str(stage_file), "-o", str(out), "--frames", "40", "-q"]) == 0
    summary = capsys.readouterr().out
    assert "4 instances x 40 frames" in summary and "MB" in summary
    assert main(["compose", str(stage_file), "-o", str(out), "--frames", "0"]) == 2
    assert main(["compose", str(stage_file), "-o", str(stage_file)]) == 1
