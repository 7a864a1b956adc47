"""Incremental compose: a rerun after an edit redoes only what the edit touched."""

import os
import shutil

import numpy as np
import pytest
from pxr import Gf, Sdf, Usd, UsdGeom, Vt
from stages import (
    define_flight,
    define_template,
    make_stage,
    played_features,
    points_of,
    turning_stage,
)

from motiongraph.cli import main
from motiongraph.compose import chunks, method, phases
from motiongraph.compose.compose_stage import compose_stage
from motiongraph.core import metrics
from motiongraph.core.errors import StageFileError
from motiongraph.scene import design_scene
from motiongraph.synthesis.params import PlaybackParams
from motiongraph.usd.read import read_stage


def edit(file, change):
    stage = Usd.Stage.Open(str(file))
    change(stage)
    stage.Save()


def set_value(file, prim, name, value, time=None):
    """Save `value` as prim's attribute `name`, keyed at `time` (or as its default)."""
    when = Usd.TimeCode.Default() if time is None else time
    edit(file, lambda stage: stage.GetPrimAtPath(prim).GetAttribute(name).Set(value, when))


def set_counts(stage, *counts):
    counts_attr = stage.GetPrimAtPath("/World/Scatter").GetAttribute("motionGraph:counts")
    counts_attr.Set(Vt.IntArray(list(counts)))


def first_difference(before, after):
    """The first frame at which each instance's points differ (None: never)."""
    result = {}
    for name, points in after.items():
        differs = np.flatnonzero(np.abs(points - before[name]).max(axis=(1, 2)) > 0)
        result[name] = int(differs[0]) if differs.size else None
    return result


def test_a_late_force_key_leaves_every_frame_before_its_window_as_it_was(tmp_path):
    file = turning_stage(tmp_path, "fixed")
    out = tmp_path / "out.usda"
    compose_stage(file, out)
    before = points_of(out, 160)

    def turn_back(stage):  # the arrow turns back to +X from frame 110 (was: stays at +Z)
        force = stage.GetPrimAtPath("/World/Wind").GetAttribute("motionGraph:force")
        force.Set(Gf.Vec3f(0, 0, 0.6), 110)
        force.Set(Gf.Vec3f(0.6, 0, 0), 125)
        force.Set(Gf.Vec3f(0.6, 0, 0), 160)

    edit(file, turn_back)
    result = compose_stage(file, out)
    assert result.redone.startswith("edited: 0 kept, 8 re-synthesized")
    after = points_of(out, 160)
    changed = first_difference(before, after)
    for name, first in changed.items():
        assert first is None or first >= result.replayed[name][0], name
    assert sum(first is not None for first in changed.values()) >= 6
    # Most instances keep the start of their motion: the margin before the edited key is
    # widened only where the walk needs a longer run-up to meet the new flow (a walk plays
    # on 1.5 s after each transition, so some do).
    assert sum(lo > 0 for lo, _ in result.replayed.values()) >= 5

    # The edited frames follow the new flow, as a fresh compose would.
    data = read_stage(file)
    instances, _ = design_scene(data, 160, 1.0)
    features = played_features(out, data, instances)
    for inst in instances:
        played = features[inst.name][135:]
        to_new = np.linalg.norm(played - inst.constraint[145], axis=1).mean()
        to_old = np.linalg.norm(played - inst.constraint[100], axis=1).mean()
        assert to_new < to_old, inst.name


def test_an_edited_result_meets_the_quality_bars_of_a_fresh_one(tmp_path):
    file = turning_stage(tmp_path, "fixed")
    out, fresh = tmp_path / "out.usda", tmp_path / "fresh.usda"
    compose_stage(file, out)
    set_value(file, "/World/Wind", "motionGraph:force", Gf.Vec3f(0.5, 0, 0.3), 120)
    compose_stage(file, out)
    compose_stage(file, fresh)
    data = read_stage(file)
    source = data.templates["/Templates/Sheet"].points
    from motiongraph.core.mesh_edges import mesh_edges

    edges = mesh_edges(data.templates["/Templates/Sheet"])
    for output in (out, fresh):
        for name, points in points_of(output, 160).items():
            assert metrics.pop_share(points, source) == 0, (output.name, name)
            assert metrics.crack_share(points, source, edges) == 0, (output.name, name)


