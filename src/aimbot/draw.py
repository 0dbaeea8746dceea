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
    """Blend a capsule (a segment with round caps) of ``half_width`` pixels; a point gives a disc."""
    if not (np.isfinite(x0) and np.isfinite(y0) and np.isfinite(x1) and np.isfinite(y1)):
        return
    height, width = image.shape[0], image.shape[1]
    reach = half_width + 1.0
    outer2 = (half_width + 0.5) ** 2
    dx, dy = x1 - x0, y1 - y0
    length2 = dx * dx + dy * dy
    v_min = max(0, int(np.floor(min(y0, y1) - reach)))
    v_max = min(height - 1, int(np.ceil(max(y0, y1) + reach)))
    for v in range(v_min, v_max + 1):
        # The part of the segment within `reach` rows of this row bounds the columns to visit.
        if dy == 0.0:
            xa, xb = min(x0, x1), max(x0, x1)
        else:
            ta = (v - reach - y0) / dy
            tb = (v + reach - y0) / dy
            t_lo, t_hi = max(0.0, min(ta, tb)), min(1.0, max(ta, tb))
            if t_lo > t_hi:
                continue
            xa, xb = x0 + t_lo * dx, x0 + t_hi * dx
            if xa > xb:
                xa, xb = xb, xa
        u_min = max(0, int(np.floor(xa - reach)))
        u_max = min(width - 1, int(np.ceil(xb + reach)))
        for u in range(u_min, u_max + 1):
            t = 0.0 if length2 == 0.0 else ((u - x0) * dx + (v - y0) * dy) / length2
            t = min(1.0, max(0.0, t))
            ex, ey = u - (x0 + t * dx), v - (y0 + t * dy)
            distance2 = ex * ex + ey * ey
            if distance2 < outer2:
                coverage = half_width + 0.5 - np.sqrt(distance2)
                _blend_pixel(image, v, u, color, min(coverage, 1.0) * opacity)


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
