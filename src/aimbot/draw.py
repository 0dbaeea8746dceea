"""Anti-aliased drawing primitives with sub-pixel coordinates (compiled with numba).

Convention:
    Images ``(H, W, 3)`` uint8 (the kernels also blend float images in ``[0, 1]`` with the same weights,
    for :mod:`aimbot.torch`), drawn in place; an ``(H, W, 4)`` image is a cue layer, premultiplied RGBA:
    its fourth channel, alpha, is blended towards opaque by the same weights as the colour, so a layer
    drawn from zeros composites over an image as the same shapes drawn into it (see :func:`composite`);
    coordinates ``(u, v)`` in pixels with pixel centres at integer coordinates. Coverage of a pixel is
    ``clip(half_width + 0.5 - distance, 0, 1)``, the distance taken from the pixel centre to the shape,
    applied in steps of 1/256. Colours are 3 values
    in the image's channel order, rounded to integers. Shapes are clipped to the image: pixels outside
    are never touched and geometry is never moved onto the border.
"""

from __future__ import annotations

import numpy as np
from numba import types
from numba.extending import overload
from numpy.typing import ArrayLike, NDArray

from aimbot.errors import check_instance, check_real, fail
from aimbot.geometry import as_float_array
from aimbot.kernels import kernel

# Beyond this many pixels from the origin a segment is clipped to the image before it is drawn.
FAR_PX = 1e7


@kernel(inline=True)
def _integer_rgb(color: np.ndarray) -> tuple[np.int32, np.int32, np.int32]:
    return np.int32(color[0] + 0.5), np.int32(color[1] + 0.5), np.int32(color[2] + 0.5)


def _mix(old, level, weight):
    """Channel value ``old`` blended towards colour level ``level`` (0..255) by ``weight / 256``.

    uint8 images blend in fixed point (a third faster than float blending, and weight 256 gives the
    colour exactly); float images (``[0, 1]``, :mod:`aimbot.torch`'s per-sample route draws into a
    tensor's own memory) with the same weights, as ``aimbot.torch.raster`` blends them. Compiled per
    image dtype by the overload below; this Python version documents it.
    """
    if isinstance(old, float | np.floating):
        return old + (level / 255.0 - old) * (weight / 256.0)
    return np.uint8(int(old) + (((level - int(old)) * weight + 128) >> 8))


@overload(_mix, inline="always")
def _mix_overload(old, level, weight):
    if isinstance(old, types.Float):

        def mix_float(old, level, weight):
            return old + (level / 255.0 - old) * (weight / 256.0)

        return mix_float

    def mix_fixed(old, level, weight):
        start = np.int32(old)
        return np.uint8(start + (((level - start) * weight + 128) >> 8))

    return mix_fixed


def _level(old, level):
    """Colour level ``level`` (0..255) in the dtype of channel value ``old`` (float images: ``[0, 1]``)."""
    return level / 255.0 if isinstance(old, float | np.floating) else level


@overload(_level, inline="always")
def _level_overload(old, level):
    if isinstance(old, types.Float):
        return lambda old, level: level / 255.0
    return lambda old, level: level


@kernel(inline=True)
def _blend_weight(alpha: float) -> np.int32:
    """The weight (in 1/256 steps, see :func:`_mix`) of a blend by ``alpha`` in [0, 1].

    Weights round at odd multiples of 1/512, away from the simple fractions (1/2, 1/4) that symmetric
    geometry produces, so rounding noise in coordinates rarely changes a pixel.
    """
    return np.int32(alpha * 256.0 + 0.5)


@kernel(inline=True)
def _mixed(red0, green0, blue0, red, green, blue, weight):
    """A pixel's channels ``red0, green0, blue0`` blended towards the integer colour ``red, green, blue`` by
    ``weight`` (:func:`_blend_weight`).

    The pixel loops read and write the channels themselves and pass scalars here: a helper given the image
    row, even inlined, costs numba a reference-count increment and decrement of the image per pixel, which
    were half the time of a line.
    """
    return _mix(red0, red, weight), _mix(green0, green, weight), _mix(blue0, blue, weight)