def test_instances_outside_an_arrows_radius_keep_their_motion(tmp_path):
    file = turning_stage(tmp_path, "fixed")

    def add_gust(stage):
        gust = stage.DefinePrim("/World/Gust", "MotionGraphForceArrow")
        UsdGeom.XformCommonAPI(gust).SetTranslate((-10, 0, -10))
        gust.GetAttribute("motionGraph:radius").Set(8.0)
        gust.GetAttribute("motionGraph:force").Set(Gf.Vec3f(0, 0, 0.9))

    edit(file, add_gust)
    out = tmp_path / "out.usda"
    compose_stage(file, out)
    before = points_of(out)
    set_value(file, "/World/Gust", "motionGraph:force", Gf.Vec3f(0.9, 0, 0))
    result = compose_stage(file, out)
    data = read_stage(file)
    instances, _ = design_scene(data, 100, 1.0)
    corner = np.array([-10.0, 0, -10])
    inside = {i.name for i in instances if np.linalg.norm(i.translations[0] - corner) < 8}
    assert 0 < len(inside) < len(instances)
    changed = first_difference(before, points_of(out))
    for name, first in changed.items():
        if name not in inside:
            assert first is None, name
    assert any(changed[name] is not None for name in inside)
    assert f"{len(instances) - len(inside)} kept" in result.redone


def test_a_template_edit_recomposes_only_its_instances(tmp_path):
    file = make_stage(tmp_path, frames=90)

    def add_second_template(stage):
        define_template(stage, "/Templates/Other", frames=90, seed=5)
        scatter = stage.GetPrimAtPath("/World/Scatter")
        scatter.GetRelationship("motionGraph:templates").AddTarget(Sdf.Path("/Templates/Other"))
        set_counts(stage, 4, 3)

    edit(file, add_second_template)
    out = tmp_path / "out.usda"
    compose_stage(file, out)
    before = points_of(out)

    def bend_other(stage):
        attr = stage.GetPrimAtPath("/Templates/Other").GetAttribute("points")
        for t in attr.GetTimeSamples():
            attr.Set(Vt.Vec3fArray.FromNumpy(1.1 * np.asarray(attr.Get(t))), t)

    edit(file, bend_other)
    result = compose_stage(file, out)
    assert "4 kept, 0 re-synthesized, 3 new" in result.redone
    for name, first in first_difference(before, points_of(out)).items():
        assert (first is None) == name.startswith("Sheet_"), name


def test_adding_instances_to_a_scatter_keeps_the_old_ones(tmp_path):
    file = make_stage(tmp_path, frames=90)
    out = tmp_path / "out.usda"
    compose_stage(file, out)
    before = points_of(out)
    edit(file, lambda stage: set_counts(stage, 7))
    result = compose_stage(file, out)
    after = points_of(out)
    assert len(after) == 7 and "4 kept, 0 re-synthesized, 3 new" in result.redone
    for name, points in before.items():
        assert np.array_equal(after[name], points), name


def test_a_longer_output_keeps_the_frames_it_had(tmp_path):
    file = make_stage(tmp_path, frames=90)
    out = tmp_path / "out.usda"
    compose_stage(file, out)
    before = points_of(out)
    result = compose_stage(file, out, frames=130)
    after = points_of(out, 130)
    assert "0 kept, 4 re-synthesized" in result.redone
    # Replayed: from the one-second margin before frame 100, less the pop guard's reach.
    assert all(lo >= 100 - 24 - PlaybackParams().span_margin for lo, _ in result.replayed.values())
    for name, points in before.items():
        lo = result.replayed[name][0]
        assert np.array_equal(after[name][:lo], points[:lo]), name
    assert Usd.Stage.Open(str(out)).GetEndTimeCode() == 130
    compose_stage(file, out, frames=60)
    for name, points in points_of(out, 60).items():
        assert np.array_equal(points, before[name][:60]), name
    stage = Usd.Stage.Open(str(out))
    prim = stage.GetPrimAtPath(f"/MotionGraph/Instances/{name}")
    assert prim.GetAttribute("points").GetTimeSamples() == list(np.arange(1.0, 61.0))


