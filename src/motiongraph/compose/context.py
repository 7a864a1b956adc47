"""The typed record one compose run passes from phase to phase (see phases.py)."""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, TypeVar

import numpy as np

from motiongraph.analysis import MotionGraphLayer
from motiongraph.compose.cache import PlaybackCache
from motiongraph.compose.edits import Edit
from motiongraph.compose.executor import Workers
from motiongraph.compose.run_state import RunState
from motiongraph.core.stage_data import StageData
from motiongraph.scene import Instance
from motiongraph.synthesis.plans import GroupPlan, Settings

if TYPE_CHECKING:
    from pxr.Usd import Stage  # pyright: ignore[reportAttributeAccessIssue] (pxr: no stubs)

T = TypeVar("T")


@dataclass(frozen=True)
class Request:
    """What the caller asked for, checked before any work starts."""

    file: str
    output: str
    frames: int | None
    seed: int | None
    fresh: bool
    command: str
    analysis_cache: bool = True  # analyses kept across stages (analysis_cache.py)
    velocities: bool = True  # author each instance's velocities (motion blur)


@dataclass(frozen=True)
class EarlierRun:
    """The result now at the output, when it can be edited: its run folder and state."""

    folder: str
    state: RunState


@dataclass(frozen=True)
class Settled:
    """The settings the run uses: options over the scene prim's values."""

    length: int  # output frames
    times: np.ndarray  # (length,) output time codes
    settings: Settings
    used: dict[str, object]  # what the output records in customLayerData
    state: dict[str, object]  # used, and what else an earlier result must share to be edited


@dataclass(frozen=True)
class Placed:
    """The scene: instances and arrows, and how the run relates to an earlier result."""

    instances: list[Instance]
    arrows: list  # the flow's arrows, DefaultForceArrow among them when one was made
    hashes: dict[str, str]  # template path -> template_hash
    edit: Edit | None  # None: everything is composed afresh...
    reason: str | None  # ...for this reason


@dataclass
class RunContext:
    """One compose run: the request, then what each phase settled, in order. stage, data,
    settled and placed are set by one phase each, and read by the later ones: read before
    then, they raise."""

    request: Request
    workers: Workers
    cache: PlaybackCache
    progress: Callable[[str], None]
    # Given, it is sent an edit's first answer once planning is done (phases.rough_answer).
    first_answer: Callable[[dict[str, tuple[int, np.ndarray]]], None] | None = None
    earlier: EarlierRun | None = None
    distrust: str | None = None  # why an earlier run was not reused (one line), if one was not
    layers: dict[str, MotionGraphLayer] = field(default_factory=dict)
    cached: frozenset[str] = frozenset()  # templates whose analysis came from the cache
    plans: dict[str, list[GroupPlan]] = field(default_factory=dict)
    seconds: dict[str, float] = field(default_factory=dict)
    _stage: Stage | None = None
    _data: StageData | None = None
    _settled: Settled | None = None
    _placed: Placed | None = None
    _clock: float = field(default_factory=time.perf_counter)

    def lap(self, name: str) -> None:
        """Record the seconds since the last lap as phase `name`."""
        now = time.perf_counter()
        self.seconds[name] = now - self._clock
        self._clock = now

    @property
    def stage(self) -> Stage:
        return required(self._stage, "RunContext.stage")

    @stage.setter
    def stage(self, stage: Stage) -> None:
        self._stage = stage

    @property
    def data(self) -> StageData:
        return required(self._data, "RunContext.data")

    @data.setter
    def data(self, data: StageData) -> None:
        self._data = data

    @property
    def settled(self) -> Settled:
        return required(self._settled, "RunContext.settled")

    @settled.setter
    def settled(self, settled: Settled) -> None:
        self._settled = settled

    @property
    def placed(self) -> Placed:
        return required(self._placed, "RunContext.placed")

    @placed.setter
    def placed(self, placed: Placed) -> None:
        self._placed = placed


def required(value: T | None, what: str) -> T:
    """`value`, which an earlier step of the run has set: still None, it is a bug in the
    order of compose's steps."""
    if value is None:
        raise RuntimeError(f"compose: {what} is read before the step that sets it")
    return value
