"""What a process keeps between the chunks and runs it composes: rigs and shared data.

A Rig holds the mixed poses it has projected (up to PlaybackParams.cached_poses_mb), so
the chunks of a run that play the same mix project it once. The cache is explicit:
compose_stage takes one (the command line's --watch passes the same one to every run, so a
recompose replays known mixes for free), and each worker process holds one made by the
pool's initializer.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from motiongraph.analysis import MotionGraphLayer
from motiongraph.core.stage_data import Template
from motiongraph.synthesis.params import PlaybackParams
from motiongraph.synthesis.rig import Rig, rig


@dataclass(frozen=True)
class Playback:
    """What every chunk of a run shares: plain data (a worker keeps the first copy it is
    sent, see PlaybackCache)."""

    run: str  # a token for the run: a worker that served an earlier run starts afresh
    templates: dict[str, Template]
    layers: dict[str, MotionGraphLayer]
    rigs: dict[str, Rig]  # with their caches of projected poses, filled as chunks play
    template_types: dict[str, str]
    times: np.ndarray
    up_axis: str
    time_codes_per_second: float
    velocities: bool = True  # author each instance's velocities


class PlaybackCache:
    """Rigs by template content and analysis (made with these playback parameters), and
    the shared data of the latest run."""

    def __init__(self, params: PlaybackParams | None = None) -> None:
        self.params = params or PlaybackParams()
        self._rigs: dict[tuple[str, str], Rig] = {}
        self._playback: Playback | None = None

    def rigs(self, templates: dict[str, tuple[Template, MotionGraphLayer, str]]) -> dict[str, Rig]:
        """A rig per template path (template, its analysis, its content hash): the cached
        one while template and analysis are the same, else a new one. Only these rigs stay
        cached: a template edited away does not hold memory."""
        keys = {path: (content, layer.data_hash) for path, (_, layer, content) in templates.items()}
        rigs = {
            path: self._rigs.get(keys[path]) or rig(template, layer, self.params)
            for path, (template, layer, _) in templates.items()
        }
        self._rigs = {keys[path]: made for path, made in rigs.items()}
        return rigs

    def playback(self, sent: Playback) -> Playback:
        """The run's shared data as this process first received it: every task brings a
        copy, but the first one's rigs hold the poses this process has projected."""
        if self._playback is None or self._playback.run != sent.run:
            self._playback = sent
        return self._playback
