"""What synthesis gives the writer for one instance: its frames, ready to author (in core,
so that usd and synthesis stay siblings)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Motion:
    """One instance's synthesized animation over the L output frames."""

    name: str  # the Instance's name
    points: np.ndarray  # (L, V, 3) float32, the template's local space
    extents: np.ndarray  # (L, 2, 3) float32, min and max corner of the points per frame
    per_point: dict[str, np.ndarray]  # template per-point attribute name -> (L, N, ...)
    source_frames: np.ndarray  # (L, G) int32 time codes of the template frame each group plays
