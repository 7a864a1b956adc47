"""What an edit changed since the earlier result of the same scene, instance by instance.

compose keeps a RunState beside its chunks. On the next run, every instance is one of:

- kept: same template (and analysis), place, scale, and the same constraint curve and
  transform at every frame: its motion is kept as it is;
- edited: the same, except at some frames (an arrow's key moved, the output grew): its
  walks are re-solved on those frames plus a margin either side (plan_template), with
  everything else frozen, and only the frames whose playback changed are played and
  written again;
- new: not in the earlier result, moved, rescaled, or its template changed (any of its
  data: points, features, per-point attributes, settings): it is planned from scratch
  (against its neighbours' kept walks).

A change of seed, weights, frame rate or start time changes every instance: the run is
then composed afresh, and `fresh_reason` says why.
"""

from __future__ import annotations

import dataclasses
import hashlib
from dataclasses import dataclass, field

import numpy as np

from motiongraph.compose.run_state import Record, RunState
from motiongraph.core.stage_data import Template
from motiongraph.scene.instance import Instance
from motiongraph.synthesis.params import PlaybackParams
from motiongraph.synthesis.plans import UNSOLVED, Earlier, GroupPlan, Settings
from motiongraph.synthesis.playback import reach, timelines

# What counts as changed: far below what playback can show, far above float rounding
# (relative to values beyond 1; features are about 1, positions in scene units, degrees).
CONSTRAINT_TOLERANCE = 1e-6
POSITION_TOLERANCE = 1e-7
YAW_TOLERANCE = 1e-6

# Settings whose change touches every instance (frames, a length, is an edit of its own).
GLOBAL_SETTINGS = (
    "version",
    "method",
    "playback",
    *Settings.RECORD_KEYS,
    "timeCodesPerSecond",
    "start",
    "upAxis",
    "velocities",
)


@dataclass
class Edit:
    """How each instance of the new run relates to the earlier result."""

    earlier: dict[str, Earlier] = field(default_factory=dict)  # kept and edited instances
    spans: dict[str, tuple[int, int]] = field(default_factory=dict)  # edited: frames replayed
    new: list[str] = field(default_factory=list)
    removed: list[str] = field(default_factory=list)

    @property
    def kept(self) -> list[str]:
        """Instances with nothing changed: their prims are copied as they were."""
        return [name for name, e in self.earlier.items() if not e.changed.any()]

    @property
    def edited(self) -> list[str]:
        """Instances whose constraint or transform changed at some frames."""
        return [name for name, e in self.earlier.items() if e.changed.any()]

    def replayed(self, name: str, plans: list[GroupPlan], params: PlaybackParams) -> None:
        """Record the output frames an edited instance must play again: where its new
        plans' timelines differ, and as far around them as playback reaches (its pop
        guard and smoothing reach across those frames, so they are played and written
        whole: playback.reach)."""
        earlier = self.earlier[name].plans
        differs = np.zeros(plans[0].frames.size, dtype=bool)
        for old, new in zip(earlier, plans, strict=True):
            for a, b in zip(timelines(old), timelines(new), strict=True):
                differs |= a != b
        span = reach(differs, params)
        if span is not None:
            self.spans[name] = span

    def describe(self, start: float = 0.0) -> str:
        """One line of what the edit kept and redid; frames said as time codes, the
        output's first frame being `start` (spans are 0-based output frames)."""
        parts = [f"{len(self.kept)} kept", f"{len(self.edited)} re-synthesized"]
        if self.spans:
            lo = min(lo for lo, _ in self.spans.values())
            hi = max(hi for _, hi in self.spans.values())
            parts[-1] += f" (time codes {start + lo:g}-{start + hi - 1:g})"
        parts.append(f"{len(self.new)} new")
        if self.removed:
            parts.append(f"{len(self.removed)} removed")
        return ", ".join(parts)