def test_nothing_changed_reuses_every_chunk_and_fresh_redoes_all(tmp_path, capsys):
    file = make_stage(tmp_path, frames=90)
    out = tmp_path / "out.usda"
    assert main(["compose", str(file), "-o", str(out), "-q"]) == 0
    assert "composed afresh (no earlier result)" in capsys.readouterr().out
    before = points_of(out)
    assert main(["compose", str(file), "-o", str(out), "-q"]) == 0
    assert "4 kept, 0 re-synthesized, 0 new; 1 of 1 chunks reused" in capsys.readouterr().out
    assert main(["compose", str(file), "-o", str(out), "-q", "--fresh"]) == 0
    assert "composed afresh (--fresh)" in capsys.readouterr().out
    assert main(["compose", str(file), "-o", str(out), "-q", "--seed", "9"]) == 0
    assert "composed afresh (seed changed (0 -> 9))" in capsys.readouterr().out
    assert len(os.listdir(tmp_path / "out.usda.motiongraph")) == 1
    after = points_of(out)
    assert before.keys() == after.keys()


def test_a_failed_edit_leaves_the_earlier_output_as_it_was(tmp_path, monkeypatch):
    file = make_stage(tmp_path, frames=90)
    out = tmp_path / "out.usda"
    compose_stage(file, out)
    folder = tmp_path / "out.usda.motiongraph"
    runs, root = os.listdir(folder), out.read_bytes()
    before = points_of(out)
    edit(file, lambda stage: set_counts(stage, 6))

    def broken(*args, **kwargs):
        raise StageFileError("disk full")

    monkeypatch.setattr(chunks, "write_chunk", broken)
    with pytest.raises(StageFileError):
        compose_stage(file, out)
    assert os.listdir(folder) == runs and out.read_bytes() == root
    after = points_of(out)
    assert all(np.array_equal(after[name], before[name]) for name in before)


def test_an_unreadable_state_composes_afresh(tmp_path):
    file = make_stage(tmp_path, frames=90)
    out = tmp_path / "out.usda"
    compose_stage(file, out)
    (state,) = (tmp_path / "out.usda.motiongraph").glob("run-*/state.npz")
    state.write_bytes(b"not a state")
    assert "state.npz is truncated or corrupt" in compose_stage(file, out).redone
    assert "4 kept" in compose_stage(file, out).redone


def test_a_template_feature_edit_replans_its_instances(tmp_path):
    file = make_stage(tmp_path, frames=90)
    out = tmp_path / "out.usda"
    compose_stage(file, out)
    set_value(file, "/Templates/Sheet", "motionGraph:feature", Gf.Vec3f(0, 0, 0.5), 1)
    assert "0 kept, 0 re-synthesized, 4 new" in compose_stage(file, out).redone


def test_an_edit_gives_the_same_values_with_one_and_two_workers(tmp_path):
    file = turning_stage(tmp_path, "fixed")
    edit(file, lambda stage: set_counts(stage, 30))  # two chunks: written by two workers
    one, two = tmp_path / "one.usda", tmp_path / "two.usda"
    compose_stage(file, one)
    compose_stage(file, two)
    set_value(file, "/World/Wind", "motionGraph:force", Gf.Vec3f(0.3, 0, 0.5), 120)
    a = compose_stage(file, one, workers=1)
    b = compose_stage(file, two, workers=2)
    assert a.redone == b.redone and "re-synthesized" in a.redone
    before, after = points_of(one, 160), points_of(two, 160)
    assert all(np.array_equal(before[name], after[name]) for name in before)


