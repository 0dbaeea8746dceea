"""Anti-aliased capsules and rings drawn into a batch of images at once, as :mod:`aimbot.draw` draws one.

Convention:
    Coordinates ``(u, v)`` in pixels with pixel centres at integer coordinates; a pixel's coverage is
    ``clip(half_width + 0.5 - distance, 0, 1)``, the distance taken from the pixel centre to the shape,
    applied in steps of 1/256 (uint8 images blend in the core's fixed point, float images in ``[0, 1]``
    with the same weights). Shapes are clipped to the image. Four-channel images are cue layers,
    premultiplied RGBA, whose alpha is blended towards opaque by the same weights (as :mod:`aimbot.draw`).

Each shape of each view is rasterised over a window of candidate pixels that holds every pixel it can
touch: ``major`` columns (rows, for a steep segment) along the segment times a few pixels across it,
each pixel at most once, so a window's pixels are gathered, blended in drawing order and scattered
back without conflicts. Window sizes are static (from the style), so no view needs a loop of its own.
"""

from __future__ import annotations

import math

import torch


def dense_elements(images: torch.Tensor) -> torch.Tensor | None:
    """A 1-D view of all of ``images``' elements in memory order, or None where they leave gaps or overlap.

    Any order of the axes qualifies, e.g. a ``(3, H, W)`` view of an ``(H, W, 3)`` decoded frame
    (``permute``), so drawing in place needs no contiguous copy; the strides say where each pixel is.
    """
    expected = 1
    for size, stride in sorted(zip(images.shape, images.stride(), strict=True), key=lambda pair: pair[1]):
        if size != 1 and stride != expected:
            return None
        expected *= size
    return images.as_strided((images.numel(),), (1,))


class Canvas:
    """``B`` images to draw into, addressed by flat index: a copy with one spare element at the end, or
    the images themselves (``inplace``: their elements must fill one block of memory, in any axis order).

    On a copy, pixels outside an image (or of inactive shapes) are sent to the spare element, so gathers
    and scatters never need a mask (nor a device-to-host synchronisation to build one). In place, the
    pixels to draw are picked out by mask instead, which spares copying every image.
    """

    def __init__(self, images: torch.Tensor, channels_last: bool, inplace: bool = False) -> None:
        """``images`` ``(B, H, W, C)`` (``channels_last``) or ``(B, C, H, W)``: C = 3 (RGB) or 4 (a cue layer)."""
        self.shape = images.shape
        self.dtype = images.dtype
        self.is_float = images.is_floating_point()
        self.spare: int | None
        if inplace:
            flat = dense_elements(images)
            if flat is None:
                raise ValueError("images to draw in place must fill one block of memory (dense_elements)")
            self.images, self.flat, self.spare = images, flat, None
        else:
            self.flat = torch.empty(images.numel() + 1, dtype=images.dtype, device=images.device)
            self.images = self.flat[:-1].view(images.shape)
            self.images.copy_(images)
            self.spare = images.numel()
        batch_stride, *rest = self.images.stride()
        self.strides = (
            (batch_stride, rest[0], rest[1], rest[2]) if channels_last else (batch_stride, *rest[1:], rest[0])
        )
        self.height, self.width = (self.shape[1], self.shape[2]) if channels_last else (self.shape[2], self.shape[3])
        self.channels = self.shape[3] if channels_last else self.shape[1]
        self.channel_offsets = torch.arange(self.channels, device=images.device) * self.strides[3]

    def blend(
        self,
        rows: torch.Tensor,
        cols: torch.Tensor,
        keep: torch.Tensor,
        coverages: list[torch.Tensor],
        colors: list[torch.Tensor],
    ) -> None:
        """Blend pixels ``(rows, cols)`` ``(B, P)`` (integers) where ``keep``, by each coverage ``(B, P)``
        towards its colour ``(B, 3)`` (0..255), in order (a cue layer's alpha towards 255: opaque)."""
        if self.channels == 4:
            opaque = {id(color): torch.nn.functional.pad(color, (0, 1), value=255.0) for color in colors}
            colors = [opaque[id(color)] for color in colors]
        batch = torch.arange(rows.shape[0], device=rows.device)[:, None] * self.strides[0]
        base = batch + rows * self.strides[1] + cols * self.strides[2]
        if self.spare is None:
            # Flat positions of the kept pixels and 1-D take: cheaper than indexing by (view, pixel) pairs.
            picked = keep.reshape(-1).nonzero()[:, 0]
            index = base.reshape(-1).take(picked)[:, None] + self.channel_offsets
            coverages = [coverage.reshape(-1).take(picked) for coverage in coverages]
            view = torch.div(picked, keep.shape[1], rounding_mode="floor")
            per_view = {id(color): color.index_select(0, view) for color in colors}  # callers repeat one colour
            colors = [per_view[id(color)] for color in colors]
        else:
            index = torch.where(keep[..., None], base[..., None] + self.channel_offsets, self.spare)
            colors = [color[:, None, :] for color in colors]
        # take / put_ on the flat elements: cheaper than advanced indexing (no index broadcasting).
        old = self.flat.take(index)
        if self.is_float:
            value = old.to(torch.promote_types(self.dtype, torch.float32))
            for coverage, color in zip(coverages, colors, strict=True):
                weight = torch.floor(coverage.clamp(0.0, 1.0) * 256.0 + 0.5) / 256.0
                value = value + (color / 255.0 - value) * weight[..., None]
            self.flat.put_(index, value.to(self.dtype))
            return
        level = old.to(torch.int32)
        for coverage, color in zip(coverages, colors, strict=True):
            weight = torch.floor(coverage.clamp(0.0, 1.0) * 256.0 + 0.5).to(torch.int32)
            rgb = torch.floor(color + 0.5).to(torch.int32)
            level = level + (((rgb - level) * weight[..., None] + 128) >> 8)
        self.flat.put_(index, level.to(self.dtype))


