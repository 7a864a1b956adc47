"""Scene design on small hand-made stage data: flow, scatter, orientation, paths, constraints."""

import numpy as np
import pytest

from motiongraph.core.errors import ContractError, ParameterError
from motiongraph.core.stage_data import (
    ForceArrow,
    Keys,
    Path,
    Scatter,
    SceneSettings,
    StageData,
    Template,
)
from motiongraph.scene import DefaultForceArrow, design_scene, flow_at
from motiongraph.scene.axes import UP_INDEX, heading_angles, heading_directions, rotate_about_up
from motiongraph.scene.flow import DEFAULT_FORCE, FLOW_EPS, default_arrow
from motiongraph.scene.orientation import max_turn_per_frame
from motiongraph.scene.scatter import footprint_radius, place_scatters

UP_AXES = ("Y", "Z")


# ---------------------------------------------------------------------------- builders


def world(x, y, up="Y", height=0.0):
    """A world point from horizontal coordinates (x, y) and a height, for either up axis:
    Y-up (x, height, y), Z-up (x, y, height)."""
    return np.array([x, height, y]) if up == "Y" else np.array([x, y, height])


def template(
    path="/T/Flag",
    radius=0.5,
    frames=8,
    features=None,
    up="Y",
    motion_type="static",
    orientation="alignToFlow",
    max_speed=1.0,
) -> Template:
    """A ring of 6 points at horizontal `radius` about the origin and one point straight up,
    growing by 10 percent over the clip (so the footprint comes from the last frame)."""
    angles = np.arange(6) * 60.0
    ring = heading_directions(angles, up) * radius
    top = np.zeros((1, 3))
    top[0, UP_INDEX[up]] = 3.0
    grow = np.linspace(1.0, 1.1, frames)[:, None, None]
    points = np.concatenate([ring, top])[None] * grow
    feature = np.zeros((frames, 3)) if features is None else np.broadcast_to(features, (frames, 3))
    return Template(
        path=path,
        times=np.arange(1, frames + 1, dtype=np.float64),
        points=points.astype(np.float32),
        features=np.array(feature, dtype=np.float64),
        face_vertex_counts=None,
        face_vertex_indices=None,
        local_to_world=np.eye(4),
        motion_type=motion_type,
        vertex_groups=0,
        components=0,
        window=1,
        orientation=orientation,
        max_speed=max_speed,
    )


def keys(values, times=(0.0,)) -> Keys:
    return Keys(np.array(times, dtype=np.float64), np.array(values, dtype=np.float64))


def arrow(position, force, radius=0.0, path="/World/Wind", times=(0.0,)) -> ForceArrow:
    """An arrow; position and force are one value, or one per time in times."""
    position, force = np.array(position, float), np.array(force, float)
    positions = keys(
        np.broadcast_to(position, (len(times), 3)) if position.ndim == 1 else position, times
    )
    forces = keys(np.broadcast_to(force, (len(times), 3)) if force.ndim == 1 else force, times)
    return ForceArrow(path=path, positions=positions, forces=forces, radius=radius)


def rectangle(x0, y0, x1, y1, up="Y", height=0.0) -> np.ndarray:
    """Two triangles (2, 3, 3) covering a horizontal rectangle."""
    a, b, c, d = (world(x, y, up, height) for x, y in ((x0, y0), (x1, y0), (x1, y1), (x0, y1)))
    return np.array([[a, b, c], [a, c, d]])


def scatter(templates, counts, triangles, seed=0, path="/World/Scatter", scale=(1.0, 1.0)):
    return Scatter(
        path=path,
        regions=("/World/Ground",),
        triangles=triangles,
        templates=tuple(templates),
        counts=tuple(counts),
        seed=seed,
        scale_range=scale,
    )


def route_path(route, template_path="/T/Bird", speed=0.5, count=1, loop=False, path="/World/Fly"):
    speed_keys = speed if isinstance(speed, Keys) else keys([speed])
    return Path(
        path=path,
        curve="/World/Route",
        route=np.array(route, dtype=np.float64),
        template=template_path,
        speed=speed_keys,
        count=count,
        loop=loop,
    )


