"""Walks played the quick way: each vertex takes its own group's template frame, with no
crossfade and no seam correction. Not an output (groups tear apart where they meet); the
editor's first answer to an edit, shown while playback proper and the write go on."""

from __future__ import annotations

import numpy as np

from motiongraph.core.stage_data import Template
from motiongraph.scene.axes import rotate_about_up
from motiongraph.scene.instance import Instance
from motiongraph.synthesis.plans import GroupPlan


def rough_points(
    instance: Instance,
    template: Template,
    labels: np.ndarray,
    plans: list[GroupPlan],
    span: tuple[int, int],
    up_axis: str,
) -> np.ndarray:
    """(hi - lo, V, 3) float32 world points of output frames [lo, hi) of span."""
    lo, hi = span
    frames = np.stack([plan.frames[lo:hi] for plan in plans], axis=1)  # (n, G)
    vertices = np.arange(labels.size)
    local = template.points[frames[:, labels], vertices] * instance.scale  # (n, V, 3)
    world = rotate_about_up(local, instance.yaws[lo:hi, None], up_axis)
    return (world + instance.translations[lo:hi, None, :]).astype(np.float32)