def _segment_window(segment: torch.Tensor, reach: float, major: int, height: int, width: int):
    """Candidate pixels ``(rows, cols, inside)`` ``(B, P)`` of everything within ``reach`` of ``segment``.

    ``segment`` ``(B, 4)`` is ``(u0, v0, u1, v1)``, finite. The window runs along the segment's major
    axis (``major`` pixels from ``reach`` before its start, clipped to the image) and, at each position
    ``t``, over the pixels within ``reach * sqrt(1 + slope^2)`` of the segment's centre line across it:
    the capsule's cross-section there, round caps included.
    """
    u0, v0, u1, v1 = segment.unbind(1)
    steep = (v1 - v0).abs() > (u1 - u0).abs()
    a0, b0 = torch.where(steep, v0, u0), torch.where(steep, u0, v0)
    a1, b1 = torch.where(steep, v1, u1), torch.where(steep, u1, v1)
    forward = a0 <= a1
    a_lo, a_hi = torch.where(forward, a0, a1), torch.where(forward, a1, a0)
    b_lo, b_hi = torch.where(forward, b0, b1), torch.where(forward, b1, b0)
    span = a_hi - a_lo
    slope = torch.where(span > 0, (b_hi - b_lo) / torch.where(span > 0, span, 1.0), 0.0)
    # Integers within [centre - half - margin, centre + half], half <= sqrt(2) reach (slope <= 1 after
    # choosing the major axis).
    margin = 1e-3
    across = math.floor(2 * math.sqrt(2) * reach + margin) + 1
    t0 = torch.ceil(a_lo - reach).clamp(min=0)
    t = t0[:, None] + torch.arange(major, device=segment.device, dtype=segment.dtype)  # (B, major)
    centre = b_lo[:, None] + slope[:, None] * (
        torch.minimum(torch.maximum(t, a_lo[:, None]), a_hi[:, None]) - a_lo[:, None]
    )
    half = reach * torch.sqrt(1 + slope * slope)
    s0 = torch.ceil(centre - half[:, None] - margin)
    s = s0[..., None] + torch.arange(across, device=segment.device, dtype=segment.dtype)  # (B, major, across)
    t = t[..., None].expand_as(s)
    rows = torch.where(steep[:, None, None], t, s).reshape(s.shape[0], -1)
    cols = torch.where(steep[:, None, None], s, t).reshape(s.shape[0], -1)
    inside = (rows >= 0) & (rows < height) & (cols >= 0) & (cols < width)
    return rows, cols, inside


