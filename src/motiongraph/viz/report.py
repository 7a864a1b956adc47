"""Library call behind `motiongraph report`: one self-contained HTML page about an output of
compose.

The page holds, per template, its vertex groups drawn on its rest pose (each triangle in the
colour of the group of its first vertex) and each group's transition cost matrix (greyscale,
darker is cheaper, the graph's kept transitions as red pixels); for up to three instances,
the template frame each group plays over the output frames, and the constraint beside the
feature each group plays (length and horizontal angle); the evaluate table and its notes;
and three preview frames spread over the output. Every image is a PNG in a base64 data URI
and the CSS is inline; the one script only counts, on load, the images that decoded
(body data-images / data-total), for automated checks. The file is written under a
temporary name in its folder and renamed when complete.
"""

from __future__ import annotations

import base64
import html
import io
import os
import time
from collections.abc import Callable

import numpy as np

from motiongraph.analysis import MotionGraphLayer
from motiongraph.analysis.transitions import cost_matrix
from motiongraph.compose.analyze_stage import analysis_of
from motiongraph.compose.run_state import STATE_NAME, load_state
from motiongraph.core.atomic import atomic_file
from motiongraph.core.errors import ParameterError
from motiongraph.measure.evaluate import VARIANTS, evaluate, read_output, sections
from motiongraph.measure.figures import FIGURES
from motiongraph.usd.run_folder import earlier_run
from motiongraph.usd.scene_geometry import fan_triangles
from motiongraph.viz import render
from motiongraph.viz.camera import frame_bounds, key_light
from motiongraph.viz.pillow import pillow_image
from motiongraph.viz.preview import render_frames

MAX_INSTANCES = 3  # instances whose source frames and constraints are plotted
PREVIEW_FRAMES = 3
PREVIEW_SIZE = (640, 360)
GROUPS_SIZE = (480, 320)
MATRIX_SIDE = 400  # cost matrices are downsampled to at most this many pixels a side
PLOT_SIZE = (560, 180)
PLOT_MARGIN = 8  # pixels
LABEL_LEFT = 44  # pixels left of a plot's axis for the y tick labels...
LABEL_BOTTOM = 14  # ...and below it for the x ones
TICK_LENGTH = 4
TICKS = 5  # about this many ticks an axis
AXIS_COLOUR = (90, 90, 90)
CONSTRAINT_COLOUR = (20, 20, 20)
MARK_COLOUR = (230, 30, 30)
# sRGB colours of vertex groups, in turn
PALETTE = (
    (31, 119, 180),
    (255, 127, 14),
    (44, 160, 44),
    (148, 103, 189),
    (140, 86, 75),
    (227, 119, 194),
    (188, 189, 34),
    (23, 190, 207),
    (214, 39, 40),
    (127, 127, 127),
)
VARIANT_TITLES = {"method": "method", "loop": "loop", "oneGroup": "one group"}
CSS = """
body { font-family: sans-serif; margin: 24px; color: #222; max-width: 1200px; }
h1 { font-size: 1.5em; } h2 { font-size: 1.25em; margin-top: 1.6em; }
h3 { font-size: 1.05em; margin-bottom: 0.3em; }
figure { display: inline-block; margin: 6px 12px 12px 0; vertical-align: top; }
figcaption { font-size: 0.85em; color: #555; max-width: 560px; }
img { border: 1px solid #ccc; }
img.matrix { image-rendering: pixelated; }
table { border-collapse: collapse; margin: 8px 0 16px; font-size: 0.9em; }
th, td { border: 1px solid #ccc; padding: 3px 8px; text-align: right; }
th:first-child, td:first-child { text-align: left; }
.swatch { display: inline-block; width: 0.9em; height: 0.9em; vertical-align: middle;
  margin: 0 3px 0 8px; border: 1px solid #888; }
"""
SCRIPT = (
    "window.addEventListener('load', function () {"
    " var images = Array.prototype.slice.call(document.images);"
    " document.body.dataset.total = images.length;"
    " document.body.dataset.images = images.filter("
    "function (i) { return i.complete && i.naturalWidth > 0; }).length; });"
)


