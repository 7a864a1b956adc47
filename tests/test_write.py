"""The compose output: chunk layers and a root layer that open, move and replace cleanly."""

import dataclasses
import os
import shutil
from pathlib import Path

import numpy as np
import pytest
from pxr import Gf, Sdf, Usd, UsdGeom, Vt
from stages import make_stage

from motiongraph.core.errors import StageFileError
from motiongraph.core.motion import Motion
from motiongraph.core.stage_data import ForceArrow, Keys
from motiongraph.scene.instance import Instance
from motiongraph.usd import write, write_root
from motiongraph.usd.read import read_stage
from motiongraph.usd.run_folder import OutputFiles, data_folder
from motiongraph.usd.write import instance_path

TEMPLATE = "/Templates/Sheet"
TIMES = np.arange(1.0, 21.0)  # 20 output frames
SETTINGS = {"seed": 7, "frames": 20, "constraintWeight": 1.0, "workers": None, "seeds": [1, 2]}
COMMAND = "motiongraph compose scene.usda -o out.usda"


def input_stage(folder: Path, up_axis: str = "Y", rate: float = 24.0) -> Path:
    """make_stage's stage, with animated normals and a primvar, at `rate` time codes/s."""
    file = make_stage(folder, up_axis=up_axis)
    stage = Usd.Stage.Open(str(file))
    stage.SetTimeCodesPerSecond(rate)
    stage.SetFramesPerSecond(rate)
    mesh = UsdGeom.Mesh(stage.GetPrimAtPath(TEMPLATE))
    normals = mesh.CreateNormalsAttr()
    mesh.SetNormalsInterpolation(UsdGeom.Tokens.vertex)
    wet = UsdGeom.PrimvarsAPI(mesh).CreatePrimvar(
        "wetness", Sdf.ValueTypeNames.FloatArray, UsdGeom.Tokens.vertex
    )
    for t in range(1, 61):
        normals.Set(Vt.Vec3fArray.FromNumpy(np.tile(np.float32([0, 0, 1]), (40, 1))), t)
        wet.Set(Vt.FloatArray.FromNumpy(np.full(40, t / 60, dtype=np.float32)), t)
    stage.GetRootLayer().Save()
    return file


def make_instances(template, up_axis: str = "Y", count: int = 5):
    """Instances that stand still, move, turn or both, with motions cut from the template."""
    length = TIMES.size
    rng = np.random.default_rng(0)
    instances, motions = [], []
    for k in range(count):
        translations = np.tile([2.0 * k, 0.0, -1.0 * k], (length, 1))
        yaws = np.full(length, 15.0 * k)
        if k % 2 == 1:  # moves
            translations[:, 0] += np.linspace(0, 3, length)
        if k % 3 == 2:  # turns
            yaws += np.linspace(0, 90, length)
        frames = (np.arange(length) * (k + 1)) % template.frame_count
        points = template.points[frames] + np.float32(0.01 * k)
        played = template.times[frames].astype(np.int32)
        source_frames = np.stack([played, played], axis=1)  # the frames the groups play
        if k == 0:  # plays the template's frames as they are, but for one frame (a blend)
            points[3] += np.float32(0.5)
        if k == 1:  # groups that play different frames
            source_frames[:, 1] = rng.integers(1, 61, size=length)
        instances.append(
            Instance(
                name=f"Sheet_{k:04d}",
                template=template.path,
                source="/World/Scatter",
                index=k,
                translations=translations,
                yaws=yaws,
                scale=1.0 + 0.1 * k,
                constraint=np.zeros((length, 3)),
            )
        )
        motions.append(
            Motion(
                name=f"Sheet_{k:04d}",
                points=points,
                extents=np.stack([points.min(axis=1), points.max(axis=1)], axis=1),
                per_point={p.name: p.values[frames] for p in template.per_point},
                source_frames=source_frames,
            )
        )
    return instances, motions


