"""Writing output files safely: atomically, never over an input, with provenance."""

from __future__ import annotations

import contextlib
import os
import re
import sys
from collections.abc import Iterator

from pxr import Sdf, Tf, Usd

from motiongraph.core.atomic import atomic_file
from motiongraph.core.errors import StageFileError

USD_EXTENSIONS = ".usd, .usda and .usdc"


def check_output_path(output: str, input_file: str | None = None) -> None:
    """Refuse, before any work, an output that cannot be written: not a USD file name,
    the input file itself, a folder, or in a folder that cannot be made. (check_not_input
    then refuses any other file the input uses, once the stage is open.)"""
    check_usd_name(output)
    target = os.path.realpath(output)
    if input_file is not None and target == os.path.realpath(input_file):
        raise StageFileError(
            f"{output}: is the input stage; input files are never written, choose another "
            "output path"
        )
    if os.path.isdir(target):
        raise StageFileError(f"{output}: is a folder; name the file to write")
    folder = os.path.dirname(target)
    while not os.path.exists(folder):
        folder = os.path.dirname(folder)
    if not os.path.isdir(folder):
        raise StageFileError(f"{output}: cannot be made, {folder} is not a folder")
    if not os.access(folder, os.W_OK | os.X_OK):
        raise StageFileError(f"{output}: cannot be made, {folder} is not writable")


def check_usd_name(output: str) -> None:
    """Refuse an output file name USD cannot write a layer to."""
    extension = os.path.splitext(output)[1].lstrip(".")
    if extension == "usdz":  # a package: USD makes one of finished files, not as a layer
        raise StageFileError(
            f"{output}: a .usdz package cannot be written as a layer; valid extensions are "
            f"{USD_EXTENSIONS} (package the result afterwards, e.g. with "
            "UsdUtils.CreateNewUsdzPackage)"
        )
    if not extension or Sdf.FileFormat.FindByExtension(extension) is None:
        raise StageFileError(
            f"{output}: not a USD file name; valid extensions are {USD_EXTENSIONS}"
        )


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
    output: str,
    command: str,
    keys: tuple[str, ...],
    overwrite: bool,
    stage_file: str,
    foreign: tuple[str, ...] = (),
) -> None:
    """Refuse to replace an existing file that is not an output of `command` (its
    customLayerData lacks a motiongraph:<key> of keys, or has one of `foreign`, which
    another command writes), unless overwrite is given: -o with a typo must not clobber
    someone's layer, or a long compose. A file the input stage at stage_file uses is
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
    other = [key for key in foreign if f"motiongraph:{key}" in data]
    if other:
        made_by = data.get("motiongraph:command") or "another motiongraph command"
        raise StageFileError(
            f"{output}: exists and is an output of `{made_by}`, not of `motiongraph "
            f"{command}`; choose another path, or pass --overwrite to replace it"
        )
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
    check_usd_name(output)
    extension = os.path.splitext(output)[1]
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
