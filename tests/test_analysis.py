"""Motion analysis on synthetic templates with known structure."""

import numpy as np
import pytest
from scipy.sparse import csgraph
from stages import grid_faces, template, wave_points

from motiongraph.analysis import analyze
from motiongraph.analysis.segment import make_coherent
from motiongraph.analysis.transitions import blend_lengths, cost_matrix, find_candidates
from motiongraph.analysis.velocity import windowed_speed_matrix
from motiongraph.core.mesh_edges import vertex_adjacency


def two_part_sheet(frames=160):
    """A 12 x 6 sheet whose left half sways slowly and whose right half flutters fast,
    each half in one phase, with amplitudes that vary across it."""
    nu, nv = 12, 6
    u, v = np.meshgrid(np.arange(nu, dtype=float), np.arange(nv, dtype=float), indexing="ij")
    u, v = u.ravel(), v.ravel()
    t = np.arange(frames)[:, None]
    left = u < nu / 2
    z = np.where(
        left, 0.4 * (1 + 0.05 * v) * np.sin(0.21 * t), 0.15 * (1 + 0.05 * u) * np.sin(0.83 * t)
    )
    points = np.stack([np.broadcast_to(u, z.shape), np.broadcast_to(v, z.shape), z], axis=2)
    return points, grid_faces(nu, nv), left


def test_windowed_speed_matrix_matches_its_definition():
    points = np.random.default_rng(1).normal(size=(12, 5, 3))
    n = 2
    expected = np.zeros((5, 12 - 2 * n))
    for s in range(5):
        for column, t in enumerate(range(n, 12 - n)):
            expected[s, column] = sum(
                np.sum((points[t + k + 1, s] - points[t + k, s]) ** 2) for k in range(-n, n)
            )
    np.testing.assert_allclose(windowed_speed_matrix(points, n), expected)


def test_cost_matrix_matches_pairwise_definition():
    points = np.random.default_rng(2).normal(size=(14, 4, 3))
    n = 1
    cost, natural = cost_matrix(points, n)
    flat = points.reshape(14, -1)
    vel = np.diff(flat, axis=0)
    size = 14 - 2 * n
    position = np.zeros((size, size))
    velocity = np.zeros((size, size))
    for a in range(size):
        for b in range(size):
            p, q = a + n, b + n
            position[a, b] = sum(np.sum((flat[p + k] - flat[q + k]) ** 2) for k in range(-n, n + 1))
            velocity[a, b] = sum(np.sum((vel[p + k] - vel[q + k]) ** 2) for k in range(-n, n))
    expected = position / np.median(np.diagonal(position, 1)) + velocity / np.median(
        np.diagonal(velocity, 1)
    )
    np.testing.assert_allclose(cost, expected, rtol=1e-6, atol=1e-9)
    assert natural == pytest.approx(np.median(np.diagonal(expected, 1)))


def test_periodic_clip_jumps_by_whole_periods():
    period = 20
    t = np.arange(100)
    points = (
        np.stack([np.sin(2 * np.pi * t / period), np.cos(2 * np.pi * t / period), 0 * t], axis=1)[
            :, None, :
        ]
        * np.array([1.0, 2.0, 3.0])[None, :, None]
    )
    candidates = find_candidates(points, window=1, min_jump=3)
    cheap = candidates.costs < 1e-6 * candidates.natural_cost + 1e-12
    assert cheap.any()
    jumps = candidates.targets[cheap] - (candidates.sources[cheap] + 1)
    assert np.all(jumps % period == 0) and np.all(jumps != 0)


def test_segmentation_separates_parts_that_move_differently():
    points, (counts, indices), left = two_part_sheet()
    layer = analyze(template(points, counts, indices))
    assert layer.group_count == 2
    labels = layer.labels
    agreement = max(np.mean(labels == left), np.mean(labels != left))
    assert agreement > 0.9


def test_groups_are_spatially_coherent():
    points, (counts, indices), _ = two_part_sheet()
    layer = analyze(template(points, counts, indices, vertex_groups=4))
    adjacency = vertex_adjacency(points.shape[1], counts, indices, points[0])
    for group in range(layer.group_count):
        members = np.flatnonzero(layer.labels == group)
        sub = adjacency[members][:, members]
        parts, _ = csgraph.connected_components(sub, directed=False)
        assert parts == 1, f"group {group} is in {parts} pieces"


def test_make_coherent_folds_small_islands():
    counts, indices = grid_faces(10, 10)
    adjacency = vertex_adjacency(100, counts, indices, np.zeros((100, 3)))
    labels = (np.arange(100) >= 50).astype(int)
    noisy = labels.copy()
    noisy[[12, 13, 77]] = 1 - noisy[[12, 13, 77]]
    np.testing.assert_array_equal(make_coherent(noisy, adjacency, np.zeros((100, 3))), labels)


def test_user_chosen_group_and_component_counts_are_used():
    counts, indices = grid_faces(20, 10)
    points = wave_points(20, 10, frames=120)
    layer = analyze(template(points, counts, indices, vertex_groups=3, components=3))
    assert layer.components == 3
    assert layer.group_count == 3


