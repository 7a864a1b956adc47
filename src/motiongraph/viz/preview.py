"""Library call behind `motiongraph preview`: a quick look at an output of compose.

It renders the instances of chosen output frames with the software renderer of
motiongraph.viz.render (flat Lambert shading of each mesh's displayColor under a fixed key
light, z-buffered), draws the force arrows and path routes on top as guide lines, and writes

- FILE.png with one frame: that frame;
- FILE.png with several frames: a contact sheet, the frames row by row (render.sheet_grid);
- FILE.gif: an animation of the frames, at the stage's frame rate times the frame step.

The stage's other visible meshes (ground, scatter regions) are drawn too. Without a camera
prim the view frames the box over the frames rendered of the five instances nearest the
middle of the field (all of them when there are fewer; SceneGeometry.readable_bounds),
looking down at 35 degrees from the front the stage's up axis implies (frame_bounds),
the same camera for every frame; a named UsdGeom.Camera is evaluated at each frame. Pillow
(a dependency) encodes the images; the file is written under a temporary name in its
folder and renamed when complete.
"""

from __future__ import annotations

import os
import re
import time
from collections.abc import Callable, Sequence

import numpy as np

from motiongraph.core.atomic import atomic_file
from motiongraph.core.errors import ParameterError
from motiongraph.usd.scene_geometry import SceneGeometry
from motiongraph.viz import render
from motiongraph.viz.camera import camera_from_prim, frame_bounds, key_light
from motiongraph.viz.pillow import pillow_image

FORMATS = {".png": "PNG", ".gif": "GIF"}
DEFAULT_SIZE = (960, 540)
MAX_SIDE = 8192  # pixels, per frame
MAX_SHEET_PIXELS = 100_000_000
ARROW_SHARE = 0.12  # an arrow of strength 1 is this share of the scene box's diagonal
LABEL_COLOUR = (30, 30, 30)
_FRAMES = re.compile(r"^\s*(-?\d+)\s*(?::\s*(-?\d+)\s*(?::\s*(-?\d+)\s*)?)?$")
_SIZE = re.compile(r"^\s*(\d+)\s*[xX]\s*(\d+)\s*$")


def parse_frames(text: str) -> list[int]:
    """'A:B:STEP' (B included; STEP 1 when left out) or 'N' -> the time codes."""
    found = _FRAMES.match(str(text))
    if not found:
        raise ParameterError(
            f"The 'frames' parameter must look like A:B or A:B:STEP (B included), e.g. "
            f"1:48:4. Got {text!r} instead."
        )
    first, last, step = found.groups()
    first = int(first)
    last = first if last is None else int(last)
    step = 1 if step is None else int(step)
    if step < 1 or last < first:
        raise ParameterError(
            f"The 'frames' parameter must have A <= B and STEP >= 1. Got {text!r} instead."
        )
    return list(range(first, last + 1, step))


def parse_size(text: str) -> tuple[int, int]:
    """'WxH' -> (W, H)."""
    found = _SIZE.match(str(text))
    if not found:
        raise ParameterError(
            f"The 'size' parameter must look like WxH, e.g. 960x540. Got {text!r} instead."
        )
    return _check_size((int(found.group(1)), int(found.group(2))))


