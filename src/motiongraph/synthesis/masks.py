"""Output frames as masks (N, L) or (L,): the runs, windows and margins a pass re-solves."""

from __future__ import annotations

import numpy as np


def dilate(mask: np.ndarray, reach: int) -> np.ndarray:
    """mask (N, L) grown by `reach` frames both ways."""
    out = mask.copy()
    for shift in range(1, reach + 1):
        out[:, shift:] |= mask[:, :-shift]
        out[:, :-shift] |= mask[:, shift:]
    return out


def free_frames(active: np.ndarray, hold: int) -> np.ndarray:
    """The active frames less a hold next to frozen ones: a new walk may change those, and
    the blends of its transitions stay inside the active frames."""
    frozen = np.pad(~active, ((0, 0), (hold, hold)))
    return active & ~dilate(frozen, hold)[:, hold:-hold]


def runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """Each run [lo, hi) of true frames of mask (L,)."""
    edges = np.flatnonzero(np.diff(np.r_[0, mask.astype(np.int8), 0]))
    return [(int(lo), int(hi)) for lo, hi in zip(edges[::2], edges[1::2], strict=True)]


def windows(free: np.ndarray, window: int) -> list[tuple[int, int, int, int]]:
    """Windows [lo, hi) of at most `window` frames, half overlapping, that cover each run of
    free frames (L,); a run no longer than a window is one window. With each, its core
    [clo, chi): the frames nearer its middle than any other window's, so the cores tile
    the runs and a conflict is re-solved in the one window it sits best in."""
    result = []
    step = window // 2
    for start, stop in runs(free):
        los = list(range(start, max(start + 1, stop - window + step), step))
        for k, lo in enumerate(los):
            hi = min(stop, lo + window)
            clo = start if k == 0 else lo + step // 2
            chi = stop if k == len(los) - 1 else lo + step + step // 2
            result.append((lo, hi, clo, chi))
    return result


def stretches(free: np.ndarray, members: np.ndarray):
    """(lo, hi, instances) for every distinct run [lo, hi) of free frames of these instances."""
    found: dict[tuple[int, int], list[int]] = {}
    for n in np.flatnonzero(members):
        for run in runs(free[n]):
            found.setdefault(run, []).append(int(n))
    for (lo, hi), ns in sorted(found.items()):
        yield lo, hi, np.array(ns)


def row_mean(values: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """Per row, the mean of values where mask (0 where none)."""
    return (values * mask).sum(axis=1) / np.maximum(mask.sum(axis=1), 1)
