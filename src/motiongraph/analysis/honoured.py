"""What the analysis used where a template asked for something it cannot give: one line
each, saying what was used instead and why. No pxr here."""

from __future__ import annotations

import math

from motiongraph.analysis.graph import MotionGraphLayer
from motiongraph.analysis.params import AnalysisParams
from motiongraph.core.stage_data import Template


def unhonoured(
    template: Template, layer: MotionGraphLayer, params: AnalysisParams | None = None
) -> list[str]:
    """A line per setting of the template (vertexGroups, components) that asked for a
    value other than the one its analysis (with these parameters) used; none when 0
    (automatic) was asked."""
    params = params or AnalysisParams()
    share, least = params.min_group_share, params.min_group_vertices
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
        minimum = max(least, math.ceil(share * vertices))
        capped = f"a {vertices}-vertex template has at most {vertices} groups, and " * (
            asked > vertices
        )
        lines.append(
            f"{where}vertexGroups = {asked} asked, {used} used: {capped}a group must be a "
            f"connected part of at least {minimum} vertices ({share:.0%} of "
            f"{vertices}, at least {least}) moving alike; smaller or scattered "
            "ones merge into the group around them"
        )
    return lines