@kernel(inline=True)
def _disc_row_span(cx: float, cy: float, radius2: float, v: float, lo: float, hi: float) -> tuple[float, float]:
    """``[lo, hi]`` widened by the columns of row ``v`` within ``sqrt(radius2)`` of ``(cx, cy)``."""
    h = radius2 - (v - cy) * (v - cy)
    if h < 0.0:
        return lo, hi
    s = np.sqrt(h)
    return min(lo, cx - s), max(hi, cx + s)


@kernel
def blend_segment(
    image: np.ndarray,
    x0: float,
    y0: float,
    x1: float,
    y1: float,
    half_width: float,
    color: np.ndarray,
    opacity: float = 1.0,
) -> None:
    """Blend a capsule (a segment with round caps) of ``half_width`` pixels; a point gives a disc.

    A steep segment is drawn column by column (through the transposed view of the image): a thin line
    then has a few long runs instead of one short run per row, about half the time for a vertical line.
    """
    if max(abs(x0), abs(y0), abs(x1), abs(y1)) > FAR_PX:
        # Keep only the part near the image: far coordinates would overflow the integer pixel ranges and
        # lose all precision in the squared lengths. Nearer segments are drawn as given.
        margin = half_width + 2.0
        x0, y0, x1, y1 = _clip_segment(
            x0, y0, x1, y1, -margin, image.shape[1] - 1 + margin, -margin, image.shape[0] - 1 + margin
        )
    if abs(y1 - y0) > abs(x1 - x0):
        _blend_capsule_rows(image.transpose(1, 0, 2), y0, x0, y1, x1, half_width, color, opacity)
    else:
        _blend_capsule_rows(image, x0, y0, x1, y1, half_width, color, opacity)


@kernel(inline=True)
def _clip_segment(x0, y0, x1, y1, u_lo, u_hi, v_lo, v_hi):
    """The part of segment ``(x0, y0)-(x1, y1)`` inside the box ``[u_lo, u_hi] x [v_lo, v_hi]``
    (Liang-Barsky), or NaNs when none is.

    A clipped end is put exactly on the box edge it crosses (its other coordinate from the slope): from
    far coordinates, ``x0 + t * dx`` would be off along the line by the rounding of ``x0`` (thousands of
    pixels at 1e19) and could end the segment inside the image.
    """
    dx, dy = x1 - x0, y1 - y0
    t0, t1 = 0.0, 1.0
    edge0, edge1 = -1, -1
    edges = ((-dx, x0 - u_lo), (dx, u_hi - x0), (-dy, y0 - v_lo), (dy, v_hi - y0))
    for edge in range(4):
        p, q = edges[edge]
        if p == 0.0:
            if q < 0.0:
                return np.nan, np.nan, np.nan, np.nan
        else:
            r = q / p
            if p < 0.0 and r > t0:
                t0, edge0 = r, edge
            elif p > 0.0 and r < t1:
                t1, edge1 = r, edge
    if not t0 <= t1:
        return np.nan, np.nan, np.nan, np.nan
    bounds = (u_lo, u_hi, v_lo, v_hi)
    ends = [x0, y0, x1, y1]
    for end, edge in ((0, edge0), (1, edge1)):
        if edge < 0:
            continue
        if edge < 2:  # a vertical edge u = bound
            ends[2 * end] = bounds[edge]
            ends[2 * end + 1] = y0 + (bounds[edge] - x0) * (dy / dx)
        else:
            ends[2 * end] = x0 + (bounds[edge] - y0) * (dx / dy)
            ends[2 * end + 1] = bounds[edge]
    return ends[0], ends[1], ends[2], ends[3]


