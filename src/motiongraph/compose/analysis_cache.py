"""Analyses kept across stages, in the user's cache folder, by the hash of what they depend
on (analysis.data_hash: the template's data and the analysis settings).

A stage that uses a template some earlier run analysed, whatever stage that was, reuses
that analysis. The folder is $MOTIONGRAPH_CACHE_DIR, else $XDG_CACHE_HOME/motiongraph,
else ~/.cache/motiongraph; one .npz per analysis (run_state's format, no pickles). It is
bounded: past MAX_BYTES the least recently used go. A cache that cannot be read or written
is no error: the analysis is computed, as without one.
"""

from __future__ import annotations

import contextlib
import dataclasses
import os
import zipfile

from motiongraph.analysis import MotionGraphLayer
from motiongraph.compose.run_state import analysis_entry, analysis_from, read_npz, write_npz
from motiongraph.core.errors import MotionGraphError

MAX_BYTES = 1 << 30  # 1 GiB: hundreds of templates (the sample flags' analysis is ~1 MB)
CACHE_VERSION = 1


def cache_folder() -> str:
    folder = os.environ.get("MOTIONGRAPH_CACHE_DIR")
    if not folder:
        base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
        folder = os.path.join(base, "motiongraph")
    return os.path.join(folder, "analyses")


def _file(data_hash: str) -> str:
    return os.path.join(cache_folder(), f"{data_hash}.npz")


def load(template: str, data_hash: str) -> MotionGraphLayer | None:
    """The cached analysis of that data, as the analysis of `template`; None if none."""
    path = _file(data_hash)
    try:
        header, arrays = read_npz(path)
        if header.get("version") != CACHE_VERSION:
            return None
        layer = analysis_from(header["analysis"], arrays)
        os.utime(path)  # recently used: the last to go
    except (OSError, ValueError, KeyError, TypeError, zipfile.BadZipFile):
        return None
    if layer.data_hash != data_hash:
        return None
    return dataclasses.replace(layer, template=template)


def store(layer: MotionGraphLayer) -> None:
    """Keep the analysis; then, past MAX_BYTES, drop the least recently used."""
    entry, arrays = analysis_entry(layer, "a")
    with contextlib.suppress(OSError, MotionGraphError):  # (read-only or full: no cache)
        write_npz(_file(layer.data_hash), {"version": CACHE_VERSION, "analysis": entry}, arrays)
        _bound(cache_folder())


def _bound(folder: str) -> None:
    files = []
    for name in os.listdir(folder):
        if name.endswith(".npz"):
            info = os.stat(os.path.join(folder, name))
            files.append((info.st_mtime_ns, info.st_size, name))
    total = sum(size for _, size, _ in files)
    for _, size, name in sorted(files):
        if total <= MAX_BYTES:
            break
        with contextlib.suppress(OSError):
            os.remove(os.path.join(folder, name))
            total -= size
