"""The pointing-ray march of :mod:`aimbot.trace` (the paper's FindStopPoint) for a batch of views at once.

Every view's ray is marched over all ``TraceConfig.max_steps`` points in one set of tensor operations;
the early stop of the compiled march becomes a mask: point ``i`` counts when fewer than ``tolerance``
invisible points precede it.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from aimbot.errors import fail
from aimbot.trace import PIXEL_SNAP, TraceConfig, ViewKind, check_view_kind

CHUNK_POINTS = 64  # ray points of the first chunk of a march; each further chunk doubles


def pixel_snap(dtype: torch.dtype, height: int, width: int) -> float:
    """How far before a pixel boundary a point already reads the pixel after it, pixels.

    The core's 1e-9 px (see :data:`aimbot.trace.PIXEL_SNAP`) is below float32's resolution at image
    coordinates; the snap grows to a few units in the last place of the largest coordinate, so that
    rounding noise never picks the pixel in either precision.
    """
    return max(PIXEL_SNAP, 64 * torch.finfo(dtype).eps * max(height, width))


@dataclass(frozen=True, eq=False)
class RayMarch:
    """Pointing rays of ``B`` views, each seen by its own camera (tensors on one device).

    Convention:
        Pixels ``(u, v)`` with centres at integer coordinates; metres. Ray point ``i`` lies
        ``(i + 1) * step_m`` from the end-effector origin along the world pointing direction.

    Attributes:
        start: ``(B, 3)`` pixel and camera-frame depth ``(u, v, z)`` of the end-effector origin
            (``u, v`` NaN behind the camera).
        start_visible: ``(B,)`` the origin is inside the image and not occluded (CheckVisibility
            with the view kind's occlusion slack).
        points_uv: ``(B, N, 2)`` pixels of the ray points (NaN behind the camera), for the ``N`` points
            (at most ``TraceConfig.max_steps``) that the longest march of the batch reached.
        visible: ``(B, N)`` visibility of each marched point; False past ``num_points``.
        num_points: ``(B,)`` number of marched points.
        last_visible: ``(B,)`` index of the last visible point, -1 when none.
        step_m: the march step, metres.
        image_size: ``(H, W)`` of the depth images, pixels.

    Derived, as the core's :class:`aimbot.trace.TraceBatch`: ``start_uv`` ``(B, 2)`` (NaN behind the
    camera); ``at_origin`` ``(B,)`` the origin is visible and no marched point is; ``stop_uv`` ``(B, 2)``
    pixel of the last visible point, ``start_uv`` at the origin, NaN when nothing is visible;
    ``distance_m`` ``(B,)`` origin-to-stop distance along the ray (0 at the origin, NaN when nothing is
    visible); ``surface_at_origin`` ``(B,)`` (docs/conventions.md, "contact").
    """

    start: torch.Tensor
    start_visible: torch.Tensor
    points_uv: torch.Tensor
    visible: torch.Tensor
    num_points: torch.Tensor
    last_visible: torch.Tensor
    step_m: float
    image_size: tuple[int, int]

    def __len__(self) -> int:
        return self.start.shape[0]

    @property
    def start_uv(self) -> torch.Tensor:
        return self.start[:, :2]

    @property
    def at_origin(self) -> torch.Tensor:
        """``(B,)`` the stop point is the origin: it is visible, no marched point is (contact, a held object)."""
        return self.start_visible & (self.last_visible < 0)

    @property
    def stop_uv(self) -> torch.Tensor:
        index = self.last_visible.clamp(min=0)[:, None, None].expand(-1, 1, 2)
        uv = self.points_uv.gather(1, index)[:, 0]
        uv = torch.where(self.at_origin[:, None], self.start_uv, uv)
        return torch.where((self.last_visible >= 0)[:, None] | self.at_origin[:, None], uv, torch.nan)

    @property
    def distance_m(self) -> torch.Tensor:
        distance = (self.last_visible + 1).to(self.points_uv.dtype) * self.step_m  # 0 at the origin
        return torch.where((self.last_visible >= 0) | self.start_visible, distance, torch.nan)

    @property
    def surface_at_origin(self) -> torch.Tensor:
        """``(B,)`` as :attr:`aimbot.trace.Trace.surface_at_origin`: the stop point is the origin because a
        surface hides the first ray point (not because that point leaves the image)."""
        height, width = self.image_size
        if self.points_uv.shape[1] == 0:
            return torch.zeros_like(self.start_visible)
        u, v = self.points_uv[:, 0].unbind(1)
        lo = -0.5 - pixel_snap(self.points_uv.dtype, height, width)
        inside = (u >= lo) & (u < width + lo) & (v >= lo) & (v < height + lo)
        return self.at_origin & (self.num_points > 0) & inside


def projection_matrices(K: torch.Tensor, cam_from_world: torch.Tensor) -> torch.Tensor:
    """``K @ cam_from_world[..., :3, :]``: ``(B, 3, 4)`` world points to homogeneous pixels.

    Convention:
        ``K`` ``(B, 3, 3)`` intrinsics with last row ``[0, 0, 1]`` (so the last row of the result
        gives the camera-frame z); ``cam_from_world`` ``(B, 4, 4)`` rigid, OpenCV camera axes, metres.
    """
    return K @ cam_from_world[..., :3, :]


def ray_pixels(projection: torch.Tensor, origin: torch.Tensor, direction: torch.Tensor, distance: torch.Tensor):
    """``(u, v, z)`` ``(B, N)`` each of ``origin + distance * direction``; NaN pixels behind the camera.

    ``distance`` ``(N,)`` or ``(B, N)``; the projection is linear, so the march adds multiples of the
    projected direction to the projected origin instead of projecting every point.
    """
    origin_h = projection[:, :, :3] @ origin[:, :, None] + projection[:, :, 3:]  # (B, 3, 1)
    direction_h = projection[:, :, :3] @ direction[:, :, None]
    homogeneous = origin_h + direction_h * distance.reshape(-1, 1, distance.shape[-1])  # (B, 3, N)
    z = homogeneous[:, 2]
    in_front = z > 0
    inverse_z = torch.where(in_front, 1.0 / z, torch.nan)
    return homogeneous[:, 0] * inverse_z, homogeneous[:, 1] * inverse_z, z


def _visible(
    depth: torch.Tensor,
    u: torch.Tensor,
    v: torch.Tensor,
    z: torch.Tensor,
    epsilon: float,
    holes_block: bool,
    snap: float,
    patch: int = 1,
) -> torch.Tensor:
    """CheckVisibility of ``(B, N)`` points: in front of the camera, inside the image, nearer than the depth
    of each of the ``patch x patch`` pixels whose centres are nearest (``TraceConfig.occlusion_patch_px``;
    pixels outside the image left out, holes by ``holes_block``), as the core's ``_is_visible``."""
    height, width = depth.shape[-2:]
    lo = -0.5 - snap
    inside = (z > 0) & (u >= lo) & (u < width + lo) & (v >= lo) & (v < height + lo)
    # The patch's first row and column: floor(v + 1 - patch / 2), i.e. the pixel containing it for 1.
    # Clamped while float (far-off or NaN points are not inside anyway), so the integers cannot overflow.
    reach = max(height, width) + patch
    first_row = torch.floor(v + (1.0 - 0.5 * patch + snap)).nan_to_num_(0.0).clamp_(-reach, reach).long()
    first_col = torch.floor(u + (1.0 - 0.5 * patch + snap)).nan_to_num_(0.0).clamp_(-reach, reach).long()
    flat = depth.reshape(depth.shape[0], height * width)
    clear = inside
    for row_offset in range(patch):
        rows = first_row + row_offset
        for col_offset in range(patch):
            cols = first_col + col_offset
            in_image = (rows >= 0) & (rows < height) & (cols >= 0) & (cols < width)
            index = rows.clamp(0, height - 1) * width + cols.clamp(0, width - 1)
            observed = flat.gather(1, index)
            hole = ~((observed > 0) & (observed < torch.inf))
            nearer = z + epsilon < observed
            clear = clear & (~in_image | torch.where(hole, not holes_block, nearer))
    return clear