def stage(templates, arrows=(), paths=(), scatters=(), up="Y", fps=24.0) -> StageData:
    return StageData(
        file="test.usda",
        up_axis=up,
        meters_per_unit=1.0,
        time_codes_per_second=fps,
        start_time_code=1.0,
        end_time_code=100.0,
        templates={t.path: t for t in templates},
        arrows=tuple(arrows),
        paths=tuple(paths),
        scatters=tuple(scatters),
        settings=SceneSettings(None, 0, 1.0, 1.0, 0),
    )


def turn(a, b):
    """a - b in degrees, wrapped into [-180, 180)."""
    return np.mod(np.asarray(a) - b + 180.0, 360.0) - 180.0


def horizontal(v, up):
    v = np.array(v, dtype=np.float64)
    v[..., UP_INDEX[up]] = 0
    return v


def inside(points, triangles, up):
    """Whether each point lies in one of the (horizontal) triangles, by barycentric signs."""
    a_i, b_i = [i for i in range(3) if i != UP_INDEX[up]]
    p = points[:, None, [a_i, b_i]]
    t = triangles[None][..., [a_i, b_i]]

    def side(u, v, w):
        return (v[..., 0] - u[..., 0]) * (w[..., 1] - u[..., 1]) - (v[..., 1] - u[..., 1]) * (
            w[..., 0] - u[..., 0]
        )

    s = [side(t[..., k, :], t[..., (k + 1) % 3, :], p) for k in range(3)]
    s = np.stack(s, -1)
    tol = 1e-9
    return ((s >= -tol).all(-1) | (s <= tol).all(-1)).any(axis=1)


def assert_no_overlaps(placements, up):
    xy = np.array([horizontal(p.position, up) for p in placements])
    radius = np.array([p.radius for p in placements])
    distance = np.linalg.norm(xy[:, None] - xy[None], axis=-1)
    np.fill_diagonal(distance, np.inf)
    assert (distance >= radius[:, None] + radius[None] - 1e-12).all()


# ---------------------------------------------------------------------------- flow


def test_one_arrow_gives_its_force_everywhere():
    wind = arrow((3, 1, -2), (0.4, 0.1, -0.3))
    points = np.random.default_rng(0).uniform(-50, 50, (20, 3))
    points[0] = (3, 1, -2)  # on the arrow itself
    flow = flow_at([wind], points, np.arange(5.0))
    assert flow.shape == (20, 5, 3)
    np.testing.assert_allclose(flow, np.broadcast_to([0.4, 0.1, -0.3], flow.shape), atol=1e-12)


def test_two_arrows_average_where_equidistant_and_follow_inverse_square_weights():
    a = arrow((-1, 0, 0), (1, 0, 0), path="/A")
    b = arrow((1, 0, 0), (0, 0, 1), path="/B")
    points = np.array([[0, 0, 0], [0, 0, 5], [0, 3, -4], [2, 0, 0]], dtype=float)
    flow = flow_at([a, b], points, np.zeros(1))[:, 0]
    np.testing.assert_allclose(flow[:3], np.broadcast_to([0.5, 0, 0.5], (3, 3)), atol=1e-12)
    # At (2, 0, 0): d_a = 3, d_b = 1, so w_a : w_b = 1/9 : 1.
    w_a, w_b = 1 / (9 + FLOW_EPS), 1 / (1 + FLOW_EPS)
    np.testing.assert_allclose(
        flow[3], (w_a * np.array([1, 0, 0]) + w_b * np.array([0, 0, 1])) / (w_a + w_b)
    )


def test_radius_falls_smoothly_to_zero_at_the_radius():
    local = arrow((0, 0, 0), (0, 0, 1), radius=2.0, path="/Local")
    points = np.array([[1, 0, 0], [2, 0, 0], [2.5, 0, 0], [0, 0, 10]], dtype=float)
    alone = flow_at([local], points, np.zeros(1))[:, 0]
    np.testing.assert_allclose(alone[0], [0, 0, 1])  # inside: the only weight
    np.testing.assert_array_equal(alone[1:], 0.0)  # at and beyond r: no weight at all -> zero

    far = arrow((10, 0, 0), (1, 0, 0), path="/Far")
    both = flow_at([local, far], points, np.zeros(1))[:, 0]
    np.testing.assert_allclose(both[1:], np.broadcast_to([1, 0, 0], (3, 3)))
    # Inside: w_local = (1 - (1/2)^2)^2 / 1, w_far = 1 / 81.
    w_local, w_far = (1 - 0.25) ** 2 / (1 + FLOW_EPS), 1 / (81 + FLOW_EPS)
    np.testing.assert_allclose(
        both[0], (w_local * np.array([0, 0, 1]) + w_far * np.array([1, 0, 0])) / (w_local + w_far)
    )