ARROWS = [
    ForceArrow(
        path="/MotionGraphDefaultArrow",
        positions=Keys(np.zeros(1), np.zeros((1, 3))),
        forces=Keys(np.zeros(1), np.array([[0.5, 0.0, 0.0]])),
        radius=0.0,
    ),
    ForceArrow(
        path="/MotionGraph/DefaultWind",
        positions=Keys(np.array([1.0, 20.0]), np.array([[0.0, 1.0, 0.0], [4.0, 1.0, 0.0]])),
        forces=Keys(np.array([1.0, 20.0]), np.array([[0.0, 0.0, 0.5], [0.5, 0.0, 0.0]])),
        radius=3.0,
    ),
]


def compose(stage_file: Path, out: Path, chunk_size: int = 2, up_axis: str = "Y"):
    """What the compose command does, in one process."""
    stage = Usd.Stage.Open(str(stage_file))
    data = read_stage(stage)
    instances, motions = make_instances(data.templates[TEMPLATE], up_axis)
    with OutputFiles(out, stage) as files:
        paths = []
        for start in range(0, len(instances), chunk_size):
            path = files.chunk_path(len(paths))
            write.write_chunk(
                path,
                instances=instances[start : start + chunk_size],
                motions=motions[start : start + chunk_size],
                templates=data.templates,
                times=TIMES,
                up_axis=data.up_axis,
                time_codes_per_second=data.time_codes_per_second,
                template_types=write.template_prim_types(stage, list(data.templates)),
            )
            paths.append(path)
        write_root.write_root(
            out,
            stage=stage,
            chunk_paths=paths,
            data=data,
            times=TIMES,
            default_arrows=ARROWS,
            settings=SETTINGS,
            command=COMMAND,
            inputs_hash="abc123",
        )
    return instances, motions


def open_output(file: Path) -> Usd.Stage:
    """Open a file freshly, even when an earlier stage of it is still alive."""
    layer = Sdf.Layer.Find(str(file))
    if layer:
        layer.Reload(force=True)
    stage = Usd.Stage.Open(str(file))
    assert not stage.GetCompositionErrors()
    return stage


def snapshot(folder: Path) -> dict[str, bytes]:
    return {
        str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()
    }


@pytest.fixture
def output(tmp_path):
    stage_file = input_stage(tmp_path)
    before = stage_file.read_bytes()
    out = tmp_path / "out.usda"
    instances, motions = compose(stage_file, out)
    yield stage_file, out, instances, motions
    assert stage_file.read_bytes() == before  # the input is never written


def test_instances_reference_their_template_and_show(output):
    _, out, instances, _ = output
    stage = open_output(out)
    template = stage.GetPrimAtPath(TEMPLATE)
    counts = np.asarray(UsdGeom.Mesh(template).GetFaceVertexCountsAttr().Get())
    assert UsdGeom.Imageable(template).ComputeVisibility(1) == UsdGeom.Tokens.invisible
    assert template.HasAPI("MotionGraphTemplateAPI")
    for instance in instances:
        prim = stage.GetPrimAtPath(instance_path(instance.name))
        assert prim and prim.IsA(UsdGeom.Mesh) and prim.GetTypeName() == "Mesh"
        assert str(prim.GetPath()) == f"/MotionGraph/Instances/{instance.name}"
        assert prim.HasAuthoredReferences()
        mesh = UsdGeom.Mesh(prim)
        np.testing.assert_array_equal(mesh.GetFaceVertexCountsAttr().Get(), counts)
        assert UsdGeom.Imageable(prim).ComputeVisibility(5) != UsdGeom.Tokens.invisible
        assert not prim.HasAPI("MotionGraphTemplateAPI")  # a result, not a template
    assert stage.GetPrimAtPath("/MotionGraph/Instances").GetTypeName() == "Scope"
    # Reading the output as an input finds the same template, not the instances.
    assert set(read_stage(stage).templates) == {TEMPLATE}