def test_a_path_edit_recomposes_its_instances_and_keeps_the_scatters(tmp_path):
    file = make_stage(tmp_path, frames=90)

    edit(file, lambda stage: define_flight(stage, frames=90, speed=0.2))
    out = tmp_path / "out.usda"
    compose_stage(file, out)
    before = points_of(out)
    set_value(file, "/World/Flight", "motionGraph:speed", 0.5)
    result = compose_stage(file, out)
    assert "4 kept" in result.redone and set(result.replayed) <= {"Bird_0000", "Bird_0001"}
    for name, first in first_difference(before, points_of(out)).items():
        if name.startswith("Sheet_"):
            assert first is None, name
    stage = Usd.Stage.Open(str(out))
    xform = UsdGeom.Xformable(stage.GetPrimAtPath("/MotionGraph/Instances/Bird_0000"))
    x = [xform.ComputeLocalToWorldTransform(t).ExtractTranslation()[0] for t in (1, 2)]
    assert np.isclose(x[1] - x[0], 0.5 * 1.0 / 24, rtol=1e-4)  # the new speed (maxSpeed 1)


def test_removing_instances_drops_them_and_keeps_the_rest(tmp_path):
    file = make_stage(tmp_path, frames=90)
    edit(file, lambda stage: set_counts(stage, 6))
    out = tmp_path / "out.usda"
    compose_stage(file, out)
    before = points_of(out)
    edit(file, lambda stage: set_counts(stage, 4))
    result = compose_stage(file, out)
    assert "4 kept, 0 re-synthesized, 0 new, 2 removed" in result.redone
    after = points_of(out)
    assert sorted(after) == [f"Sheet_{n:04d}" for n in range(4)]
    assert all(np.array_equal(after[name], before[name]) for name in after)


def test_a_rerun_with_nothing_to_plan_works_with_two_workers(tmp_path):
    file = make_stage(tmp_path, frames=90)
    out = tmp_path / "out.usda"
    compose_stage(file, out)
    assert "4 kept" in compose_stage(file, out, workers=2).redone


def test_an_unreadable_earlier_chunk_is_not_reused(tmp_path):
    file = make_stage(tmp_path, frames=90)
    out = tmp_path / "out.usda"
    compose_stage(file, out)
    (chunk,) = (tmp_path / "out.usda.motiongraph").glob("run-*/chunk_0000.usdc")
    chunk.write_bytes(b"PXR-USDC broken")
    edit(file, lambda stage: set_counts(stage, 5))
    redone = compose_stage(file, out).redone  # composed afresh, saying why
    assert redone.startswith("composed afresh (the earlier run is not reused: ")
    assert "chunk_0000.usdc cannot be read as USD" in redone


def test_composing_an_arrow_edit_layer_edits_the_earlier_result(tmp_path):
    file = turning_stage(tmp_path, "fixed")
    out = tmp_path / "out.usda"
    compose_stage(file, out)
    layer = tmp_path / "edit.usda"
    args = ["arrow", "set", str(file), "/World/Wind", "-o", str(layer), "--time", "150"]
    assert main([*args, "--force", "0.6", "0", "0"]) == 0
    result = compose_stage(layer, out)
    assert result.redone.startswith("edited: 0 kept, 8 re-synthesized")
    # The curve changes from frame 86 on; a walk that cannot meet the new constraint within
    # the 1 s margin re-solves over 4 s, back to the start, so only some keep early frames.
    assert any(lo > 0 for lo, _ in result.replayed.values())
    assert all(hi == 160 for _, hi in result.replayed.values())