def test_animated_arrow_position_and_force_are_interpolated_and_held():
    moving = arrow(
        [(0, 0, 0), (10, 0, 0)], [(1, 0, 0), (0, 0, 1)], radius=1.0, path="/Gust", times=(10, 20)
    )
    times = np.array([0.0, 10, 15, 20, 30])
    flow = flow_at([moving], np.array([[5.0, 0, 0]]), times)[0]
    # Only at t = 15 is the arrow (at x = 5) within its radius of the point.
    np.testing.assert_allclose(flow[2], [0.5, 0, 0.5])
    np.testing.assert_array_equal(flow[[0, 1, 3, 4]], 0.0)


def test_moving_points_sample_the_flow_where_they_are_at_each_time():
    a = arrow((0, 0, 0), (1, 0, 0), radius=1.0, path="/A")
    b = arrow((10, 0, 0), (0, 0, 1), radius=1.0, path="/B")
    path = np.array([[[0.0, 0, 0], [5, 0, 0], [10, 0, 0]]])  # (1, L=3, 3)
    flow = flow_at([a, b], path, np.arange(3.0))
    np.testing.assert_allclose(flow[0], [[1, 0, 0], [0, 0, 0], [0, 0, 1]], atol=1e-12)


def test_no_arrows_no_flow_and_the_default_arrow():
    assert not flow_at([], np.zeros((3, 3)), np.arange(4.0)).any()
    default = default_arrow()
    assert isinstance(default, ForceArrow) and isinstance(default, DefaultForceArrow)
    assert default.radius == 0
    np.testing.assert_array_equal(default.positions.at(7.0), [0, 0, 0])
    flow = flow_at([default], np.array([[100.0, 5, -3]]), np.array([-10.0, 1e4]))
    np.testing.assert_allclose(flow[0], [DEFAULT_FORCE, DEFAULT_FORCE])
    assert DEFAULT_FORCE == (0.5, 0.0, 0.0)


# ---------------------------------------------------------------------------- scatter


def test_footprint_is_the_horizontal_bound_of_the_whole_motion_about_the_origin():
    for up in UP_AXES:
        # The ring grows to 1.1 x radius at the last frame; the top point adds no width.
        assert footprint_radius(template(radius=0.5, up=up), up) == pytest.approx(0.55, rel=1e-6)


@pytest.mark.parametrize("up", UP_AXES)
def test_scatter_meets_counts_inside_the_region_without_overlaps(up):
    flags = [template("/T/FlagA", radius=0.5, up=up), template("/T/FlagB", radius=0.2, up=up)]
    region = np.concatenate([rectangle(0, 0, 10, 10, up, 2.0), rectangle(10, 0, 15, 5, up, 2.0)])
    placements = place_scatters(
        [scatter([t.path for t in flags], (25, 40), region, seed=4, scale=(0.8, 1.2))],
        {t.path: t for t in flags},
        up,
    )
    assert len(placements) == 65
    assert [p.template for p in placements].count("/T/FlagA") == 25
    assert sorted(p.index for p in placements if p.template == "/T/FlagB") == list(range(40))
    positions = np.array([p.position for p in placements])
    assert inside(positions, region, up).all()
    np.testing.assert_allclose(positions[:, UP_INDEX[up]], 2.0)  # on the region's surface
    assert_no_overlaps(placements, up)
    scales = np.array([p.scale for p in placements])
    yaws = np.array([p.yaw for p in placements])
    assert scales.min() >= 0.8 and scales.max() <= 1.2 and np.ptp(scales) > 0.2
    assert yaws.min() >= 0 and yaws.max() < 360 and np.ptp(yaws) > 180
    radius = {"/T/FlagA": 0.55, "/T/FlagB": 0.22}
    for p in placements:
        assert p.radius == pytest.approx(radius[p.template] * p.scale, rel=1e-6)