def test_animation_round_trips_at_every_time_code(output):
    _, out, instances, motions = output
    stage = open_output(out)
    for instance, motion in zip(instances, motions, strict=True):
        prim = stage.GetPrimAtPath(instance_path(instance.name))
        mesh = UsdGeom.Mesh(prim)
        attrs = {
            "points": (mesh.GetPointsAttr(), motion.points),
            "extent": (mesh.GetExtentAttr(), motion.extents),
            "sourceFrames": (prim.GetAttribute("motionGraph:sourceFrames"), motion.source_frames),
            "normals": (mesh.GetNormalsAttr(), motion.per_point["normals"]),
            "wetness": (
                prim.GetAttribute("primvars:wetness"),
                motion.per_point["primvars:wetness"],
            ),
        }
        for name, (attr, values) in attrs.items():
            assert attr.GetTimeSamples() == TIMES.tolist(), name
            got = np.stack([np.asarray(attr.Get(t)) for t in TIMES])
            np.testing.assert_array_equal(got, values, err_msg=name)
        assert prim.GetAttribute("motionGraph:sourceFrames").GetTypeName() == "int[]"
        assert mesh.GetNormalsInterpolation() == UsdGeom.Tokens.vertex
        primvar = UsdGeom.PrimvarsAPI(prim).GetPrimvar("wetness")
        assert primvar.GetInterpolation() == "vertex" and primvar.GetTypeName() == "float[]"


def test_moving_instances_are_time_sampled_and_land_where_placed(output):
    _, out, instances, _ = output
    stage = open_output(out)
    for instance in instances:
        xformable = UsdGeom.Xformable(stage.GetPrimAtPath(instance_path(instance.name)))
        ops = {op.GetOpName(): op for op in xformable.GetOrderedXformOps()}
        assert list(ops) == ["xformOp:translate", "xformOp:rotateY", "xformOp:scale"]
        moves = np.ptp(instance.translations, axis=0).max() > 0
        turns = np.ptp(instance.yaws) > 0
        assert ops["xformOp:translate"].GetNumTimeSamples() == (TIMES.size if moves else 0)
        assert ops["xformOp:rotateY"].GetNumTimeSamples() == (TIMES.size if turns else 0)
        assert ops["xformOp:translate"].GetTypeName() == "double3"
        for f in (0, 7, 19):
            matrix = np.array(xformable.ComputeLocalToWorldTransform(TIMES[f]))
            np.testing.assert_allclose(matrix[3, :3], instance.translations[f], atol=1e-9)
    assert any(i.moves for i in instances) and not all(i.moves for i in instances)


@pytest.mark.parametrize(("up_axis", "expected"), [("Y", (0, 0, -1)), ("Z", (0, 1, 0))])
def test_yaw_turns_about_the_stage_up_axis(tmp_path, up_axis, expected):
    stage_file = input_stage(tmp_path, up_axis=up_axis)
    stage = Usd.Stage.Open(str(stage_file))
    template = read_stage(stage).templates[TEMPLATE]
    instances, motions = make_instances(template, count=1)
    instance = Instance(
        name="Turned",
        template=TEMPLATE,
        source="/World/Scatter",
        index=0,
        translations=np.tile([1.0, 2.0, 3.0], (TIMES.size, 1)),
        yaws=np.full(TIMES.size, 90.0),
        scale=2.0,
        constraint=np.zeros((TIMES.size, 3)),
    )
    motion = dataclasses.replace(motions[0], name="Turned")
    chunk = tmp_path / "chunk.usdc"
    size = write.write_chunk(
        chunk,
        instances=[instance],
        motions=[motion],
        templates={TEMPLATE: template},
        times=TIMES,
        up_axis=up_axis,
        time_codes_per_second=24,
    )
    assert size == chunk.stat().st_size > 0
    layer = Sdf.Layer.FindOrOpen(str(chunk))
    spec = layer.GetPrimAtPath("/MotionGraph/Instances/Turned")
    assert f"xformOp:rotate{up_axis}" in spec.attributes
    assert spec.attributes[f"xformOp:rotate{up_axis}"].default == 90.0
    # The chunk alone lacks the template; a stage over it shows the transform.
    root = Usd.Stage.CreateInMemory()
    root.GetRootLayer().subLayerPaths.append(str(chunk))
    xformable = UsdGeom.Xformable(root.GetPrimAtPath("/MotionGraph/Instances/Turned"))
    matrix = xformable.ComputeLocalToWorldTransform(1)
    world = np.array(matrix.Transform(Gf.Vec3d(1, 0, 0)))
    np.testing.assert_allclose(world, np.array([1, 2, 3]) + 2 * np.array(expected), atol=1e-6)