def march(
    depth: torch.Tensor,
    projection: torch.Tensor,
    origin: torch.Tensor,
    direction: torch.Tensor,
    config: TraceConfig,
    kind: ViewKind,
) -> RayMarch:
    """March ``B`` rays, each through its own depth image, with the rules of :func:`aimbot.trace.march_ray`.

    Convention:
        ``depth`` ``(B, H, W)`` metric z-depth in metres (holes: non-finite or ``<= 0``);
        ``projection`` ``(B, 3, 4)`` (:func:`projection_matrices`); ``origin`` ``(B, 3)`` and unit
        ``direction`` ``(B, 3)`` in world coordinates, metres. All in the compute dtype, on one device.

    Args:
        config: step, tolerance, epsilon, slacks and hole policy of the march.
        kind: ``"fixed"`` or ``"wrist"``: picks the end-effector occlusion slack.
    """
    check_view_kind(kind)
    if config.rules != "paper":
        raise fail(
            "config.rules",
            f"is {config.rules!r}: the tensor engine marches by the paper's rules only",
            "trace with aimbot.trace / aimbot.trace_batch (aimbot.torch.render draws such styles by the core)",
        )
    step, tolerance = config.step_for(kind), config.tolerance_for(kind)
    snap = pixel_snap(depth.dtype, *depth.shape[-2:])
    holes_block, patch = config.holes == "block", config.occlusion_patch_px
    batch = depth.shape[0]
    zero = torch.zeros(1, dtype=depth.dtype, device=depth.device)
    su, sv, sz = ray_pixels(projection, origin, direction, zero)
    # The origin's own test, as the core's: the slack replaces the depth epsilon (visible while z - slack < depth).
    start_visible = _visible(depth, su, sv, sz, -config.slack_m(kind), holes_block, snap, patch)[:, 0]
    # FindStopPoint ends a march at the first point preceded by `tolerance` invisible points. Points are
    # marched in growing chunks until every ray has ended: most rays end within a hundred points of 400.
    invisible_so_far = torch.zeros(batch, dtype=torch.int32, device=depth.device)
    chunks: list[tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]] = []
    first, size, max_steps = 0, CHUNK_POINTS, config.max_steps_for(kind)
    while first < max_steps:
        count = min(size, max_steps - first)
        index = torch.arange(first, first + count, dtype=depth.dtype, device=depth.device)
        u, v, z = ray_pixels(projection, origin, direction, (index + 1) * step)
        visible = _visible(depth, u, v, z, config.depth_epsilon_m, holes_block, snap, patch)
        invisible = (~visible).to(torch.int32)
        marched = (invisible_so_far[:, None] + invisible.cumsum(1) - invisible) < tolerance
        chunks.append((u, v, visible & marched, marched))
        invisible_so_far += invisible.sum(1, dtype=torch.int32)
        first, size = first + count, 2 * size
        if first < max_steps and not bool((invisible_so_far < tolerance).any()):
            break
    u, v, visible, marched = (torch.cat(parts, dim=1) for parts in zip(*chunks, strict=True))
    index = torch.arange(visible.shape[1], device=depth.device)
    last_visible = torch.where(visible, index, -1).amax(1)
    return RayMarch(
        start=torch.stack([su[:, 0], sv[:, 0], sz[:, 0]], dim=1),
        start_visible=start_visible,
        points_uv=torch.stack([u, v], dim=2),
        visible=visible,
        num_points=marched.sum(1),
        last_visible=last_visible,
        step_m=step,
        image_size=(depth.shape[-2], depth.shape[-1]),
    )