def test_scatter_is_uniform_over_area():
    dot = template("/T/Dot", radius=0.0)
    big, small = rectangle(0, 0, 30, 10), rectangle(40, 0, 50, 10)  # areas 3 : 1
    placements = place_scatters(
        [scatter([dot.path], (4000,), np.concatenate([big, small]), seed=1)], {dot.path: dot}, "Y"
    )
    x = np.array([p.position[0] for p in placements])
    assert np.mean(x < 30) == pytest.approx(0.75, abs=0.03)
    assert np.mean(x[x < 30]) == pytest.approx(15, abs=0.6)  # uniform within a rectangle


def test_same_seed_same_placement_other_seed_another():
    flag = template()
    region = rectangle(0, 0, 10, 10)

    def positions(seed):
        placed = place_scatters(
            [scatter([flag.path], (20,), region, seed=seed)], {flag.path: flag}, "Y"
        )
        return np.array([[*p.position, p.yaw, p.scale] for p in placed])

    np.testing.assert_array_equal(positions(7), positions(7))
    assert not np.allclose(positions(7), positions(8))
    assert positions(-3).shape == (20, 5)  # a negative seed is a seed too


def test_an_impossible_count_names_the_scatter_and_how_many_fit():
    flag = template(radius=1.0)  # footprint radius 1.1
    region = rectangle(0, 0, 4, 4)  # a few discs of radius 1.1 fit, never 40
    with pytest.raises(ContractError) as raised:
        place_scatters(
            [scatter([flag.path], (40,), region, path="/World/Crowded")], {flag.path: flag}, "Y"
        )
    message = str(raised.value)
    assert "\n" not in message
    assert message.startswith("/World/Crowded: the region holds only ")
    fit = int(message.split("holds only ")[1].split()[0])
    assert 1 <= fit < 40
    assert f"holds only {fit} of the 40 instances asked for" in message
    assert "/T/Flag" in message and "footprint radius 1.1" in message
    assert "motionGraph:region" in message and "motionGraph:counts" in message


def test_scatters_avoid_each_other_in_prim_path_order():
    flag = template(radius=0.5)
    region = rectangle(0, 0, 8, 8)
    first = scatter([flag.path], (12,), region, seed=1, path="/World/A")
    second = scatter([flag.path], (12,), region, seed=1, path="/World/B")
    placements = place_scatters([second, first], {flag.path: flag}, "Y")
    assert [p.scatter for p in placements] == ["/World/A"] * 12 + ["/World/B"] * 12
    assert_no_overlaps(placements, "Y")
    # /World/A is placed first, so it lands exactly where it would alone.
    alone = place_scatters([first], {flag.path: flag}, "Y")
    np.testing.assert_array_equal(
        [p.position for p in alone], [p.position for p in placements[:12]]
    )


def test_a_scatter_without_area_is_an_error():
    flag = template()
    flat = np.zeros((1, 3, 3))
    with pytest.raises(ContractError, match=r"^/World/Scatter: the region .* has no area"):
        place_scatters([scatter([flag.path], (1,), flat)], {flag.path: flag}, "Y")


# ---------------------------------------------------------------------------- orientation


@pytest.mark.parametrize("up", UP_AXES)
def test_align_to_flow_turns_the_feature_onto_the_flow_at_the_first_frame(up):
    # The feature points a little off the local a-axis and has an up component.
    feature = 0.6 * heading_directions(30.0, up)
    feature[UP_INDEX[up]] = 0.2
    flag = template(features=feature, up=up, orientation="alignToFlow")
    force = world(0.3, -0.4, up, 0.1)
    wind = arrow(world(0, 0, up), [force, world(-0.5, 0, up)], times=(1, 50))
    data = stage(
        [flag], [wind], scatters=[scatter([flag.path], (6,), rectangle(0, 0, 8, 8, up))], up=up
    )
    instances, arrows = design_scene(data, 30, 1.0)
    assert len(arrows) == 1 and arrows[0] is wind
    for instance in instances:
        assert np.ptp(instance.yaws) == 0 and not instance.moves  # turned once, standing still
        turned = rotate_about_up(feature, instance.yaws[0], up)
        assert heading_angles(turned, up) == pytest.approx(heading_angles(force, up))
        # So the constraint at frame 0, in the local frame, points along the feature.
        assert heading_angles(instance.constraint[0], up) == pytest.approx(30.0)


