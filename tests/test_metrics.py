"""The quality measures on small arrays with known answers."""

import numpy as np
import pytest

from motiongraph.core import metrics


def test_long_runs_keeps_only_runs_of_the_stretch():
    mask = np.array([1, 1, 0, 1, 1, 1, 0, 1, 1, 1, 1], dtype=bool)
    np.testing.assert_array_equal(metrics.long_runs(mask, 3), [0, 0, 0, 1, 1, 1, 0, 1, 1, 1, 1])
    rows = np.stack([mask, ~mask])
    np.testing.assert_array_equal(metrics.long_runs(rows, 3)[1], np.zeros(11, dtype=bool))


def test_overlap_counts_long_shared_stretches_only():
    a = np.arange(100)
    b = a.copy()
    b[:50] += 10  # differs for the first half, the same for the second
    assert metrics.overlap_share(a, b, stretch=12) == 0.5
    c = a + np.where(np.arange(100) % 10 < 5, 0, 10)  # shares runs of 5 frames only
    assert metrics.overlap_share(a, c, stretch=12) == 0.0


def test_repeats_of_an_earlier_stretch_are_found():
    frames = np.r_[np.arange(0, 30), np.arange(100, 110), np.arange(0, 30)]
    mask = metrics.repeated_mask(frames, stretch=20)
    assert not mask[:40].any() and mask[40:].all()


def test_a_short_cycle_played_again_at_once_counts_though_the_playings_overlap():
    # 269..298 -> 60..70 -> 269..298 -> 60..70 -> 269..298: a 41-frame loop, played twice
    cycle = np.r_[np.arange(269, 299), np.arange(60, 71)]
    frames = np.r_[np.arange(100), cycle, cycle, np.arange(269, 299), np.arange(71, 200)]
    mask = metrics.repeated_mask(frames, stretch=48)
    # The stretch from the second playing on (frame 141) replays the one from frame 100:
    # its 48 frames overlap the first playing's, and 71 frames in all are seen twice.
    np.testing.assert_array_equal(np.flatnonzero(mask), np.arange(141, 212))


def test_a_loop_repeats_everything_after_its_first_playing():
    assert metrics.repeat_share(np.arange(480) % 100, stretch=48) == 380 / 480
    held = np.full(100, 7)  # a frozen frame replays itself
    assert metrics.repeat_share(held, stretch=48) == 97 / 100  # from 3 frames on


def test_a_replay_a_frame_or_two_off_still_counts():
    cycle = np.r_[np.arange(269, 299), np.arange(60, 71)]
    frames = np.r_[np.arange(100), cycle, cycle + 2, np.arange(200, 260)]
    mask = metrics.repeated_mask(frames, stretch=30)
    np.testing.assert_array_equal(np.flatnonzero(mask), np.arange(141, 182))
    assert not metrics.repeated_mask(np.r_[np.arange(100), cycle, cycle + 3], stretch=30).any()


def test_a_walk_with_no_repeats_has_none():
    assert metrics.repeat_share(np.arange(70), stretch=20) == 0.0
    # Frames seen twice, but never 20 in a row in the same order (even 2 frames off).
    frames = np.r_[np.arange(0, 60), np.arange(45, 100), np.arange(22, 41), np.arange(200, 230)]
    assert metrics.repeat_share(frames, stretch=20) == 0.0
    # Groups that replay at different times are no repeat of the whole instance.
    loop = np.arange(480) % 100
    assert metrics.repeat_share(np.stack([loop, np.arange(480)], axis=1), stretch=48) == 0.0


def test_pops_and_cracks_against_the_clip():
    t = np.linspace(0, 2 * np.pi, 50)
    clip = np.stack([np.cos(t), np.sin(t), 0 * t], axis=1)[:, None, :] * [[1], [2]]
    out = clip.copy()
    assert metrics.pop_share(out, clip) == 0.0
    out[25, :, 2] += 5.0  # a jump at one frame: three frames accelerate
    assert metrics.pop_share(out, clip) == 3 / 48
    edges = np.array([[0, 1]])
    assert metrics.crack_share(clip, clip, edges) == 0.0
    stretched = clip.copy()
    stretched[10, 1] *= 3
    assert metrics.crack_share(stretched, clip, edges) == 1 / 50


