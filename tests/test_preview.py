"""`motiongraph preview`: the renderer alone, then previews of small composed stages."""

from __future__ import annotations

import json
import sys

import numpy as np
import pytest
from PIL import Image, ImageSequence
from pxr import Gf, Usd, UsdGeom, Vt
from stages import make_stage

from motiongraph.cli import main
from motiongraph.compose.compose_stage import compose_stage
from motiongraph.core.errors import MotionGraphError
from motiongraph.usd.scene_geometry import FALLBACK_COLOUR, fan_triangles, triangle_colours
from motiongraph.viz import render
from motiongraph.viz.camera import Camera, key_light, look_at, project, to_camera
from motiongraph.viz.preview import parse_frames, preview

BACKGROUND = np.array(render.BACKGROUND, dtype=np.uint8)
SIZE = (320, 180)


# ---------------------------------------------------------------------------- helpers


def front_camera(size=(64, 48)) -> Camera:
    """Looking down -Z at the origin from z = 5."""
    return look_at((0, 0, 5), (0, 0, 0), np.array([0.0, 1.0, 0.0]), size)


def inside_triangle(points: np.ndarray, corners: np.ndarray, margin: float) -> np.ndarray:
    """Which 2D points lie inside the 2D triangle by more than `margin` pixels (a negative
    margin: within that distance of it)."""
    (ax, ay), (bx, by) = corners[1] - corners[0], corners[2] - corners[0]
    orientation = np.sign(ax * by - ay * bx)
    distances = []
    for k in range(3):
        start, edge = corners[k], corners[(k + 1) % 3] - corners[k]
        inward = orientation * np.array([-edge[1], edge[0]]) / np.linalg.norm(edge)
        distances.append((points - start) @ inward)
    return np.min(distances, axis=0) > margin


def pixel_centres(width: int, height: int) -> np.ndarray:
    rows, columns = np.mgrid[0:height, 0:width]
    return np.stack([columns.ravel() + 0.5, rows.ravel() + 0.5], axis=1)


def look_at_transform(prim: Usd.Prim, eye, target, up=(0, 1, 0)) -> None:
    view = Gf.Matrix4d().SetLookAt(Gf.Vec3d(*eye), Gf.Vec3d(*target), Gf.Vec3d(*up))
    UsdGeom.Xformable(prim).AddTransformOp().Set(view.GetInverse())