def test_root_carries_stage_metadata_and_provenance(tmp_path):
    stage_file = input_stage(tmp_path, up_axis="Z", rate=30.0)
    out = tmp_path / "shot" / "crowd.usda"
    instances, motions = compose(stage_file, out)
    stage = open_output(out)
    assert UsdGeom.GetStageUpAxis(stage) == "Z"
    assert UsdGeom.GetStageMetersPerUnit(stage) == UsdGeom.GetStageMetersPerUnit(
        Usd.Stage.Open(str(stage_file))
    )
    assert stage.GetTimeCodesPerSecond() == 30 and stage.GetFramesPerSecond() == 30
    assert (stage.GetStartTimeCode(), stage.GetEndTimeCode()) == (1.0, 20.0)
    data = stage.GetRootLayer().customLayerData
    assert data["motiongraph:version"] and data["motiongraph:contractVersion"] == 1
    assert data["motiongraph:seed"] == 7 and data["motiongraph:command"] == COMMAND
    assert data["motiongraph:inputsHash"] == "abc123"
    assert list(data["motiongraph:seeds"]) == [1, 2] and "motiongraph:workers" not in data
    # Samples are at the output's time codes: not rescaled between chunk and root rates.
    prim = stage.GetPrimAtPath(instance_path(instances[0].name))
    assert prim.GetAttribute("points").GetTimeSamples() == TIMES.tolist()
    ops = UsdGeom.Xformable(prim).GetOrderedXformOps()
    assert [op.GetOpName() for op in ops][1] == "xformOp:rotateZ"


def test_sublayers_are_relative_and_the_output_moves_with_its_folder(output, tmp_path):
    stage_file, out, instances, motions = output
    layer = Sdf.Layer.OpenAsAnonymous(str(out))
    paths = list(layer.subLayerPaths)
    assert paths[-1] == "./scene.usda"
    assert all(p.startswith("./out.usda.motiongraph/run-") for p in paths[:-1])
    assert len(paths) == 4  # 5 instances in chunks of 2, then the input
    moved = tmp_path / "elsewhere" / "deeper"
    shutil.copytree(tmp_path, moved, ignore=shutil.ignore_patterns("elsewhere"))
    stage = open_output(moved / "out.usda")
    prim = stage.GetPrimAtPath(instance_path(instances[3].name))
    assert prim.IsA(UsdGeom.Mesh) and len(UsdGeom.Mesh(prim).GetFaceVertexCountsAttr().Get())
    np.testing.assert_array_equal(prim.GetAttribute("points").Get(4), motions[3].points[3])
    used = [os.path.realpath(used.realPath) for used in stage.GetUsedLayers() if used.realPath]
    assert all(path.startswith(os.path.realpath(moved)) for path in used)


