"""Library call behind `motiongraph inspect`: what a stage or analysis layer holds."""

from __future__ import annotations

import os

import numpy as np

from motiongraph.compose.analyze_stage import analyze_stage
from motiongraph.core.stage_data import Keys


def inspect_stage(file: str | os.PathLike) -> dict:
    """A JSON-ready description of the stage's templates, their analysis and scene prims."""
    result = analyze_stage(file)
    data = result.data
    return {
        "file": os.fspath(file),
        "upAxis": data.up_axis,
        "metersPerUnit": data.meters_per_unit,
        "timeCodesPerSecond": data.time_codes_per_second,
        "timeRange": [data.start_time_code, data.end_time_code],
        "templates": [_template(result, path) for path in data.templates],
        **_scene_prims(data),
    }


def _template(result, path: str) -> dict:
    """A template and the vertex groups of its analysis."""
    template, layer = result.data.templates[path], result.layers[path]
    return {
        "path": path,
        "vertices": template.vertex_count,
        "frames": template.frame_count,
        "frameRange": [float(template.times[0]), float(template.times[-1])],
        "frameRate": result.data.time_codes_per_second,
        "motionType": template.motion_type,
        "window": template.window,
        "components": layer.components,
        # What the template asked for (0: chosen automatically) beside what was used.
        "componentsAsked": template.components,
        "vertexGroupsAsked": template.vertex_groups,
        "analysis": "stored" if path in result.reused else "computed",
        "vertexGroups": [
            {
                "group": index,
                "vertices": int(group.vertices.size),
                "transitions": int(group.sources.size),
                "meanOutDegree": round(group.mean_out_degree, 3),
                "keptShare": round(group.kept_share, 3),
                "threshold": round(group.threshold, 3),
                "static": group.static,
            }
            for index, group in enumerate(layer.groups)
        ],
    }


def _scene_prims(data) -> dict:
    """The arrows, paths and scatters, and the scene prim's settings."""
    return {
        "arrows": [
            {
                "path": a.path,
                "radius": a.radius,
                "forceKeys": _key_range(a.forces),
                "positionKeys": _key_range(a.positions),
            }
            for a in data.arrows
        ],
        "paths": [
            {
                "path": p.path,
                "curve": p.curve,
                "template": p.template,
                "count": p.count,
                "loop": p.loop,
                "routeLength": round(
                    float(np.linalg.norm(np.diff(p.route, axis=0), axis=1).sum()), 4
                ),
                "speedKeys": _key_range(p.speed),
            }
            for p in data.paths
        ],
        "scatters": [
            {
                "path": s.path,
                "regions": list(s.regions),
                "regionArea": round(_area(s.triangles), 4),
                "templates": list(s.templates),
                "counts": list(s.counts),
                "seed": s.seed,
                "scaleRange": list(s.scale_range),
            }
            for s in data.scatters
        ],
        "scene": {
            "path": data.settings.path,
            "frames": data.settings.frames,
            "constraintWeight": data.settings.constraint_weight,
            "transitionWeight": data.settings.transition_weight,
            "seed": data.settings.seed,
        },
    }


def _key_range(keys: Keys) -> dict:
    return {
        "count": int(keys.times.size),
        "first": float(keys.times[0]),
        "last": float(keys.times[-1]),
    }


def _area(triangles: np.ndarray) -> float:
    cross = np.cross(triangles[:, 1] - triangles[:, 0], triangles[:, 2] - triangles[:, 0])
    return float(0.5 * np.linalg.norm(cross, axis=1).sum())


def format_text(report: dict) -> str:
    """The report as aligned text for a terminal."""
    lines = [
        f"{report['file']}: up axis {report['upAxis']}, {report['metersPerUnit']:g} m per unit, "
        f"{report['timeCodesPerSecond']:g} fps, time codes {report['timeRange'][0]:g}.."
        f"{report['timeRange'][1]:g}"
    ]
    for t in report["templates"]:
        lines.append(
            f"template {t['path']} ({t['motionType']}): {t['vertices']} vertices, "
            f"{t['frames']} frames ({t['frameRange'][0]:g}..{t['frameRange'][1]:g}) at "
            f"{t['frameRate']:g} fps, window {t['window']}, {t['components']} ICA components"
            f"{_asked(t['componentsAsked'])}, {len(t['vertexGroups'])} vertex group"
            f"{'' if len(t['vertexGroups']) == 1 else 's'}{_asked(t['vertexGroupsAsked'])} "
            f"(analysis {t['analysis']})"
        )
        lines.append("  group  vertices  transitions  out-degree  kept   threshold")
        for g in t["vertexGroups"]:
            lines.append(
                f"  {g['group']:>5}  {g['vertices']:>8}  {g['transitions']:>11}  "
                f"{g['meanOutDegree']:>10.2f}  {g['keptShare']:>5.0%}  {g['threshold']:>9.2f}"
                + ("  (static)" if g["static"] else "")
            )
    for a in report["arrows"]:
        lines.append(
            f"arrow {a['path']}: radius {a['radius']:g}, force keys {_keys_text(a['forceKeys'])}"
            f", position keys {_keys_text(a['positionKeys'])}"
        )
    for p in report["paths"]:
        lines.append(
            f"path {p['path']}: curve {p['curve']} ({p['routeLength']:g} units), template "
            f"{p['template']}, count {p['count']}, loop {p['loop']}, speed keys "
            f"{_keys_text(p['speedKeys'])}"
        )
    for s in report["scatters"]:
        counts = ", ".join(f"{t} x{c}" for t, c in zip(s["templates"], s["counts"], strict=True))
        lines.append(
            f"scatter {s['path']}: {counts} over {', '.join(s['regions'])} (area "
            f"{s['regionArea']:g}), seed {s['seed']}, scale {s['scaleRange'][0]:g}.."
            f"{s['scaleRange'][1]:g}"
        )
    scene = report["scene"]
    lines.append(
        f"scene {scene['path'] or '(none: fallbacks)'}: frames {scene['frames']}, constraint "
        f"weight {scene['constraintWeight']:g}, transition weight "
        f"{scene['transitionWeight']:g}, seed {scene['seed']}"
    )
    return "\n".join(lines)


def _asked(value: int) -> str:
    return f" ({value} asked)" if value else " (automatic)"


def _keys_text(keys: dict) -> str:
    if keys["count"] == 1:
        return "1 (constant)"
    return f"{keys['count']} ({keys['first']:g}..{keys['last']:g})"