@kernel(inline=True)
def _cover_pixel(row, u, coverage, opaque, opacity, layer, red, green, blue):
    """Pixel ``u`` of image row ``row`` blended towards the colour ``red, green, blue`` by ``coverage`` (clipped
    to 1; 0 or less leaves the pixel as it is) times ``opacity``, and set to the colour where both are full.

    The index is unsigned: numba then emits no negative-index check per access, which also kept LLVM from
    simplifying the pixel loops (about a tenth of a horizontal arm's time).
    """
    i = np.uint64(u)
    if coverage >= 1.0 and opaque:  # the common case inside the shape: skip the blend
        row[i, 0], row[i, 1], row[i, 2] = _level(row[i, 0], red), _level(row[i, 1], green), _level(row[i, 2], blue)
        if layer:  # a cue layer's alpha: opaque
            row[i, 3] = _level(row[i, 3], 255)
    elif coverage > 0.0:
        weight = _blend_weight(min(coverage, 1.0) * opacity)
        row[i, 0], row[i, 1], row[i, 2] = _mixed(row[i, 0], row[i, 1], row[i, 2], red, green, blue, weight)
        if layer:  # a cue layer's alpha: "over" adds the coverage to what the pixel holds
            row[i, 3] = _mix(row[i, 3], 255, weight)


