"""Writing output files safely: atomically, never over an input, with provenance."""

from __future__ import annotations

import contextlib
import os
import sys
from collections.abc import Iterator

from pxr import Sdf, Tf, Usd

from motiongraph.atomic import atomic_file
from motiongraph.errors import StageFileError


def check_not_input(output: str, stage: Usd.Stage) -> None:
    """Refuse to write over the input stage or any file it uses."""
    target = os.path.realpath(output)
    for layer in stage.GetUsedLayers():
        if layer.realPath and os.path.realpath(layer.realPath) == target:
            raise StageFileError(
                f"{output}: is a file the input stage uses ({layer.identifier}); input files "
                "are never written, choose another output path"
            )


def check_replaceable(
    output: str, command: str, keys: tuple[str, ...], overwrite: bool, stage_file: str
) -> None:
    """Refuse to replace an existing file that is not an output of `command` (its
    customLayerData lacks a motiongraph:<key> of keys), unless overwrite is given: -o with
    a typo must not clobber someone's layer. A file the input stage at stage_file uses is
    refused as such (check_not_input; with overwrite, the writing refuses it later)."""
    if overwrite or not os.path.lexists(output):
        return
    if os.path.isdir(output):
        raise StageFileError(f"{output}: is a folder; give a file name for -o")
    try:
        header = Sdf.Layer.OpenAsAnonymous(output, metadataOnly=True)
    except Tf.ErrorException:
        header = None
    data = (header.customLayerData or {}) if header is not None else {}
    missing = [key for key in keys if f"motiongraph:{key}" not in data]
    if missing:
        from motiongraph.usd.read import open_stage  # (read does not import this module)

        check_not_input(output, open_stage(stage_file))  # the more telling refusal
        what = (
            "cannot be read as USD"
            if header is None
            else f"has no motiongraph:{missing[0]} in its customLayerData"
        )
        raise StageFileError(
            f"{output}: exists and is not an output of `motiongraph {command}` ({what}); "
            "choose another path, or pass --overwrite to replace it"
        )


@contextlib.contextmanager
def atomic_layer(output: str) -> Iterator[Sdf.Layer]:
    """A new layer that lands at `output` only if the block completes.

    It is written under a temporary name in the output's folder (same file format, taken
    from the extension; the folder is made if needed) and renamed over `output`; on any
    error the temporary file is removed and an existing `output` is left as it was.
    """
    extension = os.path.splitext(output)[1]
    if Sdf.FileFormat.FindByExtension(extension.lstrip(".")) is None:
        raise StageFileError(
            f"{output}: not a USD file name; valid extensions are .usd, .usda and .usdc"
        )
    with atomic_file(output) as temporary:
        layer = Sdf.Layer.CreateAnonymous(extension)
        yield layer
        if not layer.Export(temporary):
            raise StageFileError(f"{output}: could not be written")


def provenance(command: str, stage: Usd.Stage, **extra: object) -> dict:
    """customLayerData recording how an output was made."""
    from motiongraph import CONTRACT_VERSION, __version__

    data = {
        "motiongraph:version": __version__,
        "motiongraph:contractVersion": CONTRACT_VERSION,
        "motiongraph:command": command,
        "motiongraph:input": stage.GetRootLayer().identifier,
        "motiongraph:python": sys.version.split()[0],
    }
    data.update({f"motiongraph:{key}": value for key, value in extra.items()})
    return data


def relative_path(target: str, output: str) -> str:
    """target as a path relative to output's folder, "./" or "../" first (absolute when no
    relative path exists, e.g. on another drive)."""
    try:
        path = os.path.relpath(os.path.abspath(target), os.path.dirname(os.path.abspath(output)))
    except ValueError:
        return os.path.abspath(target).replace(os.sep, "/")
    path = path.replace(os.sep, "/")
    return path if path.startswith("../") else "./" + path
