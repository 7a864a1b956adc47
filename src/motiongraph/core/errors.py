"""One exception base for every failure a user can cause, with subclasses named for it.

Messages are one line: they name the file, prim or attribute, quote the bad value and say
what would be valid. The command line prints them without a traceback and exits with 1.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Problem:
    """One thing wrong with a stage, in the shape of a finding of OpenUSD's compliance
    checker: the site it is about, and what is wrong and what would be valid."""

    prim: str  # a prim path, the stage's file for stage metadata, "" for the whole stage
    property: str  # a property name, or "" for the prim itself
    message: str  # what is wrong, then what would be valid

    def __str__(self) -> str:
        where = f"{self.prim}.{self.property}" if self.property else self.prim
        return f"{where}: {self.message}" if where else self.message

    def as_dict(self) -> dict[str, str]:
        return {"prim": self.prim, "property": self.property, "message": self.message}


class MotionGraphError(Exception):
    """Base of every error motiongraph raises for bad input."""


class StageFileError(MotionGraphError):
    """A file that does not exist, is not USD, or cannot be written."""


class ContractError(MotionGraphError):
    """A stage that breaks the stage contract (shared/SCHEMA.md), with the Problem it has
    (a message alone is a problem of the whole stage)."""

    def __init__(self, problem: Problem | str, more: int = 0) -> None:
        self.problem = problem if isinstance(problem, Problem) else Problem("", "", problem)
        tail = (
            f" (and {more} more problem{'s' if more > 1 else ''}: motiongraph validate lists all)"
        )
        super().__init__(str(self.problem) + (tail if more else ""))


class ParameterError(MotionGraphError):
    """A parameter given to a library call or on the command line is out of range."""


class AnalysisError(MotionGraphError):
    """A template whose motion cannot be made into a motion graph."""


class PlanError(MotionGraphError):
    """A plan that breaks what every output keeps (a moving template frozen on one frame),
    stopped before anything is written: a fault of motiongraph's, said in one line that
    names the template and the vertex group."""


class ClusterError(MotionGraphError):
    """A Dask cluster that cannot be reached or used: no scheduler at the address, no
    workers, workers that do not share the input's and the output's folders."""


class MotionGraphWarning(UserWarning):
    """Something done other than what was asked, said in one line: what was used instead
    and why. The command line prints each as `motiongraph: warning: ...` on stderr."""
