"""Pillow, an optional dependency (the viz extra), imported where an image is written."""

from __future__ import annotations

from motiongraph.core.errors import MotionGraphError


def pillow_image(command: str):
    """PIL.Image, or an error naming the extra that installs it."""
    try:
        from PIL import Image
    except ImportError:
        raise MotionGraphError(
            f"{command} needs Pillow to write images: pip install 'motiongraph[viz]'"
        ) from None
    return Image
