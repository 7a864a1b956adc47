"""Chunk layers read back whole: before a run's root names them (verify_written), and
when an earlier run is weighed for reuse (compose/trusted_state.py).
"""

from __future__ import annotations

import contextlib
import os

from pxr import Sdf, Tf

from motiongraph.core.errors import StageFileError
from motiongraph.usd.write import instance_path


def verify_written(chunks: dict[str, list[str]]) -> None:
    """Each chunk layer a run wrote or linked (path -> its instances' names), read back
    before the run's root is written: a StageFileError when one is not whole, so that the
    previous output stays."""
    for path, names in chunks.items():
        why = chunk_problem(path, names)
        if why:
            raise StageFileError(
                f"{path}: {why.removeprefix('is ')} after it was written; the previous output "
                "is kept"
            )


def chunk_problem(path: str, names: list[str]) -> str | None:
    """Why the chunk layer at path is not whole (None when it is): missing or empty, not
    readable by Sdf, or without a prim for one of the instances."""
    if not os.path.isfile(path) or os.path.getsize(path) == 0:
        return "is missing or empty"
    layer = _open_quietly(path)
    if layer is None:
        return "cannot be read as USD"
    missing = [n for n in names if not layer.GetPrimAtPath(instance_path(n))]
    if missing:
        return f"does not hold the instance {missing[0]}"
    return None


def _open_quietly(path: str) -> Sdf.Layer | None:
    trapping = hasattr(Tf, "DiagnosticTrap")
    with Tf.DiagnosticTrap() if trapping else contextlib.nullcontext() as trap:
        try:
            layer = Sdf.Layer.OpenAsAnonymous(path)
        except Tf.ErrorException:
            layer = None
        if trapping:
            trap.Clear()
    return layer