def report(
    output: str | os.PathLike,
    file: str | os.PathLike,
    progress: Callable[[str], None] = lambda message: None,
) -> dict:
    """Write the HTML report of `output` (a compose output) to `file` (.html). Returns a
    JSON-ready summary: file, output, templates, groups, instances (plotted), images,
    bytes and seconds. `progress` is told each part done."""
    clock = time.perf_counter()
    pillow_image("report")  # fail early without Pillow
    file = os.fspath(file)
    if os.path.splitext(file)[1].lower() not in (".html", ".htm"):
        raise ParameterError(f"{file}: report writes an .html file")
    progress(f"report of {os.fspath(output)}: reading it")
    out = read_output(output)  # read once: evaluate and every section use it
    layers = _analyses(out)
    parts = (  # each makes (html lines, images)
        ("templates", lambda: _template_sections(out, layers)),
        ("instances", lambda: _instance_sections(out)),
        ("evaluation", lambda: (["<h2>Evaluation</h2>", _evaluation(evaluate(out))], 0)),
        ("preview", lambda: _preview_section(out)),
    )
    made = []
    for done, (name, make) in enumerate(parts, start=1):
        made.append(make())
        progress(f"report {done}/{len(parts)}: {name} done ({time.perf_counter() - clock:.1f} s)")
    page = _header(out)
    for lines, _ in made:
        page += lines
    page += [f"<script>{SCRIPT}</script>", "</body></html>"]
    text = "\n".join(page) + "\n"
    _write(file, text)
    return {
        "file": file,
        "output": out.file,
        "templates": len(out.data.templates),
        "groups": sum(layer.group_count for layer in layers.values()),
        "instances": min(len(out.instances), MAX_INSTANCES),
        "images": sum(images for _, images in made),
        "bytes": len(text.encode()),
        "seconds": time.perf_counter() - clock,
    }


def _header(out) -> list[str]:
    return [
        "<!DOCTYPE html>",
        '<html lang="en"><head><meta charset="utf-8">',
        f"<title>motiongraph report: {_e(os.path.basename(out.file))}</title>",
        f"<style>{CSS}</style></head><body>",
        f"<h1>motiongraph report: {_e(out.file)}</h1>",
        f"<p>{len(out.instances)} instances &times; {out.frames} frames at "
        f"{out.data.time_codes_per_second:g} fps, seed {out.settings.seed}; input "
        f"{_e(out.input_file)}.</p>",
    ]


def _analyses(out) -> dict[str, MotionGraphLayer]:
    """Each template's analysis as the run stored it (its state.npz) while it is current
    for the template, else the cache's, else made again."""
    folder = earlier_run(out.file)
    state = load_state(os.path.join(folder, STATE_NAME)) if folder else None
    stored = state.analyses if state else {}
    analyses = {}
    for path, template in out.data.templates.items():
        analyses[path] = analysis_of(template, stored.get(path))
    return analyses


def _template_sections(out, layers: dict[str, MotionGraphLayer]) -> tuple[list[str], int]:
    """Each template's vertex groups and cost matrices."""
    page = ["<h2>Templates: vertex groups and transition cost matrices</h2>"]
    images = 0
    for path, template in out.data.templates.items():
        layer = layers[path]
        count = len(layer.groups)
        page.append(f"<h3>{_e(path)}: {count} vertex group{'s' if count != 1 else ''}</h3>")
        page.append(f"<p>{_legend(count)}</p>")
        picture = _groups_image(template, layer.labels, out.data.up_axis)
        if picture is not None:
            page.append(
                _figure(
                    picture,
                    f"{path} at its first frame ({template.times[0]:g}), each triangle in "
                    "the colour of its first vertex's group",
                )
            )
            images += 1
        else:
            page.append("<p>(not a mesh: no faces to draw)</p>")
        for g, graph in enumerate(layer.groups):
            if graph.static:
                page.append(f"<p>group {g}: static, no cost matrix</p>")
                continue
            page.append(_matrix_figure(template, g, graph))
            images += 1
    return page, images


def _matrix_figure(template, g: int, graph) -> str:
    picture, side = _matrix_image(template, graph)
    return _figure(
        picture,
        f"group {g} ({graph.vertices.size} vertices): cost D between template "
        f"frames {template.times[0] + template.window:g}.."
        f"{template.times[0] + template.window + side - 1:g} (row: the frame "
        f"replaced, column: the frame played; darker is cheaper), "
        f"{graph.sources.size} kept transitions in red",
        css="matrix",
        width=200 if side < 200 else None,
    )


