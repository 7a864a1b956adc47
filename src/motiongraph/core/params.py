"""Checks shared by the method's parameter dataclasses."""

from __future__ import annotations

import dataclasses


def check_non_negative(params) -> None:
    """Every parameter is a number >= 0 (ints where the default is one)."""
    for field in dataclasses.fields(params):
        value = getattr(params, field.name)
        kind = type(field.default)
        if isinstance(value, bool) or not isinstance(value, (int, float) if kind is float else int):
            raise TypeError(
                f"The {field.name!r} parameter must be {'a number' if kind is float else 'an int'}"
                f" >= 0. Got {value!r} instead."
            )
        if not value >= 0:
            raise ValueError(f"The {field.name!r} parameter must be >= 0. Got {value!r} instead.")
