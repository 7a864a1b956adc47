"""An earlier run is reused only when it is whole: its state.npz reads, is this version's,
describes a consistent run, and every chunk layer it names opens and holds the instances
it says. Otherwise compose composes afresh and says why (one line, in its summary).
"""

from __future__ import annotations

import contextlib
import json
import os
import zipfile

import numpy as np
from pxr import Sdf, Tf

from motiongraph.errors import StageFileError
from motiongraph.run_files import CHUNK_FILE, is_own_run
from motiongraph.run_state import STATE_NAME, STATE_VERSION, RunState, _state
from motiongraph.usd.write import instance_path


class Untrusted(Exception):
    """Why an earlier run cannot be reused (the message is one line)."""


def trusted_state(folder: str | None) -> tuple[RunState | None, str | None]:
    """The earlier run's state when it can be trusted, else (None, why not). No folder
    (no earlier result) is (None, None)."""
    if folder is None:
        return None, None
    path = os.path.join(folder, STATE_NAME)
    try:
        if not is_own_run(folder):
            raise Untrusted(f"{folder} holds files compose did not write")
        if not os.path.isfile(path):
            raise Untrusted(f"{path} is missing")
        state = read_state(path)
        check_state(state)
        check_chunks(folder, state)
    except Untrusted as why:
        return None, f"the earlier run is not reused: {why}"
    return state, None


def read_state(path: str) -> RunState:
    """The RunState at path; Untrusted when it is truncated, corrupt, from another version
    or not a run state at all."""
    name = os.path.basename(path)
    if not zipfile.is_zipfile(path):  # a truncated archive has lost its central directory
        raise Untrusted(f"{name} is truncated or corrupt (not a whole .npz archive)")
    try:
        with np.load(path, allow_pickle=False) as data:
            if not hasattr(data, "files") or "header" not in data.files:
                raise Untrusted(f"{name} is not a motiongraph run state (no header)")
            header = json.loads(str(data["header"]))
            version = header.get("version") if isinstance(header, dict) else None
            if version != STATE_VERSION:
                raise Untrusted(
                    f"{name} is of state version {version!r}; this motiongraph reads "
                    f"{STATE_VERSION}"
                )
            arrays = {key: data[key] for key in data.files if key != "header"}
        return _state(header, arrays)
    except Untrusted:
        raise
    except Exception as error:  # any failure to read a cache only means: do not reuse it
        cause = str(error).strip().splitlines()[0] if str(error).strip() else ""
        raise Untrusted(
            f"{name} cannot be read ({type(error).__name__}{': ' + cause if cause else ''})"
        ) from None


def check_state(state: RunState) -> None:
    """The state describes a run compose could have made: plain chunk file names, records
    that point at them, arrays of the shapes edits compare."""
    chunks = state.chunks
    if not isinstance(chunks, list) or not all(
        isinstance(c, str) and CHUNK_FILE.match(c) for c in chunks
    ):
        raise Untrusted(f"{STATE_NAME} names chunk files compose does not write")
    if len(set(chunks)) != len(chunks):
        raise Untrusted(f"{STATE_NAME} names a chunk file twice")
    for name, record in state.records.items():
        if not isinstance(record.chunk, int) or not 0 <= record.chunk < len(chunks):
            raise Untrusted(f"{STATE_NAME}: instance {name} is in no chunk of the run")
        analysis = state.analyses.get(record.template)
        if analysis is None or record.template not in state.templates:
            raise Untrusted(f"{STATE_NAME}: instance {name} has a template the run lacks")
        shapes = (record.translations.shape, record.constraint.shape, record.yaws.shape)
        length = shapes[2][0] if len(shapes[2]) == 1 else -1
        if length < 1 or shapes[0] != (length, 3) or shapes[1] != (length, 3):
            raise Untrusted(f"{STATE_NAME}: instance {name} has arrays of the wrong shapes")
        if len(record.plans) != len(analysis.groups) or any(
            plan.frames.shape != (length,) or plan.jumps.shape != plan.blends.shape
            for plan in record.plans
        ):
            raise Untrusted(f"{STATE_NAME}: instance {name} has plans of the wrong shapes")


def check_chunks(folder: str, state: RunState) -> None:
    """Every chunk layer opens (quietly: a corrupt crate file makes USD post errors) and
    holds the instances the state puts in it."""
    members: dict[int, list[str]] = {}
    for name, record in state.records.items():
        members.setdefault(record.chunk, []).append(name)
    for index, chunk in enumerate(state.chunks):
        path = os.path.join(folder, chunk)
        why = chunk_problem(path, members.get(index, []))
        if why:
            raise Untrusted(f"{path} {why}")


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
