"""The stage contract checked over a whole stage, in one pass: check_stage returns every
problem it finds, one Problem per prim property, so that `motiongraph validate` can list
them all, and read_stage raises the first as a ContractError before it reads anything.

The pass walks the rule table (contract.RULES) and, for each kind of prim, the checks of
what else it reads (PRIM_CHECKS); then, for the prims without problems, what they target
(target_checks). A template whose own checks pass has its clip checked as well.
"""

from __future__ import annotations

import math

from pxr import Usd

from motiongraph.core.errors import Problem
from motiongraph.usd.contract import MAX_COORDINATE, RULES, check_rule, valid_rate
from motiongraph.usd.geometry_checks import check_clip, check_template
from motiongraph.usd.target_checks import check_targets
from motiongraph.usd.tokens import ARROW_TYPE, SCENE_TYPE, TEMPLATE_API
from motiongraph.usd.transform_checks import check_transforms

# What a prim of each kind is checked for besides its properties' rules.
PRIM_CHECKS = {
    TEMPLATE_API: check_template,
    ARROW_TYPE: check_transforms,
}


def check_stage(stage: Usd.Stage) -> list[Problem]:
    """Every problem of the stage with the contract, prim by prim and then across prims;
    [] when all of it can be read."""
    problems = check_metadata(stage) + check_instanced_templates(stage)
    prims = list(stage.Traverse())
    for prim in prims:
        problems += check_prim(prim)
    broken = {problem.prim for problem in problems}
    templates = {str(p.GetPath()) for p in prims if p.HasAPI(TEMPLATE_API)}
    for prim in prims:
        if str(prim.GetPath()) not in broken:
            problems += check_targets(prim, templates, broken)
    return problems + _check_scenes(prims)


def check_instanced_templates(stage: Usd.Stage) -> list[Problem]:
    """Templates inside an instanceable prim: compose reads and hides a template as a prim
    of its own, and an instance's descendants take no opinion of its own."""
    problems = []
    for instance in (prim for prim in stage.Traverse() if prim.IsInstance()):
        for prim in Usd.PrimRange(instance, Usd.TraverseInstanceProxies()):
            if prim.IsInstanceProxy() and prim.HasAPI(TEMPLATE_API):
                problems.append(
                    Problem(
                        str(prim.GetPath()),
                        "",
                        f"is a template inside the instance {instance.GetPath()}; make "
                        f"{instance.GetPath()} not instanceable (instanceable = false) so "
                        "that its templates are prims of their own",
                    )
                )
    return problems


def contract_kinds(prim: Usd.Prim) -> list[str]:
    """The contract's schemas the prim has: TEMPLATE_API and/or its prim type."""
    kinds = [TEMPLATE_API] if prim.HasAPI(TEMPLATE_API) else []
    if prim.GetTypeName() in RULES:
        kinds.append(str(prim.GetTypeName()))
    return kinds


def check_prim(prim: Usd.Prim) -> list[Problem]:
    """The problems of one prim's contract properties and of the geometry it reads."""
    problems: list[Problem] = []
    for kind in contract_kinds(prim):
        for rule in RULES[kind]:
            problems += check_rule(prim, rule)
        if kind in PRIM_CHECKS:
            problems += PRIM_CHECKS[kind](prim)
    if not problems and prim.HasAPI(TEMPLATE_API):
        problems = check_clip(prim)  # it reads the window and the points: valid by now
    return problems


def _check_scenes(prims: list[Usd.Prim]) -> list[Problem]:
    scenes = [str(p.GetPath()) for p in prims if p.GetTypeName() == SCENE_TYPE]
    if len(scenes) <= 1:
        return []
    message = (
        f"the stage has {len(scenes)} MotionGraphScene prims ({', '.join(scenes)}); at most "
        "one is valid"
    )
    return [Problem("", "", message)]


def check_metadata(stage: Usd.Stage) -> list[Problem]:
    """The stage metadata the contract uses: rate, time range, up axis, units."""
    where = stage.GetRootLayer().identifier
    problems = []

    def bad(key: str, message: str) -> None:
        problems.append(Problem(where, "", f"its {key} {message}"))

    rate = stage.GetTimeCodesPerSecond()
    if not valid_rate(rate):
        bad("timeCodesPerSecond", f"{rate:g} is not valid; it must be a finite number > 0")
    for key, value in (
        ("startTimeCode", stage.GetStartTimeCode()),
        ("endTimeCode", stage.GetEndTimeCode()),
    ):
        if not math.isfinite(value) or abs(value) > MAX_COORDINATE:
            bad(key, f"{value:g} is not valid; it must be a finite time code")
    up = stage.GetMetadata("upAxis") if stage.HasAuthoredMetadata("upAxis") else "Y"
    if up not in ("Y", "Z"):
        bad("upAxis", f"{up!r} is not valid; it must be 'Y' or 'Z'")
    if stage.HasAuthoredMetadata("metersPerUnit"):
        meters = stage.GetMetadata("metersPerUnit")
        if not (isinstance(meters, float) and math.isfinite(meters) and meters > 0):
            bad("metersPerUnit", f"{meters!r} is not valid; it must be a finite number > 0")
    return problems
