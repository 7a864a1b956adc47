"""What a compose run keeps beside its chunks so that the next run can redo only what an
edit touched: the settings, each template's analysis, and per instance its chunk, placement,
constraint curve and plans.

It is one .npz file in the run folder (numpy arrays and a JSON header; no pickles, so
loading runs no code). A file that is missing, from another version or unreadable is no
earlier result: the run composes afresh.
"""

from __future__ import annotations

import dataclasses
import io
import json
import os
import zipfile
from dataclasses import dataclass

import numpy as np

from motiongraph.analysis import GroupGraph, MotionGraphLayer
from motiongraph.core.atomic import atomic_file
from motiongraph.scene.instance import Instance
from motiongraph.synthesis.plans import GroupPlan

STATE_NAME = "state.npz"
STATE_VERSION = 4


@dataclass(frozen=True)
class Record:
    """One instance as a run composed it."""

    template: str
    chunk: int  # index into RunState.chunks
    scale: float
    translations: np.ndarray  # (L, 3)
    yaws: np.ndarray  # (L,)
    constraint: np.ndarray  # (L, 3)
    plans: list[GroupPlan]

    @staticmethod
    def of(instance: Instance, chunk: int, plans: list[GroupPlan]) -> Record:
        return Record(
            instance.template,
            chunk,
            float(instance.scale),
            np.asarray(instance.translations, np.float64),
            np.asarray(instance.yaws, np.float64),
            np.asarray(instance.constraint, np.float64),
            plans,
        )


@dataclass(frozen=True)
class RunState:
    input: str  # the input stage's real path
    settings: dict  # the values the run used (seed, frames, weights, rate, start)
    templates: dict[str, str]  # each template's edits.template_hash
    analyses: dict[str, MotionGraphLayer]
    records: dict[str, Record]  # by instance name
    chunks: list[str]  # chunk file names, in the run folder


def save_state(path: str, state: RunState) -> None:
    header = {
        "version": STATE_VERSION,
        "input": state.input,
        "settings": state.settings,
        "templates": state.templates,
        "chunks": state.chunks,
        "analyses": {},
        "records": {},
    }
    arrays: dict[str, np.ndarray] = {}
    for t, (template, layer) in enumerate(state.analyses.items()):
        header["analyses"][template], entry_arrays = analysis_entry(layer, f"a{t}")
        arrays.update(entry_arrays)
    for n, (name, record) in enumerate(state.records.items()):
        key = f"r{n}"
        header["records"][name] = {
            "key": key,
            "template": record.template,
            "chunk": record.chunk,
            "scale": record.scale,
            "plans": [_scalars(plan) for plan in record.plans],
        }
        arrays[f"{key}.translations"] = record.translations
        arrays[f"{key}.yaws"] = record.yaws
        arrays[f"{key}.constraint"] = record.constraint
        for g, plan in enumerate(record.plans):
            arrays.update(_arrays(f"{key}.{g}", plan))
    with atomic_file(path) as temporary:
        _write_npz(temporary, {"header": np.array(json.dumps(header)), **arrays})


def analysis_entry(layer: MotionGraphLayer, key: str) -> tuple[dict, dict[str, np.ndarray]]:
    """A template's analysis as a JSON header entry and arrays named after `key`."""
    entry = {
        "key": key,
        "template": layer.template,
        "data_hash": layer.data_hash,
        "components": layer.components,
        "groups": [_scalars(group) for group in layer.groups],
    }
    arrays = {f"{key}.times": layer.times, f"{key}.labels": layer.labels}
    for g, group in enumerate(layer.groups):
        arrays.update(_arrays(f"{key}.{g}", group))
    return entry, arrays


