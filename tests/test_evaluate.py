"""`motiongraph evaluate`: figures with known answers, on outputs tampered with on purpose.

One small output is composed per session (conftest.composed_sheet); each test works on its
own copy of the folder (input, root layer and chunks) and edits the chunk layers, never the
input.
"""

import json
import shutil

import numpy as np
import pytest
from pxr import Sdf, Vt

from motiongraph.cli import main
from motiongraph.core.errors import MotionGraphError
from motiongraph.measure.evaluate import evaluate, format_table, loop_frames, read_output
from motiongraph.measure.figures import (
    group_constraint_error,
    nearest_duplicates,
    transitions_per_minute,
)
from motiongraph.usd.tokens import SOURCE_FRAMES
from motiongraph.usd.write import instance_path

FRAMES = 100  # output frames (make_stage's scene prim); the template has 60
TEMPLATE = "/Templates/Sheet"


@pytest.fixture
def out(composed_sheet, tmp_path):
    shutil.copytree(composed_sheet, tmp_path / "copy")
    return tmp_path / "copy" / "out.usda"


def chunk_with(out, name):
    """The chunk layer of OUT that holds instance `name`, and the instance's prim path."""
    root = Sdf.Layer.FindOrOpen(str(out))
    path = Sdf.Path(instance_path(name))
    for sub in root.subLayerPaths[:-1]:
        layer = Sdf.Layer.FindOrOpen(root.ComputeAbsolutePath(sub))
        if layer.GetPrimAtPath(path):
            return layer, path
    raise AssertionError(f"no chunk holds {name}")


def edit_points(out, name, time, change):
    layer, path = chunk_with(out, name)
    attr = path.AppendProperty("points")
    points = np.asarray(layer.QueryTimeSample(attr, time), dtype=np.float32).copy()
    layer.SetTimeSample(attr, time, Vt.Vec3fArray.FromNumpy(change(points)))
    layer.Save()


def template_entry(report):
    (entry,) = [t for t in report["templates"] if t["path"] == TEMPLATE]
    return entry


def instance_entry(report, name):
    (row,) = [r for r in template_entry(report)["perInstance"] if r["name"] == name]
    return row


def test_untouched_output_has_every_figure_for_the_method_and_both_baselines(out):
    report = evaluate(out)
    entry = template_entry(report)
    assert entry["instances"] == 4 and report["frames"] == FRAMES
    assert not report["inputChanged"]
    for variant in ("method", "loop", "oneGroup"):
        figures = entry[variant]
        assert set(figures) == {
            "pops",
            "cracks",
            "strain",
            "strain99",
            "strain50",
            "constraintError",
            "transitionsPerMinute",
            "coverage",
            "overlap",
            "repetition",
            "wholeReplays",
            "longestStill",
            "asSource",
        }
        assert 0 < figures["coverage"] <= 1
        assert figures["longestStill"] == 1  # every walk moves
        assert figures["constraintError"] >= entry["bestConstraintError"] - 1e-9
    # the loop plays source frames only: nothing to crack, nothing but the source shown
    assert entry["loop"]["cracks"] == 0 and entry["loop"]["asSource"] == 1
    assert entry["loop"]["strain"] == 0
    method = entry["method"]
    assert 0 <= method["strain50"] <= method["strain99"] <= method["strain"]
    assert entry["method"]["asSource"] < 1  # its transitions blend
    text = format_table(report)
    assert TEMPLATE in text and "overall: 4 instances" in text and "one group" in text


def test_a_pop_made_on_purpose_is_counted(out):
    name = read_output(out).instances[0].name
    before = instance_entry(evaluate(out), name)["method"]["pops"]
    edit_points(out, name, 50.0, lambda p: p + np.float32([5.0, 0.0, 0.0]))
    report = evaluate(out)
    assert instance_entry(report, name)["method"]["pops"] > before
    assert instance_entry(report, name)["method"]["pops"] >= 1 / FRAMES
    assert template_entry(report)["method"]["pops"] > 0
    # a rigid shift stretches no edge
    assert instance_entry(report, name)["method"]["cracks"] == 0


