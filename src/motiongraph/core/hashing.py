"""The hash of a run's inputs, which compose records and evaluate checks."""

from __future__ import annotations

import hashlib
import os


def inputs_hash(files: list[str], settings: dict) -> str:
    """A hash of every file the input stage uses and of the settings used."""
    digest = hashlib.sha256(repr(sorted(settings.items())).encode())
    for path in sorted(f for f in files if f and os.path.isfile(f)):
        with open(path, "rb") as handle:
            digest.update(hashlib.sha256(handle.read()).digest())
    return digest.hexdigest()