def _instance_sections(out) -> tuple[list[str], int]:
    """Source frames and constraint against played feature for the first few instances."""
    page = ["<h2>Instances</h2>"]
    images = 0
    up_axis = out.data.up_axis
    for inst in out.instances[:MAX_INSTANCES]:
        template = out.data.templates[inst.template]
        frames = _source_frames(out, inst.name)  # (L, G) time codes
        count = frames.shape[1]
        page.append(f"<h3>{_e(inst.name)} ({_e(inst.template)})</h3>")
        page.append(f"<p>{_legend(count)}</p>")
        x = out.times
        series = [(x, frames[:, g], _colour(g)) for g in range(count)]
        picture, (y0, y1) = plot(series)
        page.append(
            _figure(
                picture,
                f"source frames: x = output frame {x[0]:g}..{x[-1]:g}, y = template frame "
                f"{y0:g}..{y1:g}, one line per group",
            )
        )
        played = [template.features[frames[:, g] - int(template.times[0])] for g in range(count)]
        for title, measure, unit in (
            ("length", _length, ""),
            ("horizontal angle", lambda v: _angle(v, up_axis), " degrees"),
        ):
            series = [(x, measure(inst.constraint), CONSTRAINT_COLOUR)]
            series += [(x, measure(f), _colour(g)) for g, f in enumerate(played)]
            picture, (y0, y1) = plot(series)
            page.append(
                _figure(
                    picture,
                    f"{title} of the constraint (black) and of the feature each group plays: "
                    f"x = output frame {x[0]:g}..{x[-1]:g}, y = {y0:.3g}..{y1:.3g}{unit}",
                )
            )
        images += 3
    return page, images


def _preview_section(out) -> tuple[list[str], int]:
    page = ["<h2>Preview</h2>"]
    times = np.unique(np.linspace(out.times[0], out.times[-1], PREVIEW_FRAMES).round())
    at = [out.reader.stage_time(t) for t in times]  # (a shot's time, through its offset)
    frames, _ = render_frames(out.file, at, size=PREVIEW_SIZE)
    for t, picture in zip(times, frames, strict=True):
        page.append(_figure(picture, f"frame {t:g}"))
    return page, len(frames)


# ---------------------------------------------------------------------------- images


def _groups_image(template, labels: np.ndarray, up_axis: str) -> np.ndarray | None:
    """The template's first frame, each triangle in its first vertex's group colour."""
    if template.face_vertex_counts is None or template.face_vertex_indices is None:
        return None
    corners, _ = fan_triangles(template.face_vertex_counts, template.face_vertex_indices)
    if not len(corners):
        return None
    indices = np.asarray(template.face_vertex_indices, dtype=np.int64)[corners]
    points = np.asarray(template.points[0], dtype=np.float64)
    triangles = points[indices]
    palette = np.array([_linear(_colour(g)) for g in range(int(labels.max()) + 1)])
    colours = palette[np.asarray(labels)[indices[:, 0]]]
    camera = frame_bounds(points.min(axis=0), points.max(axis=0), up_axis, GROUPS_SIZE)
    light = key_light(up_axis)
    return render.render(camera, triangles, colours, light=light, background=(255, 255, 255))


