"""One compose run's folder of chunk layers beside OUT, and its clean-up.

Atomicity. Every layer is written under a temporary name in its folder and renamed when
complete (files.atomic_layer). A run as a whole is made atomic by versioning: OutputFiles
gives each run a fresh folder run-<inputs hash> inside the data folder (a number is
appended while an earlier run's folder of that name still exists), and the chunks go there.
The root is written last; its rename is the moment the new output replaces the old one. Until
then the previous root and its run folder are untouched, so a run that fails at any point
(its run folder is then removed) leaves the previous output exactly as it was. Once the new
root is in place, every other run folder in the data folder (the previous run's, and any left
by a run that was killed) is removed. Renaming many chunk files into fixed names was the
alternative; it has a window in which the old root points at a mix of old and new chunks.

Same inputs, same bytes. A run that had to take a numbered folder because run-<hash> held
the earlier result ends under run-<hash> all the same, so the root names the same files:
when that folder holds the same files byte for byte, it is kept as it was and the new one
goes (OutputFiles.settle, before the root is written; a root whose bytes are unchanged is
not rewritten either, so a re-run with nothing to do changes no file); otherwise, once the
new root is in place, its files are linked under run-<hash> and the root is pointed there
(each step leaves a root whose layers all exist). Chunk layers are listed last chunk first:
USD orders a prim's children from its weakest layer up, so the instances, put into chunks in
name order, compose in name order.
"""

from __future__ import annotations

import filecmp
import os
import shutil
import warnings
from collections.abc import Sequence

from pxr import Sdf, Tf, Usd

from motiongraph.core.atomic import atomic_file
from motiongraph.core.errors import MotionGraphWarning, StageFileError
from motiongraph.usd.files import check_not_input, export_quietly, relative_path
from motiongraph.usd.run_files import is_own_run

DATA_FOLDER_SUFFIX = ".motiongraph"
RUN_PREFIX = "run-"
CHUNK_NAME = "chunk_{index:04d}.usdc"


def data_folder(output: str | os.PathLike) -> str:
    """The folder beside OUT that holds its chunk layers: OUT's file name + .motiongraph."""
    output = os.path.abspath(os.fspath(output))
    return output + DATA_FOLDER_SUFFIX


class OutputFiles:
    """The files of one compose run into OUT, and their clean-up (see the module docstring).

        with OutputFiles(out, stage) as files:
            paths = [files.chunk_path(i) for i in range(chunk_count)]
            ...  # write_chunk(paths[i], ...), in worker processes if you like
            write_root(out, stage, paths, ...)

    When the block ends, whether by an exception or not: if the root on disk is this run's,
    every other run folder is removed; otherwise this run's folder is removed and the
    previous output is as it was. Stop the workers before the block ends.
    """

    def __init__(self, output: str | os.PathLike, stage: Usd.Stage, run_name: str = "") -> None:
        self.output = os.path.abspath(os.fspath(output))
        self.folder = data_folder(self.output)
        self.run_folder: str | None = None
        # Named for the run's inputs, so the same inputs give the same file names; a
        # number is added only while a folder of that name is still in use, and the run
        # ends under the name all the same (settle, and __exit__).
        self.run_name = run_name or "0"
        self.own_folder = os.path.join(self.folder, RUN_PREFIX + self.run_name[:12])
        self._created: list[str] = []
        check_not_input(self.output, stage)
        inside = os.path.realpath(self.folder) + os.sep
        for layer in stage.GetUsedLayers():
            if layer.realPath and os.path.realpath(layer.realPath).startswith(inside):
                raise StageFileError(
                    f"{output}: the input stage uses {layer.realPath}, inside the output's "
                    f"data folder {self.folder}; choose another output path"
                )

    def __enter__(self) -> OutputFiles:
        self._created = _make_folders(self.folder)
        attempt = 0
        while self.run_folder is None:
            suffix = f"-{attempt}" if attempt else ""
            attempt += 1
            candidate = os.path.join(self.folder, RUN_PREFIX + self.run_name[:12] + suffix)
            try:
                os.mkdir(candidate)
            except FileExistsError:
                continue
            except OSError as error:
                self._remove_created()
                raise StageFileError(f"{candidate}: cannot be made ({error.strerror})") from None
            self.run_folder = candidate
        return self

    def settle(self, chunk_paths: Sequence[str]) -> list[str]:
        """The chunk paths for the root to name, once this run's files are all written: when
        this run took a numbered folder because its own name held the earlier result, and
        that holds the same files byte for byte, the earlier folder serves, untouched, and
        this run's goes."""
        chunk_paths = [os.fspath(path) for path in chunk_paths]
        own = self.own_folder
        if self.run_folder in (None, own) or not _same_files(self.run_folder, own):
            return chunk_paths
        _remove_tree(self.run_folder)
        self.run_folder = own
        return [os.path.join(own, os.path.basename(path)) for path in chunk_paths]

    def remove_temporaries(self) -> None:
        """Remove the temporary files (a dot before the name, see core/atomic.py) of chunk
        writes that never finished in this run's folder: a worker lost mid-write, whose task
        then ran again elsewhere. Only once every task of the run has ended."""
        for entry in os.listdir(self.run_folder):
            if entry.startswith("."):
                os.remove(os.path.join(self.run_folder, entry))

    def chunk_path(self, index: int) -> str:
        """The file of chunk number `index` in this run."""
        if self.run_folder is None:
            raise RuntimeError("OutputFiles.chunk_path is for use inside its `with` block")
        return os.path.join(self.run_folder, CHUNK_NAME.format(index=index))

    def __exit__(self, *exc_info: object) -> None:
        if self.run_folder is None:
            return
        if self.landed():
            for entry in os.listdir(self.folder):
                old = os.path.join(self.folder, entry)
                # only run folders compose made: never a user's file or folder
                if entry.startswith(RUN_PREFIX) and old != self.run_folder and is_own_run(old):
                    _remove_tree(old)
            if self.run_folder != self.own_folder:
                self._move_to_own_name()
        else:
            _remove_tree(self.run_folder)
            self._remove_created()
        self.run_folder = None

    def landed(self) -> bool:
        """Whether the root on disk at OUT is this run's: it sublayers a chunk of this run."""
        return self.run_folder is not None and self.landed_in(self.run_folder)

    def _move_to_own_name(self) -> None:
        """After the root landed on a numbered folder (the one of the run's own name held a
        different earlier result, now removed): link the files under the own name, point
        the root there, remove the numbered folder. A failure leaves the numbered run, and
        a folder of the own name that compose did not make (a user's) is never touched."""
        numbered, own = self.run_folder, self.own_folder
        if os.path.lexists(own):  # not compose's (cleanup removed its own): left as it is
            return
        try:
            os.mkdir(own)
            for entry in sorted(os.listdir(numbered)):
                link_file(os.path.join(numbered, entry), os.path.join(own, entry))
            _point_root(self.output, numbered, own)
        except (OSError, StageFileError) as error:
            warnings.warn(
                f"{own}: could not take the run's files ({error}); they stay in {numbered}",
                MotionGraphWarning,
                stacklevel=3,
            )
            if os.path.isdir(own) and not self.landed_in(own):
                _remove_tree(own)
            return
        self.run_folder = own
        _remove_tree(numbered)

    def landed_in(self, folder: str) -> bool:
        """Whether the root on disk at OUT sublayers a chunk in `folder`."""
        if not os.path.isfile(self.output):
            return False
        try:
            header = Sdf.Layer.OpenAsAnonymous(self.output, metadataOnly=True)
        except Tf.ErrorException:
            return False
        if header is None:
            return False
        base = os.path.dirname(self.output)
        inside = os.path.realpath(folder) + os.sep
        return any(
            os.path.realpath(os.path.join(base, path)).startswith(inside)
            for path in header.subLayerPaths
        )

    def _remove_created(self) -> None:
        for folder in reversed(self._created):
            if os.path.isdir(folder) and not os.listdir(folder):
                os.rmdir(folder)
        self._created = []