def test_a_key_that_leaves_the_curve_as_it_was_changes_nothing(tmp_path):
    """A key added on a linear span at the value the curve has there splits the span: the
    curve is the same but for float rounding, which must not count as an edit."""
    file = turning_stage(tmp_path, "fixed")
    out = tmp_path / "out.usda"
    compose_stage(file, out)
    stage = Usd.Stage.Open(str(file))
    force = stage.GetPrimAtPath("/World/Wind").GetAttribute("motionGraph:force")
    value = force.Get(78.0)  # inside the 75 -> 85 turn, not a round number
    assert value != force.Get(75.0) and value != force.Get(85.0)
    set_value(file, "/World/Wind", "motionGraph:force", value, 78.0)
    result = compose_stage(file, out)
    assert result.redone.startswith("edited: 8 kept, 0 re-synthesized"), result.redone


def test_rounding_is_no_change_and_a_real_change_is():
    """Change detection ignores float rounding (a split interpolation span) in constraint,
    position and heading, and sees any change a viewer could."""
    from motiongraph.compose.edits import _changed_frames
    from motiongraph.compose.run_state import Record
    from motiongraph.scene.instance import Instance

    rng = np.random.default_rng(0)
    length = 50
    constraint = rng.uniform(-1, 1, (length, 3))
    translations = rng.uniform(-500, 500, (length, 3))
    yaws = rng.uniform(-180, 180, length)
    record = Record("/T", 0, 1.0, translations, yaws, constraint, [])

    def instance(constraint, translations, yaws):
        return Instance("T_0000", "/T", "/S", 0, translations, yaws, 1.0, constraint)

    rounded = [x * (1 + 1e-12) for x in (constraint, translations, yaws)]
    assert not _changed_frames(record, instance(*rounded)).any()
    moved = translations.copy()
    moved[30, 0] += 1e-3
    keyed = constraint.copy()
    keyed[40:, 2] += 1e-4
    changed = _changed_frames(record, instance(keyed, moved, yaws))
    np.testing.assert_array_equal(np.flatnonzero(changed), [30, *range(40, length)])


def test_a_result_of_other_code_composes_afresh(tmp_path, monkeypatch):
    """An upgrade's first run redoes what an older build made, instead of keeping its
    frames beside the new build's."""
    file = make_stage(tmp_path, frames=90)
    out = tmp_path / "out.usda"
    compose_stage(file, out)
    assert "4 kept" in compose_stage(file, out).redone
    monkeypatch.setattr(phases, "method_hash", lambda: "another build")
    redone = compose_stage(file, out).redone
    assert redone == "composed afresh (the earlier result was made by other motiongraph code)"
    assert "4 kept" in compose_stage(file, out).redone


def test_a_result_played_with_other_playback_parameters_composes_afresh(tmp_path):
    """Played whole, then in blocks: an edit would keep frames the other playback played,
    so the second run plays every frame anew (and the third, alike, keeps them)."""
    from motiongraph.compose.cache import PlaybackCache
    from motiongraph.synthesis.params import PlaybackParams

    file = make_stage(tmp_path, frames=90)
    out = tmp_path / "out.usda"
    compose_stage(file, out)
    blocks = PlaybackParams(block_frames=30)
    redone = compose_stage(file, out, cache=PlaybackCache(blocks)).redone
    assert redone == (
        "composed afresh (the earlier result was played with other playback parameters)"
    )
    assert "4 kept" in compose_stage(file, out, cache=PlaybackCache(blocks)).redone


def test_the_method_hash_follows_the_code_that_decides_outputs(tmp_path, monkeypatch):
    package = tmp_path / "motiongraph"
    shutil.copytree(method.PACKAGE, package)
    monkeypatch.setattr(method, "PACKAGE", package)
    hashes = [method.method_hash.__wrapped__()]
    for changed in ("viz/preview.py", "synthesis/playback.py", "core/kernels.py"):
        with open(package / changed, "a") as code:
            code.write("\n# a change\n")
        hashes.append(method.method_hash.__wrapped__())
    assert hashes[0] == hashes[1]  # what shows results decides nothing written
    assert len(set(hashes[1:])) == 3