def preview(
    output: str | os.PathLike,
    file: str | os.PathLike,
    frames: int | Sequence[int] | None = None,
    camera: str | None = None,
    size: tuple[int, int] = DEFAULT_SIZE,
    *,
    guides: bool = True,
    scenery: bool = True,
    progress: Callable[[str], None] = lambda message: None,
    prim: str | None = None,
) -> dict:
    """Render frames of `output` (a compose output, or a shot over one: `prim` is where a
    shot references it) into `file` (.png or .gif).

    frames: a time code, several, or None for the output's first. camera: a UsdGeom.Camera
    in the output stage, or None for the default view. guides: draw the arrows and routes.
    scenery: draw the stage's other meshes (ground, regions). Returns a JSON-ready summary
    of what was drawn, how, and in how many seconds; its 'cameras' (one per frame) are
    Camera.to_dict() descriptions, which project takes to find where a world point lands.
    """
    clock = time.perf_counter()
    image_module = pillow_image("preview")
    file = os.fspath(file)
    extension = _check_file(file)
    size = _check_size(size)
    geometry = SceneGeometry(output, prim)
    geometry.draw_scenery = scenery
    times = _check_times(frames, geometry)
    if extension == ".png":
        _check_sheet(len(times), size)
    rendered = _render(geometry, times, camera, size, guides, progress)
    cameras, counts, seconds = rendered["cameras"], rendered["counts"], rendered["seconds"]
    seconds["read"] += time.perf_counter() - clock - rendered["elapsed"]
    start = time.perf_counter()
    kind, image_size = _write_images(
        file, extension, image_module, rendered["images"], times, size, geometry
    )
    seconds["write"] = time.perf_counter() - start
    return {
        "file": file,
        "output": geometry.file,
        "format": FORMATS[extension].lower(),
        "kind": kind,
        "frames": [float(t) for t in times],
        "size": list(size),
        "imageSize": [int(image_size[0]), int(image_size[1])],
        "grid": list(render.sheet_grid(len(times))) if kind == "contactSheet" else [1, 1],
        "upAxis": geometry.up_axis,
        "cameraPrim": camera,
        "camera": cameras[0],
        "cameras": cameras,
        "instances": max(c[0] for c in counts),
        "triangles": max(c[1] for c in counts),
        "arrowLength": rendered["arrowLength"],
        "seconds": {**seconds, "total": time.perf_counter() - clock},
        "secondsPerFrame": (seconds["read"] + seconds["render"]) / len(times),
    }


def _write_images(
    file: str,
    extension: str,
    image_module,
    images: list[np.ndarray],
    times: list[float],
    size: tuple[int, int],
    geometry: SceneGeometry,
) -> tuple[str, tuple[int, int]]:
    """Write the rendered frames as one picture, a labelled contact sheet or a GIF; the
    kind of image and its size."""
    if extension == ".gif":
        _write_animation(file, image_module, images, times, geometry.time_codes_per_second)
        return "animation", size
    kind = "frame" if len(images) == 1 else "contactSheet"
    picture = image_module.fromarray(
        images[0] if len(images) == 1 else _label(render.contact_sheet(images), times, size)
    )
    _write(file, picture, "PNG")
    return kind, picture.size


def _check_file(file: str) -> str:
    """The image file's extension, once it is one preview writes."""
    extension = os.path.splitext(file)[1].lower()
    if extension not in FORMATS:
        raise ParameterError(
            f"{file}: preview writes .png (a frame or a contact sheet) or .gif (an "
            f"animation); got {extension or 'no extension'!r}"
        )
    return extension


def _check_sheet(count: int, size: tuple[int, int]) -> None:
    """Refuse a contact sheet too large to hold in memory."""
    if count < 2:
        return
    width, height = render.sheet_size(count, size)
    if width * height > MAX_SHEET_PIXELS:
        raise ParameterError(
            f"a contact sheet of {count} frames at {size[0]}x{size[1]} would be "
            f"{width}x{height} pixels; give fewer frames (a larger STEP) or a smaller size"
        )


def _write_animation(file: str, image_module, images, times: list[float], rate: float) -> None:
    """An animated GIF of the frames, each shown for its share of the output's time."""
    step = float(np.median(np.diff(times))) if len(times) > 1 else 1.0
    duration = int(round(1000.0 * step / rate))
    pictures = [image_module.fromarray(image) for image in images]
    _write(
        file,
        pictures[0],
        "GIF",
        save_all=True,
        append_images=pictures[1:],
        duration=max(duration, 20),
        loop=0,
    )


def render_frames(
    output: str | os.PathLike,
    frames: int | Sequence[int] | None = None,
    camera: str | None = None,
    size: tuple[int, int] = DEFAULT_SIZE,
    *,
    guides: bool = True,
    progress: Callable[[str], None] = lambda message: None,
) -> tuple[list[np.ndarray], dict]:
    """Render frames of `output` (a compose output) as preview does, without writing a file:
    the (H, W, 3) uint8 images, one per frame, and a summary: frames, size, upAxis,
    cameras (Camera.to_dict() each), instances and triangles (most in one frame)."""
    size = _check_size(size)
    geometry = SceneGeometry(output)
    times = _check_times(frames, geometry)
    rendered = _render(geometry, times, camera, size, guides, progress)
    counts = rendered["counts"]
    return rendered["images"], {
        "output": geometry.file,
        "frames": [float(t) for t in times],
        "size": list(size),
        "upAxis": geometry.up_axis,
        "cameras": rendered["cameras"],
        "instances": max(c[0] for c in counts),
        "triangles": max(c[1] for c in counts),
    }


