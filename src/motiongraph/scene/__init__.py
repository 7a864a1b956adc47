"""Scene design: where every instance stands or travels, how it turns, what it must follow.

Pure numpy/scipy on the plain data of stage_data; no pxr. The one entry point is
design_scene; the modules hold the parts:

- flow: the Shepard blend of force arrows, and the default arrow
- scatter: non-overlapping placement of scattered instances over their regions
- orientation: the yaw over time of static instances (fixed, alignToFlow, followFlow)
- paths: dynamic instances moving along their routes
- constraints: each instance's constraint curve in its own local frame
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np

from motiongraph.core.errors import ParameterError
from motiongraph.core.stage_data import ForceArrow, Path, StageData
from motiongraph.scene.axes import check_up_axis
from motiongraph.scene.constraints import dynamic_constraints, static_constraints
from motiongraph.scene.flow import (
    DEFAULT_ARROW_PATH,
    DefaultForceArrow,
    default_arrow,
    flow_at,
)
from motiongraph.scene.instance import Instance
from motiongraph.scene.orientation import feature_heading, static_yaws
from motiongraph.scene.paths import travel
from motiongraph.scene.scatter import Placement, place_scatters

__all__ = [
    "DefaultForceArrow",
    "Instance",
    "default_arrow",
    "design_scene",
    "flow_at",
    "instance_names",
]


def design_scene(
    data: StageData, frames: int, start_time: float
) -> tuple[list[Instance], list[ForceArrow]]:
    """All instances of the stage over the output times start_time + arange(frames), and the
    force arrows their constraints came from.

    Instances come scatters first, then paths, each in prim-path order; a scatter's
    instances in the order of its templates, then by number. The arrows are the stage's
    own, or, when the stage has none but has static templates, one DefaultForceArrow
    (isinstance tells it apart) that the writer must write into the output layer.
    """
    if isinstance(frames, bool) or not isinstance(frames, (int, np.integer)) or frames < 1:
        raise ParameterError(f"The 'frames' parameter must be an int >= 1. Got {frames!r} instead.")
    if not data.time_codes_per_second > 0:
        raise ParameterError(
            "The stage's time codes per second must be > 0. "
            f"Got {data.time_codes_per_second!r} instead."
        )
    check_up_axis(data.up_axis)
    times = float(start_time) + np.arange(int(frames), dtype=np.float64)

    placements = place_scatters(data.scatters, data.templates, data.up_axis)
    arrows = _arrows(data, placements)
    names = instance_names(data.templates)
    instances = _scattered(data, placements, arrows, times, names)
    for path in sorted(data.paths, key=lambda p: p.path):
        instances += _travelling(data, path, times, names)
    return instances, arrows


def instance_names(templates: Iterable[str]) -> _Names:
    """Deterministic, readable, unique instance names: <TemplateName>_<NNNN>, numbered per
    template in the order asked for. A template name shared by two templates becomes its
    whole path with '/' as '_' (e.g. Props_Flag_0000 and Set_Flag_0000)."""
    return _Names(list(templates))


class _Names:
    def __init__(self, template_paths: list[str]) -> None:
        leaf = {p: p.rstrip("/").rsplit("/", 1)[-1] for p in template_paths}
        shared = {n for n in leaf.values() if list(leaf.values()).count(n) > 1}
        self._base = {
            p: (p.strip("/").replace("/", "_") if n in shared else n) for p, n in leaf.items()
        }
        self._next: dict[str, int] = {}

    def __call__(self, template: str) -> str:
        number = self._next.get(template, 0)
        self._next[template] = number + 1
        return f"{self._base[template]}_{number:04d}"


def _arrows(data: StageData, placements: list[Placement]) -> list[ForceArrow]:
    if data.arrows:
        return list(data.arrows)
    static = any(t.motion_type == "static" for t in data.templates.values())
    if not (static or placements):
        return []
    taken = {*data.templates, *(s.path for s in data.scatters), *(p.path for p in data.paths)}
    path, n = DEFAULT_ARROW_PATH, 1
    while path in taken:  # never shadow a prim the stage has
        path, n = f"{DEFAULT_ARROW_PATH}_{n}", n + 1
    return [default_arrow(path)]


def _scattered(
    data: StageData,
    placements: list[Placement],
    arrows: list[ForceArrow],
    times: np.ndarray,
    names: _Names,
) -> list[Instance]:
    """Static instances: the flow at their positions, their yaws by orientation, their
    constraints; each orientation's instances computed at once."""
    if not placements:
        return []
    up, length = data.up_axis, len(times)
    positions = np.array([p.position for p in placements])
    flows = flow_at(arrows, positions, times)
    headings = {path: feature_heading(t, up) for path, t in data.templates.items()}
    feature = np.array(
        [np.nan if headings[p.template] is None else headings[p.template] for p in placements]
    )
    scattered = np.array([p.yaw for p in placements])
    orientation = np.array([data.templates[p.template].orientation for p in placements])

    yaws = np.zeros((len(placements), length))
    for token in np.unique(orientation):
        group = orientation == token
        template = placements[int(np.argmax(group))].template
        yaws[group] = static_yaws(
            str(token),
            scattered[group],
            feature[group],
            flows[group],
            up,
            data.time_codes_per_second,
            template,
        )
    constraints = static_constraints(flows, yaws, up)
    return [
        Instance(
            name=names(p.template),
            template=p.template,
            source=p.scatter,
            index=p.index,
            translations=np.broadcast_to(p.position, (length, 3)),
            yaws=_constant_view(yaws[i]),
            scale=p.scale,
            constraint=constraints[i],
        )
        for i, p in enumerate(placements)
    ]


def _travelling(data: StageData, path: Path, times: np.ndarray, names: _Names) -> list[Instance]:
    template = data.templates[path.template]
    motion = travel(path, template, times, data.time_codes_per_second, data.up_axis)
    constraints = dynamic_constraints(motion.headings, motion.tau, motion.yaws, data.up_axis)
    return [
        Instance(
            name=names(path.template),
            template=path.template,
            source=path.path,
            index=k,
            translations=motion.translations[k],
            yaws=motion.yaws[k],
            scale=1.0,
            constraint=constraints[k],
        )
        for k in range(path.count)
    ]


def _constant_view(values: np.ndarray) -> np.ndarray:
    """A series that does not change as a read-only broadcast of its first value (saves
    memory for the many static instances); others as they are."""
    if np.all(values == values[0]):
        return np.broadcast_to(values[0], values.shape)
    return values
