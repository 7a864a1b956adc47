"""An instance: one duplicate of a template, with where it is and what it must follow."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Instance:
    """Plain data for one duplicate over the output frames (L of them).

    The instance's local frame is its template's local space: a template point p lands in
    the world at  translate[t] + R_up(yaw[t]) (scale * p),  R_up a turn about the stage's
    up axis.
    """

    name: str  # prim name, unique in the output, deterministic (e.g. "FlagA_0007")
    template: str  # template prim path
    source: str  # the scatter or path prim that made it
    index: int  # its number among the instances its source made for this template
    translations: np.ndarray  # (L, 3) world-space position
    yaws: np.ndarray  # (L,) degrees about the up axis
    scale: float
    constraint: np.ndarray  # (L, 3) c^(t): the constraint in the instance's local frame

    @property
    def moves(self) -> bool:
        """Whether its transform changes over time (so xformOps are time-sampled)."""
        return bool(np.ptp(self.translations, axis=0).max() > 0 or np.ptp(self.yaws) > 0)
