"""Files that appear whole or not at all: every output motiongraph writes goes through here."""

from __future__ import annotations

import contextlib
import filecmp
import os
import secrets
from collections.abc import Iterator

from motiongraph.core.errors import StageFileError


@contextlib.contextmanager
def atomic_file(output: str | os.PathLike) -> Iterator[str]:
    """A temporary path, beside `output` and with its extension, that is renamed over
    `output` when the block completes.

    The folder is made if needed. On any error the temporary file is removed, a folder made
    for this write goes too, and an existing `output` is left as it was; an OSError becomes
    a one-line StageFileError naming `output`. A write whose bytes are those of the file
    already at `output` leaves that file alone (its modification time too): a run with
    nothing new to say changes nothing on disk.
    """
    output = os.fspath(output)
    folder = os.path.dirname(os.path.abspath(output))
    created = not os.path.isdir(folder)
    try:
        os.makedirs(folder, exist_ok=True)
        temporary = _new_file(folder, f".{os.path.basename(output)}.", os.path.splitext(output)[1])
    except OSError as error:
        raise StageFileError(f"{output}: cannot be written ({error.strerror})") from None
    try:
        yield temporary
        if not _same_bytes(temporary, output):
            os.replace(temporary, output)
    except OSError as error:
        raise StageFileError(f"{output}: cannot be written ({error.strerror or error})") from None
    finally:
        if os.path.exists(temporary):
            os.remove(temporary)
        if created and not os.listdir(folder):
            os.rmdir(folder)


def _new_file(folder: str, prefix: str, suffix: str) -> str:
    """Create an empty file with a fresh name, with the permissions of any new file (the
    umask's; tempfile.mkstemp would give 0600, and the rename would keep them)."""
    while True:
        path = os.path.join(folder, prefix + secrets.token_hex(4) + suffix)
        try:
            os.close(os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666))
        except FileExistsError:
            continue
        return path


def _same_bytes(a: str, b: str) -> bool:
    return (
        os.path.isfile(b)
        and os.path.getsize(a) == os.path.getsize(b)
        and filecmp.cmp(a, b, shallow=False)
    )
