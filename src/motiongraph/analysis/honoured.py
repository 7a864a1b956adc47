"""What the analysis used where a template asked for something it cannot give: one line
each, saying what was used instead and why. No pxr here."""

from __future__ import annotations

import math

from motiongraph.analysis.graph import MotionGraphLayer
from motiongraph.analysis.segment import MIN_GROUP_SHARE, MIN_GROUP_VERTICES
from motiongraph.core.stage_data import Template


def unhonoured(template: Template, layer: MotionGraphLayer) -> list[str]:
    """A line per setting of the template (vertexGroups, components) that asked for a
    value other than the one its analysis used; none when 0 (automatic) was asked."""
    lines = []
    where = f"{template.path}.motionGraph:"
    vertices = template.vertex_count
    asked, used = template.components, layer.components
    if asked and used != asked:
        lines.append(
            f"{where}components = {asked} asked, {used} used: the clip's windowed velocity "
            f"matrix has only {used} independent direction{'s' if used != 1 else ''}, and "
            "ICA cannot separate more components than that"
        )
    asked, used = template.vertex_groups, layer.group_count
    if asked and used != asked:
        minimum = max(MIN_GROUP_VERTICES, math.ceil(MIN_GROUP_SHARE * vertices))
        capped = f"a {vertices}-vertex template has at most {vertices} groups, and " * (
            asked > vertices
        )
        lines.append(
            f"{where}vertexGroups = {asked} asked, {used} used: {capped}a group must be a "
            f"connected part of at least {minimum} vertices ({MIN_GROUP_SHARE:.0%} of "
            f"{vertices}, at least {MIN_GROUP_VERTICES}) moving alike; smaller or scattered "
            "ones merge into the group around them"
        )
    return lines
