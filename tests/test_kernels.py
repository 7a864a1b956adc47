"""The compiled kernels give, to the bit, what their plain definitions give, on their share
of the cores."""

import os
import subprocess
import sys

import numpy as np
import pytest
from numba import get_num_threads, set_num_threads
from scipy import ndimage

from motiongraph.compose.executor import task_threads, workers
from motiongraph.core.kernels import (
    RELAXED_UNTIL,
    frame_mismatches,
    mix_into,
    project_frames,
    smooth_rows,
)

KERNEL = np.array([1, 4, 6, 4, 1], dtype=np.float32) / 16


@pytest.mark.parametrize("length", [1, 2, 3, 4, 5, 6, 40])
def test_smoothing_equals_scipy_convolution(length):
    rng = np.random.default_rng(length)
    scale = 10.0 ** rng.uniform(-6, 3, (length, 30))
    values = (rng.standard_normal((length, 30)) * scale).astype(np.float32)
    expected = values
    for _ in range(5):
        expected = ndimage.convolve1d(expected, KERNEL, axis=0, mode="constant")
    assert smooth_rows(values, 5).tobytes() == expected.tobytes()
    assert smooth_rows(values, 0).tobytes() == values.tobytes()


def test_frame_mismatches_equal_the_largest_distances_over_the_vertices():
    rng = np.random.default_rng(4)
    points = (rng.standard_normal((12, 7, 3)) * 10.0 ** rng.uniform(-3, 2, (12, 7, 1))).astype(
        np.float32
    )
    steps = np.diff(points, axis=0)
    far, fast = frame_mismatches(points, steps)
    assert far.shape == fast.shape == (11, 11)
    for table, values in ((far, points[:-1]), (fast, steps)):
        # The same float32 sums of squares, the largest over the vertices, then the root.
        d = values[None] - values[:, None]
        squares = d[..., 0] * d[..., 0] + d[..., 1] * d[..., 1] + d[..., 2] * d[..., 2]
        expected = np.sqrt(squares.max(axis=2).astype(np.float64))
        assert table.tobytes() == expected.tobytes()


def test_mix_equals_the_blend_formula():
    rng = np.random.default_rng(3)
    values = rng.standard_normal((12, 9, 3)).astype(np.float32)
    support = np.array([0, 2, 3, 8])
    weights = rng.uniform(0.1, 1, support.size).astype(np.float32)
    toward, source = rng.integers(0, 12, 50), rng.integers(0, 12, 50)
    w = np.where(rng.random(50) < 0.5, 1.0, rng.random(50))
    out = rng.standard_normal((50, 9, 3)).astype(np.float32)
    expected = out.copy()
    fade = np.where(w < 1, 1 - w, 0).astype(np.float32)
    mix_into(out, values, support, weights, source, toward, fade)
    ew = weights[None, :, None]
    played = ew * values[toward][:, support]
    blend = w < 1
    played[blend] += fade[blend, None, None] * (
        ew * (values[source[blend]][:, support] - values[toward[blend]][:, support])
    )
    expected[:, support] += played
    assert out.tobytes() == expected.tobytes()


def reference_projection(
    frame, starts, stops, shortest, longest, share, movable, passes, tol, relaxation
):
    """Over-relaxed Gauss-Seidel projection of one frame in float32 scalars, every edge
    every pass: relaxed passes until within RELAXED_UNTIL tolerances, then plain ones."""
    over = np.float32(relaxation)
    for _ in range(passes):
        worst = 0.0
        for e in range(starts.size):
            i, j = starts[e], stops[e]
            d = frame[j] - frame[i]
            length = np.sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2])
            clipped = min(max(length, shortest[e]), longest[e])
            excess = (length - clipped) / max(length, np.float32(1e-12))
            worst = max(worst, abs(excess))
            fix = excess * share[e] * over
            frame[i] += fix * movable[i] * d
            frame[j] -= fix * movable[j] * d
        if worst <= tol and over == 1:
            break
        if worst <= RELAXED_UNTIL * tol:
            over = np.float32(1)


