"""The files a stage is made of, for `compose --watch`, and reloading those USD holds."""

from __future__ import annotations

import contextlib
import os

from pxr import Sdf, Tf, UsdUtils


def watched_files(file: str) -> list[str]:
    """The stage's root file and every layer and asset it depends on (sublayers, references,
    payloads, clips, textures...); the root alone while it does not read."""
    files = {os.path.abspath(file)}
    try:
        layers, assets, _ = UsdUtils.ComputeAllDependencies(Sdf.AssetPath(os.fspath(file)))
    except Exception:  # a broken stage: watch its root until it reads again
        return sorted(files)
    files.update(os.path.abspath(layer.realPath) for layer in layers if layer.realPath)
    files.update(os.path.abspath(asset) for asset in assets if asset)
    return sorted(files)


def reload_layers(files: list[str]) -> None:
    """Reload the layers USD still holds whose files changed on disk (it would otherwise
    compose their old contents)."""
    for path in files:
        layer = Sdf.Layer.Find(path)
        if layer is not None:  # unreadable now: opening the stage reports it in one line
            with contextlib.suppress(Tf.ErrorException):
                layer.Reload()