def test_fixed_keeps_the_scattered_yaw_and_no_direction_keeps_it_too():
    region = rectangle(0, 0, 8, 8)
    fixed = template("/T/Fixed", features=(0.5, 0, 0), orientation="fixed")
    upright = template("/T/Upright", features=(0, 0.5, 0), orientation="alignToFlow")
    data = stage(
        [fixed, upright],
        [arrow((0, 0, 0), (0, 0, 1))],
        scatters=[scatter([fixed.path, upright.path], (3, 3), region, seed=2)],
    )
    placed = {
        (p.template, p.index): p.yaw for p in place_scatters(data.scatters, data.templates, "Y")
    }
    instances, _ = design_scene(data, 10, 0.0)
    for instance in instances:
        np.testing.assert_array_equal(instance.yaws, placed[instance.template, instance.index])

    # alignToFlow in a flow straight up: no horizontal direction to meet, so no turn.
    aligned = template("/T/Aligned", features=(0.5, 0, 0), orientation="alignToFlow")
    calm = stage(
        [aligned], [arrow((0, 0, 0), (0, 0.7, 0))], scatters=[scatter([aligned.path], (3,), region)]
    )
    placed = {p.index: p.yaw for p in place_scatters(calm.scatters, calm.templates, "Y")}
    for instance in design_scene(calm, 5, 0.0)[0]:
        np.testing.assert_array_equal(instance.yaws, placed[instance.index])


@pytest.mark.parametrize("up", UP_AXES)
def test_follow_flow_turns_smoothly_with_a_turning_arrow(up):
    fps, frames = 24.0, 240
    flag = template(features=0.5 * heading_directions(0.0, up), up=up, orientation="followFlow")
    # The wind turns by 90 degrees in one frame, half-way through the clip.
    east, north = 0.8 * heading_directions(-60.0, up), 0.8 * heading_directions(30.0, up)
    wind = arrow(world(0, 0, up), [east, east, north, north], times=(0, 120, 121, 400))
    data = stage(
        [flag],
        [wind],
        scatters=[scatter([flag.path], (4,), rectangle(0, 0, 8, 8, up))],
        up=up,
        fps=fps,
    )
    instances, _ = design_scene(data, frames, 0.0)
    limit = max_turn_per_frame(fps)
    assert limit == pytest.approx(90.0 / 24.0)
    for instance in instances:
        yaws = instance.yaws
        assert instance.moves
        assert np.abs(np.diff(yaws)).max() <= limit + 1e-9
        assert turn(yaws[0], -60.0) == pytest.approx(0, abs=1e-6)  # meets the flow at frame 0
        assert turn(yaws[90], -60.0) == pytest.approx(0, abs=1e-6)  # still, before the turn
        assert yaws[-1] - yaws[0] == pytest.approx(90.0, abs=1e-6)  # turned the short way
        # Smooth: the turn takes at least 90 / limit frames, and never reverses.
        assert np.all(np.diff(yaws) >= -1e-9)
        assert np.count_nonzero(np.diff(yaws) > 1e-6) >= 90 / limit - 1
        # The constraint follows: local flow along the feature before and after the turn.
        assert heading_angles(instance.constraint[[0, -1]], up) == pytest.approx([0, 0], abs=1e-6)


def test_follow_flow_holds_through_calm_frames_and_keeps_yaw_without_any_flow():
    flag = template(features=(0.5, 0, 0), orientation="followFlow")
    gust = arrow((0, 0, 0), [(0, 0, 0.5), (0, 0, 0), (0, 0, 0), (0, 0, 0.5)], times=(0, 10, 20, 30))
    data = stage([flag], [gust], scatters=[scatter([flag.path], (2,), rectangle(0, 0, 8, 8))])
    for instance in design_scene(data, 40, 0.0)[0]:
        np.testing.assert_allclose(instance.yaws, instance.yaws[0])  # +X feature onto +Z wind
        assert np.mod(instance.yaws[0], 360) == pytest.approx(270.0)

    calm = stage([flag], [arrow((0, 0, 0), (0, 0, 0))], scatters=data.scatters)
    placed = {p.index: p.yaw for p in place_scatters(calm.scatters, calm.templates, "Y")}
    for instance in design_scene(calm, 40, 0.0)[0]:
        np.testing.assert_array_equal(instance.yaws, placed[instance.index])


# ---------------------------------------------------------------------------- paths


def bird(up="Y", max_speed=2.0, features=None):
    return template(
        "/T/Bird", 0.3, features=features, up=up, motion_type="dynamic", max_speed=max_speed
    )