def test_default_arrows_are_written_and_arrows_hidden(output):
    _, out, _, _ = output
    stage = open_output(out)
    assert UsdGeom.Imageable(stage.GetPrimAtPath("/World/Wind")).ComputeVisibility(1) == (
        UsdGeom.Tokens.invisible
    )
    plain = stage.GetPrimAtPath("/MotionGraphDefaultArrow")
    assert plain.GetTypeName() == "MotionGraphForceArrow"
    assert plain.GetAttribute("motionGraph:force").Get(5) == Gf.Vec3f(0.5, 0, 0)
    assert UsdGeom.Imageable(plain).ComputeVisibility(1) == UsdGeom.Tokens.invisible
    keyed = stage.GetPrimAtPath("/MotionGraph/DefaultWind")
    assert keyed.GetTypeName() == "MotionGraphForceArrow" and keyed.IsDefined()
    assert keyed.GetAttribute("motionGraph:radius").Get() == 3.0
    force = keyed.GetAttribute("motionGraph:force")
    assert force.GetTimeSamples() == [1.0, 20.0] and force.Get(20) == Gf.Vec3f(0.5, 0, 0)
    matrix = UsdGeom.Xformable(keyed).ComputeLocalToWorldTransform(20)
    assert matrix.ExtractTranslation() == Gf.Vec3d(4, 1, 0)
    # The reader takes the written arrows as the stage's own arrows.
    arrows = {a.path for a in read_stage(stage).arrows}
    assert arrows == {"/World/Wind", "/MotionGraphDefaultArrow", "/MotionGraph/DefaultWind"}


def test_rerun_replaces_the_output_cleanly(output):
    stage_file, out, _, _ = output
    first = next(Path(data_folder(out)).iterdir())
    compose(stage_file, out, chunk_size=4)
    runs = list(Path(data_folder(out)).iterdir())
    # The run's own name again (the same run name, as the same inputs would give).
    assert len(runs) == 1 and runs[0].name == first.name
    assert sorted(p.name for p in runs[0].iterdir()) == ["chunk_0000.usdc", "chunk_0001.usdc"]
    stage = open_output(out)
    assert len(stage.GetRootLayer().subLayerPaths) == 3
    assert stage.GetPrimAtPath(instance_path("Sheet_0004")).IsA(UsdGeom.Mesh)
    leftovers = [p.name for p in out.parent.iterdir() if p.name.startswith(".")]
    assert leftovers == []


def test_a_failed_run_leaves_the_previous_output_as_it_was(output, monkeypatch):
    stage_file, out, _, _ = output
    before = snapshot(out.parent)
    real = write.write_chunk
    calls = []

    def failing(path, *args, **kwargs):
        calls.append(path)
        if len(calls) == 2:
            real(path, *args, **kwargs)  # written completely, then the run fails
            raise RuntimeError("worker died")
        return real(path, *args, **kwargs)

    monkeypatch.setattr(write, "write_chunk", failing)
    with pytest.raises(RuntimeError, match="worker died"):
        compose(stage_file, out)
    assert snapshot(out.parent) == before
    assert open_output(out).GetPrimAtPath(instance_path("Sheet_0004"))


def test_a_failed_first_run_leaves_nothing(tmp_path, monkeypatch):
    stage_file = input_stage(tmp_path)
    before = snapshot(tmp_path)

    def failing(*args, **kwargs):
        raise RuntimeError("no")

    monkeypatch.setattr(write_root, "write_root", failing)
    with pytest.raises(RuntimeError):
        compose(stage_file, tmp_path / "new" / "out.usda")
    assert snapshot(tmp_path) == before and not (tmp_path / "new").exists()


def write_one_chunk(files: OutputFiles, stage) -> str:
    """One instance's chunk, the run's first, written into the run folder."""
    path = files.chunk_path(0)
    data = read_stage(stage)
    instances, motions = make_instances(data.templates[TEMPLATE], count=1)
    write.write_chunk(
        path,
        instances=instances,
        motions=motions,
        templates=data.templates,
        times=TIMES,
        up_axis="Y",
        time_codes_per_second=24,
    )
    return path


def test_a_run_that_never_writes_its_root_is_discarded(output):
    stage_file, out, _, _ = output
    before = snapshot(out.parent)
    stage = Usd.Stage.Open(str(stage_file))
    with OutputFiles(out, stage) as files:
        write_one_chunk(files, stage)
    assert snapshot(out.parent) == before