@pytest.mark.parametrize("relaxation", [1.0, 1.5])
def test_projection_equals_its_plain_definition(relaxation):
    """The kernel skips edges well inside their range; that must change nothing. Relaxed
    or not, it ends a frame only with every edge within tolerance of its range."""
    rng = np.random.default_rng(5)
    vertices, edges = 12, 30
    pairs = np.array([rng.choice(vertices, 2, replace=False) for _ in range(edges)])
    base = rng.standard_normal((vertices, 3)).astype(np.float32)
    rest = np.linalg.norm(base[pairs[:, 1]] - base[pairs[:, 0]], axis=1).astype(np.float32)
    shortest, longest = rest * np.float32(0.95), rest * np.float32(1.05)
    share = np.full(edges, 0.5, dtype=np.float32)
    movable = np.ones(vertices, dtype=np.float32)
    movable[0] = 0
    frames = (base + rng.normal(0, 0.05, (6, vertices, 3))).astype(np.float32)
    frames[0] = base  # every edge inside its range: nothing moves
    args = (pairs[:, 0].copy(), pairs[:, 1].copy(), shortest, longest, share, movable, 200, 0.005)
    args += (relaxation,)
    out = frames.copy()
    project_frames(out, *args)
    for k, frame in enumerate(frames.copy()):
        reference_projection(frame, *args)
        assert out[k].tobytes() == frame.tobytes()
    assert out[0].tobytes() == base.tobytes()
    assert not np.array_equal(out[1:], frames[1:])
    length = np.linalg.norm(out[:, pairs[:, 1]] - out[:, pairs[:, 0]], axis=2)
    # (a later edge's correction may move an earlier one by as much again)
    assert (length >= shortest * 0.99).all() and (length <= longest * 1.01).all()


def threads_in_a_task() -> int:
    """What a compose task in a worker runs its kernels on."""
    task_threads()
    return get_num_threads()


def test_workers_share_the_cores(monkeypatch):
    """Processes that compute side by side split the cores between their kernels: a pool's
    workers by the pool's size, a Dask worker's tasks by OMP_NUM_THREADS."""
    with workers(2) as pool:
        assert pool.executor.submit(threads_in_a_task).result() == max(1, os.cpu_count() // 2)
    monkeypatch.setenv("OMP_NUM_THREADS", "1")
    before = get_num_threads()
    try:
        assert threads_in_a_task() == 1
    finally:
        set_num_threads(before)


OPENMP_START = """
import numba
import numpy as np
from motiongraph.core.kernels import frame_mismatches
points = np.zeros((4, 3, 3), np.float32)
frame_mismatches(points, np.diff(points, axis=0))  # a parallel kernel: OpenMP starts
print("layer", numba.threading_layer())
"""


@pytest.mark.parametrize(
    ("given", "expected"),
    [(None, "GOMP_SPINCOUNT = '0'"), ("active", "OMP_WAIT_POLICY = 'ACTIVE'")],
)
def test_openmp_threads_sleep_while_they_wait_unless_told(given, expected):
    """The kernels' OpenMP threads sleep as soon as they wait (beside another busy process,
    spinning ones take its cores; OpenMP's own default spins 300,000 times first), as OpenMP
    reports when it starts; a user's own wait policy stays."""
    env = {k: v for k, v in os.environ.items() if k != "OMP_WAIT_POLICY"}
    env.update({"OMP_DISPLAY_ENV": "VERBOSE"} | ({"OMP_WAIT_POLICY": given} if given else {}))
    run = subprocess.run(
        [sys.executable, "-c", OPENMP_START], env=env, capture_output=True, text=True, check=True
    )
    if "layer omp" not in run.stdout:
        pytest.skip(f"numba runs its kernels on another threading layer: {run.stdout.strip()}")
    assert expected in run.stderr
