"""The method's parameters for planning walks and playing them, with the defaults every
figure in the README was measured with. Like scikit-learn's estimators' parameters, they
are plain values checked where work starts; a caller who wants other ones passes its own
(`Settings(..., params=SynthesisParams(repeat_penalty=0.1))`, `rig(..., PlaybackParams(...))`).
"""

from __future__ import annotations

from dataclasses import dataclass

from motiongraph.core.params import check_non_negative


@dataclass(frozen=True)
class SynthesisParams:
    """How walks are planned (synthesis/synthesize.py)."""

    start_tolerance: float = 1.0  # start frames within this many constraint units of the best
    blend_cost: float = 0.02  # per frame crossfaded: a blend softens the source's detail
    cost_spread: float = 0.3  # log-normal spread of each instance's transition costs
    neighbours: int = 4  # nearest duplicates of the same template compared
    neighbour_penalty: float = 0.45  # per output frame and neighbour playing the same frame
    # (at 0.6, overlap was 0.00-0.40% against its 2% bar, bought with constraint: dev_flags'
    # Veering closed 49.6% of its gap at seed 0, and 52% at 0.45 with overlap under 0.25%)
    repeat_penalty: float = 0.15  # per output frame a group plays in step with a replay, as
    # it is planned (times its moving vertices over the largest group's)...
    repair_penalty: float = 0.4  # ...and as the replays left are re-planned: planned dear,
    # a walk gave up constraint to avoid replays the repair breaks anyway (Pennant's gap
    # 48% at 0.4, 51% at 0.15 with the repair at 0.4, its replays 1.9% and 2.2%)
    repeat_breaking: float = 3.0  # how much dearer a repeat is in the pass that breaks them up
    breaking_rounds: int = 3  # ...which runs again on what still replays, at most this often,
    run_rounds: int = 1  # then this often against every frame of a long run it replays
    repair_transition_scale: float = (
        1.0  # an instance's replays its groups' borders keep are re-solved
    )
    # with transitions this much dearer (4 cost dev_flags 3-9 points of its gap and bought
    # under a point of repetition, now that every group pays for its own replays)
    repeat_seconds: float = 2.0  # a replayed stretch this long is visible
    horizon_seconds: float = 20.0  # the first pass solves this far ahead, and keeps half
    play_seconds: float = 0.75  # a walk plays on this long after each transition
    max_rate: float = 40.0  # transitions a minute a group makes at most: they get dearer...
    rate_headroom: float = 2.0  # ...until single walks make this many fewer
    window_seconds: float = 4.0  # the length of a replaced subsequence
    overlap_seconds: float = 0.5  # playing a neighbour's frames this long is visible
    coupling_weight: float = 0.1  # per output frame, per squared edge length of border mismatch
    margin_seconds: float = 1.0  # an edit re-solves this far beyond each end of a change...
    widening: int = 3  # ...and this many times as far where that is too short...
    widenings: int = 1  # ...up to this many times

    def __post_init__(self) -> None:
        check_non_negative(self)


@dataclass(frozen=True)
class PlaybackParams:
    """How plans become points (synthesis/playback.py)."""

    border_rings: int = 3  # rings of mesh neighbours over which adjacent groups mix
    projection_passes: int = 200  # edge projection passes per frame, at most
    projection_relaxation: float = 1.5  # over-relaxed corrections: half the passes
    projection_slack: float = 0.03  # edges kept within 3% of their range in the clip...
    crack_slack: float = 0.045  # ...or 4.5% where that would leave a pop
    projection_tolerance: float = 0.005  # an edge this close to its range counts as inside...
    crack_tolerance: float = 0.001  # ...or this close, past crack_slack: well inside a crack
    pop_guard: float = 1.4  # smooth where a vertex accelerates past 1.4x the clip's largest
    pop_passes: int = 1  # smoothing passes per guard round...
    correction_passes: int = 5  # temporal smoothing of edge projection's corrections...
    correction_rounds: int = 4  # ...in this many rounds over every mixed frame...
    settling_rounds: int = 4  # ...then up to this many more around the frames whose last
    correction_settled: float = 0.5  # correction jumps past this x the clip's largest acceleration,
    settling_passes: int = 2  # each smoothing this many passes
    guard_rounds: int = 14  # ...in rounds of projection and pop smoothing, each on what still pops
    cached_poses_mb: float = 32.0  # projected mixed poses a rig keeps for its duplicates
    block_frames: int = 0  # 0: the output is played whole; else in blocks of this many
    # output frames, each alone, so that a frame depends on its block's source frames only
    block_overlap: int = 12  # ...each played this many frames past either end, crossfaded

    def __post_init__(self) -> None:
        check_non_negative(self)
        if self.block_frames and not 1 <= self.block_overlap <= self.block_frames // 2:
            raise ValueError(
                "The 'block_overlap' parameter must be >= 1 and at most half of "
                f"'block_frames' ({self.block_frames}). Got {self.block_overlap!r} instead."
            )
        if not 1 <= self.projection_relaxation < 2:  # over-relaxation diverges from 2 on
            raise ValueError(
                "The 'projection_relaxation' parameter must be >= 1 and < 2. "
                f"Got {self.projection_relaxation!r} instead."
            )

    @property
    def span_margin(self) -> int:
        """Frames played beyond each end of a span: each pass of the pop guard, and of the
        smoothing of projection's corrections, reads two frames either side of those it
        changes (and which frames are projected depends on the mixed ones
        2 x correction_passes away), so past this margin a span plays what the whole
        output plays."""
        return (
            2 * self.pop_passes * (self.guard_rounds + 1)
            + 2 * self.correction_passes * (self.correction_rounds + 1)
            + 2 * self.settling_passes * self.settling_rounds
            + 2
        )