def test_a_failed_chunk_leaves_no_file(tmp_path):
    stage = Usd.Stage.Open(str(input_stage(tmp_path)))
    template = read_stage(stage).templates[TEMPLATE]
    instances, motions = make_instances(template, count=3)
    motions[2] = dataclasses.replace(motions[2], points=motions[2].points[:, :10])
    chunk = tmp_path / "chunks" / "chunk.usdc"
    with pytest.raises(ValueError, match="points has shape"):
        write.write_chunk(
            chunk,
            instances=instances,
            motions=motions,
            templates={TEMPLATE: template},
            times=TIMES,
            up_axis="Y",
            time_codes_per_second=24,
        )
    assert not (tmp_path / "chunks").exists()


def test_inputs_are_never_written(output):
    stage_file, out, _, _ = output
    stage = Usd.Stage.Open(str(stage_file))
    with pytest.raises(StageFileError, match="input"):
        OutputFiles(stage_file, stage)
    data = read_stage(stage)
    with pytest.raises(StageFileError, match="input"):
        write_root.write_root(
            stage_file,
            stage=stage,
            chunk_paths=[],
            data=data,
            times=TIMES,
            default_arrows=[],
            settings=SETTINGS,
            command=COMMAND,
            inputs_hash="x",
        )
    # An input that uses an earlier output's chunks: rewriting that output would remove them.
    chunk = next(Path(data_folder(out)).rglob("chunk_0000.usdc"))
    over = Usd.Stage.CreateNew(str(out.parent / "edit.usda"))
    over.GetRootLayer().subLayerPaths.append(str(chunk))
    over.Save()
    with pytest.raises(StageFileError, match="data folder"):
        OutputFiles(out, over)
    OutputFiles(out.parent / "other.usda", over)  # another output is fine


def test_files_get_the_permissions_of_new_files(tmp_path):
    mask = os.umask(0o027)
    try:
        stage_file = input_stage(tmp_path)
        out = tmp_path / "out.usda"
        compose(stage_file, out)
    finally:
        os.umask(mask)
    chunk = next(Path(data_folder(out)).rglob("*.usdc"))
    assert out.stat().st_mode & 0o777 == 0o640
    assert chunk.stat().st_mode & 0o777 == 0o640


def test_a_chunk_at_another_rate_is_refused(tmp_path):
    # USD would rescale a sublayer's samples by the ratio of the rates.
    stage = Usd.Stage.Open(str(input_stage(tmp_path, rate=30.0)))
    data = read_stage(stage)
    instances, motions = make_instances(data.templates[TEMPLATE], count=1)
    chunk = tmp_path / "chunk.usdc"
    write.write_chunk(
        chunk,
        instances=instances,
        motions=motions,
        templates=data.templates,
        times=TIMES,
        up_axis="Y",
        time_codes_per_second=24,
    )
    with pytest.raises(ValueError, match="timeCodesPerSecond 24 but the input has 30"):
        write_root.write_root(
            tmp_path / "out.usda",
            stage=stage,
            chunk_paths=[chunk],
            data=data,
            times=TIMES,
            default_arrows=[],
            settings=SETTINGS,
            command=COMMAND,
            inputs_hash="x",
        )
    assert not (tmp_path / "out.usda").exists()


def test_a_lost_writes_temporary_file_is_removed(output):
    """A chunk write killed mid-way (a lost cluster worker) leaves its temporary file; the
    run removes it once every task has ended, and keeps the chunks."""
    stage_file, out, _, _ = output
    stage = Usd.Stage.Open(str(stage_file))
    with OutputFiles(out, stage) as files:
        path = write_one_chunk(files, stage)
        lost = os.path.join(files.run_folder, ".chunk_0001.usdc.1a2b3c4d.usdc")
        open(lost, "wb").close()
        files.remove_temporaries()
        assert os.listdir(files.run_folder) == [os.path.basename(path)]
