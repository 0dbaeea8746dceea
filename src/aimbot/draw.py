"""Anti-aliased drawing primitives with sub-pixel coordinates (compiled with numba).

Convention:
    Images ``(H, W, 3)`` uint8, drawn in place; coordinates ``(u, v)`` in pixels with pixel centres at
    integer coordinates. Coverage of a pixel is ``clip(half_width + 0.5 - distance, 0, 1)``, the
    distance taken from the pixel centre to the shape. Shapes are clipped to the image: pixels outside
    are never touched and geometry is never moved onto the border.
"""

from __future__ import annotations

import numba
import numpy as np
from numpy.typing import ArrayLike


@numba.njit(cache=True, nogil=True, inline="always")
def _blend_pixel(image: np.ndarray, v: int, u: int, color: np.ndarray, alpha: float) -> None:
    for c in range(3):
        old = image[v, u, c]
        image[v, u, c] = np.uint8(old + (color[c] - old) * alpha + 0.5)


@numba.njit(cache=True, nogil=True, inline="always")
def _disc_row_span(cx: float, cy: float, radius2: float, v: float, lo: float, hi: float) -> tuple[float, float]:
    """``[lo, hi]`` widened by the columns of row ``v`` within ``sqrt(radius2)`` of ``(cx, cy)``."""
    h = radius2 - (v - cy) * (v - cy)
    if h < 0.0:
        return lo, hi
    s = np.sqrt(h)
    return min(lo, cx - s), max(hi, cx + s)


@numba.njit(cache=True, nogil=True)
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

    Each row of the capsule is one interval (it is convex): the hull of the rows of the two end discs and
    of the band beside the segment (``|cross| <= outer * length`` and ``0 <= dot <= length^2``).
    """
    if not (np.isfinite(x0) and np.isfinite(y0) and np.isfinite(x1) and np.isfinite(y1)):
        return
    height, width = image.shape[0], image.shape[1]
    outer = half_width + 0.5  # coverage reaches zero at this distance
    outer2 = outer * outer
    inner2 = max(outer - 1.0, 0.0) ** 2  # full coverage within this squared distance
    dx, dy = x1 - x0, y1 - y0
    length2 = dx * dx + dy * dy
    inverse_length2 = 0.0 if length2 == 0.0 else 1.0 / length2
    reach = outer * np.sqrt(length2)
    # Per-row band limits as multiplications (no division in the row loop).
    inverse_dx = 0.0 if dx == 0.0 else 1.0 / dx
    inverse_dy = 0.0 if dy == 0.0 else 1.0 / dy
    v_min = max(0, int(np.ceil(min(y0, y1) - outer)))
    v_max = min(height - 1, int(np.floor(max(y0, y1) + outer)))
    for v in range(v_min, v_max + 1):
        lo, hi = _disc_row_span(x0, y0, outer2, v, np.inf, -np.inf)
        lo, hi = _disc_row_span(x1, y1, outer2, v, lo, hi)
        if length2 > 0.0:
            band_lo, band_hi = -np.inf, np.inf
            cross_offset = -(v - y0) * dx  # cross((u, v) - p0, d) = (u - x0) dy + cross_offset
            dot_offset = (v - y0) * dy  # dot((u, v) - p0, d) = (u - x0) dx + dot_offset
            inside = True
            if dy != 0.0:
                p, q = (-reach - cross_offset) * inverse_dy, (reach - cross_offset) * inverse_dy
                band_lo, band_hi = x0 + min(p, q), x0 + max(p, q)
            elif abs(cross_offset) > reach:
                inside = False
            if dx != 0.0:
                p, q = -dot_offset * inverse_dx, (length2 - dot_offset) * inverse_dx
                band_lo, band_hi = max(band_lo, x0 + min(p, q)), min(band_hi, x0 + max(p, q))
            elif not 0.0 <= dot_offset <= length2:
                inside = False
            if inside and band_lo <= band_hi:
                lo, hi = min(lo, band_lo), max(hi, band_hi)
        if lo > hi:
            continue
        for u in range(max(0, int(np.ceil(lo))), min(width - 1, int(np.floor(hi))) + 1):
            t = min(1.0, max(0.0, ((u - x0) * dx + (v - y0) * dy) * inverse_length2))
            ex, ey = u - (x0 + t * dx), v - (y0 + t * dy)
            distance2 = ex * ex + ey * ey
            if distance2 <= inner2:
                _blend_pixel(image, v, u, color, opacity)
            elif distance2 < outer2:
                _blend_pixel(image, v, u, color, (outer - np.sqrt(distance2)) * opacity)


@numba.njit(cache=True, nogil=True)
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
    reach = radius + half_width + 1.0
    for v in range(max(0, int(np.floor(cy - reach))), min(height - 1, int(np.ceil(cy + reach))) + 1):
        for u in range(max(0, int(np.floor(cx - reach))), min(width - 1, int(np.ceil(cx + reach))) + 1):
            distance = np.sqrt((u - cx) ** 2 + (v - cy) ** 2)
            coverage = half_width + 0.5 - abs(distance - radius)
            if coverage > 0.0:
                _blend_pixel(image, v, u, color, min(coverage, 1.0) * opacity)


def _color_array(color: ArrayLike) -> np.ndarray:
    return np.asarray(color, dtype=np.float64).reshape(3)


def draw_line(image: np.ndarray, start_uv: ArrayLike, end_uv: ArrayLike, width_px: float, color: ArrayLike) -> None:
    """Draw an anti-aliased line of ``width_px`` from ``start_uv`` to ``end_uv`` into ``image`` (in place).

    Convention:
        ``image`` ``(H, W, 3)`` uint8; ``(u, v)`` pixels, centres at integers; ``color`` 3 values in
        the image's channel order.
    """
    (x0, y0), (x1, y1) = np.asarray(start_uv, float), np.asarray(end_uv, float)
    blend_segment(image, x0, y0, x1, y1, width_px / 2, _color_array(color))


def draw_disc(image: np.ndarray, center_uv: ArrayLike, radius_px: float, color: ArrayLike) -> None:
    """Draw an anti-aliased filled disc into ``image`` (in place). Conventions as :func:`draw_line`."""
    x, y = np.asarray(center_uv, float)
    blend_segment(image, x, y, x, y, radius_px, _color_array(color))


def draw_circle(image: np.ndarray, center_uv: ArrayLike, radius_px: float, width_px: float, color: ArrayLike) -> None:
    """Draw an anti-aliased circle outline into ``image`` (in place). Conventions as :func:`draw_line`."""
    x, y = np.asarray(center_uv, float)
    blend_ring(image, x, y, radius_px, width_px / 2, _color_array(color))
