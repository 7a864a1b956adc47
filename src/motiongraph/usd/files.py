"""Writing output files safely: atomically, never over an input, with provenance."""

from __future__ import annotations

import contextlib
import os
import sys
from collections.abc import Iterator

from pxr import Sdf, Usd

from motiongraph.core.atomic import atomic_file
from motiongraph.core.errors import StageFileError


def check_not_input(output: str, stage: Usd.Stage) -> None:
    """Refuse to write over the input stage or any file it uses."""
    target = os.path.realpath(output)
    for layer in stage.GetUsedLayers():
        if layer.realPath and os.path.realpath(layer.realPath) == target:
            raise StageFileError(
                f"{output}: is a file the input stage uses ({layer.identifier}); input files "
                "are never written, choose another output path"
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