def test_edge_strain_is_how_far_an_edge_is_past_its_range_in_the_clip():
    # One edge, its length 1 to 2 over the clip (the second vertex moves out and back).
    clip = np.zeros((21, 2, 3))
    clip[:, 1, 0] = 1 + np.abs(np.linspace(-1, 1, 21))
    edges = np.array([[0, 1]])
    out = clip[:4].copy()
    out[1, 1, 0] = 2.2  # 10% longer than its longest
    out[2, 1, 0] = 0.8  # 20% shorter than its shortest
    np.testing.assert_allclose(metrics.edge_strain(out, clip, edges), [0, 0.1, 0.2, 0])
    assert metrics.edge_strain(out, clip, np.zeros((0, 2), np.int64)).tolist() == [0] * 4


def test_constraint_errors_of_loop_and_best():
    features = np.stack([np.linspace(0, 1, 10), np.zeros(10), np.zeros(10)], axis=1)
    constraint = np.tile([0.5, 0, 0], (20, 1))
    # the nearest features to 0.5 are 4/9 and 5/9; a loop from 0 plays every k/9 twice
    assert metrics.best_error(features, constraint) == pytest.approx(1 / 18)
    assert metrics.constraint_error(features, np.full(20, 0), constraint) == 0.5
    assert metrics.loop_error(features, constraint, np.array([0])) == pytest.approx(5 / 18)


def _replayed_by_brute_force(column, stretch, near=2):
    """(L,) frames inside a stretch-long window equal (within near) to one played some
    shift > near frames before: the definition, frame by frame."""
    length = column.size
    out = np.zeros(length, bool)
    for shift in range(near + 1, length):
        for start in range(shift, length - stretch + 1):
            window = np.arange(start, start + stretch)
            if (np.abs(column[window] - column[window - shift]) <= near).all():
                out[window] = True
    return out


def test_a_small_group_playing_something_else_does_not_hide_the_rest_replaying():
    """A corner of 23 vertices walks on fresh frames while the other 402 loop: the whole
    instance never replays, yet 402/425 of the mesh replays what a loop replays."""
    length, stretch = 200, 48
    loop = np.arange(length) % 60  # replays from frame 60 on
    fresh = np.arange(length) + 300
    frames = np.stack([loop, fresh], axis=1)
    labels = np.r_[np.zeros(402, int), np.ones(23, int)]
    points = np.zeros((5, 425, 3))
    points[:, :, 0] = np.arange(5)[:, None]  # every vertex moves
    weights = metrics.group_weights(points, labels, 2)
    np.testing.assert_allclose(weights, [402 / 425, 23 / 425])
    assert metrics.repeat_share(frames, stretch) == 0.0  # whole-instance replays
    share = metrics.vertex_repeat_share(frames, weights, stretch)
    expected = (402 / 425) * _replayed_by_brute_force(loop, stretch).mean()
    assert share == pytest.approx(expected) and share > 0.6
    replays = metrics.group_repeated(frames, stretch)
    np.testing.assert_array_equal(replays[:, 0], np.arange(length) >= 60)
    assert not replays[:, 1].any()


def test_vertices_that_do_not_move_weigh_nothing():
    points = np.zeros((4, 6, 3))
    points[:, :4, 2] = np.arange(4)[:, None]  # vertices 0..3 move, 4..5 are pinned...
    points[:, 4, 2] = np.float32(0.4) + np.array([0, 3e-8, -3e-8, 0])  # ...up to rounding
    labels = np.array([0, 0, 0, 1, 2, 2])
    np.testing.assert_allclose(metrics.group_weights(points, labels, 3), [0.75, 0.25, 0.0])
    assert not metrics.group_weights(np.zeros((4, 6, 3)), labels, 3).any()


@pytest.mark.parametrize("seed", range(3))
def test_group_replays_match_the_definition_frame_by_frame(seed):
    rng = np.random.default_rng(seed)
    pieces = [
        np.arange(a, a + n)
        for a, n in zip(rng.integers(0, 40, 12), rng.integers(5, 30, 12), strict=True)
    ]
    column = np.concatenate(pieces)[:150]
    np.testing.assert_array_equal(
        metrics.group_repeated(column, 20)[:, 0], _replayed_by_brute_force(column, 20)
    )


def test_longest_still_counts_one_frame_played_in_a_row():
    assert metrics.longest_still(np.arange(10)) == 1
    assert metrics.longest_still(np.stack([np.arange(10), np.r_[0, 1, 1, 1, 2:8]], 1)) == 3
    assert metrics.longest_still(np.zeros(480, int)) == 480


def test_a_gap_of_rounding_is_no_gap():
    assert metrics.gap_closed(0.5, 0.2, 0.35) == pytest.approx(0.5)
    assert metrics.gap_closed(0.0420001, 0.042, 0.042) is None
    assert metrics.gap_closed(0.2, 0.3, 0.25) is None
