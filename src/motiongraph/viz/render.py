"""A small software renderer for previews, in numpy only: a z-buffered rasterizer with
flat Lambert shading, guide lines drawn on top, and contact sheets. Cameras and projection
are in camera.py, with USD's conventions.

Pixel (row i, column j) has its centre at image coordinates (j + 0.5, i + 0.5), x to the
right and y down. Colours given to the renderer are linear (as displayColor is); images
come out as sRGB uint8 (H, W, 3).

Rasterization is vectorized, with no Python loop over pixels or triangles: a small triangle's
whole pixel box is tested at once with the other triangles whose boxes have the same size
class (powers of two in width and height), in batches; a large one is cut into scanlines,
each row's span of covered pixel centres found from where its barycentric coordinates cross
zero. Quantized inverse depth and triangle id are packed into one int64 per fragment, so
that np.maximum.at resolves the z-buffer (the nearest fragment wins).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from motiongraph.viz.camera import Camera, key_light, to_camera

BACKGROUND = (214, 221, 230)  # sRGB uint8
GUTTER = (60, 64, 70)  # between the tiles of a contact sheet
SHEET_GAP = 4  # pixels between tiles
AMBIENT = 0.35  # share of the light that does not depend on the surface's orientation
LINE_WIDTH = 2  # pixels
BATCH_PIXELS = 1 << 20  # pixel tests per rasterization batch
SMALL_BOX = 256  # pixels: triangles with larger boxes are rasterized by scanlines
_DEPTH_LEVELS = (1 << 30) - 1
_ID_BITS = 32


# ---------------------------------------------------------------------------- shading


def shade(
    triangles: np.ndarray,
    colours: np.ndarray,
    eye: np.ndarray,
    light: np.ndarray,
    ambient: float = AMBIENT,
) -> np.ndarray:
    """(T, 3) linear colours of flat, two-sided Lambert shading: each face turned toward
    the eye, lit by ambient + (1 - ambient) max(0, n . light)."""
    triangles = np.asarray(triangles, dtype=np.float64).reshape(-1, 3, 3)
    normal = np.cross(triangles[:, 1] - triangles[:, 0], triangles[:, 2] - triangles[:, 0])
    length = np.linalg.norm(normal, axis=1, keepdims=True)
    normal = np.divide(normal, length, out=np.zeros_like(normal), where=length > 0)
    toward_eye = np.asarray(eye, dtype=np.float64) - triangles.mean(axis=1)
    normal *= np.where(np.sum(normal * toward_eye, axis=1) < 0, -1.0, 1.0)[:, None]
    lambert = np.clip(normal @ np.asarray(light, dtype=np.float64), 0.0, 1.0)
    return (
        np.asarray(colours, dtype=np.float64).reshape(-1, 3)
        * (ambient + (1.0 - ambient) * lambert)[:, None]
    )


def to_srgb(linear: np.ndarray) -> np.ndarray:
    """Linear colours in [0, 1] -> sRGB uint8."""
    c = np.clip(np.asarray(linear, dtype=np.float64), 0.0, 1.0)
    encoded = np.where(c <= 0.0031308, 12.92 * c, 1.055 * np.power(c, 1 / 2.4) - 0.055)
    return np.round(encoded * 255).astype(np.uint8)


# ---------------------------------------------------------------------------- rasterization


def clip_near(triangles: np.ndarray, near: float) -> tuple[np.ndarray, np.ndarray]:
    """Camera-space triangles (T, 3, 3) cut at the plane depth = near: (T', 3, 3) and, for
    each, the index of the triangle it comes from. Wholly nearer triangles go; one with a
    corner too near becomes one or two triangles."""
    depth = -triangles[..., 2]
    inside = depth >= near
    count = inside.sum(axis=1)
    rows = np.arange(len(triangles))
    pieces, owners = [triangles[count == 3]], [rows[count == 3]]

    def cut(p: np.ndarray, q: np.ndarray) -> np.ndarray:
        dp, dq = -p[:, 2:3], -q[:, 2:3]
        return p + (near - dp) / (dq - dp) * (q - p)

    for kept, pick in ((1, np.argmax), (2, np.argmin)):
        which = np.flatnonzero(count == kept)
        if not which.size:
            continue
        odd = pick(inside[which], axis=1)  # the one vertex on its own side
        order = (odd[:, None] + np.arange(3)) % 3
        a, b, c = (triangles[which, order[:, k]] for k in range(3))
        if kept == 1:  # a is in front: one smaller triangle
            pieces.append(np.stack([a, cut(a, b), cut(a, c)], axis=1))
            owners.append(which)
        else:  # a is behind: the quad b, c, ca, ba as two triangles
            ba, ca = cut(b, a), cut(c, a)
            pieces += [np.stack([b, c, ca], axis=1), np.stack([b, ca, ba], axis=1)]
            owners += [which, which]
    return np.concatenate(pieces), np.concatenate(owners)


def rasterize(camera: Camera, triangles: np.ndarray) -> np.ndarray:
    """(H, W) the index of the nearest triangle covering each pixel centre, -1 where none
    does. triangles: (T, 3, 3) in world space."""
    width, height = camera.width, camera.height
    ids = np.full(width * height, -1, dtype=np.int64)
    triangles = np.asarray(triangles, dtype=np.float64).reshape(-1, 3, 3)
    if not len(triangles):
        return ids.reshape(height, width)
    local = to_camera(camera, triangles.reshape(-1, 3)).reshape(-1, 3, 3)
    local, owner = clip_near(local, camera.near)
    if not len(local):
        return ids.reshape(height, width)
    inverse = 1.0 / -local[..., 2]  # (T, 3); linear in screen space
    scale = camera.pixels_per_unit
    x = width / 2 + local[..., 0] * inverse * scale
    y = height / 2 - local[..., 1] * inverse * scale

    # Pixels whose centres may be inside: the bounding box, cut to the image.
    x0 = np.clip(np.ceil(x.min(axis=1) - 0.5), 0, width).astype(np.int64)
    x1 = np.clip(np.floor(x.max(axis=1) - 0.5), -1, width - 1).astype(np.int64)
    y0 = np.clip(np.ceil(y.min(axis=1) - 0.5), 0, height).astype(np.int64)
    y1 = np.clip(np.floor(y.max(axis=1) - 0.5), -1, height - 1).astype(np.int64)
    area = (x[:, 1] - x[:, 0]) * (y[:, 2] - y[:, 0]) - (x[:, 2] - x[:, 0]) * (y[:, 1] - y[:, 0])
    keep = np.flatnonzero((x0 <= x1) & (y0 <= y1) & (np.abs(area) > 1e-12))
    if not keep.size:
        return ids.reshape(height, width)

    # Barycentric coordinates and inverse depth as linear forms a x + b y + c per triangle.
    xs, ys, area = x[keep], y[keep], area[keep]
    forms = np.empty((len(keep), 4, 3))  # (l0, l1, l2, inverse depth) x (a, b, c)
    for k in range(3):
        i, j = (k + 1) % 3, (k + 2) % 3
        forms[:, k, 0] = (ys[:, i] - ys[:, j]) / area
        forms[:, k, 1] = (xs[:, j] - xs[:, i]) / area
        forms[:, k, 2] = (xs[:, i] * ys[:, j] - xs[:, j] * ys[:, i]) / area
    forms[:, 3] = np.einsum("tk,tkf->tf", inverse[keep], forms[:, :3])
    forms[:, 3] *= _DEPTH_LEVELS / inverse[keep].max()  # quantized inverse depth in [0, levels]

    boxes = _Boxes(
        forms, x0[keep], y0[keep], x1[keep] - x0[keep] + 1, y1[keep] - y0[keep] + 1, keep
    )
    best = np.zeros(width * height, dtype=np.int64)
    _raster_all(boxes, width, best)
    hit = best > 0
    ids[hit] = owner[best[hit] & ((1 << _ID_BITS) - 1)]
    return ids.reshape(height, width)


@dataclass(frozen=True)
class _Boxes:
    """The triangles left to rasterize: linear forms (T, 4, 3) of their barycentric
    coordinates and quantized inverse depth over image x, y; their pixel boxes, from
    (x0, y0), w x h pixels; and their ids."""

    forms: np.ndarray
    x0: np.ndarray
    y0: np.ndarray
    w: np.ndarray
    h: np.ndarray
    ids: np.ndarray


def _raster_all(boxes: _Boxes, width: int, best: np.ndarray) -> None:
    """Every box into `best`: small ones batched by size class, large ones by scanlines."""
    small = np.flatnonzero(boxes.w * boxes.h <= SMALL_BOX)
    size_class = _log2_ceil(boxes.w[small]) * 64 + _log2_ceil(boxes.h[small])
    order = small[np.argsort(size_class, kind="stable")]
    classes, starts = np.unique(np.sort(size_class), return_index=True)
    bounds = [*starts.tolist(), len(order)]
    for n, cls in enumerate(classes.tolist()):
        cw, ch = 1 << (cls // 64), 1 << (cls % 64)
        members = order[bounds[n] : bounds[n + 1]]
        step = max(1, BATCH_PIXELS // (cw * ch))
        for first in range(0, len(members), step):
            _raster_boxes(boxes, members[first : first + step], cw, ch, width, best)
    large = np.flatnonzero(boxes.w * boxes.h > SMALL_BOX)
    if large.size:
        area = np.cumsum(boxes.w[large] * boxes.h[large])
        batch = area // BATCH_PIXELS  # consecutive triangles of about BATCH_PIXELS pixels
        for members in np.split(large, np.flatnonzero(np.diff(batch)) + 1):
            _raster_spans(boxes, members, width, best)


def _raster_boxes(
    boxes: _Boxes, batch: np.ndarray, cw: int, ch: int, width: int, best: np.ndarray
) -> None:
    """Test every pixel of the (cw x ch) boxes of a batch of small triangles at once."""
    dx, dy = np.arange(cw), np.arange(ch)
    px = (boxes.x0[batch, None] + dx)[:, None, :]  # (B, 1, cw)
    py = (boxes.y0[batch, None] + dy)[:, :, None]  # (B, ch, 1)
    cx, cy = px + 0.5, py + 0.5
    f = boxes.forms[batch]
    inside = (dx < boxes.w[batch, None, None]) & (dy[:, None] < boxes.h[batch, None, None])
    for k in range(3):
        inside &= (
            f[:, k, 0, None, None] * cx + f[:, k, 1, None, None] * cy + f[:, k, 2, None, None] >= 0
        )
    if not inside.any():
        return
    depth = f[:, 3, 0, None, None] * cx + f[:, 3, 1, None, None] * cy + f[:, 3, 2, None, None]
    pixel = np.broadcast_to(py * width + px, inside.shape)[inside]
    triangle = np.broadcast_to(boxes.ids[batch, None, None], inside.shape)[inside]
    _keep_nearest(best, pixel, depth[inside], triangle)


def _raster_spans(boxes: _Boxes, batch: np.ndarray, width: int, best: np.ndarray) -> None:
    """Scanlines for large triangles: per row of its box, the span of pixel centres inside
    each triangle, from where each barycentric coordinate crosses zero."""
    rows = boxes.h[batch]
    triangle = np.repeat(batch, rows)
    first_row = np.cumsum(rows) - rows
    y = boxes.y0[triangle] + np.arange(rows.sum()) - np.repeat(first_row, rows)
    cy = y + 0.5
    f = boxes.forms[triangle]
    low = boxes.x0[triangle] + 0.5  # pixel centres
    high = boxes.x0[triangle] + boxes.w[triangle] - 0.5
    with np.errstate(divide="ignore", invalid="ignore"):
        for k in range(3):
            a, rest = f[:, k, 0], f[:, k, 1] * cy + f[:, k, 2]  # inside: a x + rest >= 0
            crossing = -rest / a
            low = np.where(a > 0, np.maximum(low, crossing), low)
            high = np.where(a < 0, np.minimum(high, crossing), high)
            high = np.where((a == 0) & (rest < 0), -np.inf, high)
    start = np.ceil(low - 0.5).astype(np.int64)
    count = np.maximum(np.floor(high - 0.5).astype(np.int64) - start + 1, 0)
    count[~np.isfinite(high)] = 0
    span = np.repeat(np.arange(len(y)), count)
    x = start[span] + np.arange(count.sum()) - np.repeat(np.cumsum(count) - count, count)
    g = f[span, 3]
    depth = g[:, 0] * (x + 0.5) + g[:, 1] * cy[span] + g[:, 2]
    _keep_nearest(best, y[span] * width + x, depth, boxes.ids[triangle[span]])


def _keep_nearest(
    best: np.ndarray, pixel: np.ndarray, depth: np.ndarray, triangle: np.ndarray
) -> None:
    """Fragments into the z-buffer: quantized inverse depth above the triangle id, so the
    largest key at a pixel is its nearest fragment."""
    level = np.clip(depth, 1, _DEPTH_LEVELS).astype(np.int64)
    np.maximum.at(best, pixel, (level << _ID_BITS) | triangle)


def _log2_ceil(values: np.ndarray) -> np.ndarray:
    """Smallest k with 2**k >= value, for values >= 1."""
    return np.ceil(np.log2(np.maximum(values, 1))).astype(np.int64)


# ---------------------------------------------------------------------------- lines


def draw_segments(
    image: np.ndarray,
    camera: Camera,
    segments: np.ndarray,
    colours: np.ndarray,
    width: int = LINE_WIDTH,
) -> np.ndarray:
    """Draw world-space segments (S, 2, 3) in colours (S, 3; sRGB in [0, 1]) over `image`
    (H, W, 3 uint8, changed in place and returned), without depth test, `width` px wide."""
    segments = np.asarray(segments, dtype=np.float64).reshape(-1, 2, 3)
    if not len(segments):
        return image
    colours = np.round(np.clip(np.asarray(colours).reshape(-1, 3), 0, 1) * 255).astype(np.uint8)
    local = to_camera(camera, segments.reshape(-1, 3)).reshape(-1, 2, 3)
    depth = -local[..., 2]
    near = camera.near
    front = depth >= near
    keep = front.any(axis=1)
    local, depth, front, colours = local[keep], depth[keep], front[keep], colours[keep]
    # Cut the part behind the near plane.
    p, q = local[:, 0], local[:, 1]
    dp, dq = depth[:, 0:1], depth[:, 1:2]
    with np.errstate(divide="ignore", invalid="ignore"):  # t is used only where it is finite
        t = (near - dp) / (dq - dp)
        crossing = p + t * (q - p)
    p = np.where(front[:, 0:1], p, crossing)
    q = np.where(front[:, 1:2], q, crossing)
    scale = camera.pixels_per_unit
    h, w = camera.height, camera.width

    def screen(v: np.ndarray) -> np.ndarray:
        return np.stack([w / 2 + v[:, 0] / -v[:, 2] * scale, h / 2 - v[:, 1] / -v[:, 2] * scale], 1)

    a, b, kept = _clip_to_box(screen(p), screen(q), w, h)
    if not len(a):
        return image
    steps = np.ceil(np.abs(b - a).max(axis=1)).astype(np.int64) + 1
    owner = np.repeat(np.arange(len(steps)), steps)
    first = np.cumsum(steps) - steps
    fraction = (np.arange(steps.sum()) - first[owner]) / np.maximum(steps[owner] - 1, 1)
    points = a[owner] + fraction[:, None] * (b[owner] - a[owner])
    colour = colours[kept][owner]
    spread = np.arange(width) - (width - 1) // 2
    ox, oy = (g.ravel() for g in np.meshgrid(spread, spread))
    px = (np.floor(points[:, 0])[:, None] + ox).ravel().astype(np.int64)
    py = (np.floor(points[:, 1])[:, None] + oy).ravel().astype(np.int64)
    colour = np.repeat(colour, len(ox), axis=0)
    inside = (px >= 0) & (px < w) & (py >= 0) & (py < h)
    image[py[inside], px[inside]] = colour[inside]
    return image


def _clip_to_box(
    a: np.ndarray, b: np.ndarray, width: int, height: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Liang-Barsky: the parts of the 2D segments a-b inside [0, width] x [0, height], as
    new ends and the indices of the segments that have one."""
    d = b - a
    low, high = np.zeros(len(a)), np.ones(len(a))
    with np.errstate(divide="ignore", invalid="ignore"):
        for axis, limit in ((0, width), (1, height)):
            for p, q in ((-d[:, axis], a[:, axis]), (d[:, axis], limit - a[:, axis])):
                r = q / p
                parallel = p == 0
                low = np.where(~parallel & (p < 0), np.maximum(low, r), low)
                high = np.where(~parallel & (p > 0), np.minimum(high, r), high)
                high = np.where(parallel & (q < 0), -1.0, high)
    kept = np.flatnonzero((low <= high) & np.isfinite(a).all(axis=1) & np.isfinite(b).all(axis=1))
    return a[kept] + low[kept, None] * d[kept], a[kept] + high[kept, None] * d[kept], kept


# ---------------------------------------------------------------------------- frames


def render(
    camera: Camera,
    triangles: np.ndarray,
    colours: np.ndarray,
    segments: np.ndarray | None = None,
    segment_colours: np.ndarray | None = None,
    light: np.ndarray | None = None,
    background: tuple[int, int, int] = BACKGROUND,
) -> np.ndarray:
    """One frame, (H, W, 3) uint8: the triangles (T, 3, 3, world space) in their linear
    colours (T, 3), shaded by the key light (a unit vector toward it; default from above
    for a Y-up stage) and z-buffered, then the guide segments on top."""
    light = key_light("Y") if light is None else np.asarray(light, dtype=np.float64)
    image = np.empty((camera.height, camera.width, 3), dtype=np.uint8)
    image[:] = np.asarray(background, dtype=np.uint8)
    ids = rasterize(camera, triangles)
    hit = ids >= 0
    if hit.any():
        used, where = np.unique(ids[hit], return_inverse=True)
        lit = shade(np.asarray(triangles)[used], np.asarray(colours)[used], camera.position, light)
        image[hit] = to_srgb(lit)[where]
    if segments is not None and len(segments):
        draw_segments(image, camera, segments, segment_colours)
    return image


def sheet_grid(count: int) -> tuple[int, int]:
    """(columns, rows) of a contact sheet of `count` frames: as square as can be."""
    columns = max(1, int(np.ceil(np.sqrt(count))))
    return columns, max(1, int(np.ceil(count / columns)))


def sheet_size(count: int, size: tuple[int, int], gap: int = SHEET_GAP) -> tuple[int, int]:
    """(width, height) of the contact sheet of `count` frames of `size`."""
    columns, rows = sheet_grid(count)
    return columns * size[0] + (columns - 1) * gap, rows * size[1] + (rows - 1) * gap


def contact_sheet(
    images: list[np.ndarray], gap: int = SHEET_GAP, gutter: tuple[int, int, int] = GUTTER
) -> np.ndarray:
    """Frames of one size in a grid, row by row, `gap` pixels apart (sheet_grid's shape)."""
    height, width = images[0].shape[:2]
    columns, rows = sheet_grid(len(images))
    sheet_w, sheet_h = sheet_size(len(images), (width, height), gap)
    sheet = np.empty((sheet_h, sheet_w, 3), dtype=np.uint8)
    sheet[:] = np.asarray(gutter, dtype=np.uint8)
    for n, image in enumerate(images):
        row, column = divmod(n, columns)
        top, left = row * (height + gap), column * (width + gap)
        sheet[top : top + height, left : left + width] = image
    return sheet
