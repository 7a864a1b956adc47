"""`motiongraph compose` end to end on a small stage."""

import os
import subprocess
import sys

import numpy as np
import pytest
from pxr import Sdf, Usd, UsdGeom, Vt
from stages import (
    define_flight,
    instance_prims,
    make_stage,
    played_features,
    points_of,
    turning_stage,
)

from motiongraph.cli import main
from motiongraph.compose.compose_stage import compose_stage
from motiongraph.compose.executor import workers
from motiongraph.core import metrics
from motiongraph.scene import design_scene
from motiongraph.usd.read import read_stage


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


def test_a_callers_executor_gives_the_same_values(tmp_path):
    """The executor seam: any concurrent.futures Executor plans and writes the chunks (two
    chunks here), with the result of one process."""
    from concurrent.futures import ThreadPoolExecutor

    stage_file = make_stage(tmp_path, frames=90)
    stage = Usd.Stage.Open(str(stage_file))
    ground = stage.GetPrimAtPath("/World/Ground").GetAttribute("points")
    ground.Set(Vt.Vec3fArray([p * 2 for p in ground.Get()]))  # room for 30
    stage.GetPrimAtPath("/World/Scatter").GetAttribute("motionGraph:counts").Set(Vt.IntArray([30]))
    stage.Save()
    one, pooled = tmp_path / "one.usda", tmp_path / "pooled.usda"
    compose_stage(stage_file, one, seed=3)
    with ThreadPoolExecutor(2) as executor:
        result = compose_stage(stage_file, pooled, seed=3, executor=executor)
    assert result.layers == 3  # two chunks and the root
    a, b = points_of(one), points_of(pooled)
    assert a.keys() == b.keys() and len(a) == 30
    for name in a:
        np.testing.assert_array_equal(a[name], b[name])


def test_rerun_replaces_the_output_cleanly(tmp_path):
    stage_file = make_stage(tmp_path, frames=90)
    out = tmp_path / "crowd.usda"
    assert main(["compose", str(stage_file), "-o", str(out), "-q", "--seed", "1"]) == 0
    assert main(["compose", str(stage_file), "-o", str(out), "-q", "--seed", "2"]) == 0
    runs = os.listdir(tmp_path / "crowd.usda.motiongraph")
    assert len(runs) == 1
    stage = Usd.Stage.Open(str(out))
    assert stage.GetRootLayer().customLayerData["motiongraph:seed"] == 2


def test_progress_says_planning_has_started_and_each_template_done(tmp_path):
    said = []
    compose_stage(make_stage(tmp_path), tmp_path / "crowd.usda", progress=said.append)
    start = said.index("planning 4 instances x 100 frames of 1 template")
    assert any(line.endswith(": planned 4 instances x 100 frames") for line in said[start:])
    assert said[-1].startswith("chunks 1/1: chunk_0000.usdc written (")


def test_cli_summary_and_bad_options(tmp_path, capsys):
    stage_file = make_stage(tmp_path, frames=90)
    out = tmp_path / "crowd.usda"
    assert main(["compose", str(stage_file), "-o", str(out), "--frames", "40", "-q"]) == 0
    summary = capsys.readouterr().out
    assert "4 instances x 40 frames" in summary and "MB" in summary
    assert main(["compose", str(stage_file), "-o", str(out), "--frames", "0"]) == 1
    assert main(["compose", str(stage_file), "-o", str(stage_file)]) == 1


def test_static_instances_follow_an_arrow_that_turns(tmp_path):
    file = turning_stage(tmp_path, "fixed")
    out = tmp_path / "out.usda"
    compose_stage(file, out)
    data = read_stage(file)
    instances, _ = design_scene(data, 160, 1.0)
    features = played_features(out, data, instances)
    for inst in instances:
        early, late = inst.constraint[20], inst.constraint[140]
        assert not np.allclose(early, late)
        played_late = features[inst.name][110:]
        to_late = np.linalg.norm(played_late - late, axis=1).mean()
        to_early = np.linalg.norm(played_late - early, axis=1).mean()
        assert to_late < to_early, inst.name