def capsule_coverage(
    u: torch.Tensor, v: torch.Tensor, segment: torch.Tensor, half_width: float | torch.Tensor
) -> torch.Tensor:
    """Coverage ``(B, P)`` of pixels ``(u, v)`` by capsules ``(B, 4)`` of ``half_width`` (one for all, or
    ``(B,)``; a point: a disc)."""
    if isinstance(half_width, torch.Tensor):
        half_width = half_width[:, None]
    u0, v0, u1, v1 = (c[:, None] for c in segment.unbind(1))
    du, dv = u1 - u0, v1 - v0
    length2 = du * du + dv * dv
    pu, pv = u - u0, v - v0
    along = ((pu * du + pv * dv) / torch.where(length2 > 0, length2, 1.0)).clamp(0.0, 1.0)
    distance = torch.hypot(pu - along * du, pv - along * dv)
    return half_width + 0.5 - distance


def ring_coverage(u: torch.Tensor, v: torch.Tensor, centre: torch.Tensor, radius: torch.Tensor, half_width: float):
    """Coverage ``(B, P)`` of pixels ``(u, v)`` by circles of ``radius`` ``(B,)`` around ``centre`` ``(B, 2)``."""
    distance = torch.hypot(u - centre[:, :1], v - centre[:, 1:])
    return half_width + 0.5 - (distance - radius[:, None]).abs()


def draw_capsules(
    canvas: Canvas,
    hull: torch.Tensor,
    segments: list[torch.Tensor],
    active: list[torch.Tensor],
    half_width: float | torch.Tensor,
    color: torch.Tensor,
    major: int,
    widest: float | None = None,
) -> None:
    """Blend capsules ``segments[k]`` ``(B, 4)`` of one colour ``(B, 3)`` one after the other, where ``active[k]``.

    All of a view's capsules lie on its ``hull`` segment ``(B, 4)`` (the runs of one shooting line), so one
    window serves them all; ``major`` bounds the hull's extent along its major axis plus both caps, pixels.
    ``half_width`` is one for all capsules or ``(B,)`` per view, bounded by ``widest`` (pixels).
    """
    finite = torch.isfinite(hull).all(1)
    for segment in segments:
        finite &= torch.isfinite(segment).all(1)
    hull = torch.where(finite[:, None], hull, 0.0)
    reach = (float(half_width) if widest is None else widest) + 0.5 + 1e-3
    rows, cols, inside = _segment_window(hull, reach, major, canvas.height, canvas.width)
    coverages = []
    for segment, on in zip(segments, active, strict=True):
        coverage = capsule_coverage(cols, rows, torch.where(finite[:, None], segment, 0.0), half_width)
        coverages.append(torch.where((on & finite)[:, None], coverage, 0.0))
    keep = inside & (torch.stack(coverages).amax(0) > 0)
    canvas.blend(rows.long(), cols.long(), keep, coverages, [color] * len(coverages))


def draw_rings(
    canvas: Canvas,
    centre: torch.Tensor,
    radii: list[torch.Tensor],
    active: torch.Tensor,
    half_width: float,
    color: torch.Tensor,
    max_radius: float,
) -> None:
    """Blend circles of ``radii[k]`` ``(B,)`` around ``centre`` ``(B, 2)``, stroked ``2 * half_width``, in order.

    ``max_radius`` bounds every radius (pixels): it sizes the window.
    """
    finite = torch.isfinite(centre).all(1) & active
    for radius in radii:
        finite &= torch.isfinite(radius)
    centre = torch.where(finite[:, None], centre, 0.0)
    reach = max_radius + half_width + 0.5 + 1e-3
    point = torch.cat([centre, centre], dim=1)
    rows, cols, inside = _segment_window(point, reach, math.floor(2 * reach) + 2, canvas.height, canvas.width)
    coverages = [
        torch.where(finite[:, None], ring_coverage(cols, rows, centre, torch.where(finite, r, 0.0), half_width), 0.0)
        for r in radii
    ]
    keep = inside & (torch.stack(coverages).amax(0) > 0)
    canvas.blend(rows.long(), cols.long(), keep, coverages, [color] * len(coverages))