def _render(
    geometry: SceneGeometry,
    times: list[float],
    camera: str | None,
    size: tuple[int, int],
    guides: bool,
    progress: Callable[[str], None],
) -> dict:
    """The frames at `times`: images, cameras, (instances, triangles) per frame, the arrow
    length, seconds (read, render) and the elapsed seconds in all."""
    clock = time.perf_counter()
    fixed = None
    if camera is not None:
        geometry.camera(camera, times[0])  # a bad prim fails before any work
    bounds = geometry.readable_bounds(times)
    if bounds is None:  # nothing visible: frame the guides' neighbourhood
        bounds = (np.full(3, -1.0), np.full(3, 1.0))
    lo, hi = bounds
    arrow_length = ARROW_SHARE * max(float(np.linalg.norm(hi - lo)), 1e-6)
    if camera is None:
        fixed = frame_bounds(lo, hi, geometry.up_axis, size)
    light = key_light(geometry.up_axis)
    seconds = {"read": time.perf_counter() - clock, "render": 0.0}

    images, cameras, counts = [], [], []
    for n, t in enumerate(times):
        start = time.perf_counter()
        triangles, colours, instances = geometry.triangles(t)
        segments, segment_colours = (
            geometry.guide_lines(t, arrow_length) if guides else (None, None)
        )
        view = fixed or camera_from_prim(geometry.camera(camera, t), size)
        middle = time.perf_counter()
        images.append(render.render(view, triangles, colours, segments, segment_colours, light))
        seconds["read"] += middle - start
        seconds["render"] += time.perf_counter() - middle
        cameras.append(view.to_dict())
        counts.append((instances, len(triangles)))
        progress(f"frame {t:g} ({n + 1}/{len(times)}): {len(triangles)} triangles")

    return {
        "images": images,
        "cameras": cameras,
        "counts": counts,
        "arrowLength": arrow_length,
        "seconds": seconds,
        "elapsed": time.perf_counter() - clock,
    }


def _check_size(size: Sequence[int]) -> tuple[int, int]:
    values = tuple(size) if isinstance(size, Sequence) and not isinstance(size, str) else ()
    if len(values) != 2 or not all(
        isinstance(v, int | np.integer) and 1 <= v <= MAX_SIDE for v in values
    ):
        raise ParameterError(
            f"The 'size' parameter must be two ints (width, height) in [1, {MAX_SIDE}]. "
            f"Got {size!r} instead."
        )
    return int(values[0]), int(values[1])


def _check_times(frames: int | Sequence[int] | None, geometry: SceneGeometry) -> list[float]:
    if frames is None:
        return [geometry.start]
    values = [frames] if np.ndim(frames) == 0 else list(frames)
    if not values:
        raise ParameterError("The 'frames' parameter must hold at least one time code.")
    times = []
    for value in values:
        if isinstance(value, bool) or not isinstance(value, int | float | np.number):
            raise ParameterError(
                f"The 'frames' parameter must hold time codes (numbers). Got {value!r} instead."
            )
        t = float(value)
        if not (np.isfinite(t) and geometry.start <= t <= geometry.end):
            raise ParameterError(
                f"{geometry.file}: frame {value:g} is outside its time codes "
                f"{geometry.start:g}..{geometry.end:g}"
            )
        times.append(t)
    return times


def _label(sheet: np.ndarray, times: list[float], size: tuple[int, int]) -> np.ndarray:
    """Write each tile's time code in its top-left corner."""
    from PIL import Image, ImageDraw

    picture = Image.fromarray(sheet)
    draw = ImageDraw.Draw(picture)
    columns, _ = render.sheet_grid(len(times))
    for n, t in enumerate(times):
        row, column = divmod(n, columns)
        left = column * (size[0] + render.SHEET_GAP)
        top = row * (size[1] + render.SHEET_GAP)
        draw.text((left + 6, top + 4), f"{t:g}", fill=LABEL_COLOUR)
    return np.asarray(picture)


def _write(file: str, picture, image_format: str, **options) -> None:
    with atomic_file(file) as temporary:
        picture.save(temporary, format=image_format, **options)
