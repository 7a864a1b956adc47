"""Writing output files safely: atomically, never over an input, with provenance."""

from __future__ import annotations

import contextlib
import os
import re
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
        export_quietly(layer, temporary, output)


def export_quietly(layer: Sdf.Layer, path: str, output: str) -> None:
    """layer.Export(path), or a one-line StageFileError naming `output` and the cause (a
    full disk, a quota, an I/O error). USD's own diagnostics are trapped while it writes:
    a failed crate write posts thousands of them."""
    if not hasattr(Tf, "DiagnosticTrap"):  # older usd-core: its errors are printed
        try:
            written = layer.Export(path)
        except Tf.ErrorException as error:
            raise StageFileError(
                f"{output}: cannot be written ({write_cause(str(error))})"
            ) from None
        if not written:
            raise StageFileError(f"{output}: cannot be written")
        return
    with Tf.DiagnosticTrap() as trap:
        try:
            written, failure = layer.Export(path), ""
        except Tf.ErrorException as error:
            written, failure = False, str(error)
        messages = [failure, *(e.commentary for e in trap.GetErrors())]
        trap.Clear()
    if not written or any(messages):
        cause = next((write_cause(m) for m in messages if m), "USD reported no cause")
        raise StageFileError(f"{output}: cannot be written ({cause})")


def write_cause(text: str) -> str:
    """The operating system's reason in a USD write error ("No space left on device"), else
    its first message."""
    found = re.search(r"[Ee]rror occurred writing file: ([^'\n]+)", text)
    if found:
        return found.group(1).strip().rstrip(".")
    for line in text.splitlines():
        quoted = re.search(r" : '(.*)'\s*$", line)
        if quoted or line.strip():
            return (quoted.group(1) if quoted else line.strip())[:200]
    return "unknown error"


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
