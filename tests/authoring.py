"""Authoring any property with any type on a saved test stage, through Sdf (Usd's API
refuses a value of the wrong type; a user's text file does not)."""

from __future__ import annotations

import hashlib
from pathlib import Path

from pxr import Sdf


def author_attribute(
    file: Path,
    prim: str,
    name: str,
    type_name: Sdf.ValueTypeName,
    values: dict,
    uniform: bool = False,
) -> None:
    """Replace prim's property `name` in file's root layer by an attribute of type_name;
    values maps a time code (None: the default) to a value."""
    layer = Sdf.Layer.FindOrOpen(str(file))
    spec = layer.GetPrimAtPath(prim)
    if name in spec.properties:
        spec.RemoveProperty(spec.properties[name])
    author_values(layer, spec, name, type_name, values, uniform)
    layer.Save()


def author_values(
    layer: Sdf.Layer, spec, name: str, type_name, values: dict, uniform: bool = False
) -> None:
    """A new attribute `name` of type_name on prim spec, with values by time code (None:
    the default)."""
    variability = Sdf.VariabilityUniform if uniform else Sdf.VariabilityVarying
    attr = Sdf.AttributeSpec(spec, name, type_name, variability)
    for t, value in values.items():
        if t is None:
            attr.default = value
        else:
            layer.SetTimeSample(attr.path, t, value)


def author_relationship(file: Path, prim: str, name: str, targets: list[str]) -> None:
    """Replace prim's property `name` by a relationship to targets."""
    layer = Sdf.Layer.FindOrOpen(str(file))
    spec = layer.GetPrimAtPath(prim)
    if name in spec.properties:
        spec.RemoveProperty(spec.properties[name])
    rel = Sdf.RelationshipSpec(spec, name)
    for target in targets:
        rel.targetPathList.Append(Sdf.Path(target))
    layer.Save()


def file_hashes(folder: Path) -> dict[str, str]:
    """Every file under folder by relative path, with its SHA-256: to show inputs untouched."""
    return {
        str(path.relative_to(folder)): hashlib.sha256(path.read_bytes()).hexdigest()
        for path in sorted(folder.rglob("*"))
        if path.is_file()
    }