def analysis_from(entry: dict, arrays: dict[str, np.ndarray]) -> MotionGraphLayer:
    """What analysis_entry made, read back."""
    key = entry["key"]
    groups = tuple(
        GroupGraph(**_read(arrays, f"{key}.{g}", GroupGraph), **scalars)
        for g, scalars in enumerate(entry["groups"])
    )
    return MotionGraphLayer(
        template=entry["template"],
        data_hash=entry["data_hash"],
        times=arrays[f"{key}.times"],
        labels=arrays[f"{key}.labels"],
        components=entry["components"],
        groups=groups,
    )


def write_npz(path: str, header: dict, arrays: dict[str, np.ndarray]) -> None:
    """header (as JSON) and the arrays into path, atomically, the same bytes for the same
    data."""
    with atomic_file(path) as temporary:
        _write_npz(temporary, {"header": np.array(json.dumps(header)), **arrays})


def read_npz(path: str) -> tuple[dict, dict[str, np.ndarray]]:
    """What write_npz wrote (OSError, ValueError, KeyError or zipfile.BadZipFile else)."""
    with np.load(path, allow_pickle=False) as data:
        header = json.loads(str(data["header"]))
        return header, {key: data[key] for key in data.files if key != "header"}


# Every member's zip date: np.savez stamps the time of writing, and the same run must give
# the same bytes (pipelines cache outputs by content).
ZIP_DATE = (1980, 1, 1, 0, 0, 0)


def _write_npz(path: str, arrays: dict[str, np.ndarray]) -> None:
    """What np.savez writes (uncompressed .npy members), with fixed member dates."""
    with zipfile.ZipFile(path, "w", zipfile.ZIP_STORED, allowZip64=True) as archive:
        for name, array in arrays.items():
            buffer = io.BytesIO()
            np.lib.format.write_array(buffer, np.asanyarray(array), allow_pickle=False)
            info = zipfile.ZipInfo(f"{name}.npy", date_time=ZIP_DATE)
            info.external_attr = 0o644 << 16
            archive.writestr(info, buffer.getvalue())


def load_state(path: str) -> RunState | None:
    """The state at path, or None when there is none this version can use."""
    if not os.path.isfile(path):
        return None
    try:
        header, arrays = read_npz(path)
        if header.get("version") != STATE_VERSION:
            return None
        return _state(header, arrays)
    except (OSError, ValueError, KeyError, TypeError, zipfile.BadZipFile):
        return None


def _state(header: dict, arrays: dict[str, np.ndarray]) -> RunState:
    analyses = {
        template: analysis_from(entry, arrays) for template, entry in header["analyses"].items()
    }
    records = {}
    for name, entry in header["records"].items():
        key = entry["key"]
        records[name] = Record(
            template=entry["template"],
            chunk=entry["chunk"],
            scale=entry["scale"],
            translations=arrays[f"{key}.translations"],
            yaws=arrays[f"{key}.yaws"],
            constraint=arrays[f"{key}.constraint"],
            plans=[
                GroupPlan(**_read(arrays, f"{key}.{g}", GroupPlan), **scalars)
                for g, scalars in enumerate(entry["plans"])
            ],
        )
    return RunState(
        header["input"],
        header["settings"],
        header["templates"],
        analyses,
        records,
        header["chunks"],
    )


def _fields(kind: type) -> list[dataclasses.Field]:
    return list(dataclasses.fields(kind))


def _arrays(key: str, item: object) -> dict[str, np.ndarray]:
    return {
        f"{key}.{f.name}": getattr(item, f.name)
        for f in _fields(type(item))
        if isinstance(getattr(item, f.name), np.ndarray)
    }


def _scalars(item: object) -> dict:
    values = {f.name: getattr(item, f.name) for f in _fields(type(item))}
    return {
        name: value.item() if isinstance(value, np.generic) else value
        for name, value in values.items()
        if not isinstance(value, np.ndarray)
    }


def _read(arrays: dict[str, np.ndarray], key: str, kind: type) -> dict[str, np.ndarray]:
    found = ((f.name, f"{key}.{f.name}") for f in _fields(kind))
    return {name: arrays[full] for name, full in found if full in arrays}
