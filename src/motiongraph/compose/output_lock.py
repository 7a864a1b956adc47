"""One compose at a time into one output: a second compose into the same OUT, while the
first reads its earlier run and writes the new one, refuses with one line instead of
interleaving with it.

The lock is an flock on a hidden file beside OUT (.<name>.lock), removed when the run
ends. The kernel releases the lock when its process dies, so a file left by kill -9 never
blocks a later run. Where fcntl is missing (Windows) runs are not locked.
"""

from __future__ import annotations

import contextlib
import os
import sys
from collections.abc import Iterator

from motiongraph.core.errors import StageFileError

if sys.platform == "win32":
    fcntl = None
else:
    import fcntl


def lock_path(output: str | os.PathLike) -> str:
    output = os.path.abspath(os.fspath(output))
    return os.path.join(os.path.dirname(output), f".{os.path.basename(output)}.lock")


@contextlib.contextmanager
def output_lock(output: str | os.PathLike) -> Iterator[None]:
    """Hold OUT's lock for the block; StageFileError at once when another run holds it."""
    if fcntl is None:
        yield
        return
    path = lock_path(output)
    folder = os.path.dirname(path)
    made = not os.path.isdir(folder)
    try:
        os.makedirs(folder, exist_ok=True)
        fd = _acquire(path, output)
    except OSError as error:
        _remove_if_empty(folder, made)
        raise StageFileError(f"{output}: cannot be locked ({error.strerror})") from None
    except StageFileError:
        _remove_if_empty(folder, made)
        raise
    try:
        yield
    finally:
        # Unlinked before it is unlocked: a run that opened the old file then finds it
        # replaced (see _acquire) and locks the new one.
        with contextlib.suppress(FileNotFoundError):
            os.unlink(path)
        fcntl.flock(fd, fcntl.LOCK_UN)
        os.close(fd)
        _remove_if_empty(folder, made)


def _acquire(path: str, output: str | os.PathLike) -> int:
    while True:
        fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o666)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(fd)
            raise StageFileError(
                f"{output}: another compose is writing it now (it holds {path}); wait for "
                "it to finish, or choose another output"
            ) from None
        except BaseException:
            os.close(fd)
            raise
        try:
            same = os.path.samestat(os.fstat(fd), os.stat(path))
        except FileNotFoundError:
            same = False
        if same:
            return fd
        os.close(fd)  # the holder removed it as we opened it: lock the new one


def _remove_if_empty(folder: str, made: bool) -> None:
    if made:
        with contextlib.suppress(OSError):
            os.rmdir(folder)