@kernel
def _blend_capsule_rows(image, x0, y0, x1, y1, half_width, color, opacity):
    """:func:`blend_segment` (same arguments) scanning rows.

    Each row of the capsule is one interval (it is convex): the hull of the rows of the two end discs and
    of the band beside the segment (``|cross| <= outer * length`` and ``0 <= dot <= length^2``). Along a
    row the dot and cross products with the segment grow linearly, so beside the segment the distance
    is ``|cross| / length`` without a square root; only the round caps need one. A segment along the rows
    (``dy == 0``: every horizontal one, and every vertical one through the transposed view) is the same
    distance from every pixel of a row beside it, so that run takes one coverage, computed once: a 20-30 px
    arm draws in 62-68% of the time of the per-pixel test. In a point's disc the run within full coverage
    takes the colour without a square root per pixel: a 3-3.5 px dot in 85% of the time (README, "Speed").
    """
    if not (np.isfinite(x0) and np.isfinite(y0) and np.isfinite(x1) and np.isfinite(y1)):
        return
    height, width = image.shape[0], image.shape[1]
    layer = image.shape[2] > 3  # a cue layer, premultiplied RGBA
    outer = half_width + 0.5  # coverage reaches zero at this distance
    outer2 = outer * outer
    inner2 = (outer - 1.0) ** 2 if outer >= 1.0 else -1.0  # full coverage within this squared distance
    red, green, blue = _integer_rgb(color)  # scalars: an array here would cost reference counting per pixel
    opaque = opacity >= 1.0
    dx, dy = x1 - x0, y1 - y0
    length2 = dx * dx + dy * dy
    length = np.hypot(dx, dy)  # not sqrt(length2): that squares tiny segments into imprecise subnormals
    inverse_length = 0.0 if length2 == 0.0 else 1.0 / length
    reach = outer * length
    # Per-row band limits as multiplications (no division in the row loop).
    inverse_dx = 0.0 if dx == 0.0 else 1.0 / dx
    inverse_dy = 0.0 if dy == 0.0 else 1.0 / dy
    # Clamped as floats before the conversion: a float beyond the int64 range has no integer value.
    v_min = int(max(0.0, np.ceil(min(y0, y1) - outer)))
    v_max = int(min(height - 1.0, np.floor(max(y0, y1) + outer)))
    for v in range(v_min, v_max + 1):
        lo, hi = _disc_row_span(x0, y0, outer2, v, np.inf, -np.inf)
        lo, hi = _disc_row_span(x1, y1, outer2, v, lo, hi)
        cross_offset = -(v - y0) * dx  # cross((u, v) - p0, d) = (u - x0) dy + cross_offset
        dot_offset = (v - y0) * dy  # dot((u, v) - p0, d) = (u - x0) dx + dot_offset
        dot_lo, dot_hi = -np.inf, np.inf  # where along the row 0 <= dot <= length^2 (when dx != 0)
        if length2 > 0.0:
            band_lo, band_hi = -np.inf, np.inf
            inside = True
            if dy != 0.0:
                p, q = (-reach - cross_offset) * inverse_dy, (reach - cross_offset) * inverse_dy
                band_lo, band_hi = x0 + min(p, q), x0 + max(p, q)
            elif abs(cross_offset) > reach:
                inside = False
            if dx != 0.0:
                p, q = -dot_offset * inverse_dx, (length2 - dot_offset) * inverse_dx
                dot_lo, dot_hi = x0 + min(p, q), x0 + max(p, q)
                band_lo, band_hi = max(band_lo, dot_lo), min(band_hi, dot_hi)
            elif not 0.0 <= dot_offset <= length2:
                inside = False
            if inside and band_lo <= band_hi:
                lo, hi = min(lo, band_lo), max(hi, band_hi)
        if not lo <= hi:
            continue
        u_first = int(max(0.0, np.ceil(lo)))
        u_last = int(min(width - 1.0, np.floor(hi)))
        row = image[v]
        # A run of pixels of one coverage, found from an estimate widened by a pixel and then the per-pixel
        # test itself (so each pixel is drawn as the loop below would draw it): beside a segment along the rows
        # (dx != 0 there) the pixels whose dot lies in [0, length^2]; in a point's disc those within inner2.
        run_first, run_last, run_coverage = u_last + 1, u_last, 0.0  # none
        if dx == 0.0 and dy == 0.0:
            ey2 = (v - y0) * (v - y0)
            if inner2 - ey2 >= 0.0:
                half_run = np.sqrt(inner2 - ey2)
                run_first = int(max(u_first, np.ceil(x0 - half_run) - 1.0))  # clamped as floats, as above
                run_last = int(min(u_last, np.floor(x0 + half_run) + 1.0))
                while run_first <= run_last and not (run_first - x0) * (run_first - x0) + ey2 <= inner2:
                    run_first += 1
                while run_last >= run_first and not (run_last - x0) * (run_last - x0) + ey2 <= inner2:
                    run_last -= 1
                run_coverage = 1.0
        elif dy == 0.0 and length2 > 0.0:
            run_first = int(max(u_first, np.ceil(dot_lo) - 1.0))
            run_last = int(min(u_last, np.floor(dot_hi) + 1.0))
            while run_first <= run_last and not 0.0 <= (run_first - x0) * dx + dot_offset <= length2:
                run_first += 1
            while run_last >= run_first and not 0.0 <= (run_last - x0) * dx + dot_offset <= length2:
                run_last -= 1
            run_coverage = outer - abs(cross_offset) * inverse_length
        for u in range(run_first, run_last + 1):
            _cover_pixel(row, u, run_coverage, opaque, opacity, layer, red, green, blue)
        if run_first > run_last:  # no run: the loop below takes the whole row, once
            run_first, run_last = u_last + 1, u_last
        for start, stop in ((u_first, run_first), (run_last + 1, u_last + 1)):
            dot = (start - x0) * dx + dot_offset
            cross = (start - x0) * dy + cross_offset
            for u in range(start, stop):
                if length2 > 0.0 and 0.0 <= dot <= length2:
                    coverage = outer - abs(cross) * inverse_length
                else:
                    ex, ey = (u - x0, v - y0) if dot <= 0.0 else (u - x1, v - y1)
                    distance2 = ex * ex + ey * ey
                    coverage = 1.0 if distance2 <= inner2 else outer - np.sqrt(distance2)
                _cover_pixel(row, u, coverage, opaque, opacity, layer, red, green, blue)
                dot += dx
                cross += dy