def distance_to_polyline(points, route):
    a, b = route[:-1], route[1:]
    ab = b - a
    t = np.clip(np.einsum("psc,sc->ps", points[:, None] - a, ab) / np.sum(ab**2, axis=1), 0, 1)
    closest = a + t[..., None] * ab
    return np.linalg.norm(points[:, None] - closest, axis=-1).min(axis=1)


@pytest.mark.parametrize("up", UP_AXES)
def test_path_instances_lie_on_the_route_evenly_spaced_at_the_requested_speed(up):
    fps, speed, max_speed = 24.0, 0.75, 2.0
    route = np.array([world(0, 0, up, 1.0), world(30, 0, up, 1.0), world(30, 40, up, 1.0)])
    walk = route_path(route, speed=speed, count=4)  # length 70
    data = stage([bird(up, max_speed)], paths=[walk], up=up, fps=fps)
    instances, arrows = design_scene(data, 48, 1.0)
    assert arrows == []  # no static template, no default arrow
    assert [i.name for i in instances] == [f"Bird_{k:04d}" for k in range(4)]
    for instance in instances:
        assert distance_to_polyline(instance.translations, route).max() < 1e-9
    start = np.array([i.translations[0] for i in instances])  # at 0, 1/4, 1/2, 3/4 of 70
    expected = [
        world(0, 0, up, 1),
        world(17.5, 0, up, 1),
        world(30, 5, up, 1),
        world(30, 22.5, up, 1),
    ]
    np.testing.assert_allclose(start, expected, atol=1e-12)
    # Along one straight segment, the distance per frame is tau x maxSpeed / fps.
    steps = np.linalg.norm(np.diff(instances[0].translations, axis=0), axis=1)
    np.testing.assert_allclose(steps, speed * max_speed / fps)
    for instance in instances:
        np.testing.assert_allclose(np.linalg.norm(instance.constraint, axis=1), speed)


def test_path_speed_keys_set_the_distance_travelled():
    route = np.array([[0, 0, 0], [100, 0, 0]], dtype=float)
    speed = keys([0.2, 1.0], times=(1, 25))
    data = stage([bird(max_speed=3.0)], paths=[route_path(route, speed=speed)], fps=24.0)
    (instance,), _ = design_scene(data, 40, 1.0)
    x = instance.translations[:, 0]
    tau = np.clip(0.2 + 0.8 * (np.arange(40) / 24), 0, 1)
    np.testing.assert_allclose(np.diff(x), 0.5 * (tau[1:] + tau[:-1]) * 3.0 / 24.0)
    np.testing.assert_allclose(np.linalg.norm(instance.constraint, axis=1), tau)


def square_route(side=4.0, closed=True):
    corners = [[0, 0, 0], [side, 0, 0], [side, 0, side], [0, 0, side]]
    return np.array(corners + ([corners[0]] if closed else []), dtype=float)


@pytest.mark.parametrize("closed", [True, False])
def test_looping_paths_wrap_around(closed):
    fps = 24.0
    # 1 unit per frame on a square of perimeter 16: twice round in 32 frames.
    loop = route_path(square_route(closed=closed), speed=1.0, loop=True)
    data = stage([bird(max_speed=fps)], paths=[loop], fps=fps)
    (instance,), _ = design_scene(data, 33, 0.0)
    np.testing.assert_allclose(instance.translations[[0, 16, 32]], np.zeros((3, 3)), atol=1e-9)
    np.testing.assert_allclose(instance.translations[4], [4, 0, 0], atol=1e-9)
    np.testing.assert_allclose(instance.translations[12], [0, 0, 4], atol=1e-9)
    assert distance_to_polyline(instance.translations, square_route()).max() < 1e-9
    # +X, then +Z, -X, -Z: a clockwise turn about +Y, -360 degrees per lap, continuously.
    assert instance.yaws[32] - instance.yaws[0] == pytest.approx(-720.0, abs=1e-6)
    assert np.abs(np.diff(instance.yaws)).max() < 90.0