def composed(tmp_path, up_axis="Y", coloured=True):
    """make_stage with two cameras (one toward the sheets, one away) and, with `coloured`,
    a uniform displayColor on the template (red faces, then blue); composed to 12 frames."""
    file = make_stage(tmp_path, up_axis=up_axis, frames=60)
    stage = Usd.Stage.Open(str(file))
    up = (0, 1, 0) if up_axis == "Y" else (0, 0, 1)
    toward = (0, 12, 25) if up_axis == "Y" else (0, -25, 12)
    away = (0, 2, 30) if up_axis == "Y" else (0, -30, 2)
    for name, eye, target in (("Cam", toward, (0, 0, 0)), ("AwayCam", away, np.multiply(away, 2))):
        camera = UsdGeom.Camera.Define(stage, f"/World/{name}")
        camera.CreateFocalLengthAttr(35.0)
        camera.CreateHorizontalApertureAttr(36.0)
        look_at_transform(camera.GetPrim(), eye, tuple(float(v) for v in target), up)
    ortho = UsdGeom.Camera.Define(stage, "/World/OrthoCam")
    ortho.CreateProjectionAttr(UsdGeom.Tokens.orthographic)
    if coloured:
        mesh = UsdGeom.Mesh(stage.GetPrimAtPath("/Templates/Sheet"))
        faces = len(mesh.GetFaceVertexCountsAttr().Get())
        colours = np.zeros((faces, 3), dtype=np.float32)
        colours[: faces // 2] = (0.9, 0.05, 0.05)
        colours[faces // 2 :] = (0.05, 0.1, 0.9)
        primvar = mesh.CreateDisplayColorPrimvar(UsdGeom.Tokens.uniform)
        primvar.Set(Vt.Vec3fArray.FromNumpy(colours))
    stage.GetRootLayer().Save()
    out = tmp_path / "out" / "crowd.usda"
    compose_stage(file, out, frames=12)
    return out


def instance_origins(out, time: float) -> np.ndarray:
    stage = Usd.Stage.Open(str(out))
    cache = UsdGeom.XformCache(time)
    prims = stage.GetPrimAtPath("/MotionGraph/Instances").GetChildren()
    return np.array(
        [np.array(cache.GetLocalToWorldTransform(p)).reshape(4, 4)[3, :3] for p in prims]
    )


def differs_from_background(image: np.ndarray) -> np.ndarray:
    return np.any(image != BACKGROUND, axis=-1)


# ---------------------------------------------------------------------------- renderer


def test_a_triangle_is_filled_with_its_shaded_colour_and_nothing_else():
    camera = front_camera()
    triangle = np.array([[[-1.5, -1.0, 0.0], [1.5, -1.2, 0.0], [0.2, 1.4, 0.0]]])
    colour = np.array([[0.8, 0.3, 0.1]])
    light = key_light("Y")
    image = render.render(camera, triangle, colour, light=light)
    assert image.shape == (48, 64, 3) and image.dtype == np.uint8

    expected = render.to_srgb(render.shade(triangle, colour, camera.position, light))[0]
    corners, depth = project(camera, triangle[0])
    assert np.all(depth > 0)
    centres = pixel_centres(64, 48)
    pixels = image.reshape(-1, 3)
    inner = inside_triangle(centres, corners, 0.5)
    outer = ~inside_triangle(centres, corners, -0.5)
    assert inner.sum() > 100 and outer.sum() > 100
    assert np.all(pixels[inner] == expected)
    assert np.all(pixels[outer] == BACKGROUND)
    # Lit from above the camera's side: brighter than ambient alone, darker than full light.
    assert np.all(expected > render.to_srgb(colour[0] * render.AMBIENT))
    assert np.any(expected < render.to_srgb(colour[0]))


def test_the_nearer_triangle_hides_the_farther_one_in_either_order():
    camera = front_camera()
    far = [[-2.0, -2.0, 0.0], [2.0, -2.0, 0.0], [0.0, 2.0, 0.0]]
    near = [[-0.5, -0.5, 1.0], [0.5, -0.5, 1.0], [0.0, 0.5, 1.0]]
    red, blue = [0.9, 0.0, 0.0], [0.0, 0.0, 0.9]
    centre = (24, 32)  # row, column of the image centre: both triangles cover it
    edge = (36, 32)  # only the far one
    for triangles, colours in (([far, near], [blue, red]), ([near, far], [red, blue])):
        image = render.render(camera, np.array(triangles), np.array(colours))
        assert image[centre][0] > 100 and image[centre][2] < 50  # red, in front
        assert image[edge][2] > 100 and image[edge][0] < 50  # blue behind, seen around it


def test_triangles_through_the_near_plane_are_cut_not_dropped():
    camera = front_camera()
    # A floor under the camera, from behind it to far in front.
    floor = np.array([[[0.0, -1.0, 20.0], [3.0, -1.0, -20.0], [-3.0, -1.0, -20.0]]])
    local = to_camera(camera, floor.reshape(-1, 3)).reshape(-1, 3, 3)
    pieces, owner = render.clip_near(local, camera.near)
    assert len(pieces) == 2 and np.all(owner == 0)
    assert np.all(-pieces[..., 2] >= camera.near - 1e-9)
    image = render.render(camera, floor, np.array([[0.5, 0.5, 0.5]]))
    assert differs_from_background(image)[-1, 16:48].all()  # the floor just under the camera


def test_guide_lines_are_drawn_on_top_and_only_in_front_of_the_camera():
    camera = front_camera()
    wall = np.array([[[-9.0, -9.0, 0.0], [9.0, -9.0, 0.0], [0.0, 9.0, 0.0]]])
    segments = np.array([[[-1.0, 0.0, 0.5], [1.0, 0.0, -2.0]], [[0, 0, 6.0], [1, 1, 9.0]]])
    colours = np.array([[1.0, 1.0, 0.0], [0.0, 1.0, 1.0]])
    image = render.render(camera, wall, np.array([[0.2, 0.2, 0.2]]), segments, colours)
    yellow = np.all(image == (255, 255, 0), axis=-1)
    assert yellow.sum() > 20  # over the nearer wall: lines ignore depth
    assert not np.any(np.all(image == (0, 255, 255), axis=-1))  # behind the camera
    ends, _ = project(camera, segments[0])
    rows, columns = np.nonzero(yellow)
    assert columns.min() <= ends[:, 0].min() + 2 and columns.max() >= ends[:, 0].max() - 2


def test_display_colours_per_triangle_for_each_interpolation():
    counts, indices = np.array([4, 3]), np.array([0, 1, 2, 3, 1, 4, 2])
    face_vertices, faces = fan_triangles(counts, indices)
    assert face_vertices.tolist() == [[0, 1, 2], [0, 2, 3], [4, 5, 6]]
    assert faces.tolist() == [0, 0, 1]
    corners = indices[face_vertices]

    def colours(interpolation, values):
        return triangle_colours(interpolation, values, corners, faces, face_vertices, 2, 5)

    np.testing.assert_allclose(colours("constant", [[1, 0, 0]]), [[1, 0, 0]] * 3)
    np.testing.assert_allclose(
        colours("uniform", [[1, 0, 0], [0, 0, 1]]), [[1, 0, 0], [1, 0, 0], [0, 0, 1]]
    )
    per_point = np.eye(5, 3) * 3
    np.testing.assert_allclose(colours("vertex", per_point)[0], per_point[[0, 1, 2]].mean(0))
    per_corner = np.arange(21, dtype=float).reshape(7, 3)
    np.testing.assert_allclose(colours("faceVarying", per_corner)[2], per_corner[4:].mean(0))
    grey = [list(FALLBACK_COLOUR)] * 3
    np.testing.assert_allclose(colours("vertex", [[1, 0, 0]]), grey)  # too few values
    np.testing.assert_allclose(colours(None, None), grey)


def test_contact_sheet_grid():
    assert [render.sheet_grid(n) for n in (1, 2, 4, 5, 9, 10)] == [
        (1, 1),
        (2, 1),
        (2, 2),
        (3, 2),
        (3, 3),
        (4, 3),
    ]
    tiles = [np.full((10, 20, 3), n, dtype=np.uint8) for n in range(5)]
    sheet = render.contact_sheet(tiles, gap=2)
    assert sheet.shape == (22, 64, 3)
    assert np.all(sheet[12:22, 22:42] == 4) and np.all(sheet[12:22, 44:64] == render.GUTTER)


# ---------------------------------------------------------------------------- preview


@pytest.mark.parametrize("up_axis", ["Y", "Z"])
def test_instances_are_drawn_where_the_stage_puts_them(tmp_path, up_axis):
    out = composed(tmp_path, up_axis=up_axis, coloured=up_axis == "Y")
    png = tmp_path / "frame.png"
    summary = preview(out, png, frames=6, size=SIZE, guides=False, scenery=False)
    image = np.asarray(Image.open(png).convert("RGB"))
    assert image.shape == (SIZE[1], SIZE[0], 3)
    assert summary["imageSize"] == list(SIZE) and summary["kind"] == "frame"
    assert summary["instances"] == 4 and summary["upAxis"] == up_axis
    json.dumps(summary)  # plain data
    assert list(tmp_path.glob(".frame*")) == []  # the temporary file was renamed

    drawn = differs_from_background(image)
    assert 0.001 < drawn.mean() < 0.5
    xy, depth = project(summary["camera"], instance_origins(out, 6.0))
    assert np.all(depth > 0)
    for x, y in xy:
        column, row = int(x), int(y)
        assert 2 <= column < SIZE[0] - 2 and 2 <= row < SIZE[1] - 2
        assert drawn[row - 2 : row + 3, column - 2 : column + 3].any(), (x, y)
    # The default camera looks down at about 35 degrees.
    view = -np.asarray(summary["camera"]["cameraToWorld"])[2, :3]
    up = np.eye(3)[1 if up_axis == "Y" else 2]
    assert np.degrees(np.arcsin(-view @ up)) == pytest.approx(35, abs=1)

    pixels = image[drawn].astype(int)
    if up_axis == "Y":  # the template's uniform colours, red faces and blue ones
        red, blue = pixels[:, 0] - pixels[:, 2] > 60, pixels[:, 2] - pixels[:, 0] > 60
        assert red.any() and blue.any()
    else:  # no displayColor: mid grey
        assert np.all(pixels.max(axis=1) - pixels.min(axis=1) <= 1)


def test_guides_are_drawn_over_the_scene(tmp_path):
    out = composed(tmp_path)
    with_guides = preview(out, tmp_path / "a.png", frames=1, size=SIZE)
    preview(out, tmp_path / "b.png", frames=1, size=SIZE, guides=False)
    a = np.asarray(Image.open(tmp_path / "a.png").convert("RGB"))
    b = np.asarray(Image.open(tmp_path / "b.png").convert("RGB"))
    arrow = np.round(np.array([1.0, 0.78, 0.1]) * 255)
    assert np.any(np.all(a == arrow, axis=-1)) and not np.any(np.all(b == arrow, axis=-1))
    # The arrow starts at /World/Wind's origin, (0, 0, 0).
    (start,), _ = project(with_guides["camera"], np.zeros((1, 3)))
    column, row = int(start[0]), int(start[1])
    assert np.any(np.all(a[row - 2 : row + 3, column - 2 : column + 3] == arrow, axis=-1))


def test_contact_sheet_and_animation(tmp_path):
    out = composed(tmp_path)
    sheet = preview(out, tmp_path / "sheet.png", frames=[1, 4, 7, 10], size=(160, 90))
    gap = render.SHEET_GAP
    assert sheet["kind"] == "contactSheet" and sheet["grid"] == [2, 2]
    assert Image.open(tmp_path / "sheet.png").size == (2 * 160 + gap, 2 * 90 + gap)
    assert sheet["imageSize"] == [2 * 160 + gap, 2 * 90 + gap]

    animation = preview(out, tmp_path / "anim.gif", frames=parse_frames("1:12:2"), size=(160, 90))
    assert animation["kind"] == "animation" and animation["frames"] == [1, 3, 5, 7, 9, 11]
    gif = Image.open(tmp_path / "anim.gif")
    frames = list(ImageSequence.Iterator(gif))
    assert len(frames) == 6 and gif.size == (160, 90)
    assert gif.info["duration"] == pytest.approx(1000 * 2 / 24, abs=10)


def test_a_named_camera_is_used(tmp_path):
    out = composed(tmp_path)
    away = preview(out, tmp_path / "away.png", frames=3, camera="/World/AwayCam", size=SIZE)
    image = np.asarray(Image.open(tmp_path / "away.png").convert("RGB"))
    assert np.all(image == BACKGROUND)
    assert away["cameraPrim"] == "/World/AwayCam"
    np.testing.assert_allclose(away["camera"]["position"], [0, 2, 30], atol=1e-6)

    toward = preview(out, tmp_path / "toward.png", frames=3, camera="/World/Cam", size=SIZE)
    image = np.asarray(Image.open(tmp_path / "toward.png").convert("RGB"))
    np.testing.assert_allclose(toward["camera"]["position"], [0, 12, 25], atol=1e-6)
    assert toward["camera"]["focalLength"] == 35.0
    drawn = differs_from_background(image)
    xy, _ = project(toward["camera"], instance_origins(out, 3.0))
    inside = (xy[:, 0] >= 2) & (xy[:, 0] < SIZE[0] - 2) & (xy[:, 1] >= 2) & (xy[:, 1] < SIZE[1] - 2)
    assert inside.any()
    for x, y in xy[inside]:
        assert drawn[int(y) - 2 : int(y) + 3, int(x) - 2 : int(x) + 3].any()


def test_cli_writes_the_file_and_says_so(tmp_path, capsys):
    out = composed(tmp_path)
    png = tmp_path / "shots" / "look.png"
    args = ["preview", str(out), "-o", str(png), "--frames", "2:8:3", "--size", "96x54", "-q"]
    assert main(args) == 0
    assert Image.open(png).size == (2 * 96 + render.SHEET_GAP, 2 * 54 + render.SHEET_GAP)
    said = capsys.readouterr().out
    assert said.startswith(f"wrote {png}: a contact sheet of 3 frames") and "per frame" in said


@pytest.mark.parametrize(
    "args, message",
    [
        (["--frames", "1-5"], "must look like A:B or A:B:STEP"),
        (["--frames", "5:1"], "A <= B"),
        (["--frame", "13"], "frame 13 is outside its time codes 1..12"),
        (["--frames", "0:4"], "frame 0 is outside"),
        (["--camera", "/World/Ground"], "/World/Ground is a Mesh, not a Camera"),
        (["--camera", "/World/Nothing"], "has no prim /World/Nothing"),
        (["--camera", "/World/OrthoCam"], "perspective cameras only"),
        (["--camera", "World"], "must be an absolute prim path"),
        (["--frame", "2", "--frames", "1:3"], "give --frame or --frames, not both"),
        (["--size", "96by54"], "must look like WxH"),
        ([], "must be an output of `motiongraph compose`"),
        ([], "preview writes .png"),
    ],
)
def test_cli_errors_are_one_line_and_exit_1(tmp_path, capsys, args, message):
    out = composed(tmp_path)
    target, file = str(out), str(tmp_path / "p.png")
    if "compose" in message:
        target = str(tmp_path / "scene.usda")  # the input, not an output
    if ".png" in message:
        file = str(tmp_path / "p.jpg")
    assert main(["preview", target, "-o", file, *args]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("motiongraph: error: ") and message in err
    assert not any(p.suffix in (".png", ".jpg") for p in tmp_path.iterdir())


def test_without_pillow_it_says_how_to_install_it(tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "PIL", None)
    with pytest.raises(MotionGraphError, match=r"pip install 'motiongraph\[viz\]'"):
        preview(tmp_path / "out.usda", tmp_path / "p.png")