def test_follow_flow_instances_turn_with_the_arrow(tmp_path):
    file = turning_stage(tmp_path, "followFlow", circling=False)
    out = tmp_path / "out.usda"
    compose_stage(file, out)
    stage = Usd.Stage.Open(str(out))
    for prim in instance_prims(stage):
        rotate = prim.GetAttribute("xformOp:rotateY")
        yaws = np.array([rotate.Get(t) for t in range(1, 161)])
        assert abs(yaws[150] - yaws[10]) > 45
        assert np.abs(np.diff(yaws)).max() < 10  # no snap between frames


def test_neighbours_play_different_frames(tmp_path):
    file = make_stage(tmp_path, frames=90)
    stage = Usd.Stage.Open(str(file))
    stage.GetPrimAtPath("/World/Scatter").GetAttribute("motionGraph:counts").Set(Vt.IntArray([8]))
    stage.Save()
    out = tmp_path / "out.usda"
    compose_stage(file, out)
    result = Usd.Stage.Open(str(out))
    prims = instance_prims(result)
    played = [
        np.array([p.GetAttribute("motionGraph:sourceFrames").Get(t) for t in range(1, 101)])
        for p in prims
    ]
    where = np.array(
        [UsdGeom.Xformable(p).ComputeLocalToWorldTransform(1).ExtractTranslation() for p in prims]
    )
    distance = np.linalg.norm(where[:, None] - where[None], axis=2)
    shares = [
        metrics.overlap_share(played[i], played[j], stretch=12)
        for i in range(len(prims))
        for j in np.argsort(distance[i])[1:5]  # its 4 nearest duplicates
    ]
    assert np.mean(shares) < 0.05


def test_path_instances_travel_the_route_at_their_speed(tmp_path):
    file = tmp_path / "flight.usda"
    stage = Usd.Stage.CreateNew(str(file))
    UsdGeom.SetStageUpAxis(stage, "Y")
    stage.SetStartTimeCode(1)
    stage.SetEndTimeCode(60)
    define_flight(stage, frames=60, speed=0.6, max_speed=2.0)
    stage.Save()
    out = tmp_path / "out.usda"
    compose_stage(file, out)
    result = Usd.Stage.Open(str(out))
    prims = instance_prims(result)
    assert len(prims) == 2
    for prim in prims:
        xform = UsdGeom.Xformable(prim)
        positions = np.array(
            [xform.ComputeLocalToWorldTransform(t).ExtractTranslation() for t in range(1, 61)]
        )
        np.testing.assert_allclose(positions[:, 1:], np.tile([1, 0], (60, 1)), atol=1e-6)
        steps = np.diff(positions[:, 0])
        moving = steps > 0
        np.testing.assert_allclose(steps[moving], 0.6 * 2.0 / 24, rtol=1e-4)


def test_a_failed_chunk_leaves_no_worker_writing(monkeypatch):
    """When one chunk fails, the error reaches the caller (who then removes the run's
    files) only after every chunk already started has finished: none writes later."""
    import threading
    import time
    from concurrent.futures import ThreadPoolExecutor

    from motiongraph.compose import chunks
    from motiongraph.compose.executor import Workers

    running, finished, lock = [0], [], threading.Lock()

    def fake_write_job(job, shared):
        with lock:
            running[0] += 1
        try:
            if job == 0:
                raise RuntimeError("chunk 0 failed")
            time.sleep(0.2)  # a chunk still being written when chunk 0 fails
            finished.append(job)
            return 1
        finally:
            with lock:
                running[0] -= 1

    monkeypatch.setattr(chunks, "write_task", fake_write_job)
    with ThreadPoolExecutor(2) as pool:
        try:
            list(chunks.play_and_write([0, 1, 2, 3], "shared", Workers(pool)))
        except RuntimeError as error:
            assert "chunk 0" in str(error)
            assert running[0] == 0  # nothing is still writing
        else:
            raise AssertionError("the failed chunk was not reported")
    assert 1 in finished and 3 not in finished  # the one running finished; queued ones never ran