def _matrix_image(template, graph) -> tuple[np.ndarray, int]:
    """A group's cost matrix D in greyscale (log scale, darker is cheaper), its kept
    transitions in red, at most MATRIX_SIDE pixels a side; and D's side before that."""
    n = template.window
    points = template.points[:, graph.vertices]
    cost, _ = cost_matrix(points, n)
    side = cost.shape[0]
    shown = np.log1p(np.maximum(cost, 0.0))
    top = float(shown.max()) or 1.0
    grey = np.round(255 * shown / top).astype(np.uint8)
    step = max(1, -(-side // MATRIX_SIDE))
    grey = grey[::step, ::step]
    image = np.repeat(grey[:, :, None], 3, axis=2)
    rows = np.asarray(graph.sources, dtype=np.int64) + 1 - n
    columns = np.asarray(graph.targets, dtype=np.int64) - n
    inside = (rows >= 0) & (rows < side) & (columns >= 0) & (columns < side)
    image[rows[inside] // step, columns[inside] // step] = MARK_COLOUR
    return image, side


def plot(
    series: list[tuple[np.ndarray, np.ndarray, tuple[int, int, int]]],
    size: tuple[int, int] = PLOT_SIZE,
) -> tuple[np.ndarray, tuple[float, float]]:
    """Polylines (x, y, sRGB colour) on a white (H, W, 3) uint8 image with axis lines on
    the left and bottom, ticks at round values and their labels; NaN in y breaks a line.
    Returns the image and its y range."""
    width, height = size
    image = np.full((height, width, 3), 255, dtype=np.uint8)
    xs = np.concatenate([np.asarray(x, dtype=np.float64) for x, _, _ in series])
    ys = np.concatenate([np.asarray(y, dtype=np.float64) for _, y, _ in series])
    ys = ys[np.isfinite(ys)]
    x0, x1 = float(xs.min()), float(xs.max())
    y0, y1 = (float(ys.min()), float(ys.max())) if ys.size else (0.0, 1.0)
    if x1 == x0:
        x1 = x0 + 1.0
    if y1 == y0:
        y0, y1 = y0 - 0.5, y1 + 0.5
    m = PLOT_MARGIN
    left, right = m + LABEL_LEFT, width - 1 - m
    top, bottom = m, height - 1 - m - LABEL_BOTTOM
    image[top : bottom + 1, left - 1] = AXIS_COLOUR
    image[bottom + 1, left - 1 : right + 1] = AXIS_COLOUR
    for x, y, colour in series:
        px = left + (np.asarray(x, dtype=np.float64) - x0) / (x1 - x0) * (right - left)
        py = bottom - (np.asarray(y, dtype=np.float64) - y0) / (y1 - y0) * (bottom - top)
        _polyline(image, px, py, colour)
    image = _ticks(image, (x0, x1), (y0, y1), (left, right, top, bottom))
    return image, (y0 + 0.0, y1 + 0.0)  # + 0.0: no '-0' in labels


def nice_ticks(lo: float, hi: float, count: int = TICKS) -> np.ndarray:
    """About `count` round values in [lo, hi], 1, 2 or 5 times a power of ten apart."""
    span = hi - lo
    if not (np.isfinite(span) and span > 0):
        return np.array([lo])
    raw = span / max(count, 1)
    power = 10.0 ** np.floor(np.log10(raw))
    step = next(m * power for m in (1, 2, 5, 10) if m * power >= raw * (1 - 1e-9))
    first = np.ceil(lo / step - 1e-9) * step
    return np.arange(first, hi + step * 1e-9, step) + 0.0  # + 0.0: no -0


def _tick_text(value: float, ticks: np.ndarray) -> str:
    step = float(np.diff(ticks).min()) if len(ticks) > 1 else 1.0
    decimals = max(0, int(-np.floor(np.log10(step)))) if step > 0 else 0
    return f"{value:.{decimals}f}"


def _ticks(image: np.ndarray, xs: tuple, ys: tuple, box: tuple) -> np.ndarray:
    """Tick marks outside the axes at round values, each with its label."""
    from PIL import Image, ImageDraw

    (x0, x1), (y0, y1), (left, right, top, bottom) = xs, ys, box
    picture = Image.fromarray(image)
    draw = ImageDraw.Draw(picture)
    ticks = nice_ticks(x0, x1)
    for value in ticks:
        px = round(left + (value - x0) / (x1 - x0) * (right - left))
        draw.line([(px, bottom + 1), (px, bottom + 1 + TICK_LENGTH)], fill=AXIS_COLOUR)
        text = _tick_text(value, ticks)
        x_left, _, x_right, _ = draw.textbbox((0, 0), text)
        width = x_right - x_left
        column = min(max(px - width // 2, 0), image.shape[1] - width)
        draw.text((column, bottom + 2 + TICK_LENGTH), text, fill=AXIS_COLOUR)
    ticks = nice_ticks(y0, y1)
    for value in ticks:
        py = round(bottom - (value - y0) / (y1 - y0) * (bottom - top))
        draw.line([(left - 2 - TICK_LENGTH, py), (left - 2, py)], fill=AXIS_COLOUR)
        text = _tick_text(value, ticks)
        x_left, y_top, x_right, y_bottom = draw.textbbox((0, 0), text)
        row = min(max(py - (y_bottom - y_top) // 2 - y_top, 0), image.shape[0] - y_bottom)
        draw.text((left - 4 - TICK_LENGTH - (x_right - x_left), row), text, fill=AXIS_COLOUR)
    return np.asarray(picture).copy()


def _polyline(image: np.ndarray, px: np.ndarray, py: np.ndarray, colour) -> None:
    """Draw consecutive points' segments, 2 pixels thick; a segment with NaN is skipped."""
    if px.size == 1:
        px, py = np.repeat(px, 2), np.repeat(py, 2)
    a = np.stack([px[:-1], py[:-1]], axis=1)
    b = np.stack([px[1:], py[1:]], axis=1)
    good = np.isfinite(a).all(axis=1) & np.isfinite(b).all(axis=1)
    a, b = a[good], b[good]
    if not len(a):
        return
    steps = np.ceil(np.abs(b - a).max(axis=1)).astype(np.int64) + 1
    owner = np.repeat(np.arange(len(a)), steps)
    share = (np.arange(steps.sum()) - np.repeat(np.cumsum(steps) - steps, steps)) / np.maximum(
        steps[owner] - 1, 1
    )
    xy = a[owner] + share[:, None] * (b[owner] - a[owner])
    height, width = image.shape[:2]
    for dx, dy in ((0, 0), (1, 0), (0, 1), (1, 1)):
        column = np.round(xy[:, 0]).astype(np.int64) + dx
        row = np.round(xy[:, 1]).astype(np.int64) + dy
        ok = (column >= 0) & (column < width) & (row >= 0) & (row < height)
        image[row[ok], column[ok]] = colour


def png_uri(image: np.ndarray) -> str:
    """A data:image/png;base64 URI of an (H, W, 3) uint8 image."""
    buffer = io.BytesIO()
    pillow_image("report").fromarray(np.ascontiguousarray(image)).save(buffer, format="PNG")
    return "data:image/png;base64," + base64.b64encode(buffer.getvalue()).decode("ascii")


# ---------------------------------------------------------------------------- data


def _source_frames(out, name: str) -> np.ndarray:
    """(L, G) the template time codes an instance's groups play at the output times."""
    return out.reader.samples(name, out.times)[1]


def _length(vectors: np.ndarray) -> np.ndarray:
    return np.linalg.norm(np.asarray(vectors, dtype=np.float64), axis=1)


def _angle(vectors: np.ndarray, up_axis: str) -> np.ndarray:
    """Degrees about the up axis in the horizontal plane, NaN at a wrap (breaks the line)
    and where the horizontal part is zero."""
    v = np.asarray(vectors, dtype=np.float64)
    across, depth = (v[:, 0], v[:, 1]) if up_axis == "Z" else (v[:, 0], -v[:, 2])
    angle = np.degrees(np.arctan2(depth, across))
    angle[np.hypot(across, depth) < 1e-9] = np.nan
    angle[1:][np.abs(np.diff(angle)) > 180.0] = np.nan
    return angle


# ---------------------------------------------------------------------------- html


def _evaluation(result: dict) -> str:
    parts = [
        "<p>Lower is better, except for coverage (higher); transitions per minute and edge "
        "strain have no better side.</p>"
    ]
    for title, entry in sections(result):
        rows = [
            f"<h3>{_e(title)}</h3>",
            '<table class="evaluate"><tr><th>figure</th>'
            + "".join(f"<th>{VARIANT_TITLES[v]}</th>" for v in VARIANTS)
            + "</tr>",
        ]
        for key, label, _, form in FIGURES:
            cells = ["-" if entry[v][key] is None else form.format(entry[v][key]) for v in VARIANTS]
            rows.append(
                f"<tr><td>{_e(label)}</td>" + "".join(f"<td>{_e(c)}</td>" for c in cells) + "</tr>"
            )
        rows.append("</table>")
        parts += rows
    notes = result["notes"]
    parts.append("<h3>Notes</h3>")
    parts.append(
        "<ul>" + "".join(f"<li>{_e(note)}</li>" for note in notes) + "</ul>"
        if notes
        else "<p>none: the method beats both baselines on every figure</p>"
    )
    return "\n".join(parts)


def _figure(image: np.ndarray, caption: str, css: str = "", width: int | None = None) -> str:
    height, image_width = image.shape[:2]
    shown = width or image_width
    shown_height = round(height * shown / image_width)
    return (
        f'<figure><img src="{png_uri(image)}" width="{shown}" height="{shown_height}"'
        + (f' class="{css}"' if css else "")
        + f' alt="{_e(caption)}"><figcaption>{_e(caption)}</figcaption></figure>'
    )


def _legend(count: int) -> str:
    return "".join(
        f'<span class="swatch" style="background: rgb{_colour(g)}"></span>group {g}'
        for g in range(count)
    )


def _colour(group: int) -> tuple[int, int, int]:
    return PALETTE[group % len(PALETTE)]


def _linear(colour: tuple[int, int, int]) -> np.ndarray:
    c = np.asarray(colour, dtype=np.float64) / 255.0
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)


def _e(text) -> str:
    return html.escape(str(text), quote=True)


def _write(file: str, text: str) -> None:
    with atomic_file(file) as temporary, open(temporary, "w", encoding="utf-8") as stream:
        stream.write(text)