def test_open_paths_stop_at_the_end_keeping_position_and_heading():
    route = np.array([[0, 0, 0], [3, 0, 0], [3, 0, 3]], dtype=float)  # length 6
    stop = route_path(route, speed=1.0, count=2, loop=False)
    data = stage([bird(max_speed=24.0)], paths=[stop], fps=24.0)  # 1 unit per frame
    first, second = design_scene(data, 10, 0.0)[0]
    np.testing.assert_allclose(second.translations[0], [3, 0, 0])
    np.testing.assert_allclose(second.translations[3:], np.broadcast_to([3, 0, 3], (7, 3)))
    np.testing.assert_allclose(first.translations[6:], np.broadcast_to([3, 0, 3], (4, 3)))
    assert np.ptp(second.yaws[3:]) == 0 and np.ptp(first.yaws[6:]) == 0
    np.testing.assert_array_equal(second.constraint[3:], 0.0)  # tau 0 while stopped
    np.testing.assert_allclose(np.linalg.norm(second.constraint[:3], axis=1), 1.0)
    # Facing along the route: the bird's default forward (+Z) meets the tangent.
    heading = rotate_about_up([0, 0, 1], first.yaws[1], "Y")
    np.testing.assert_allclose(heading, [1, 0, 0], atol=1e-9)
    heading = rotate_about_up([0, 0, 1], first.yaws[-1], "Y")
    np.testing.assert_allclose(heading, [0, 0, 1], atol=1e-6)


def test_heading_turns_smoothly_through_corners():
    fps = 24.0
    # 6 units/s = 0.25 units per frame, one lap of a 4 x 4 square in 64 frames: each corner
    # is a 90-degree kink of the polyline.
    loop = route_path(square_route(), speed=1.0, loop=True)
    data = stage([bird(max_speed=6.0)], paths=[loop], fps=fps)
    (instance,), _ = design_scene(data, 65, 0.0)
    steps = np.abs(np.diff(instance.yaws))
    # The half-second window at 6 units/s spreads each corner over 3 units = 12 frames, the
    # fastest part of the turn (mid-corner) at about 9.5 degrees per frame; a snap would be 90.
    assert steps.max() < 10.0
    assert np.count_nonzero(steps > 1e-9) >= 4 * 11
    assert instance.yaws[64] - instance.yaws[0] == pytest.approx(-360.0, abs=1e-6)


@pytest.mark.parametrize("up", UP_AXES)
def test_heading_uses_the_template_feature_as_forward(up):
    feature = 0.5 * heading_directions(45.0, up)  # the template flies towards heading 45
    route = np.array([np.zeros(3), 10 * heading_directions(90.0, up)])  # travel towards 90
    data = stage([bird(up, features=feature)], paths=[route_path(route, speed=0.5)], up=up)
    (instance,), _ = design_scene(data, 5, 0.0)
    np.testing.assert_allclose(instance.yaws, 45.0)
    np.testing.assert_allclose(instance.constraint, np.broadcast_to(feature, (5, 3)), atol=1e-12)

    default = stage([bird(up)], paths=data.paths, up=up)  # no feature: +Z (Y-up) or +Y (Z-up)
    (instance,), _ = design_scene(default, 5, 0.0)
    np.testing.assert_allclose(instance.yaws, 90.0 if up == "Y" else 0.0, atol=1e-9)


# ---------------------------------------------------------------------------- constraints


@pytest.mark.parametrize(("up", "expected"), [("Y", (0, 0.1, 0.5)), ("Z", (0, -0.5, 0.1))])
def test_static_constraint_is_the_flow_in_the_local_frame(up, expected):
    force = np.array([0.5, 0, 0])  # world +X, with a little up component
    force[UP_INDEX[up]] = 0.1
    # A feature 90 degrees short of world +X, so that alignToFlow gives yaw 90 exactly.
    feature = 0.5 * heading_directions(heading_angles(force, up) - 90.0, up)
    flag = template(features=feature, up=up)
    region = rectangle(0, 0, 5, 5, up)
    data = stage(
        [flag], [arrow((0, 0, 0), force)], scatters=[scatter([flag.path], (1,), region)], up=up
    )
    (instance,), _ = design_scene(data, 3, 0.0)
    np.testing.assert_allclose(instance.yaws, 90.0)
    # Y-up: yaw 90 takes local +Z to world +X, so world +X is local +Z; Z-up: yaw 90 takes
    # local -Y to world +X. The up component stays.
    np.testing.assert_allclose(instance.constraint, np.broadcast_to(expected, (3, 3)), atol=1e-12)
    back = rotate_about_up(instance.constraint, instance.yaws, up)
    np.testing.assert_allclose(back, np.broadcast_to(force, (3, 3)), atol=1e-12)


