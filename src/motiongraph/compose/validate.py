"""Library call behind `motiongraph validate`: the stage contract's checker, the way
`usdchecker` is USD's.

It reports every problem that would stop `motiongraph compose` for an input reason, one
per prim property, without analysing any motion: reading (types, variability, shapes,
ranges, targets, topology; usd/stage_checks.py), the output length, and the scene's design
(placement over the regions, the routes), which compose runs in the same way before any
synthesis. It also reports what OpenUSD's own validators find, which does not change the
verdict.
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass, field

from motiongraph.core.errors import ContractError, ParameterError, Problem, StageFileError
from motiongraph.core.stage_data import StageData
from motiongraph.usd.contract import check_length
from motiongraph.usd.read import open_stage, stage_problems
from motiongraph.usd.usd_checks import UsdFinding, available, usd_findings


@dataclass(frozen=True)
class Validation:
    file: str
    problems: list[Problem]  # every one stops compose; [] when the stage composes
    usd: list[UsdFinding] = field(default_factory=list)  # OpenUSD's validators' findings
    usd_validators: bool = True  # whether UsdValidation could run
    seconds: float = 0.0

    @property
    def valid(self) -> bool:
        return not self.problems

    def as_dict(self) -> dict:
        return {
            "file": self.file,
            "valid": self.valid,
            "problems": [p.as_dict() for p in self.problems],
            "usdValidation": [f.as_dict() for f in self.usd] if self.usd_validators else None,
            "seconds": round(self.seconds, 4),
        }


def validate_stage(file: str | os.PathLike) -> Validation:
    """Every problem of the stage at `file` that would make compose fail, and USD's own
    validators' findings."""
    start = time.perf_counter()
    file = os.fspath(file)
    try:
        stage = open_stage(file)
    except StageFileError as error:
        problem = as_problem(error, file)
        return Validation(file, [problem], [], available(), time.perf_counter() - start)
    problems, data = stage_problems(stage)
    if data is not None:
        problems += scene_problems(file, data)
    findings = usd_findings(stage)
    return Validation(file, problems, findings, available(), time.perf_counter() - start)


def output_length(data: StageData, frames: int | None = None) -> int:
    """The output's length in frames: --frames, else the scene prim's, else the stage's
    time range (compose uses this too)."""
    if frames:
        return frames
    return data.settings.frames or int(data.end_time_code - data.start_time_code + 1)


def check_output_length(data: StageData, file: str) -> int:
    """output_length without --frames, checked: one line naming where it came from."""
    length = output_length(data)
    if data.settings.frames:
        check_length(length, data.settings.path or file, "motionGraph:frames")
    else:
        check_length(length, file)
    return length


def scene_problems(file: str, data: StageData) -> list[Problem]:
    """What compose finds after reading and before analysis: no templates, an output
    length out of range, a region too small for its counts, a route of length 0, no
    instances."""
    from motiongraph.scene import design_scene

    if not data.templates:
        return [
            Problem(
                file,
                "",
                "has no motion templates; apply MotionGraphTemplateAPI to a Mesh whose points "
                "are time-sampled",
            )
        ]
    try:
        length = check_output_length(data, file)
        instances, _ = design_scene(data, length, data.start_time_code)
    except (ContractError, ParameterError) as error:
        return [as_problem(error, file)]
    if not instances:
        return [
            Problem(file, "", "places no instances; add a MotionGraphScatter or a MotionGraphPath")
        ]
    return []


def as_problem(error: Exception, file: str) -> Problem:
    """An error as a Problem: a ContractError's own, else one about the file (when its
    message names it first) or the whole stage."""
    if isinstance(error, ContractError):
        return error.problem
    text = str(error)
    if text.startswith(f"{file}: "):
        return Problem(file, "", text.removeprefix(f"{file}: "))
    return Problem("", "", text)


def format_text(result: Validation) -> str:
    """One line per problem, then one per USD finding, then the verdict."""
    lines = [f"error: {problem}" for problem in result.problems]
    lines += [f"usd: {finding}" for finding in result.usd]
    if not result.usd_validators:
        lines.append("usd: UsdValidation is not in this usd-core; USD's validators were not run")
    count = len(result.problems)
    verdict = (
        "valid: composes"
        if result.valid
        else f"{count} problem{'s' if count != 1 else ''}; compose would stop"
    )
    lines.append(f"{result.file}: {verdict} ({result.seconds:.2f} s)")
    return "\n".join(lines)