def test_a_crack_made_on_purpose_is_counted(out):
    name = read_output(out).instances[1].name

    def pull(points):
        points[-1] += np.float32([0.0, 10.0, 0.0])
        return points

    before = instance_entry(evaluate(out), name)["method"]["cracks"]
    edit_points(out, name, 30.0, pull)
    report = evaluate(out)
    assert instance_entry(report, name)["method"]["cracks"] > before
    assert instance_entry(report, name)["method"]["cracks"] >= 1 / FRAMES
    assert template_entry(report)["method"]["cracks"] > 0
    # the pulled vertex's edges are strained past the crack's 5%, and the template's
    # largest strain is its worst instance's
    pulled = instance_entry(report, name)["method"]["strain"]
    assert pulled > 0.05
    rows = template_entry(report)["perInstance"]
    assert template_entry(report)["method"]["strain"] == max(r["method"]["strain"] for r in rows)


def test_two_identical_neighbours_raise_the_overlap(out):
    members = [i for i in read_output(out).instances if i.template == TEMPLATE]
    nearest = nearest_duplicates(members)
    a, b = 0, int(nearest[0][0])
    before = template_entry(evaluate(out))["method"]["overlap"]
    layer_a, path_a = chunk_with(out, members[a].name)
    source = path_a.AppendProperty(SOURCE_FRAMES)
    samples = {
        t: layer_a.QueryTimeSample(source, t) for t in layer_a.ListTimeSamplesForPath(source)
    }
    layer_b, path_b = chunk_with(out, members[b].name)
    for t, value in samples.items():
        layer_b.SetTimeSample(path_b.AppendProperty(SOURCE_FRAMES), t, value)
    layer_b.Save()
    report = evaluate(out)
    pairs = sum(len(row) for row in nearest)
    shared = int(b in nearest[a]) + int(a in nearest[b])  # ordered pairs of the two
    assert template_entry(report)["method"]["overlap"] >= shared / pairs - 1e-9
    assert template_entry(report)["method"]["overlap"] > before
    assert instance_entry(report, members[a].name)["method"]["overlap"] >= 1 / len(nearest[a])


def test_loop_transitions_per_minute_count_its_wraps(out):
    report = evaluate(out)
    entry = template_entry(report)
    count, fps = entry["templateFrames"], report["timeCodesPerSecond"]
    minutes = FRAMES / fps / 60
    wraps = []
    for row in entry["perInstance"]:
        u = np.arange(1, FRAMES)
        wrapped = int(np.count_nonzero((u + row["loopOffset"]) % count == 0))
        wraps.append(wrapped)
        assert row["loop"]["transitionsPerMinute"] == pytest.approx(wrapped / minutes)
    assert entry["loop"]["transitionsPerMinute"] == pytest.approx(np.mean(wraps) / minutes)
    assert min(wraps) >= 1  # 100 output frames of a 60-frame clip wrap at least once
    # the offsets are the seeded Generator's and the same on every run
    again = template_entry(evaluate(out))["perInstance"]
    assert [r["loopOffset"] for r in again] == [r["loopOffset"] for r in entry["perInstance"]]


def test_transitions_and_loop_frames_by_hand():
    frames = np.array([[3, 3], [4, 4], [5, 9], [6, 10], [2, 2]])
    # group 0 jumps once (6 -> 2), group 1 twice (4 -> 9, 10 -> 2): 1.5 on average
    minutes = 5 / 24 / 60
    assert transitions_per_minute(frames, 24) == pytest.approx(1.5 / minutes)
    assert transitions_per_minute(frames[:, 0], 24) == pytest.approx(1.0 / minutes)
    np.testing.assert_array_equal(loop_frames(3, 6, 4), [3, 0, 1, 2, 3, 0])


