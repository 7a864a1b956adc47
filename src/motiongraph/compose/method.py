"""Which build of the method made a result: a hash of the code that decides what compose
writes. An edit reuses an earlier run's plans and frames only when they were made by the
same code, so that upgrading motiongraph never leaves an output half one build's motion and
half another's (the package version is not bumped for every change that moves a frame)."""

from __future__ import annotations

import hashlib
from functools import cache
from pathlib import Path

PACKAGE = Path(__file__).resolve().parent.parent
# Code that reads, measures or shows results, and decides nothing that compose writes.
OUTSIDE = ("cli", "measure", "viz")


@cache
def method_hash() -> str:
    digest = hashlib.sha256()
    for file in sorted(PACKAGE.rglob("*.py")):
        relative = file.relative_to(PACKAGE)
        if relative.parts[0] in OUTSIDE:
            continue
        digest.update(relative.as_posix().encode())
        digest.update(file.read_bytes())
    return digest.hexdigest()[:12]
