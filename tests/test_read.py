"""Reading a stage into plain data."""

import pickle

import numpy as np
import pytest
from pxr import Gf, Sdf, Usd, UsdGeom, Vt
from stages import define_template, make_stage, wave_points

from motiongraph.usd.read import read_stage


def test_template_points_features_and_topology(tmp_path):
    data = read_stage(make_stage(tmp_path, frames=40, feature_keys={1: (0, 0, 0), 41: (1, 0, 0)}))
    template = data.templates["/Templates/Sheet"]
    assert template.points.shape == (40, 40, 3)
    np.testing.assert_allclose(template.points, wave_points(frames=40), atol=1e-6)
    np.testing.assert_array_equal(template.times, np.arange(1, 41))
    # Features: USD's linear interpolation between the keys at 1 and 41.
    np.testing.assert_allclose(template.features[:, 0], (template.times - 1) / 40, atol=1e-6)
    assert template.face_vertex_counts.sum() == template.face_vertex_indices.size
    assert (template.window, template.motion_type, template.orientation) == (
        1,
        "static",
        "alignToFlow",
    )


@pytest.mark.parametrize("up_axis", ["Y", "Z"])
def test_up_axis_units_and_rate(tmp_path, up_axis):
    file = make_stage(tmp_path, up_axis=up_axis)
    stage = Usd.Stage.Open(str(file))
    UsdGeom.SetStageMetersPerUnit(stage, 0.01)
    stage.SetTimeCodesPerSecond(30)
    stage.Save()
    data = read_stage(file)
    assert data.up_axis == up_axis
    assert data.meters_per_unit == pytest.approx(0.01)
    assert data.time_codes_per_second == 30
    area = np.cross(
        data.scatters[0].triangles[:, 1] - data.scatters[0].triangles[:, 0],
        data.scatters[0].triangles[:, 2] - data.scatters[0].triangles[:, 0],
    )
    assert 0.5 * np.linalg.norm(area, axis=1).sum() == pytest.approx(400)


def test_templates_referenced_from_another_file(tmp_path):
    asset = Usd.Stage.CreateNew(str(tmp_path / "asset.usdc"))
    define_template(asset, "/Flag", frames=30)
    asset.SetDefaultPrim(asset.GetPrimAtPath("/Flag"))
    asset.Save()
    shot = Usd.Stage.CreateNew(str(tmp_path / "shot.usda"))
    prim = shot.DefinePrim("/Set/FlagA")
    prim.GetReferences().AddReference("./asset.usdc")
    UsdGeom.XformCommonAPI(prim).SetTranslate((5, 0, 0))
    shot.Save()
    template = read_stage(tmp_path / "shot.usda").templates["/Set/FlagA"]
    assert template.frame_count == 30
    np.testing.assert_allclose(template.local_to_world[3, :3], (5, 0, 0))


def test_animated_per_point_data_is_carried(tmp_path):
    file = make_stage(tmp_path, frames=20)
    stage = Usd.Stage.Open(str(file))
    mesh = UsdGeom.Mesh(stage.GetPrimAtPath("/Templates/Sheet"))
    normals = mesh.CreateNormalsAttr()
    mesh.SetNormalsInterpolation(UsdGeom.Tokens.vertex)
    for t in range(1, 21):
        normals.Set(Vt.Vec3fArray([Gf.Vec3f(0, 0, t)] * 40), t)
    st = UsdGeom.PrimvarsAPI(mesh).CreatePrimvar(
        "st", Sdf.ValueTypeNames.TexCoord2fArray, UsdGeom.Tokens.vertex
    )
    st.Set(Vt.Vec2fArray([Gf.Vec2f(0, 0)] * 40))  # not animated: not carried
    stage.Save()
    template = read_stage(file).templates["/Templates/Sheet"]
    (carried,) = template.per_point
    assert carried.name == "normals" and carried.interpolation == "vertex"
    assert carried.values.shape == (20, 40, 3)
    np.testing.assert_allclose(carried.values[:, 0, 2], np.arange(1, 21))


def test_arrows_paths_and_settings(tmp_path):
    file = make_stage(tmp_path)
    stage = Usd.Stage.Open(str(file))
    wind = stage.GetPrimAtPath("/World/Wind")
    translate = UsdGeom.Xformable(wind).GetOrderedXformOps()[0]
    translate.Set(Gf.Vec3d(0, 0, 0), 1)
    translate.Set(Gf.Vec3d(10, 0, 0), 11)
    dynamic = define_template(stage, "/Templates/Bird", frames=30)
    dynamic.GetPrim().GetAttribute("motionGraph:motionType").Set("dynamic")
    route = UsdGeom.BasisCurves.Define(stage, "/World/Route")
    route.CreatePointsAttr([(0, 0, 0), (4, 0, 0), (4, 0, 3)])
    route.CreateCurveVertexCountsAttr([3])
    UsdGeom.XformCommonAPI(route).SetTranslate((0, 1, 0))
    path = stage.DefinePrim("/World/Flight", "MotionGraphPath")
    path.GetRelationship("motionGraph:curve").SetTargets(["/World/Route"])
    path.GetRelationship("motionGraph:template").SetTargets(["/Templates/Bird"])
    stage.Save()

    data = read_stage(file)
    (arrow,) = data.arrows
    np.testing.assert_allclose(arrow.positions.at(6.0), (5, 0, 0))
    np.testing.assert_allclose(arrow.forces.at(25.5), (0.25, 0, 0.4))
    (flight,) = data.paths
    np.testing.assert_allclose(flight.route, [(0, 1, 0), (4, 1, 0), (4, 1, 3)])
    assert (flight.count, flight.loop, float(flight.speed.at(10.0))) == (1, False, 0.5)
    assert data.settings.frames == 100 and data.settings.path == "/World/Scene"


def test_settings_fall_back_to_the_schema_without_a_scene_prim(tmp_path):
    file = make_stage(tmp_path)
    stage = Usd.Stage.Open(str(file))
    stage.RemovePrim("/World/Scene")
    stage.Save()
    settings = read_stage(file).settings
    assert settings.path is None
    assert (settings.frames, settings.seed, settings.constraint_weight) == (0, 0, 1.0)
    assert settings.transition_weight == pytest.approx(0.5)


def test_stage_data_pickles(tmp_path):
    data = read_stage(make_stage(tmp_path))
    again = pickle.loads(pickle.dumps(data))
    np.testing.assert_array_equal(
        again.templates["/Templates/Sheet"].points, data.templates["/Templates/Sheet"].points
    )


def test_the_input_is_not_written(tmp_path):
    file = make_stage(tmp_path)
    before = file.read_bytes()
    read_stage(file)
    assert file.read_bytes() == before