def test_pruned_graphs_never_dead_end():
    counts, indices = grid_faces(8, 5)
    layer = analyze(template(wave_points(frames=120), counts, indices))
    for group in layer.groups:
        assert group.kept_share >= 0.5
        successors = group.successors()
        kept = np.flatnonzero(group.kept)
        out_degree = np.asarray(successors[kept].sum(axis=1)).ravel()
        assert np.all(out_degree >= 1)
        assert np.all(group.kept[group.sources]) and np.all(group.kept[group.targets])
        parts, _ = csgraph.connected_components(
            successors[kept][:, kept], directed=True, connection="strong"
        )
        assert parts == 1
        assert np.all(np.abs(group.targets - group.sources - 1) >= 3)


def test_analysis_is_deterministic():
    counts, indices = grid_faces(8, 5)
    tpl = template(wave_points(frames=90, seed=3), counts, indices)
    first, second = analyze(tpl), analyze(tpl)
    np.testing.assert_array_equal(first.labels, second.labels)
    for a, b in zip(first.groups, second.groups, strict=True):
        np.testing.assert_array_equal(a.sources, b.sources)
        np.testing.assert_array_equal(a.targets, b.targets)
        np.testing.assert_array_equal(a.blends, b.blends)


def test_blends_are_short_for_exact_matches_and_longer_for_rough_ones():
    period = 24
    t = np.arange(120)[:, None]
    base = np.sin(2 * np.pi * t / period) * np.ones((1, 3))
    points = np.stack([base, 0 * base, 0 * base], axis=2)
    rough = points.copy()
    rough[60:] += 0.3 * np.sin(2 * np.pi * t[60:] / 7)[:, :, None]
    exact, _ = blend_lengths(points, np.array([30]), np.array([31 + period]))
    loose, _ = blend_lengths(rough, np.array([30]), np.array([31 + 2 * period]))
    assert exact[0] == 1
    assert loose[0] > exact[0] and loose[0] % 2 == 1


def test_a_still_group_gets_a_loop():
    points = np.zeros((30, 40, 3))
    points[:, :, 0] = np.arange(40)  # a row of points: the first half still, the rest moving
    points[:, 20:, 2] = np.sin(np.arange(30) * 0.5)[:, None]
    layer = analyze(template(points, vertex_groups=2, components=2))
    still = [g for g in layer.groups if g.static]
    assert still and still[0].kept.all()


def test_point_clouds_without_faces_are_analysed():
    points, _, left = two_part_sheet()
    layer = analyze(template(points))
    assert layer.group_count >= 1 and layer.labels.shape == left.shape


def test_reaching_candidates_jump_from_every_few_frames_into_every_stretch_of_the_clip():
    from motiongraph.analysis import AnalysisParams
    from motiongraph.analysis.transitions import reaching_candidates

    rows, span = AnalysisParams().reach_rows, AnalysisParams().reach_span

    t = np.arange(120)[:, None]
    points = np.stack([np.sin(t / 7.0), np.cos(t / 11.0), 0 * t], axis=2) * np.ones((1, 4, 1))
    found = reaching_candidates(points, window=1, min_jump=6)
    assert (np.abs(found.targets - found.sources - 1) >= 6).all()
    # D index a is frame a + 1 (the window), replaced: the jump leaves a + 1 - 1 = a.
    block, stretch = found.sources // rows, (found.targets - 1) // span
    assert np.unique(block * 1000 + stretch).size == found.sources.size  # one per tile
    stretches = -(-(120 - 2) // span)
    for source in (10, 60, 110):
        mine = stretch[block == source // rows]
        assert np.unique(mine).size >= stretches - 2  # (one or two are too near)
    # Each is the cheapest of its tile.
    cost, _ = cost_matrix(points, 1)
    b = found.targets - 1
    for a, target, value in zip(found.sources[:20], b[:20], found.costs[:20], strict=True):
        lo, hi = (a // rows) * rows, (target // span) * span
        tile = cost[lo : lo + rows, hi : hi + span].copy()
        near = np.abs(
            np.arange(hi, hi + tile.shape[1])[None] - np.arange(lo, lo + tile.shape[0])[:, None]
        )
        tile[near < 6] = np.inf
        assert value == tile.min()


def test_analysis_parameters_are_checked_used_and_keyed():
    from motiongraph.analysis import AnalysisParams, data_hash

    with pytest.raises(ValueError, match="'min_kept_share' parameter must be >= 0"):
        AnalysisParams(min_kept_share=-0.1)
    points, (counts, indices), _ = two_part_sheet()
    sheet = template(points, counts, indices)
    assert analyze(sheet).group_count == 2
    alone = analyze(sheet, params=AnalysisParams(max_groups=1))
    assert alone.group_count == 1  # no k in [2, 1] to choose from
    assert alone.data_hash != analyze(sheet).data_hash  # a cached layer is not reused
    assert data_hash(sheet, AnalysisParams()) == data_hash(sheet)