INDEXED_COMPOSE = """
import sys
from motiongraph.compose.compose_stage import compose_stage
compose_stage(sys.argv[1], sys.argv[2], seed=4)
"""


def _with_primvar(folder, indexed: bool):
    """make_stage, its template with an animated faceVarying normals primvar over four
    values per frame: indexed by face corner, or the same values flattened."""
    file = make_stage(folder, frames=90)
    stage = Usd.Stage.Open(str(file))
    mesh = UsdGeom.Mesh(stage.GetPrimAtPath("/Templates/Sheet"))
    corners = len(mesh.GetFaceVertexIndicesAttr().Get())
    indices = np.arange(corners) % 4
    primvar = UsdGeom.PrimvarsAPI(mesh).CreatePrimvar(
        "normals", Sdf.ValueTypeNames.Normal3fArray, UsdGeom.Tokens.faceVarying
    )
    for t in mesh.GetPointsAttr().GetTimeSamples():
        angle = 0.05 * t
        values = np.array(
            [[np.sin(angle + k), np.cos(angle + k), 0.0] for k in range(4)], np.float32
        )
        primvar.Set(Vt.Vec3fArray.FromNumpy(values if indexed else values[indices]), t)
    if indexed:
        primvar.SetIndices(Vt.IntArray.FromNumpy(indices.astype(np.int32)))
    stage.Save()
    return file


def test_an_indexed_primvar_plays_as_its_flattened_values(tmp_path):
    """An indexed primvar's values are mixed per element (flattened) and its instances
    block the template's indices: the same values as the primvar authored flattened. (In a
    process of its own: mixing per index once read past the values, a crash.)"""
    outputs = {}
    for indexed in (True, False):
        folder = tmp_path / ("indexed" if indexed else "flat")
        folder.mkdir()
        file, out = _with_primvar(folder, indexed), folder / "out.usda"
        command = [sys.executable, "-c", INDEXED_COMPOSE, str(file), str(out)]
        subprocess.run(command, check=True, capture_output=True, timeout=300)
        outputs[indexed] = Usd.Stage.Open(str(out))
    for name in ("Sheet_0000", "Sheet_0003"):
        path = f"/MotionGraph/Instances/{name}"
        indexed, flat = (
            UsdGeom.PrimvarsAPI(outputs[k].GetPrimAtPath(path)).GetPrimvar("normals")
            for k in (True, False)
        )
        assert not indexed.IsIndexed()  # the template's indices are blocked on the instance
        times = indexed.GetAttr().GetTimeSamples()
        assert len(times) == 100 and times == flat.GetAttr().GetTimeSamples()
        for t in times:
            np.testing.assert_array_equal(indexed.ComputeFlattened(t), flat.ComputeFlattened(t))


def test_a_template_transform_is_said_not_to_carry(tmp_path, capfd):
    """Instances author their own placement over the template's points: a transform on the
    template (a Z-up cache turned upright) does not reach them, and compose says so."""
    file = make_stage(tmp_path, frames=90)
    stage = Usd.Stage.Open(str(file))
    UsdGeom.XformCommonAPI(stage.GetPrimAtPath("/Templates/Sheet")).SetRotate((-90, 0, 0))
    stage.Save()
    capfd.readouterr()
    assert main(["compose", str(file), "-o", str(tmp_path / "out.usda"), "-q"]) == 0
    warned = [line for line in capfd.readouterr().err.splitlines() if "warning" in line]
    assert warned == [
        "motiongraph: warning: /Templates/Sheet: has a transform (its own or a parent's), "
        "which its instances do not take: each authors its own placement over the points as "
        "they are; bake the transform into the points to keep it"
    ]


def test_ending_a_pool_waits_for_its_manager_thread():
    """A failed run ends its pool at once and then waits for the pool's manager thread,
    which closes a pipe that Python's exit hook would otherwise write to as it closes (a
    traceback at exit, after the run's own one line)."""
    with pytest.raises(RuntimeError), workers(2) as pool:
        manager = pool.executor._executor_manager_thread
        raise RuntimeError("a task failed")
    assert not manager.is_alive()
