"""An earlier run is reused only when it is whole: its state.npz reads, is this version's,
describes a consistent run, and every chunk layer it names opens and holds the instances
it says (usd/trusted_run.py reads the layers). Otherwise compose composes afresh and says
why (one line, in its summary).
"""

from __future__ import annotations

import json
import math
import os
import zipfile

import numpy as np

from motiongraph.compose.run_state import STATE_NAME, STATE_VERSION, RunState, _state
from motiongraph.usd.run_files import CHUNK_FILE, is_own_run
from motiongraph.usd.trusted_run import chunk_problem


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
        if not all(_positive(plan.transition_scale) for plan in record.plans):
            raise Untrusted(f"{STATE_NAME}: instance {name} has plans of no transition cost")


def _positive(value: object) -> bool:
    return isinstance(value, int | float) and math.isfinite(value) and value > 0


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
