"""USD's diagnostics, trapped and said in one line: what the stage checks and readers quote
when USD itself refuses a value or a file."""

from __future__ import annotations

import re

from pxr import Tf

_PARSE_ERROR = re.compile(r":(\d+):(\d+): parse error matching \S+ at '(.*?)'(?: in <|$)")


class _NoTrap:
    """What an older usd-core, without Tf.DiagnosticTrap, traps: nothing (USD prints it)."""

    def __enter__(self) -> _NoTrap:
        return self

    def __exit__(self, *exc: object) -> None:
        return None

    def GetErrors(self) -> list:
        return []

    def GetWarnings(self) -> list:
        return []

    def Clear(self) -> None:
        return None


def diagnostic_trap():
    """A Tf.DiagnosticTrap (new in recent usd-core): what USD posts inside it stays quiet
    once cleared, and is passed on when it closes otherwise."""
    return Tf.DiagnosticTrap() if hasattr(Tf, "DiagnosticTrap") else _NoTrap()


def quietly(call):
    """call() with USD's diagnostics trapped: (its result, the first error or warning as
    USD's first sentence, "" when there was none)."""
    with diagnostic_trap() as trap:
        try:
            result, failure = call(), ""
        except Tf.ErrorException as error:
            result, failure = None, str(error)
        posted = [d.commentary for d in (*trap.GetErrors(), *trap.GetWarnings())]
        failure = failure or next(iter(posted), "")
        trap.Clear()
    return result, first_line(failure).split(". ")[0].rstrip(".")


def first_line(error: object) -> str:
    """The message of a USD error without its C++ function, file and line; a syntax error
    in a text layer as its line, column and text (not the parser's internal names)."""
    text = str(error).strip()
    syntax = _PARSE_ERROR.search(text)
    if syntax:
        line, column, near = syntax.groups()
        return f"a syntax error at line {line}, column {column}, near {near[:40]!r}"
    found = re.search(r" in file \S+ : '(.*?)'\s*$", text.splitlines()[0] if text else "")
    if found:
        return found.group(1)
    return text.splitlines()[0].split(" -- ")[-1].split("Warning:")[0].strip() if text else ""
