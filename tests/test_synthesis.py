"""Synthesis: exact best walks, plans that follow constraints and differ, smooth playback."""

import dataclasses
import pickle

import numpy as np
import pytest
from stages import grid_faces, template, wave_points

from motiongraph.analysis import analyze
from motiongraph.scene.instance import Instance
from motiongraph.synthesis import rate, synthesize, tasks
from motiongraph.synthesis.costs import aligned_plays, constraint_unit, plays_outside
from motiongraph.synthesis.params import SynthesisParams
from motiongraph.synthesis.passes import search_end
from motiongraph.synthesis.plans import Earlier, GroupPlan, Settings
from motiongraph.synthesis.playback import play, timelines
from motiongraph.synthesis.rig import rig
from motiongraph.synthesis.search import BLOCKED, best_walks, make_edges
from motiongraph.synthesis.synthesize import plan_template


def brute_force(frame_costs, edges, start):
    """Cheapest walk by enumerating every walk (tiny cases only): after a jump the walk
    plays on through that transition's hold, then may jump again."""
    length, frames = frame_costs.shape
    best = (np.inf, None)

    def extend(walk, cost):
        nonlocal best
        u = len(walk)
        if u == length:
            best = min(best, (cost, tuple(walk)))
            return
        f = walk[-1]
        if f + 1 < frames and edges.natural[f + 1] == 0:
            extend(walk + [f + 1], cost + frame_costs[u, f + 1])
        for j in np.flatnonzero(edges.sources == f):
            hold = [edges.targets[j] + k for k in range(edges.holds[j])]
            if u + len(hold) <= length:
                extra = sum(frame_costs[u + k, h] for k, h in enumerate(hold))
                extend(walk + hold, cost + edges.costs[j] + extra)

    extend([start], frame_costs[0, start])
    return best


def test_best_walks_match_brute_force():
    rng = np.random.default_rng(4)
    frames, length = 12, 13
    kept = np.ones(frames, dtype=bool)
    # Blends of 1, 3 and 5 frames: each jump comes half a blend early and holds its own
    # blend; (10, 5) and (9, 4) both become 8 -> 3, and the cheaper one stays.
    edges = make_edges(
        kept,
        np.array([5, 7, 10, 11, 9]),
        np.array([1, 2, 5, 3, 4]),
        np.array([0.3, 0.1, 0.2, 0.4, 0.25]),
        np.array([1, 3, 5, 3, 3]),
    )
    np.testing.assert_array_equal(edges.sources, [5, 6, 8, 10])
    np.testing.assert_array_equal(edges.targets, [1, 1, 3, 2])
    np.testing.assert_array_equal(edges.holds, [1, 3, 5, 3])
    assert len(list(searches_like_brute_force(edges, rng, length, frames))) == 8


def searches_like_brute_force(edges, rng, length, frames, rounds=8):
    """Search random costs from frame 2 and check each walk costs what brute force finds;
    yields each walk's jump times."""
    for _ in range(rounds):
        costs = rng.uniform(0, 1, (1, length, frames))
        starts = np.full((1, frames), BLOCKED)
        starts[0, 2] = 0
        walks, jumps = best_walks(costs, edges, starts)
        cost, walk = brute_force(costs[0], edges, 2)
        got = costs[0, np.arange(length), walks[0]].sum() + sum(
            edges.costs[(edges.sources == walks[0][u - 1]) & (edges.targets == walks[0][u])][0]
            for u in jumps[0]
        )
        assert np.isclose(got, cost), (walks[0], walk)
        yield jumps[0]


def sheet_layer(frames=160):
    counts, indices = grid_faces(10, 6)
    tpl = template(wave_points(10, 6, frames=frames), counts, indices)
    tpl = type(tpl)(**{**tpl.__dict__, "features": _features(frames)})
    return tpl, analyze(tpl)


def _features(frames):
    angle = np.linspace(-0.5, 0.5, frames) * np.pi / 2
    return np.stack([np.cos(angle), 0 * angle, np.sin(angle)], axis=1) * 0.8


def instances(count, length, constraint):
    rng = np.random.default_rng(0)
    return [
        Instance(
            f"S_{i:04d}",
            "/T",
            "/Scatter",
            i,
            np.tile(rng.uniform(-5, 5, 3), (length, 1)),
            np.zeros(length),
            1.0,
            constraint,
        )
        for i in range(count)
    ]


def test_plans_follow_the_constraint_better_than_a_loop():
    tpl, layer = sheet_layer()
    length = 200
    target = _features(160)[np.r_[np.arange(120, 20, -1), np.arange(20, 120)]]
    insts = instances(6, length, target)
    plans = plan_template(layer, tpl, insts, Settings(1.0, 0.1, 0, 24.0))
    error = np.mean(
        [np.linalg.norm(tpl.features[p[0].frames] - target, axis=1).mean() for p in plans]
    )
    loops = [
        np.linalg.norm(tpl.features[(np.arange(length) + o) % 160] - target, axis=1).mean()
        for o in range(0, 160, 10)
    ]
    assert error < np.mean(loops)


def test_plans_do_not_depend_on_the_units_features_are_authored_in():
    """Constraint cost is in units of the template's feature spread: features and
    constraints ten times larger (wind in other units) give the same walks. Features that
    never change cost in a unit of their size, far above their rounding."""
    tpl, layer = sheet_layer()
    target = _features(160)[np.r_[np.arange(120, 20, -1), np.arange(20, 120)]]
    settings = Settings(1.0, 0.5, 3, 24.0)
    plans = plan_template(layer, tpl, instances(4, 200, target), settings)
    scaled = type(tpl)(**{**tpl.__dict__, "features": tpl.features * 10})
    again = plan_template(layer, scaled, instances(4, 200, target * 10), settings)
    for first, second in zip(plans, again, strict=True):
        for a, b in zip(first, second, strict=True):
            np.testing.assert_array_equal(a.frames, b.frames)
    still = np.tile([0.3, 0.0, 0.0], (5, 1))
    assert constraint_unit(still, still[:2]) == pytest.approx(0.003)
    assert constraint_unit(still * 0, still[:2] * 0) == 1.0