@kernel
def blend_ring(
    image: np.ndarray,
    cx: float,
    cy: float,
    radius: float,
    half_width: float,
    color: np.ndarray,
    opacity: float = 1.0,
) -> None:
    """Blend a circle of ``radius`` pixels stroked ``2 * half_width`` wide, centred at ``(cx, cy)``."""
    if not (np.isfinite(cx) and np.isfinite(cy) and np.isfinite(radius)):
        return
    height, width = image.shape[0], image.shape[1]
    layer = image.shape[2] > 3
    red, green, blue = _integer_rgb(color)
    reach = radius + half_width + 1.0
    v_first, v_last = int(max(0.0, np.floor(cy - reach))), int(min(height - 1.0, np.ceil(cy + reach)))
    u_first, u_last = int(max(0.0, np.floor(cx - reach))), int(min(width - 1.0, np.ceil(cx + reach)))
    for v in range(v_first, v_last + 1):
        row = image[v]
        for u in range(u_first, u_last + 1):
            distance = np.sqrt((u - cx) ** 2 + (v - cy) ** 2)
            coverage = half_width + 0.5 - abs(distance - radius)
            if coverage > 0.0:
                weight = _blend_weight(min(coverage, 1.0) * opacity)
                row[u, 0], row[u, 1], row[u, 2] = _mixed(row[u, 0], row[u, 1], row[u, 2], red, green, blue, weight)
                if layer:  # a cue layer's alpha: "over" adds the coverage to what the pixel holds
                    row[u, 3] = _mix(row[u, 3], 255, weight)


def _color_array(color: ArrayLike) -> np.ndarray:
    values = as_float_array(color, "color", (3,))
    if values.shape != (3,) or np.any(values < 0) or np.any(values > 255):
        raise fail("color", f"is {color!r}", "pass 3 values in [0, 255] in the image's channel order")
    return values


def _point(value: ArrayLike, name: str) -> tuple[float, float]:
    point = as_float_array(value, name, (2,))
    if point.shape != (2,):
        raise fail(name, f"has shape {point.shape}", "pass one pixel (u, v)")
    return float(point[0]), float(point[1])


_UINT8 = np.dtype(np.uint8)


def check_rgb(rgb: ArrayLike, name: str = "rgb", batched: bool = False) -> NDArray[np.uint8]:
    """Validate an RGB image ``(H, W, 3)`` uint8 (``(F, H, W, 3)`` when ``batched``); returns it, no copy."""
    image = np.asarray(rgb)
    want = 4 if batched else 3
    if image.ndim != want or image.shape[-1] != 3:
        shape = "(F, H, W, 3)" if batched else "(H, W, 3)"
        raise fail(name, f"has shape {image.shape}", f"pass RGB of shape {shape}")
    if image.dtype is not _UINT8 and image.dtype != _UINT8:  # the identity test is the cheap common case
        raise fail(
            name,
            f"has dtype {image.dtype}",
            "pass uint8 RGB (use (x * 255).round().astype(np.uint8) for [0, 1] floats)",
        )
    return image


def _target(image: object) -> np.ndarray:
    """``image`` itself when it is a writable ``(H, W, 3)`` uint8 array; raises naming ``image`` otherwise."""
    check_instance(image, np.ndarray, "image", "a NumPy array (H, W, 3) uint8 to draw into")
    assert isinstance(image, np.ndarray)
    target = check_rgb(image, "image")
    if not target.flags.writeable:
        raise fail("image", "is read-only", "pass a writable array (the primitives draw in place), e.g. image.copy()")
    return target


def _draw(kernel_function, image: object, *args: object) -> None:
    """Run a drawing kernel on a checked ``image``, through a C-contiguous copy written back when it is
    not C-contiguous itself (the kernels are compiled for one layout)."""
    target = _target(image)
    if target.flags.c_contiguous:
        kernel_function(target, *args)
        return
    contiguous = np.ascontiguousarray(target)
    kernel_function(contiguous, *args)
    target[...] = contiguous


def draw_line(image: np.ndarray, start_uv: ArrayLike, end_uv: ArrayLike, width_px: float, color: ArrayLike) -> None:
    """Draw an anti-aliased line of ``width_px`` from ``start_uv`` to ``end_uv`` into ``image`` (in place).

    Convention:
        ``image`` ``(H, W, 3)`` uint8, writable; ``(u, v)`` pixels, centres at integers; ``color`` 3 values
        in ``[0, 255]`` in the image's channel order.

    Raises:
        InputError: naming the argument (an image that is not a writable ``(H, W, 3)`` uint8 array,
            non-finite coordinates, a negative width, a colour outside ``[0, 255]``).
    """
    (x0, y0), (x1, y1) = _point(start_uv, "start_uv"), _point(end_uv, "end_uv")
    width = check_real(width_px, "width_px", "pass a width in pixels >= 0", minimum=0)
    _draw(blend_segment, image, x0, y0, x1, y1, width / 2, _color_array(color), 1.0)


