"""Plans: which template frame each vertex group of each instance plays, the settings they
are planned with, and the check no plan may fail (a moving group never freezes)."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np

from motiongraph.analysis import MotionGraphLayer
from motiongraph.core.errors import PlanError
from motiongraph.core.metrics import moving_vertices
from motiongraph.core.stage_data import Template
from motiongraph.scene.instance import Instance
from motiongraph.synthesis.params import SynthesisParams

UNSOLVED = -1_000_000  # the frame of a walk not solved yet: no frame is near it


@dataclass(frozen=True)
class Settings:
    constraint_weight: float  # alpha
    transition_weight: float  # beta
    seed: int
    time_codes_per_second: float  # the output frame rate: plans count frames, rates count seconds
    params: SynthesisParams = field(default_factory=SynthesisParams)  # the method's

    # The keys an output records these settings under (its rate is its own timeCodesPerSecond).
    RECORD_KEYS: ClassVar[tuple[str, ...]] = ("seed", "constraintWeight", "transitionWeight")

    def record(self) -> dict[str, int | float]:
        """The settings as an output records them, under RECORD_KEYS."""
        return {
            "seed": self.seed,
            "constraintWeight": self.constraint_weight,
            "transitionWeight": self.transition_weight,
        }

    @classmethod
    def from_record(cls, record: Mapping[str, Any], time_codes_per_second: float) -> Settings:
        """The settings an output recorded (record() read back), at the output's rate."""
        return cls(
            float(record["constraintWeight"]),
            float(record["transitionWeight"]),
            int(record["seed"]),
            time_codes_per_second,
        )


@dataclass(frozen=True)
class GroupPlan:
    """One instance's walk on one group's graph."""

    frames: np.ndarray  # (L,) template frame index played at each output frame
    jumps: np.ndarray  # (K,) output frames at which a transition's target is played
    blends: np.ndarray  # (K,) frames crossfaded from each jump on (odd)
    transition_scale: float = 1.0  # how much dearer its group's transitions were made (max_rate)


@dataclass(frozen=True)
class Earlier:
    """An instance's plans from an earlier run, and the output frames an edit opened."""

    plans: list[GroupPlan]  # one per group, over the new output length
    changed: np.ndarray  # (L,) bool: output frames whose constraint the edit changed
    within: np.ndarray | None = None  # (L,) bool: the frames it may change at all, however
    # far a margin or its widening reaches (None: any)


def check_plans(
    layer: MotionGraphLayer, template: Template, instances: list[Instance], plans
) -> None:
    """Stop on a plan that would freeze a moving group: one that plays a frame its graph
    does not keep, or one frame on two output frames in a row (a walk plays on or jumps,
    and either changes the frame). Not a setting: a frozen background is never wanted."""
    if not moving_vertices(template.points).any():
        return
    for g, group in enumerate(layer.groups):
        if group.static:
            continue
        for inst, groups in zip(instances, plans, strict=True):
            frames = groups[g].frames
            held = np.flatnonzero(frames[1:] == frames[:-1])
            lost = np.flatnonzero(~group.kept[np.clip(frames, 0, group.kept.size - 1)])
            if held.size or lost.size or frames.min(initial=0) < 0:
                what = (
                    f"holds template frame {int(frames[held[0]])} from output frame "
                    f"{int(held[0])} on"
                    if held.size
                    else f"plays a frame its graph does not keep at output frame "
                    f"{int(lost[0]) if lost.size else int(np.argmin(frames))}"
                )
                raise PlanError(
                    f"{template.path}: vertex group {g} of {inst.name} {what}, which would "
                    "freeze a moving template; nothing was written (please report this "
                    "stage: no setting of it should plan that)"
                )