def _held(rng, length, hold):
    """A constraint that holds one of the sheet's features for `hold` frames at a time."""
    return _features(160)[np.repeat(rng.integers(0, 160, length // hold), hold)]


def _rate(plans, fps, length):
    """Each group's transitions a minute, averaged over the instances."""
    minutes = length / fps / 60
    return [np.mean([p[g].jumps.size for p in plans]) / minutes for g in range(len(plans[0]))]


def test_transitions_are_rationed_to_the_rate_where_cheap_ones_would_follow_every_gust():
    """A constraint that jumps every few frames, with transitions nearly free: they get
    dearer until each group makes at most max_rate transitions a minute, and the edit of
    one instance re-solves with the costs the run planned with."""
    tpl, layer = sheet_layer()
    length, fps = 240, 24.0
    rng = np.random.default_rng(5)
    target = _held(rng, length, 6)
    insts = instances(4, length, target)
    free = Settings(1.0, 0.01, 0, fps, SynthesisParams(max_rate=1000.0))
    assert max(_rate(plan_template(layer, tpl, insts, free), fps, length)) > 50
    plans = plan_template(layer, tpl, insts, Settings(1.0, 0.01, 0, fps))
    assert max(_rate(plans, fps, length)) <= SynthesisParams().max_rate
    assert min(plan.transition_scale for p in plans for plan in p) > 1
    changed = np.zeros(length, bool)
    changed[100:140] = True
    kept = [[dataclasses.replace(plan, transition_scale=3.5) for plan in p] for p in plans]
    earlier = [Earlier(p, changed if n == 0 else ~changed & changed) for n, p in enumerate(kept)]
    edited = plan_template(layer, tpl, insts, Settings(1.0, 0.01, 0, fps), earlier)
    assert {plan.transition_scale for p in edited for plan in p} == {3.5}


def test_a_group_over_the_rate_plans_again_only_its_instances_over_the_aim():
    """Where a group's first plans run over max_rate (here: its transitions at 0.6 of the
    cost its single walks ask, 6 steps of 2^(1/8), a gust every few frames), only the
    instances over the aim (39 a minute) are planned again from scratch, with dearer
    transitions; those that list one of them as a neighbour may move in the global pass,
    the rest keep their walks; the group ends within the rate."""
    tpl, layer = sheet_layer()
    length, fps, params = 240, 24.0, SynthesisParams()
    settings = Settings(1.0, 0.01, 0, fps)
    insts = instances(8, length, _held(np.random.default_rng(5), length, 6))
    shared = tasks.planning(layer, tpl, insts, settings)
    everywhere = np.ones((len(insts), length), bool)
    task = tasks.group_task(
        shared, 0, [], [None] * len(insts), everywhere, everywhere, SynthesisParams().repeat_penalty
    )
    calls = []

    def recorded(task, transition_scale, active):
        calls.append((task, active, *synthesize.solve_group(task, transition_scale, active)))
        return calls[-1][2:]

    headroom = params.max_rate - params.rate_headroom
    step = rate.rate_step(task.costs, task.edges, settings, headroom) - 6
    plans, active = synthesize.plan_group(task, everywhere, recorded, step)
    assert active is everywhere  # no edit widened it
    aim = (params.max_rate - params.rate_headroom / 2) * length / fps / 60
    first = calls[0][2]  # the first plans
    over = np.array([plan.jumps.size > aim for plan in first])
    assert over.any() and not over.all()
    again, frames = calls[1][:2]
    assert [plan is None for plan in again.earlier] == over.tolist()  # planned from scratch
    near = over | over[shared.neighbours].any(axis=1)
    assert (frames.any(axis=1) == near).all() and (near & ~over).any()
    for plan, earlier, anew, moves in zip(plans, first, over, near, strict=True):
        if anew:
            assert plan.transition_scale > earlier.transition_scale
        elif not moves:
            np.testing.assert_array_equal(plan.frames, earlier.frames)
    assert rate.rate(plans, settings) <= params.max_rate


def test_a_try_at_a_rate_depends_on_its_inputs_alone():
    """Solving a group twice with the same costs plans the same walks: its random numbers
    are data drawn once, not streams each try would use up."""
    tpl, layer = sheet_layer()
    insts = instances(4, 120, _held(np.random.default_rng(3), 120, 12))
    shared = tasks.planning(layer, tpl, insts, Settings(1.0, 0.05, 0, 24.0))
    everywhere = np.ones((len(insts), 120), bool)
    task = tasks.group_task(
        shared, 0, [], [None] * len(insts), everywhere, everywhere, SynthesisParams().repeat_penalty
    )
    first, again = (synthesize.solve_group(task, 2.0, everywhere)[0] for _ in range(2))
    for a, b in zip(first, again, strict=True):
        np.testing.assert_array_equal(a.frames, b.frames)
        np.testing.assert_array_equal(a.jumps, b.jumps)


def test_keeping_to_the_rate_steps_dearer_by_secant_and_bisects_back_from_well_under():
    """Four walks over 10 s (max_rate 40: 26.7 transitions in all, the aim 26, well under
    25.3) making 40 transitions: the secant step from 0 lands at 10 (20, well under);
    halfway back, 5 runs over (28), and halfway again, 7 is within (25)."""
    count, length, fps = 4, 240, 24.0
    curve = {10: 20, 5: 28, 7: 25}
    tried = []

    def plans_making(total: int, transition_scale: float) -> list:
        split = np.array_split(np.arange(total), count)
        return [
            GroupPlan(np.zeros(length, int), part + 1, np.ones(part.size), transition_scale)
            for part in split
        ]

    def solve(transition_scale, active):
        step = int(round(8 * np.log2(transition_scale)))
        tried.append(step)
        return plans_making(curve[step], transition_scale), active

    active = np.ones((count, length), bool)
    settings = Settings(1.0, 0.01, 0, fps)
    plans, _ = rate.keep_to_rate(plans_making(40, 1.0), solve, 1.0, active, settings)
    assert tried == [10, 5, 7]
    assert sum(plan.jumps.size for plan in plans) == 25


@pytest.mark.parametrize("seed", [5, 6, 7, 8])
def test_a_few_instances_keep_to_the_rate_however_unevenly_it_falls(seed):
    """Four instances over 10 s: one transition more or less is 1.5 a minute, and the
    rate does not fall evenly with their cost. (Three re-plans left these over 40.)"""
    tpl, layer = sheet_layer()
    length, fps = 240, 24.0
    rng = np.random.default_rng(seed)
    calm = _held(rng, length, 24)
    plans = plan_template(layer, tpl, instances(4, length, calm), Settings(1.0, 0.01, 0, fps))
    assert max(_rate(plans, fps, length)) <= SynthesisParams().max_rate


def test_an_edit_that_runs_over_the_rate_re_solves_its_frames_with_dearer_transitions(
    monkeypatch,
):
    """Calm constraints planned within max_rate, then gusts every 4 frames over the second
    half: with the costs the run planned with, the edit makes more transitions than the
    rate allows, so its frames are solved again with dearer ones; the frames before the
    re-solve's reach stay as they were."""
    tpl, layer = sheet_layer()
    length, fps = 240, 24.0
    rng = np.random.default_rng(2)
    calm, gusty = _held(rng, length, 24), _held(rng, length, 4)
    settings, params = Settings(1.0, 0.01, 0, fps), SynthesisParams()
    insts = instances(4, length, calm)
    plans = plan_template(layer, tpl, insts, settings)
    start = length // 2
    edited = [dataclasses.replace(i, constraint=np.r_[calm[:start], gusty[start:]]) for i in insts]
    earlier = [Earlier(p, np.arange(length) >= start) for p in plans]
    again = plan_template(layer, tpl, edited, settings, earlier)
    assert max(_rate(plans, fps, length)) <= params.max_rate
    assert max(_rate(again, fps, length)) <= params.max_rate
    assert min(p[0].transition_scale for p in again) > max(p[0].transition_scale for p in plans)
    kept = start - int(params.margin_seconds * fps) * params.widening**params.widenings
    for new, old in zip(again, plans, strict=True):
        np.testing.assert_array_equal(new[0].frames[:kept], old[0].frames[:kept])
    with monkeypatch.context() as patch:
        patch.setattr(rate, "RATE_REPLANS", 0)  # the earlier costs only
        assert max(_rate(plan_template(layer, tpl, edited, settings, earlier), fps, length)) > 40


def test_plans_are_deterministic_and_independent_of_order():
    tpl, layer = sheet_layer()
    insts = instances(5, 120, np.tile([0.5, 0, 0], (120, 1)))
    settings = Settings(1.0, 0.1, 7, 24.0)
    planned = plan_template(layer, tpl, insts, settings)
    first = {inst.name: plans for inst, plans in zip(insts, planned, strict=True)}
    for order in ([0, 1, 2, 3, 4], [4, 3, 2, 1, 0], [2, 0, 4, 1, 3]):
        members = [insts[k] for k in order]
        again = plan_template(layer, tpl, members, settings)
        for inst, plans in zip(members, again, strict=True):
            assert len(plans) == len(first[inst.name]) == layer.group_count
            for a, b in zip(first[inst.name], plans, strict=True):
                np.testing.assert_array_equal(a.frames, b.frames)
                np.testing.assert_array_equal(a.jumps, b.jumps)
                np.testing.assert_array_equal(a.blends, b.blends)


def test_playback_is_continuous_and_reports_source_frames():
    tpl, layer = sheet_layer()
    insts = instances(3, 150, np.tile([0.5, 0, 0], (150, 1)))
    plans = plan_template(layer, tpl, insts, Settings(1.0, 0.1, 1, 24.0))
    prepared = rig(tpl, layer)
    np.testing.assert_allclose(prepared.weights.sum(axis=1), 1.0)
    source = tpl.points.astype(np.float64)
    largest = np.linalg.norm(source[2:] - 2 * source[1:-1] + source[:-2], axis=2).max()
    for inst, plan in zip(insts, plans, strict=True):
        motion = play(inst.name, tpl, layer, plan, prepared)
        assert motion.points.shape == (150, tpl.vertex_count, 3)
        assert motion.source_frames.shape == (150, layer.group_count)
        assert np.all(np.isin(motion.source_frames, tpl.times))
        p = motion.points.astype(np.float64)
        accel = np.linalg.norm(p[2:] - 2 * p[1:-1] + p[:-2], axis=2).max()
        assert accel < 3 * largest
        assert np.all(motion.extents[:, 0] <= p.min(axis=1) + 1e-6)
        assert np.all(motion.extents[:, 1] >= p.max(axis=1) - 1e-6)


def test_timelines_crossfade_from_a_jump_on():

    frames = np.r_[np.arange(10, 20), np.arange(50, 60)]
    plan = GroupPlan(frames, np.array([10]), np.array([5]))
    source, toward, weight = timelines(plan)
    np.testing.assert_array_equal(toward, frames)  # the edit decision list, blends included
    np.testing.assert_array_equal(source[10:15], [20, 21, 22, 23, 24])
    assert np.all(np.diff(weight[10:15]) > 0) and weight[9] == 1 and weight[15] == 1
    assert weight[12] == 0.5  # the middle of the blend shows both timelines equally


def test_edge_projection_brings_every_edge_into_its_clip_range():
    from motiongraph.core.mesh_edges import mesh_edges
    from motiongraph.synthesis.corrections import project_edges
    from motiongraph.synthesis.params import PlaybackParams
    from motiongraph.synthesis.rig import edge_colours

    tolerance = PlaybackParams().projection_tolerance

    tpl, layer = sheet_layer()
    shared = rig(tpl, layer)
    edges = mesh_edges(tpl)
    # Colour classes partition the edges, and no two edges of a class share a vertex.
    classes = list(shared.colours)
    assert sorted(np.concatenate(classes).tolist()) == list(range(len(edges)))
    for c in classes:
        ends = edges[c].ravel()
        assert np.unique(ends).size == ends.size
    assert edge_colours(edges, tpl.vertex_count)[0].size == classes[0].size
    # Poses shrunk by 15% (the pinned edge stays put) break every free edge's range;
    # projection puts them back in range and leaves pinned vertices where they are.
    mixed = tpl.points[10:40].copy()
    moving = shared.movable > 0
    mixed[:, moving] *= np.float32(0.85)
    out = project_edges(mixed, shared)
    length = np.linalg.norm(out[:, edges[:, 1]] - out[:, edges[:, 0]], axis=2)
    slack = shared.params.projection_slack
    low, high = shared.clip_shortest * (1 - slack), shared.clip_longest * (1 + slack)
    assert np.all(length >= low * (1 - 2 * tolerance))
    assert np.all(length <= high * (1 + 2 * tolerance))
    pinned = shared.movable == 0
    np.testing.assert_array_equal(out[:, pinned], mixed[:, pinned])
    before = np.linalg.norm(mixed[:, edges[:, 1]] - mixed[:, edges[:, 0]], axis=2)
    assert np.any((before < low) | (before > high))  # there was something to fix
    one = mixed[:1].copy()
    np.testing.assert_array_equal(project_edges(one, shared), out[:1])
    np.testing.assert_array_equal(one, mixed[:1])  # its input is left as it was


def test_the_loose_projection_stops_well_inside_a_crack():
    """Where the pop guard pulls edges back only to crack_slack past their range, it does
    so to within crack_tolerance. The tight projection's tolerance there would let an
    edge stop at up to 4.5% x 1.005 past its range, at the 5% a crack is; on these
    stretched poses it stops at 4.9%."""
    from motiongraph.core.mesh_edges import mesh_edges
    from motiongraph.core.metrics import CRACK_SLACK, crack_share
    from motiongraph.synthesis.corrections import project_edges
    from motiongraph.synthesis.params import PlaybackParams

    tpl, layer = sheet_layer()
    params, edges = PlaybackParams(), mesh_edges(tpl)
    assert params.crack_slack + 2 * params.crack_tolerance < CRACK_SLACK
    wide = dataclasses.replace(params, crack_tolerance=params.projection_tolerance)
    for factor in (0.8, 1.2):  # every free edge shrunk, then stretched, past a crack
        stopped = {}
        for name, chosen in (("default", params), ("wide", wide)):
            shared = rig(tpl, layer, chosen)
            strained = tpl.points[10:40].copy()
            strained[:, shared.movable > 0] *= np.float32(factor)
            assert crack_share(strained, tpl.points, edges) == 1.0
            out = project_edges(strained, shared, loose=True)
            assert crack_share(out, tpl.points, edges) == 0.0
            length = np.linalg.norm(out[:, edges[:, 1]] - out[:, edges[:, 0]], axis=2)
            stopped[name] = np.maximum(
                1 - length / shared.clip_shortest, length / shared.clip_longest - 1
            ).max()
        within = (1 + params.crack_slack) * (1 + 2 * params.crack_tolerance) - 1
        assert stopped["default"] <= within
        if factor > 1:
            assert stopped["wide"] > (1 + params.crack_slack) * (1 + 3 * params.crack_tolerance) - 1


@pytest.mark.parametrize("groups", [1, 2])
def test_cached_poses_play_the_same_points(groups, monkeypatch):
    """Projected mixed poses are kept and shared by every instance that plays the same mix,
    as many as the cap allows: playing from a full cache, a small one or none gives the
    points that projecting every mixed frame anew gives, to the bit."""
    from motiongraph.synthesis import corrections, playback
    from motiongraph.synthesis.params import PlaybackParams

    tpl, _ = sheet_layer()
    # One group mixes poses in its crossfades only; two mix them along their border too.
    layer = analyze(type(tpl)(**{**tpl.__dict__, "vertex_groups": groups}))
    assert layer.group_count == groups
    insts = instances(5, 150, np.tile([0.5, 0, 0], (150, 1)))
    plans = plan_template(layer, tpl, insts, Settings(1.0, 0.1, 1, 24.0))
    # The last loops from the clip's last frame to its first: that crossfade holds the
    # last frame (it blends from past the clip's end).
    loop = np.arange(150) + tpl.frame_count - 3
    plans[-1] = [
        GroupPlan((loop + g) % tpl.frame_count, np.array([3 - g]), np.array([3]))
        for g in range(groups)
    ]

    def play_all(shared):
        return [
            play(i.name, tpl, layer, p, shared).points for i, p in zip(insts, plans, strict=True)
        ]

    def anew(points, frames, lines, rig):  # the reference: every mixed frame projected anew
        points[frames] = corrections.project_edges(points[frames], rig)

    with monkeypatch.context() as patched:
        patched.setattr(playback, "_project_mixes", anew)
        reference = play_all(rig(tpl, layer))
    shared = rig(tpl, layer)
    size = shared.pose_bytes / 1e6
    small, none = (rig(tpl, layer, PlaybackParams(cached_poses_mb=mb)) for mb in (5.5 * size, 0))
    for cached in (shared, shared, small, none):  # shared: filling it, then from it
        for points, expected in zip(play_all(cached), reference, strict=True):
            np.testing.assert_array_equal(points, expected)
    assert len(shared.poses) > 5 and len(small.poses) == 5 and not none.poses
    assert not pickle.loads(pickle.dumps(shared)).poses  # a worker's rig comes without
    assert all(pose.base is None for pose in shared.poses.values())  # not views of a batch
    poisoned = rig(tpl, layer)  # the poses kept are what is played
    poisoned.poses.update((key, pose + 1) for key, pose in shared.poses.items())
    played = zip(play_all(poisoned), reference, strict=True)
    assert not any(np.array_equal(a, b) for a, b in played)


def two_group_plans(count: int, length: int = 300):
    """The sheet in two groups, and plans of `count` instances over `length` frames of a
    target that sweeps back and forth: mixed frames along the border and in crossfades."""
    tpl, _ = sheet_layer()
    layer = analyze(type(tpl)(**{**tpl.__dict__, "vertex_groups": 2}))
    target = _features(160)[(np.abs(np.arange(length) * 3 % 240 - 120) + 20).astype(int)]
    insts = instances(count, length, target)
    return tpl, layer, insts, plan_template(layer, tpl, insts, Settings(1.0, 0.05, 1, 24.0))


def test_settling_rounds_go_on_until_the_last_corrections_are_small(monkeypatch):
    """Where projection's last corrections still jump by more than correction_settled x
    the clip's largest acceleration (there, the pop guard would have to smooth them), the
    settling rounds go on around those frames until none does; without them, some do."""
    from motiongraph.synthesis import corrections
    from motiongraph.synthesis.params import PlaybackParams

    tpl, layer, insts, plans = two_group_plans(4)
    project = corrections.project_edges

    def last_corrections(params):  # per instance: each round's projection's largest move
        shared, moves = rig(tpl, layer, params), []

        def recorded(points, rig, loose=False):
            out = project(points, rig, loose)
            if not loose:
                moves[-1].append(float(np.abs(out - points).max(initial=0.0)))
            return out

        monkeypatch.setattr(corrections, "project_edges", recorded)
        for inst, plan in zip(insts, plans, strict=True):
            moves.append([])
            play(inst.name, tpl, layer, plan, shared)
        monkeypatch.setattr(corrections, "project_edges", project)
        return [np.array(m) / shared.largest_acceleration for m in moves]

    settled = 0.05
    without = last_corrections(PlaybackParams(settling_rounds=0, correction_settled=settled))
    within = last_corrections(PlaybackParams(settling_rounds=20, correction_settled=settled))
    rounds = PlaybackParams().correction_rounds
    assert all(len(m) == rounds for m in without)
    assert any(m[-1] > settled for m in without)
    assert any(len(m) > rounds for m in within)
    assert all(m[-1] <= settled for m in within)


@pytest.mark.parametrize("blocks", [0, 40])
def test_a_span_plays_what_the_whole_output_plays(blocks):
    """An edit replays only spans of an instance; with the pop guard and the settling
    rounds working hard (lower limits than the defaults, two groups), every span still
    equals the whole playback there, whether the output is played whole or in blocks
    (spans across their seams too)."""
    from motiongraph.synthesis.params import PlaybackParams

    tpl, layer, insts, plans = two_group_plans(2)
    length = plans[0][0].frames.size
    params = PlaybackParams(pop_guard=1.2, correction_settled=0.05, block_frames=blocks)
    shared = rig(tpl, layer, params)
    for inst, plan in zip(insts, plans, strict=True):
        whole = play(inst.name, tpl, layer, plan, shared).points
        for lo in range(0, length - 10, 11):
            for width in (1, 20):
                hi = min(length, lo + width)
                part = play(inst.name, tpl, layer, plan, shared, (lo, hi)).points
                np.testing.assert_array_equal(part, whole[lo:hi], err_msg=f"span {lo}-{hi}")


def test_in_blocks_a_frame_depends_on_its_blocks_source_frames_alone():
    """Two walks that part from output frame 200 on: played in blocks of 48 frames (8
    played past either end), every frame before the first block played over frame 200
    (from 184) is the same to the bit, and reach says so; played whole, the smoothing and
    the pop guard reach span_margin frames back."""
    from motiongraph.synthesis.params import PlaybackParams
    from motiongraph.synthesis.playback import reach

    tpl, layer = sheet_layer()
    length = 300
    target = _features(160)[(np.abs(np.arange(length) * 3 % 240 - 120) + 20).astype(int)]
    insts = instances(1, length, target)
    plans = plan_template(layer, tpl, insts, Settings(1.0, 0.05, 1, 24.0))[0]
    parted = [
        dataclasses.replace(p, frames=np.r_[p.frames[:200], p.frames[200:][::-1]]) for p in plans
    ]
    differs = np.zeros(length, bool)
    differs[200:] = True
    whole = PlaybackParams(block_frames=0)
    blocks = PlaybackParams(block_frames=48, block_overlap=8)
    for params, first in ((blocks, 184), (whole, None)):
        shared = rig(tpl, layer, params)
        a = play("S", tpl, layer, plans, shared).points
        b = play("S", tpl, layer, parted, shared).points
        changed = np.flatnonzero((a != b).any(axis=(1, 2)))[0]
        lo, hi = reach(differs, params)
        assert lo <= changed and hi == length
        if first is not None:
            assert lo == first and changed >= first
        else:
            assert lo == 200 - params.span_margin
    with pytest.raises(ValueError, match="'block_overlap' parameter must be >= 1"):
        PlaybackParams(block_frames=10, block_overlap=6)


def test_a_search_window_ends_past_the_holds_it_would_cut():
    # A walk is only seen to arrive through a transition where its hold ends: a window
    # ending inside an old hold could never rejoin the walk pinned there.
    frames = 40
    edges = make_edges(np.ones(frames, bool), np.array([20]), np.array([5]), [0.1], [5])
    old = np.r_[np.arange(10, 19), np.arange(3, 14)]  # jumps at 9, holds frames 9..13

    def rejoins(end):
        costs = np.full((1, end, frames), BLOCKED, np.float32)
        costs[0, np.arange(end), old[:end]] = 0
        starts = np.full((1, frames), BLOCKED)
        starts[0, old[0]] = 0
        return bool((best_walks(costs, edges, starts)[0][0] == old[:end]).all())

    assert not rejoins(12) and rejoins(14)
    jumps = [np.array([9])]
    assert search_end(jumps, [0], 12, int(edges.holds[0]), old.size) == 14
    assert search_end(jumps, [0], 16, int(edges.holds[0]), old.size) == 16  # none cut
    assert search_end(jumps, [0], 12, int(edges.holds[0]), 13) == 13  # the output's end


def test_a_walk_plays_on_for_the_least_hold_after_every_jump():
    rng = np.random.default_rng(7)
    frames, length = 12, 14
    edges = make_edges(
        np.ones(frames, dtype=bool),
        np.array([5, 7, 10, 11, 9]),
        np.array([1, 2, 5, 3, 4]),
        np.array([0.3, 0.1, 0.2, 0.4, 0.25]),
        np.array([1, 3, 5, 3, 3]),
        min_hold=4,
    )
    np.testing.assert_array_equal(edges.holds, [4, 4, 5, 4])
    np.testing.assert_array_equal(edges.blends, [1, 3, 5, 3])  # crossfades stay as short
    for jumps in searches_like_brute_force(edges, rng, length, frames):
        assert (np.diff(jumps) >= 4).all()


def test_frames_whose_every_way_on_is_cut_by_a_hold_are_not_playable():
    # Frames 0..9: 3 -> 0 loops 0..3; the only jump out of 4..9 lands on 7 and would hold
    # 7..9 and a frame past the clip, so it goes, and 4..9 lead nowhere but the end.
    edges = make_edges(
        np.ones(10, dtype=bool),
        np.array([3, 8]),
        np.array([0, 7]),
        np.array([0.1, 0.1]),
        np.array([1, 1]),
        min_hold=4,
    )
    np.testing.assert_array_equal(edges.playable, [1, 1, 1, 1, 0, 0, 0, 0, 0, 0])
    np.testing.assert_array_equal(edges.sources, [3])
    assert edges.natural[4] == BLOCKED


def test_a_group_pays_for_replaying_what_it_played_outside_the_window():
    length, frames = 40, 50
    walk = np.arange(length)[None] % frames
    penalty = plays_outside(walk, 30, 40, frames, margin=0)
    # Every frame played outside counts, for itself and the frames within 2 of it.
    assert penalty.shape == (1, 1, frames) and penalty[0, 0, 5] == 5 and penalty[0, 0, 31] == 1
    assert penalty[0, 0, 33] == 0 and penalty[0, 0, 40] == 0
    far = plays_outside(walk, 30, 40, frames, margin=10)  # 20..29 are too near to count
    assert far[0, 0, 17] == 5 and far[0, 0, 21] == 1 and far[0, 0, 22] == 0


def test_only_frames_that_keep_a_replay_in_step_cost():
    """A walk replaying 0..59 at output 60..119 pays, inside the window, for the frames in
    step with the first playing (at shifts 58..62, each within 2: 4 frames either side of
    the one 60 frames before) and for nothing else; a walk that comes back to
    the same frames in pieces shorter than the stretch pays nothing."""
    frames, stretch = 200, 48
    walk = np.r_[np.arange(60), np.arange(60), np.arange(100, 160)][None]
    penalty = aligned_plays(walk, 70, 80, frames, stretch)
    assert penalty.shape == (1, 10, frames)
    for k, u in enumerate(range(70, 80)):
        keeps = np.zeros(frames, bool)
        keeps[u - 64 : u - 55] = True
        assert (penalty[0, k, keeps] > 0).all() and not penalty[0, k, ~keeps].any()
    # The first playing is kept by the second as well: the earlier window pays too.
    assert aligned_plays(walk, 10, 20, frames, stretch).any()
    pieces = np.r_[np.arange(60), np.arange(30, 60), np.arange(0, 30), np.arange(100, 160)]
    assert not aligned_plays(pieces[None], 60, 120, frames, stretch).any()
    # whole_runs: the first playing is one run of 60 frames, so any frame of it (within 2)
    # keeps the walk in step with it at some shift: each costs, once.
    whole = aligned_plays(walk, 70, 80, frames, stretch, whole_runs=True)
    assert (whole[0, :, :62] == 1).all() and not whole[0, :, 62:].any()


def test_an_output_shorter_than_the_smoothing_reach_plays_its_blends():

    tpl, layer = sheet_layer()
    length = 12  # fewer frames than projection's corrections are smoothed over
    frames = np.r_[np.arange(10, 15), np.arange(40, 47)]
    plan = GroupPlan(frames, np.array([5]), np.array([5]))  # a jump, crossfaded over 5
    motion = play("S_0000", tpl, layer, [plan] * layer.group_count, rig(tpl, layer))
    assert motion.points.shape == (length, tpl.vertex_count, 3)
    assert np.isfinite(motion.points).all()
    assert not np.array_equal(motion.points[6], tpl.points[41])  # blended, not cut


def test_method_parameters_are_checked_and_used():
    from motiongraph.synthesis.params import PlaybackParams, SynthesisParams

    with pytest.raises(ValueError, match="'repeat_penalty' parameter must be >= 0. Got -1"):
        SynthesisParams(repeat_penalty=-1)
    with pytest.raises(TypeError, match="'pop_passes' parameter must be an int >= 0"):
        PlaybackParams(pop_passes=2.5)
    with pytest.raises(ValueError, match="'projection_relaxation' parameter must be >= 1 and < 2"):
        PlaybackParams(projection_relaxation=2.0)
    tpl, layer = sheet_layer()
    length = 200
    target = _features(160)[np.r_[np.arange(120, 20, -1), np.arange(20, 120)]]
    insts = instances(3, length, target)
    fps = 24.0

    def shortest_run(play_seconds: float) -> int:
        params = SynthesisParams(play_seconds=play_seconds)
        plans = plan_template(layer, tpl, insts, Settings(1.0, 0.0, 0, fps, params))
        gaps = [np.diff(p[0].jumps) for p in plans if p[0].jumps.size > 1]
        return min(int(g.min()) for g in gaps) if gaps else length

    # A walk plays on at least play_seconds after each jump (a quarter of the clip at most).
    assert shortest_run(2.0) >= min(round(2.0 * fps), 160 // 4)
    assert shortest_run(0.25) < min(round(2.0 * fps), 160 // 4)


def sample_template(sample_stage, name="bird", which=0):
    """A sample stage's analysis, one template, its placed instances and the settings."""
    from motiongraph.compose.analyze_stage import analyze_templates
    from motiongraph.compose.validate import output_length
    from motiongraph.scene import design_scene
    from motiongraph.usd.read import open_stage, read_stage

    stage = open_stage(str(sample_stage(name)))
    data = read_stage(stage)
    layers, _, _ = analyze_templates(stage, data, lambda message: None, None)
    insts, _ = design_scene(data, output_length(data), data.start_time_code)
    path, tpl = list(data.templates.items())[which]
    insts = [inst for inst in insts if inst.template == path]
    fps = data.time_codes_per_second
    settings = Settings(1.0, data.settings.transition_weight, data.settings.seed, fps)
    return layers[path], tpl, insts, settings


def bird(sample_stage):
    return sample_template(sample_stage)


def test_replays_a_border_keeps_are_repaired_within_the_rate(sample_stage, monkeypatch):
    """On the flag field's second flag, whose bands' borders hold them to each other, the
    first pass leaves groups that replay their own 2 s stretches; the repair re-solves
    those frames of every group, replays fewer vertex-frames, and no group runs over
    max_rate."""
    from motiongraph.core import metrics

    layer, tpl, insts, settings = sample_template(sample_stage, "flag_field", 1)
    fps = settings.time_codes_per_second
    stretch = int(SynthesisParams().repeat_seconds * fps)
    weights = metrics.group_weights(tpl.points, layer.labels, layer.group_count)

    def replayed(planned):
        return np.mean(
            [
                metrics.vertex_repeat_share(
                    np.stack([p.frames for p in plans], axis=1), weights, stretch
                )
                for plans in planned
            ]
        )

    repaired = plan_template(layer, tpl, insts, settings)
    assert max(_rate(repaired, fps, insts[0].constraint.shape[0])) <= 40.0
    with monkeypatch.context() as patch:
        patch.setattr(synthesize, "_repair_replays", lambda planning, earlier, plans, *_: plans)
        unrepaired = plan_template(layer, tpl, insts, settings)
    assert replayed(repaired) < replayed(unrepaired)
    assert replayed(unrepaired) > 0.01


def test_an_edit_of_a_repaired_plan_keeps_every_frame_before_its_reach(sample_stage):
    """The bird's plans (3 of 5 instances repaired), edited from frame 240 to ask for what
    its first frames asked for: re-solving, and repairing what the edit replays, leave every
    frame before the re-solve's widest reach as it was."""
    layer, tpl, insts, settings = bird(sample_stage)
    fps = settings.time_codes_per_second
    fresh = plan_template(layer, tpl, insts, settings)
    length, start = insts[0].constraint.shape[0], 240
    changed = np.arange(length) >= start
    # The second half asks for what the first did: walks that follow it replay.
    edited = [
        dataclasses.replace(
            i, constraint=np.r_[i.constraint[:start], i.constraint[: length - start]]
        )
        for i in insts
    ]
    earlier = [Earlier(plans, changed) for plans in fresh]
    plans = plan_template(layer, tpl, edited, settings, earlier)
    params = SynthesisParams()
    reach = int(params.margin_seconds * fps) * params.widening**params.widenings
    for new, old in zip(plans, fresh, strict=True):
        for a, b in zip(new, old, strict=True):
            np.testing.assert_array_equal(a.frames[: start - reach], b.frames[: start - reach])
    moved = [
        (a.frames != b.frames).any()
        for p, q in zip(plans, fresh, strict=True)
        for a, b in zip(p, q, strict=True)
    ]
    assert any(moved)


def test_an_edit_bounded_to_some_frames_changes_no_other(sample_stage):
    """However far its margin and widening would reach, an edit whose frames are bounded
    (as the replay repair bounds an edit's to the frames it planned anew) changes those
    frames alone, in every group."""
    layer, tpl, insts, settings = bird(sample_stage)
    fresh = plan_template(layer, tpl, insts, settings)
    length, start = insts[0].constraint.shape[0], 240
    edited = [
        dataclasses.replace(
            i, constraint=np.r_[i.constraint[:start], i.constraint[: length - start]]
        )
        for i in insts
    ]
    changed, within = np.arange(length) >= start, np.arange(length) >= start + 10
    earlier = [Earlier(plans, changed, within) for plans in fresh]
    plans = plan_template(layer, tpl, edited, settings, earlier)
    moved = False
    for new, old in zip(plans, fresh, strict=True):
        for a, b in zip(new, old, strict=True):
            np.testing.assert_array_equal(a.frames[~within], b.frames[~within])
            moved |= bool((a.frames != b.frames).any())
    assert moved


def test_repairs_are_taken_while_every_group_keeps_to_the_rate():
    from motiongraph.synthesis.synthesize import _within_rate

    def plans(*counts):
        return [
            GroupPlan(np.zeros(60, np.int64), np.arange(k), np.ones(k, np.int64)) for k in counts
        ]

    # 60 frames at 1 fps is a minute: 3 instances may make 3 x 40 = 120 transitions a group.
    before = [plans(40, 30), plans(40, 30), plans(38, 30)]
    after = [plans(43, 30), plans(41, 31), plans(38, 38)]
    taken = _within_rate(before, after, Settings(1.0, 0.1, 0, 1.0))
    # Fewest added first: instance 1 (+2: group 0 at 119), then 0 (+3: 122 > 120, refused),
    # then 2 (+8, all in group 1: 99).
    assert [p[0].jumps.size for p in taken] == [40, 41, 38]
    assert [p[1].jumps.size for p in taken] == [30, 31, 38]


def _figures(plans, tpl, layer, fps):
    """Coverage, transitions a minute and vertex-weighted self-repetition of the plans."""
    from motiongraph.core import metrics

    walks = [np.stack([p.frames for p in groups], axis=1) for groups in plans]
    weights = metrics.group_weights(tpl.points, layer.labels, layer.group_count)
    stretch = int(2.0 * fps)
    played = np.zeros(tpl.frame_count, bool)
    for walk in walks:
        played[walk.ravel()] = True
    return {
        "coverage": played.mean(),
        "rate": np.mean(_rate(plans, fps, walks[0].shape[0])),
        "repetition": np.mean([metrics.vertex_repeat_share(w, weights, stretch) for w in walks]),
        "still": max(metrics.longest_still(w) for w in walks),
    }


@pytest.mark.parametrize("offset", [0.0, 0.1])
def test_features_constant_up_to_rounding_plan_like_exactly_constant_ones(offset):
    """Blender writes a constant as 0.39999998..0.40000004: a feature that is constant
    but for float32 noise (1e-8 to 1e-6 of it) plans as the exactly constant one does,
    whether the constraint is that constant or off it, and neither freezes."""
    tpl, layer = sheet_layer()
    fps, length = 24.0, 240
    constant = np.tile(np.float32([0.4, 0.19, 0.0]), (tpl.frame_count, 1))
    rng = np.random.default_rng(2)
    noise = rng.uniform(-1, 1, constant.shape) * 10.0 ** rng.uniform(-8, -6, constant.shape)
    noisy = (constant * (1 + noise)).astype(np.float32)
    target = np.tile(constant[0] + np.float32([offset, 0, 0]), (length, 1))
    settings = Settings(1.0, 0.5, 3, fps)
    figures = []
    for features in (constant, noisy):
        tpl_f = type(tpl)(**{**tpl.__dict__, "features": features})
        figures.append(
            _figures(
                plan_template(layer, tpl_f, instances(6, length, target), settings),
                tpl_f,
                layer,
                fps,
            )
        )
    exact, rounded = figures
    assert exact["still"] == rounded["still"] == 1
    assert exact["coverage"] >= 0.3 and abs(exact["coverage"] - rounded["coverage"]) <= 0.05
    assert abs(exact["repetition"] - rounded["repetition"]) <= 0.03
    assert abs(exact["rate"] - rounded["rate"]) <= 0.1 * exact["rate"] + 1
    assert exact["rate"] <= 40.0


@pytest.mark.parametrize("scale", [1e-3, 1e3])
def test_features_far_from_the_constraints_scale_still_move_and_vary(scale):
    """Features a thousandth or a thousand times the constraint's size (authored in other
    units): every walk moves, covers the clip and keeps to the rate."""
    tpl, layer = sheet_layer()
    fps, length = 24.0, 240
    tpl = type(tpl)(**{**tpl.__dict__, "features": _features(160) * scale})
    target = _features(160)[np.r_[np.arange(120, 0, -1), np.arange(0, 120)]]
    plans = plan_template(layer, tpl, instances(6, length, target), Settings(1.0, 0.5, 3, fps))
    figures = _figures(plans, tpl, layer, fps)
    assert figures["still"] == 1 and figures["coverage"] >= 0.3
    assert figures["rate"] <= 40.0 and figures["repetition"] <= 0.1


def test_a_plan_that_would_freeze_a_moving_group_stops_with_one_line():
    from motiongraph.core.errors import PlanError
    from motiongraph.synthesis.plans import check_plans

    tpl, layer = sheet_layer()
    insts = instances(2, 50, np.tile(_features(160)[0], (50, 1)))
    moving = [GroupPlan(np.arange(50) + 3, np.zeros(0, int), np.zeros(0, int))] * len(layer.groups)
    check_plans(layer, tpl, insts, [moving, moving])  # plays on: fine
    frozen = np.r_[np.arange(10), np.full(40, 9)]
    held = [dataclasses.replace(moving[0], frames=frozen)] + moving[1:]
    with pytest.raises(PlanError, match=r"^/T: vertex group 0 of S_0001 holds template frame 9 "):
        check_plans(layer, tpl, insts, [moving, held])
    lost = np.arange(50) + 200  # past the clip
    with pytest.raises(PlanError, match="plays a frame its graph does not keep"):
        check_plans(
            layer, tpl, insts, [[dataclasses.replace(moving[0], frames=lost)] + moving[1:]] * 2
        )


def test_a_clip_too_short_for_the_rate_still_moves():
    """30 frames played for 100 with blends held 15-17 frames: no walk keeps to 40
    transitions a minute (each runs out of clip within 27 frames), so transitions get as
    dear as they may, and no dearer: a jump that cost more than BLOCKED would leave no
    walk at all, and the search's trace would hold frame 0 throughout."""
    from motiongraph.core import metrics
    from motiongraph.synthesis.rate import MAX_TRANSITION_SCALE

    tpl, layer = sheet_layer(frames=30)
    insts = instances(4, 100, np.tile(_features(30)[5], (100, 1)))
    plans = plan_template(layer, tpl, insts, Settings(1.0, 0.5, 0, 24.0))
    for groups in plans:
        assert metrics.longest_still(np.stack([p.frames for p in groups], axis=1)) == 1
        assert all(p.transition_scale <= MAX_TRANSITION_SCALE for p in groups)


def test_the_rate_sample_is_evenly_spaced_and_its_own_neighbours():
    """Under SAMPLED_FROM instances every solve is of them all; from there, SOLVED_SAMPLE
    of them, evenly spaced in name order, each with neighbours among the sample alone."""
    calm = np.zeros((100, 3))
    assert rate.rate_sample(instances(rate.SAMPLED_FROM - 1, 100, calm), 4) is None
    sample = rate.rate_sample(instances(30, 100, calm), 4)
    assert sample is not None
    np.testing.assert_array_equal(sample.rows, np.linspace(0, 29, 8).round().astype(int))
    assert sample.neighbours.shape == (8, 4)
    assert sample.neighbours.max() < 8
    assert all(n not in row for n, row in enumerate(sample.neighbours))


def test_the_sample_sets_the_step_from_its_full_solves():
    """rate_step's single walks said step 0, but the sample's solves make 60 transitions
    there (max_rate allows 53.3 over 10 s): the step is the least at which they keep to it."""
    count, length, fps = 8, 240, 24.0

    def curve(step):
        return round(60 * 2.0 ** (-step / 8))

    def solve(transition_scale, active):
        step = int(round(8 * np.log2(transition_scale)))
        split = np.array_split(np.arange(curve(step)), count)
        plans = [
            GroupPlan(np.zeros(length, int), part + 1, np.ones(part.size), transition_scale)
            for part in split
        ]
        return plans, active

    settings = Settings(1.0, 0.01, 0, fps)
    step = rate.sample_step(solve, 0, np.ones((count, length), bool), settings)
    cap = SynthesisParams().max_rate * count * length / fps / 60
    assert curve(step) <= cap < curve(step - 1)


def test_a_template_of_many_instances_keeps_to_the_rate_from_its_samples_step():
    """With a sample (SAMPLED_FROM instances), every instance keeps to the rate."""
    tpl, layer = sheet_layer()
    length, fps = 240, 24.0
    calm = _held(np.random.default_rng(3), length, 24)
    many = instances(rate.SAMPLED_FROM, length, calm)
    plans = plan_template(layer, tpl, many, Settings(1.0, 0.01, 0, fps))
    assert max(_rate(plans, fps, length)) <= SynthesisParams().max_rate


def test_the_replays_planning_leaves_are_repaired_at_the_repair_penalty(sample_stage):
    """Planned cheaply (repeat_penalty), the flag field's second flag leaves replays that the
    repair then breaks: at a dearer repair_penalty it replays fewer vertex-frames than with
    the repair at the planning's own charge."""
    from motiongraph.core import metrics

    layer, tpl, insts, settings = sample_template(sample_stage, "flag_field", 1)
    stretch = int(SynthesisParams().repeat_seconds * settings.time_codes_per_second)
    weights = metrics.group_weights(tpl.points, layer.labels, layer.group_count)

    def replayed(repair_penalty):
        params = SynthesisParams(repeat_penalty=0.15, repair_penalty=repair_penalty)
        planned = plan_template(layer, tpl, insts, dataclasses.replace(settings, params=params))
        return np.mean(
            [
                metrics.vertex_repeat_share(
                    np.stack([p.frames for p in plans], axis=1), weights, stretch
                )
                for plans in planned
            ]
        )

    assert replayed(0.4) < replayed(0.15)