def draw_disc(image: np.ndarray, center_uv: ArrayLike, radius_px: float, color: ArrayLike) -> None:
    """Draw an anti-aliased filled disc into ``image`` (in place). Conventions and errors as :func:`draw_line`."""
    x, y = _point(center_uv, "center_uv")
    radius = check_real(radius_px, "radius_px", "pass a radius in pixels >= 0", minimum=0)
    _draw(blend_segment, image, x, y, x, y, radius, _color_array(color), 1.0)


def draw_circle(image: np.ndarray, center_uv: ArrayLike, radius_px: float, width_px: float, color: ArrayLike) -> None:
    """Draw an anti-aliased circle outline into ``image`` (in place). Conventions and errors as :func:`draw_line`."""
    x, y = _point(center_uv, "center_uv")
    radius = check_real(radius_px, "radius_px", "pass a radius in pixels >= 0", minimum=0)
    width = check_real(width_px, "width_px", "pass a width in pixels >= 0", minimum=0)
    _draw(blend_ring, image, x, y, radius, width / 2, _color_array(color), 1.0)


#: A cue layer's dtype: premultiplied RGBA in ``[0, 1]``.
LAYER_DTYPE = np.dtype(np.float32)


def new_layers(shape: tuple[int, ...]) -> NDArray[np.float32]:
    """Transparent cue layers ``(*shape, 4)`` (zeros) for the kernels to draw into."""
    return np.zeros((*shape, 4), dtype=LAYER_DTYPE)


def composite(rgb: ArrayLike, layer: ArrayLike) -> NDArray[np.uint8]:
    """``layer`` blended over ``rgb``: a new image, what drawing the same cues into ``rgb`` gives.

    Premultiplied "over": ``out = 255 * layer_rgb + rgb * (1 - alpha)``, rounded half up to uint8. The
    drawing path rounds each blend to whole levels where the layer keeps the fractions, so the two agree
    within 1 level, exactly where one opaque or partly covering shape touches a pixel, and may differ by 1
    where partly covering shapes overlap or a blend lands on a half level.

    Convention:
        ``rgb`` ``(..., H, W, 3)`` uint8 RGB; ``layer`` ``(..., H, W, 4)`` premultiplied RGBA in ``[0, 1]``
        (float), as :func:`aimbot.cue_layer` / :func:`aimbot.cue_layer_batch` return; leading axes broadcast.

    Raises:
        InputError: naming ``rgb`` or ``layer`` (wrong shape or dtype, sizes that differ).
    """
    image = np.asarray(rgb)
    check_rgb(image[(0,) * (image.ndim - 3)] if image.ndim > 3 else image)
    cues = np.asarray(layer)
    if cues.ndim < 3 or cues.shape[-1] != 4 or cues.dtype.kind != "f":
        raise fail(
            "layer", f"is {cues.shape} {cues.dtype}", "pass a cue layer (..., H, W, 4) float, premultiplied RGBA"
        )
    if cues.shape[-3:-1] != image.shape[-3:-1]:
        raise fail("layer", f"is {cues.shape[-2]}x{cues.shape[-3]} (WxH) for an image of "
                   f"{image.shape[-2]}x{image.shape[-3]}", "pass the layer drawn for this image's camera")  # fmt: skip
    try:
        out = np.array(np.broadcast_to(image, (*cues.shape[:-1], 3)))
    except ValueError:
        raise fail("layer", f"has leading axes {cues.shape[:-3]} for images {image.shape[:-3]}",
                   "pass one layer per image (or one image for all layers)") from None  # fmt: skip
    covered = cues[..., 3] > 0  # the cues are sparse: blend only the pixels they touch
    colour, alpha = cues[covered, :3], cues[covered, 3:]
    blended = colour * np.float32(255.0) + out[covered] * (np.float32(1.0) - alpha)
    out[covered] = np.floor(blended + np.float32(0.5)).clip(0, 255).astype(np.uint8)
    return out
