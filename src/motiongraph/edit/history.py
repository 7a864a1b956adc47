"""Undo and redo of the edit layer, without limit in a session.

Every edit writes the layer whole (usd/arrow_keys.py), so a state of the edit is the layer's
bytes, or its absence before the first edit. Undo writes back the state before; redo the
state after. Both go through the same atomic write as the edits, so a state the contract
accepted is the only thing ever written.
"""

from __future__ import annotations

import os

from motiongraph.core.atomic import atomic_file


class LayerHistory:
    def __init__(self, file: str | os.PathLike) -> None:
        self.file = os.fspath(file)
        self._undo: list[tuple[bytes | None, str]] = []  # (state before, what the edit did)
        self._redo: list[tuple[bytes | None, str]] = []  # (state after, what the edit did)

    def state(self) -> bytes | None:
        try:
            with open(self.file, "rb") as f:
                return f.read()
        except FileNotFoundError:
            return None

    def done(self, before: bytes | None, what: str) -> None:
        """Record an edit made since `before` was taken."""
        self._undo.append((before, what))
        self._redo.clear()

    @property
    def can_undo(self) -> bool:
        return bool(self._undo)

    @property
    def can_redo(self) -> bool:
        return bool(self._redo)

    def undo(self) -> str:
        """Restore the state before the last edit; returns what that edit did."""
        before, what = self._undo.pop()
        self._redo.append((self.state(), what))
        self._restore(before)
        return what

    def redo(self) -> str:
        after, what = self._redo.pop()
        self._undo.append((self.state(), what))
        self._restore(after)
        return what

    def _restore(self, state: bytes | None) -> None:
        if state is None:
            if os.path.exists(self.file):
                os.remove(self.file)
            return
        with atomic_file(self.file) as temporary, open(temporary, "wb") as f:
            f.write(state)