def test_dynamic_constraint_is_forward_times_tau_in_the_local_frame():
    route = np.array([[0, 0, 0], [0, 0, -5], [5, 0, -5]], dtype=float)
    data = stage([bird(max_speed=2.0)], paths=[route_path(route, speed=0.4)])
    (instance,), _ = design_scene(data, 30, 0.0)
    # Whatever the heading in the world, in its own frame the bird flies along its forward
    # (+Z, its default) at tau.
    np.testing.assert_allclose(
        instance.constraint, np.broadcast_to([0, 0, 0.4], (30, 3)), atol=1e-12
    )


# ---------------------------------------------------------------------------- design_scene


def test_design_scene_names_sources_and_default_arrow():
    flag_a, flag_b = template("/T/FlagA"), template("/T/FlagB")
    walker = bird()
    region = rectangle(0, 0, 10, 10)
    data = stage(
        [flag_a, flag_b, walker],
        scatters=[
            scatter([flag_a.path], (3,), region, path="/World/S2"),
            scatter([flag_a.path, flag_b.path], (2, 1), region, path="/World/S1"),
        ],
        paths=[route_path([[0, 0, 0], [5, 0, 0]], count=2)],
    )
    instances, arrows = design_scene(data, 6, 1.0)
    assert [(i.name, i.source, i.index) for i in instances] == [
        ("FlagA_0000", "/World/S1", 0),
        ("FlagA_0001", "/World/S1", 1),
        ("FlagB_0000", "/World/S1", 0),
        ("FlagA_0002", "/World/S2", 0),
        ("FlagA_0003", "/World/S2", 1),
        ("FlagA_0004", "/World/S2", 2),
        ("Bird_0000", "/World/Fly", 0),
        ("Bird_0001", "/World/Fly", 1),
    ]
    assert len(arrows) == 1 and isinstance(arrows[0], DefaultForceArrow)
    for instance in instances[:6]:
        assert instance.translations.shape == (6, 3) and instance.yaws.shape == (6,)
        assert instance.constraint.shape == (6, 3)
        # alignToFlow with no feature keeps the scattered yaw; the flow is the default wind.
        np.testing.assert_allclose(
            rotate_about_up(instance.constraint, instance.yaws, "Y"),
            np.broadcast_to(DEFAULT_FORCE, (6, 3)),
            atol=1e-12,
        )
    again, _ = design_scene(data, 6, 1.0)
    for a, b in zip(instances, again, strict=True):
        np.testing.assert_array_equal(a.translations, b.translations)
        np.testing.assert_array_equal(a.constraint, b.constraint)


def test_design_scene_uses_output_times_from_start_time():
    flag = template(orientation="fixed")
    wind = arrow((0, 0, 0), [(1, 0, 0), (0, 0, 1)], times=(100, 110))
    data = stage([flag], [wind], scatters=[scatter([flag.path], (1,), rectangle(0, 0, 2, 2))])
    (instance,), arrows = design_scene(data, 11, 100.0)
    assert len(arrows) == 1 and arrows[0] is wind
    world_flow = rotate_about_up(instance.constraint, instance.yaws, "Y")
    s = np.arange(11) / 10  # output times 100 .. 110 run through the two keys
    np.testing.assert_allclose(world_flow, np.stack([1 - s, 0 * s, s], 1), atol=1e-12)


def test_template_names_shared_by_two_templates_use_their_paths():
    a, b = template("/Props/Flag"), template("/Set/Flag")
    region = rectangle(0, 0, 10, 10)
    data = stage([a, b], scatters=[scatter([a.path, b.path], (1, 2), region)])
    names = [i.name for i in design_scene(data, 2, 0.0)[0]]
    assert names == ["Props_Flag_0000", "Set_Flag_0000", "Set_Flag_0001"]


def test_design_scene_checks_its_parameters():
    data = stage([template()])
    with pytest.raises(ParameterError, match="'frames' parameter must be an int >= 1. Got 0"):
        design_scene(data, 0, 1.0)
    instances, arrows = design_scene(data, 3, 1.0)
    assert instances == [] and len(arrows) == 1  # a static template and no arrow: the default