def earlier_run(output: str | os.PathLike) -> str | None:
    """The run folder of the result now at OUT (the folder of its chunks), or None."""
    output = os.path.abspath(os.fspath(output))
    if not os.path.isfile(output):
        return None
    try:
        header = Sdf.Layer.OpenAsAnonymous(output, metadataOnly=True)
    except Tf.ErrorException:
        return None
    inside = os.path.realpath(data_folder(output)) + os.sep
    for path in header.subLayerPaths if header else []:
        folder = os.path.dirname(os.path.realpath(os.path.join(os.path.dirname(output), path)))
        if (folder + os.sep).startswith(inside) and os.path.isdir(folder):
            return folder
    return None


def link_file(source: str, target: str) -> int:
    """An earlier run's file at target as well (a hard link where the file system has them,
    else a copy, made atomically); returns its size."""
    try:
        os.link(source, target)
    except OSError:
        with atomic_file(target) as temporary:
            shutil.copyfile(source, temporary)
    return os.path.getsize(target)


def _same_files(a: str, b: str) -> bool:
    """Whether folders a and b hold the same file names with the same bytes."""
    if not (os.path.isdir(a) and os.path.isdir(b)):
        return False
    names = sorted(os.listdir(a))
    if names != sorted(os.listdir(b)):
        return False
    for name in names:
        x, y = os.path.join(a, name), os.path.join(b, name)
        if not (os.path.isfile(x) and os.path.isfile(y)):
            return False
        if not (os.path.samefile(x, y) or filecmp.cmp(x, y, shallow=False)):
            return False
    return True


def _point_root(output: str, old: str, new: str) -> None:
    """Rewrite the root layer at output (atomically) so that its sublayers in folder old
    name the files of the same names in folder new."""
    layer = Sdf.Layer.OpenAsAnonymous(output)
    if layer is None:
        raise StageFileError(f"{output}: cannot be read back")
    base = os.path.dirname(output)
    old = os.path.realpath(old)
    paths = []
    for path in layer.subLayerPaths:
        full = os.path.realpath(os.path.join(base, path))
        if os.path.dirname(full) == old:
            path = relative_path(os.path.join(new, os.path.basename(full)), output)
        paths.append(path)
    layer.subLayerPaths = paths
    with atomic_file(output) as temporary:
        export_quietly(layer, temporary, output)


def _make_folders(folder: str) -> list[str]:
    """Make folder and its missing parents; return those made, outermost first."""
    missing = []
    current = folder
    while not os.path.isdir(current):
        missing.append(current)
        current = os.path.dirname(current)
    try:
        os.makedirs(folder, exist_ok=True)
    except OSError as error:
        raise StageFileError(f"{folder}: cannot be made ({error.strerror})") from None
    return list(reversed(missing))


def _remove_tree(folder: str) -> None:
    try:
        shutil.rmtree(folder)
    except FileNotFoundError:
        pass
    except OSError as error:
        warnings.warn(
            f"{folder}: could not be removed ({error.strerror}); the next run into this output "
            "removes it",
            MotionGraphWarning,
            stacklevel=3,
        )