def test_cli_json_and_a_file_that_is_not_an_output(out, capsys):
    assert main(["evaluate", str(out), "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    entry = template_entry(report)
    for variant in ("method", "loop", "oneGroup"):
        assert "constraintError" in entry[variant] and "pops" in entry[variant]
    assert main(["evaluate", str(out)]) == 0
    assert "constraint error" in capsys.readouterr().out

    stage_file = out.parent / "scene.usda"
    assert main(["evaluate", str(stage_file)]) == 1
    error = capsys.readouterr().err.strip().splitlines()
    assert len(error) == 1
    assert str(stage_file) in error[0] and "motiongraph compose" in error[0]
    with pytest.raises(MotionGraphError, match="must be an output of `motiongraph compose`"):
        evaluate(stage_file)


@pytest.fixture
def two_groups(tmp_path):
    """The test stage with its sheet asked for 2 vertex groups, composed with seed 5."""
    from pxr import Usd
    from stages import make_stage

    from motiongraph.compose.compose_stage import compose_stage

    stage_file = make_stage(tmp_path, frames=60)
    stage = Usd.Stage.Open(str(stage_file))
    stage.GetPrimAtPath(TEMPLATE).GetAttribute("motionGraph:vertexGroups").Set(2)
    stage.Save()
    compose_stage(stage_file, tmp_path / "out.usda", seed=5)
    return tmp_path / "out.usda"


def test_repetition_counts_each_groups_own_replays_by_its_moving_vertices(two_groups):
    """Constructed walks: one instance's largest group loops a 30-frame stretch while
    every other group walks on fresh frames. No whole-instance replay, yet the largest
    group's vertices replay what a loop would: evaluate counts them, weighted by the moving
    vertices the group holds, as the definition does frame by frame."""
    from motiongraph.analysis import analyze
    from motiongraph.core import metrics

    out = two_groups
    read = read_output(out)
    template = read.data.templates[TEMPLATE]
    layer = analyze(template)
    assert layer.group_count == 2
    weights = metrics.group_weights(template.points, layer.labels, 2)
    big = int(np.argmax(weights))
    name = read.instances[0].name
    layer, path = chunk_with(out, name)
    attr = path.AppendProperty(SOURCE_FRAMES)
    start = int(template.times[0])
    u = np.arange(FRAMES)
    loop = u % 30  # replays from output frame 30 on
    fresh = np.random.default_rng(1).integers(0, template.frame_count, FRAMES)  # no replay
    columns = [loop if g == big else fresh for g in range(weights.size)]
    for k, t in enumerate(read.times):
        value = Vt.IntArray([int(c[k]) + start for c in columns])
        layer.SetTimeSample(attr, float(t), value)
    layer.Save()
    row = instance_entry(evaluate(out), name)["method"]
    stretch = int(2.0 * read.data.time_codes_per_second)
    replayed = np.zeros(FRAMES, bool)
    for shift in range(3, FRAMES):  # the definition: a window equal to one played before
        for lo in range(shift, FRAMES - stretch + 1):
            window = np.arange(lo, lo + stretch)
            if (np.abs(loop[window] - loop[window - shift]) <= 2).all():
                replayed[window] = True
    assert row["repetition"] == pytest.approx(weights[big] * replayed.mean())
    assert row["repetition"] > 0.2 and row["wholeReplays"] == 0.0


def test_evaluate_says_each_template_done_and_only_on_a_terminal(out, capfd):
    said = []
    evaluate(out, progress=said.append)
    assert said[0] == f"evaluating {out}: reading it"
    assert said[-1].startswith("evaluated 1/1 templates (/Templates/Sheet, ")
    assert main(["evaluate", str(out)]) == 0
    assert capfd.readouterr().err == ""  # not a terminal: the report alone


def test_constraint_error_is_weighted_by_the_vertices_each_group_moves():
    """A corner of 23 vertices on the constraint's frame cannot make the other 402, which
    play far from it, look as if they followed it."""
    features = np.array([[0.0, 0, 0], [1.0, 0, 0]])
    constraint = np.zeros((50, 3))
    frames = np.stack([np.ones(50, int), np.zeros(50, int)], axis=1)  # (L, G)
    weights = np.array([402, 23]) / 425
    error = group_constraint_error(features, frames, constraint, weights)
    assert error == pytest.approx(402 / 425)
    still = group_constraint_error(features, frames, constraint, np.zeros(2))
    assert still == pytest.approx(0.5)  # nothing moves: the groups count alike
