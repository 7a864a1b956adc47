"""Which folders in OUT.motiongraph/ are compose's own runs, so that cleanup removes those
and nothing else.

A run folder is named run-<hash>[-N] and holds only files compose writes there: its chunk
layers, its state.npz, and the temporary files of those while they are written (a run
stopped by kill -9 leaves them). A folder of that name that holds anything else, or that is
a link, is not compose's, and stays.
"""

from __future__ import annotations

import os
import re

RUN_PREFIX = "run-"
# chunk_0000.usdc, state.npz, and the temporaries of them that atomic_file (and USD's own
# safe writing inside it) name .<file name>.<random>...
OWN_FILE = re.compile(
    r"^\.?(?:chunk_\d{4,}\.usdc|state\.npz)$|^\.(?:chunk_\d{4,}\.usdc|state\.npz)\..+$"
)
CHUNK_FILE = re.compile(r"^chunk_\d{4,}\.usdc$")


def is_own_run(folder: str) -> bool:
    """Whether `folder` is a run folder that compose made (see the module docstring)."""
    if not os.path.basename(folder).startswith(RUN_PREFIX):
        return False
    if os.path.islink(folder) or not os.path.isdir(folder):
        return False
    try:
        entries = os.scandir(folder)
    except OSError:
        return False
    with entries:
        return all(
            entry.is_file(follow_symlinks=False) and OWN_FILE.match(entry.name) for entry in entries
        )