def fresh_reason(state: RunState | None, settings: dict) -> str | None:
    """Why the earlier result cannot be edited (None: it can). The input file may differ:
    a layer over the earlier input (an `arrow` edit layer) composes the same scene, and
    find_edit compares what the instances are, not where they came from."""
    if state is None:
        return "no earlier result"
    for key in GLOBAL_SETTINGS:
        if state.settings.get(key) != settings.get(key):
            if key == "method":  # (a hash means nothing to a reader)
                return "the earlier result was made by other motiongraph code"
            if key == "playback":
                return "the earlier result was played with other playback parameters"
            return f"{key} changed ({state.settings.get(key)} -> {settings.get(key)})"
    return None


def find_edit(
    state: RunState, instances: list[Instance], templates: dict[str, tuple[str, str]]
) -> Edit:
    """Sort the new run's instances into those it can edit and new ones, against the
    earlier state (templates: each template's template_hash and analysis data_hash);
    Edit.replayed then records what each edited one plays differently."""
    edit = Edit()
    names = {inst.name for inst in instances}
    edit.removed = sorted(set(state.records) - names)
    for inst in instances:
        record = state.records.get(inst.name)
        if record is None or not _same_instance(record, inst, state, templates):
            edit.new.append(inst.name)
            continue
        length = inst.constraint.shape[0]
        plans = [_fit(plan, length) for plan in record.plans]
        edit.earlier[inst.name] = Earlier(plans, _changed_frames(record, inst))
    return edit


def template_hash(template: Template) -> str:
    """A hash of all of a template's data: features, per-point data and settings too (an
    edit to any of them re-plans its instances)."""
    digest = hashlib.sha256()

    def add(value: object) -> None:
        if isinstance(value, np.ndarray):
            data = np.ascontiguousarray(value)
            digest.update(f"{data.dtype.str}{data.shape}".encode())
            digest.update(data.tobytes())
        elif dataclasses.is_dataclass(value):
            for item in dataclasses.fields(value):
                add(getattr(value, item.name))
        elif isinstance(value, tuple):
            for item in value:
                add(item)
        else:
            digest.update(repr(value).encode())

    add(template)
    return digest.hexdigest()


def _same_instance(
    record: Record, inst: Instance, state: RunState, templates: dict[str, tuple[str, str]]
) -> bool:
    earlier = state.analyses.get(inst.template)
    content, analysis = templates[inst.template]
    return (
        record.template == inst.template
        and state.templates.get(inst.template) == content
        and earlier is not None
        and earlier.data_hash == analysis
        and record.scale == inst.scale
        and bool(_same(record.translations[0], inst.translations[0], POSITION_TOLERANCE).all())
    )


def _changed_frames(record: Record, inst: Instance) -> np.ndarray:
    """(L,) output frames whose constraint or transform differ by more than rounding (all
    frames past the earlier output's end). A key added where a curve already was splits an
    interpolation span: the curve after it is the same but for float rounding."""
    length = inst.constraint.shape[0]
    common = min(length, record.constraint.shape[0])
    changed = np.ones(length, dtype=bool)
    changed[:common] = ~(
        _same(record.constraint[:common], inst.constraint[:common], CONSTRAINT_TOLERANCE).all(1)
        & _same(record.translations[:common], inst.translations[:common], POSITION_TOLERANCE).all(1)
        & _same(record.yaws[:common], inst.yaws[:common], YAW_TOLERANCE)
    )
    return changed


def _same(a: np.ndarray, b: np.ndarray, tolerance: float) -> np.ndarray:
    """Elementwise: equal within tolerance, relative to the larger magnitude beyond 1."""
    return np.abs(a - b) <= tolerance * np.maximum(1.0, np.maximum(np.abs(a), np.abs(b)))


def _fit(plan: GroupPlan, length: int) -> GroupPlan:
    """A plan cut or extended (with unsolved frames) to `length` output frames."""
    frames = plan.frames[:length]
    if frames.size < length:
        frames = np.r_[frames, np.full(length - frames.size, UNSOLVED, dtype=frames.dtype)]
    keep = plan.jumps < length
    return GroupPlan(frames, plan.jumps[keep], plan.blends[keep], plan.transition_scale)
