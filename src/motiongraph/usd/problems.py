"""Every problem of an input stage at once, for `motiongraph validate`.

read_stage stops at the first problem; this reads the stage prim by prim with the same
checks (usd/contract.py, then read.py's readers) and goes on after each problem. A prim
whose properties are broken is not read further, and a path or scatter that targets a
broken template is not read either, so that one mistake gives one line, not a cascade.
When nothing is wrong, the stage is read once more with read_stage itself: validate and
compose cannot disagree about what reading accepts.
"""

from __future__ import annotations

import re

from pxr import Usd

from motiongraph.core.errors import ContractError, Problem
from motiongraph.core.stage_data import StageData
from motiongraph.usd import read
from motiongraph.usd.contract import (
    check_instanced_templates,
    check_metadata,
    check_prim,
)
from motiongraph.usd.tokens import (
    ARROW_TYPE,
    NS,
    PATH_TYPE,
    SCATTER_TYPE,
    SCENE_TYPE,
    TEMPLATE_API,
)

# "<prim path>[.<property>]: <message>", as every ContractError of read.py says it.
_WHERE = re.compile(r"^(?P<prim>/[^\s.:]*)(?:\.(?P<property>[\w:]+))?: (?P<message>.*)$")
_TARGETS = {PATH_TYPE: ("template",), SCATTER_TYPE: ("templates",)}


def as_problem(error: Exception, fallback: str) -> Problem:
    """A one-line error as a Problem, split into prim, property and message."""
    text = str(error)
    if text.startswith(f"{fallback}: "):  # about the file itself
        return Problem(fallback, "", text.removeprefix(f"{fallback}: "))
    found = _WHERE.match(text)
    if found:
        return Problem(found["prim"], found["property"] or "", found["message"])
    return Problem("", "", text)


def stage_problems(stage: Usd.Stage) -> tuple[list[Problem], StageData | None]:
    """Every problem reading the stage finds, and the stage's data when there is none."""
    where = stage.GetRootLayer().identifier
    problems = check_metadata(stage) + check_instanced_templates(stage)
    prims = list(stage.Traverse())
    broken = set()
    for prim in prims:
        found = check_prim(prim)
        if found:
            broken.add(str(prim.GetPath()))
            problems += found

    def attempt(prim: Usd.Prim, reader, *args):
        if str(prim.GetPath()) in broken:
            return None
        try:
            return reader(prim, *args)
        except ContractError as error:
            broken.add(str(prim.GetPath()))
            problems.append(as_problem(error, where))
            return None

    templates = {}
    for prim in prims:
        if prim.HasAPI(TEMPLATE_API):
            template = attempt(prim, read.read_template)
            if template is not None:
                templates[template.path] = template
    # In read_stage's order (arrows, paths, scatters), so that its first problem is ours.
    for kind, reader, args in (
        (ARROW_TYPE, read._read_arrow, ()),
        (PATH_TYPE, read._read_path, (templates,)),
        (SCATTER_TYPE, read._read_scatter, (templates,)),
    ):
        for prim in prims:
            if prim.GetTypeName() != kind or str(prim.GetPath()) in broken:
                continue  # a broken prim's relationships may not even be relationships
            if kind == ARROW_TYPE or not _targets_broken(prim, kind, broken):
                attempt(prim, reader, *args)
    scenes = [p for p in prims if p.GetTypeName() == SCENE_TYPE]
    if len(scenes) > 1:
        names = ", ".join(str(p.GetPath()) for p in scenes)
        problems.append(
            Problem(
                "",
                "",
                f"the stage has {len(scenes)} MotionGraphScene prims ({names}); at most one "
                "is valid",
            )
        )
    elif scenes:
        attempt(scenes[0], read._read_settings)
    if problems:
        return problems, None
    try:
        return [], read.read_stage(stage)
    except ContractError as error:  # a check only the whole stage makes
        return [as_problem(error, where)], None


def _targets_broken(prim: Usd.Prim, kind: str, broken: set[str]) -> bool:
    """Whether the prim targets a template already reported as broken."""
    for name in _TARGETS[kind]:
        rel = prim.GetRelationship(NS + name)
        if rel and any(str(path) in broken for path in rel.GetForwardedTargets()):
            return True
    return False