def metric_depth(
    depth: torch.Tensor, depth_scale: float | None, dtype: torch.dtype, name: str = "depth"
) -> torch.Tensor:
    """``(B, H, W)`` depth in metres in ``dtype``, from ``(B, H, W)``, ``(B, 1, H, W)`` or ``(B, H, W, 1)``.

    Convention:
        Float depth is metres unless ``depth_scale`` is given; integer depth (uint16 millimetres, say)
        needs ``depth_scale`` in metres per unit (RealSense: 0.001). Non-finite or ``<= 0``: holes.
    """
    if depth.ndim == 4 and depth.shape[1] == 1:
        depth = depth[:, 0]
    elif depth.ndim == 4 and depth.shape[3] == 1:
        depth = depth[..., 0]
    if depth.ndim != 3:
        raise fail(name, f"has shape {tuple(depth.shape)}", "pass (B, H, W), (B, 1, H, W) or (B, H, W, 1) depth")
    if depth.dtype == torch.bool or depth.is_complex():
        raise fail(name, f"has dtype {depth.dtype}", "pass float metres or integer depth with depth_scale")
    if depth_scale is None:
        if not depth.is_floating_point():
            raise fail(
                name,
                f"has integer dtype {depth.dtype} but no depth_scale was given",
                "pass depth_scale= in metres per unit (RealSense: 0.001) or convert to metres",
            )
        return depth.to(dtype)
    if not depth_scale > 0 or depth_scale == float("inf"):
        raise fail("depth_scale", f"is {depth_scale}", "pass metres per depth unit, > 0 (RealSense: 0.001)")
    return depth.to(dtype) * depth_scale
