"""Shooting lines and scope reticles for a batch of views on one device (the tensor twin of aimbot.render).

The rules are the core's (RenderOnFixedCamera / RenderOnWristCamera of the paper's Appendix A.1, as
:mod:`aimbot.render` implements them): march, then, when the end-effector origin is visible, draw the
line over the longest visible span (open gripper) or every span (closed) and the end-effector dot on fixed
views, the reticle at the last visible point on wrist views. The core is the reference: the tests hold
this module to its traces and pixels, and to the golden images in tests/golden/.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable
from dataclasses import dataclass, replace
from functools import lru_cache
from typing import Any, TypeVar

import numpy as np
import torch

from aimbot.camera import Camera
from aimbot.deprecation import warn_deprecated
from aimbot.end_effector import EndEffector
from aimbot.errors import fail, wrong_type
from aimbot.render import render_view
from aimbot.style import Style
from aimbot.torch.jitter import jittered, sample_keys
from aimbot.torch.march import RayMarch, march, metric_depth, projection_matrices, ray_pixels
from aimbot.torch.raster import Canvas, dense_elements, draw_capsules, draw_rings
from aimbot.trace import DEFAULT_TRACE_CONFIG, TraceConfig, ViewKind, check_view_kind

F = TypeVar("F", bound=Callable[..., Any])


def channels_last_of(images: torch.Tensor, channels_last: bool | None = None, name: str = "images") -> bool:
    """Whether ``images`` ``(B, H, W, 3)`` (True) or ``(B, 3, H, W)`` (False) hold channels last.

    ``None`` infers it from the shape: the axis of size 3 (``(B, 3, H, 3)`` is ambiguous: pass it).
    """
    if images.ndim != 4:
        raise fail(name, f"has shape {tuple(images.shape)}", "pass a batch (B, H, W, 3) or (B, 3, H, W)")
    last, first = images.shape[3] == 3, images.shape[1] == 3
    if channels_last is None:
        if last == first:
            raise fail(name, f"has shape {tuple(images.shape)}", "pass channels_last=True (B, H, W, 3) or False")
        return last
    if not (last if channels_last else first):
        layout = "(B, H, W, 3)" if channels_last else "(B, 3, H, W)"
        raise fail(name, f"has shape {tuple(images.shape)}", f"pass {layout} images for channels_last={channels_last}")
    return channels_last


def _batched(value: Any, name: str, tail: tuple[int, ...], batch: int, like: torch.Tensor) -> torch.Tensor:
    """``value`` as a ``(batch, *tail)`` tensor of ``like``'s dtype and device (one shared value broadcast)."""
    # NumPy input is copied: small matrices, and a read-only array (a Camera's) cannot be shared.
    tensor = value if isinstance(value, torch.Tensor) else torch.from_numpy(np.array(value, dtype=np.float64))
    tensor = tensor.to(device=like.device, dtype=like.dtype)
    if tensor.shape == tail:
        tensor = tensor.expand(batch, *tail)
    if tuple(tensor.shape) != (batch, *tail):
        shape = ", ".join(map(str, tail))
        raise fail(name, f"has shape {tuple(tensor.shape)} for {batch} views", f"pass ({shape}) or ({batch}, {shape})")
    return tensor


def row_text(row: int, leading: tuple[int, ...]) -> str:
    """Row ``row`` of ``N = prod(leading)`` flattened rows as a user indexes it: ``"row 2"``, ``"row (1, 3)"``."""
    index = np.unravel_index(row, leading)
    return f"row {int(index[0])}" if len(leading) == 1 else f"row {tuple(int(i) for i in index)}"


def check_finite_rows(
    values: torch.Tensor, name: str, leading: tuple[int, ...], fix: str, problem: str = "holds NaN or infinity"
) -> None:
    """Raise naming ``name`` and the first row of ``values`` ``(N, ...)`` holding NaN or infinity (``problem``).

    ``leading`` is the shape the ``N = prod(leading)`` rows come from (``()``: one sample, no row to name).
    A non-finite pose or camera matrix would draw no cue on its row and say nothing, where the core raises.
    """
    bad = ~torch.isfinite(values.reshape(len(values), math.prod(values.shape[1:]))).all(1)
    if not bool(bad.any()):
        return
    rows = bad.nonzero()[:, 0].tolist()
    if not leading:
        raise fail(name, problem, fix)
    others = f" (and {len(rows) - 1} more rows)" if len(rows) > 1 else ""
    total = leading[0] if len(leading) == 1 else leading
    raise fail(name, f"{row_text(rows[0], leading)} of {total} {problem}{others}", fix)


def _flags(value: Any, name: str, batch: int, device: torch.device) -> torch.Tensor:
    tensor = value.to(device) if isinstance(value, torch.Tensor) else torch.from_numpy(np.array(value)).to(device)
    if tensor.ndim == 0:
        tensor = tensor.expand(batch)
    if tuple(tensor.shape) != (batch,) or tensor.is_floating_point() or tensor.is_complex():
        raise fail(name, f"is {tuple(tensor.shape)} {tensor.dtype}", f"pass ({batch},) bools (or one bool)")
    return tensor.bool()


@lru_cache(maxsize=64)
def _colors(style: Style, device: torch.device, dtype: torch.dtype) -> dict[str, torch.Tensor]:
    """The style's colours as ``(2, 3)`` tensors (row 0: closed / not holding, row 1: open / holding), 0..255."""
    holding = style.reticle_color if style.grasp is None else style.grasp.color
    pairs = {
        "line": (style.line_closed, style.line_open),
        "dot": (style.dot_closed, style.dot_open),
        "arms": (style.reticle_color, holding),
    }
    return {key: torch.tensor([c.as_rgb() for c in pair], dtype=dtype, device=device) for key, pair in pairs.items()}


def _pick(colors: torch.Tensor, state: torch.Tensor) -> torch.Tensor:
    """``(B, 3)``: row 1 of ``colors`` where ``state``, row 0 elsewhere."""
    return torch.where(state[:, None], colors[1], colors[0])


def _point(uv: torch.Tensor) -> torch.Tensor:
    """``(B, 4)`` zero-length segments (discs) at ``uv`` ``(B, 2)``."""
    return torch.cat([uv, uv], dim=1)


def _draw_shooting_line(
    canvas: Canvas, ray: RayMarch, is_open: torch.Tensor, style: Style, scale: float, tolerance: int
) -> None:
    """Line over the longest visible span (open) or every span (closed) where the origin is visible, then the dot.

    Spans are runs of visible points among ``[origin, point 0, point 1, ...]``: index ``j`` is point ``j - 1``,
    ``j = 0`` the origin (visible where anything is drawn). A march sees at most ``tolerance`` invisible
    points, so a ray has at most ``tolerance + 1`` spans.
    """
    batch = len(ray)
    device = ray.visible.device
    drawn = ray.start_visible
    visible = torch.cat([torch.ones_like(ray.visible[:, :1]), ray.visible], dim=1)  # (B, N + 1)
    nothing = torch.zeros_like(visible[:, :1])
    starts = visible & ~torch.cat([nothing, visible[:, :-1]], dim=1)
    ends = visible & ~torch.cat([visible[:, 1:], nothing], dim=1)
    slots = tolerance + 1
    run = starts.long().cumsum(1) - 1
    index = torch.arange(visible.shape[1], device=device).expand(batch, -1)
    spare = torch.full((batch, slots + 1), 0, dtype=torch.long, device=device)
    first = spare.scatter(1, torch.where(starts, run, slots), index)[:, :slots]
    last = spare.scatter(1, torch.where(ends, run, slots), index)[:, :slots]
    slot = torch.arange(slots, device=device)
    exists = slot < starts.sum(1, keepdim=True)
    best = torch.where(exists, last - first, -1).argmax(1, keepdim=True)  # the first of the longest
    first = torch.where(is_open[:, None], first.gather(1, best), first)
    last = torch.where(is_open[:, None], last.gather(1, best), last)
    active = torch.where(is_open[:, None], slot == 0, exists) & drawn[:, None]
    used = max(1, int(active.sum(1).max())) if batch else 1  # spans drawn by the busiest view
    first, last, active = first[:, :used], last[:, :used], active[:, :used]
    uv = torch.cat([ray.start_uv[:, None], ray.points_uv], dim=1)  # (B, N + 1, 2)
    begin = uv.gather(1, first[..., None].expand(-1, -1, 2))
    end = uv.gather(1, last[..., None].expand(-1, -1, 2))
    final = (active.sum(1) - 1).clamp(min=0)[:, None, None].expand(-1, 1, 2)
    hull = torch.cat([begin[:, 0], end.gather(1, final)[:, 0]], dim=1)
    colors = _colors(style, device, ray.points_uv.dtype)
    half_width = style.line_width_px / 2 * scale
    # The window spans the longest drawn line of the batch (not the image): most lines are short.
    extent = torch.where(active[:, 0], (hull[:, 2:] - hull[:, :2]).abs().amax(1), 0.0)
    longest = min(float(extent.max()) if batch else 0.0, max(canvas.height, canvas.width))
    draw_capsules(
        canvas,
        hull,
        [torch.cat([begin[:, k], end[:, k]], dim=1) for k in range(used)],
        [active[:, k] for k in range(used)],
        half_width,
        _pick(colors["line"], is_open),
        math.floor(longest + 2 * (half_width + 0.5 + 1e-3)) + 2,
    )
    _draw_dot(canvas, ray.start_uv, drawn, style.dot_radius_px * scale, _pick(colors["dot"], is_open))


def _draw_dot(
    canvas: Canvas,
    uv: torch.Tensor,
    active: torch.Tensor,
    radius: float | torch.Tensor,
    color: torch.Tensor,
    largest: float | None = None,
) -> None:
    """Discs of ``radius`` (pixels, one for all or ``(B,)``; ``largest`` bounds a per-view radius) at ``uv``."""
    point = _point(uv)
    bound = float(radius) if largest is None else largest
    major = math.floor(2 * (bound + 0.5 + 1e-3)) + 2
    draw_capsules(canvas, point, [point], [active], radius, color, major, bound)


def _center_radius(length: torch.Tensor, style: Style, scale: float) -> tuple[torch.Tensor | float, float]:
    """Reticle centre-dot radius ``(B,)`` (or one for all) and its largest value, pixels (``center_radius``
    of :mod:`aimbot.render`: ``Style.reticle_center_sizes`` steps it with the arm ``length`` ``(B,)``)."""
    sizes = style.reticle_center_sizes
    if sizes is None:
        constant = style.reticle_center_radius_px * scale
        return constant, constant
    sizes = sizes.scaled(scale)
    stepped = torch.where(
        length < sizes.short_below_px,
        sizes.short_radius_px,
        torch.where(length > sizes.long_above_px, sizes.long_radius_px, sizes.middle_radius_px),
    )
    return stepped, max(sizes.short_radius_px, sizes.middle_radius_px, sizes.long_radius_px)


def _roll_angle(
    projection: torch.Tensor,
    cam_from_world: torch.Tensor,
    origin: torch.Tensor,
    direction: torch.Tensor,
    x_axis: torch.Tensor,
    distance: torch.Tensor,
    centre: torch.Tensor,
    style: Style,
) -> torch.Tensor:
    """``(B,)`` angle of the crosshair's first arm from the image's +u towards +v, radians (0 without roll)."""
    if not style.rotate_with_roll:
        return torch.zeros_like(distance)
    if style.roll_angle == "camera_frame":
        # atan2(R[1, 0], R[0, 0]) of R = R_cam_from_world @ R_world_from_ee: its first column is the
        # gripper's x axis in camera axes (the core recovers the same from the projection alone).
        x_cam = (cam_from_world[:, :3, :3] @ x_axis[:, :, None])[:, :, 0]
        return torch.atan2(x_cam[:, 1], x_cam[:, 0])
    point = origin + distance[:, None] * direction
    tip_u, tip_v, _ = ray_pixels(
        projection, point, x_axis, torch.full((1,), 0.01, dtype=origin.dtype, device=origin.device)
    )
    tip = torch.cat([tip_u, tip_v], dim=1)
    turns = torch.isfinite(tip).all(1) & (tip != centre).any(1)
    return torch.where(turns, torch.atan2(tip[:, 1] - centre[:, 1], tip[:, 0] - centre[:, 0]), 0.0)


def _draw_reticle(
    canvas: Canvas,
    ray: RayMarch,
    projection: torch.Tensor,
    cam_from_world: torch.Tensor,
    origin: torch.Tensor,
    direction: torch.Tensor,
    x_axis: torch.Tensor,
    is_open: torch.Tensor,
    holding: torch.Tensor,
    style: Style,
    scale: float,
) -> None:
    """Crosshair (or bullseye) at the stop point, arms longer the nearer the surface, then the centre dot.

    The stop point is the last visible ray point or, with none, the (visible) origin at distance 0:
    contact or a held object, the longest arms (``RayMarch.distance_m``; docs/conventions.md, "contact").
    """
    drawn = ray.start_visible
    distance = ray.distance_m.nan_to_num(0.0)  # NaN only where nothing is drawn
    centre = ray.stop_uv
    min_length, max_length = style.reticle_min_length_px * scale, style.reticle_max_length_px * scale
    if style.fixed_length_px is not None:
        longest = style.fixed_length_px * scale
        length = torch.full_like(distance, longest)
    else:
        longest = max_length
        if style.reticle_distance == "camera_z":  # the stop point's depth in the wrist camera
            law_distance = ray_pixels(projection, origin, direction, distance[:, None])[2][:, 0]
        else:
            law_distance = distance
        nearness = ((style.max_surface_distance_m - law_distance) / style.max_surface_distance_m).clamp(min=0.0)
        length = min_length + nearness * (max_length - min_length)
    angle = _roll_angle(projection, cam_from_world, origin, direction, x_axis, distance, centre, style)
    colors = _colors(style, origin.device, origin.dtype)
    arms = _pick(colors["arms"], holding)
    half_width = style.reticle_width_px / 2 * scale
    if style.reticle_shape == "bullseye":
        draw_rings(canvas, centre, [length, length / 2], drawn, half_width, arms, longest)
    else:
        cos, sin = torch.cos(angle), torch.sin(angle)
        du, dv = length * cos, length * sin
        cu, cv = centre.unbind(1)
        major = math.floor(2 * longest + 2 * (half_width + 0.5 + 1e-3)) + 2
        lines = (
            torch.stack([cu - du, cv - dv, cu + du, cv + dv], dim=1),
            torch.stack([cu + dv, cv - du, cu - dv, cv + du], dim=1),
        )
        if style.reticle_gap_divisor is None:
            for segment in lines:
                draw_capsules(canvas, segment, [segment], [drawn], half_width, arms, major)
        else:
            # Four arms from the gap out where the gap is at least a pixel, the two lines elsewhere, in
            # the core's drawing order (blending order decides overlapping pixels).
            gap = torch.floor(length / style.reticle_gap_divisor)
            gu, gv = gap * cos, gap * sin
            has_gap = gap > 0
            arm_segments = (
                torch.stack([cu + gu, cv + gv, cu + du, cv + dv], dim=1),
                torch.stack([cu - gu, cv - gv, cu - du, cv - dv], dim=1),
                torch.stack([cu - gv, cv + gu, cu - dv, cv + du], dim=1),
                torch.stack([cu + gv, cv - gu, cu + dv, cv - du], dim=1),
            )
            for k, arm in enumerate(arm_segments):
                segment = torch.where(has_gap[:, None], arm, lines[k]) if k < 2 else arm
                active = drawn if k < 2 else drawn & has_gap
                draw_capsules(canvas, segment, [segment], [active], half_width, arms, major)
    radius, largest = _center_radius(length, style, scale)
    _draw_dot(canvas, centre, drawn, radius, _pick(colors["dot"], is_open), largest)


@lru_cache(maxsize=64)
def unjittered(style: Style) -> Style:
    """``style`` without its jitter, cached (its kernel settings with it): for a pose misaligned already."""
    return replace(style, jitter=None)


def _render_by_core(
    images: torch.Tensor,
    depth_m: torch.Tensor,
    K: Any,
    cam_from_world: Any,
    world_from_ee: Any,
    is_open: Any,
    kind: ViewKind,
    style: Style,
    gripper_width_m: Any,
    last: bool,
    inplace: bool,
) -> torch.Tensor:
    """:func:`render` for a style with ``TraceConfig.rules="official_libero"``: the numba core draws view by
    view on the CPU (float64 geometry; the engine has no tensor version of those rules), into a copy of the
    images (``images`` itself when ``inplace``) on their device. ``world_from_ee`` is already misaligned."""
    batch = images.shape[0]
    height, width = depth_m.shape[-2:]
    like = torch.empty(0, dtype=torch.float64)
    K64, cameras, poses = (t.numpy() for t in _pose_inputs(depth_m.cpu(), K, cam_from_world, world_from_ee, like.dtype))
    opened = _flags(is_open, "is_open", batch, torch.device("cpu")).numpy()
    widths = None
    if style.grasp is not None and gripper_width_m is not None:
        widths = _batched(gripper_width_m, "gripper_width_m", (), batch, like).clamp(min=0.0).numpy()
    out = images if inplace else images.clone()
    work = out.cpu() if out.dtype in (torch.uint8, torch.float32) else out.cpu().float()
    depths = depth_m.detach().cpu().double().numpy()
    for b in range(batch):
        view = work[b] if last else work[b].permute(1, 2, 0)
        ee = EndEffector.from_matrix(poses[b], bool(opened[b]), None if widths is None else float(widths[b]))
        camera = Camera(K64[b], cameras[b], width, height)
        float_canvas = view.dtype == torch.float32
        canvas = view.numpy()
        render_view(
            kind, canvas, depths[b], camera, ee, unjittered(style), None, traced=False, float_canvas=float_canvas
        )
    if work.data_ptr() != out.data_ptr():
        out.copy_(work)
    return out


@dataclass(frozen=True, eq=False)
class CameraBatch:
    """The cameras of ``B`` views as tensors: what :class:`aimbot.Camera` is to the core.

    Convention:
        ``K`` ``(B, 3, 3)`` or one ``(3, 3)`` shared by all views; ``cam_from_world`` ``(B, 4, 4)`` or one
        ``(4, 4)``, rigid, metres, OpenCV camera axes. Tensors on any device, NumPy arrays or nested
        sequences; checked by the function they are passed to.
    """

    K: Any
    cam_from_world: Any

    @staticmethod
    def of(camera: Camera) -> CameraBatch:
        """The batch of an :class:`aimbot.Camera` (one pose, or ``(F, 4, 4)`` poses of a moving camera)."""
        return CameraBatch(camera.K, camera.cam_from_world)


@dataclass(frozen=True, eq=False)
class EndEffectorBatch:
    """The end-effectors of ``B`` views as tensors: what :class:`aimbot.EndEffector` is to the core.

    Convention:
        ``world_from_ee`` ``(B, 4, 4)`` or one ``(4, 4)``, rigid, metres (the gripper points along
        ``TraceConfig.pointing_axis`` of its frame); ``is_open`` ``(B,)`` bools or one bool;
        ``gripper_width_m`` ``(B,)`` finger openings in metres or one, or None (needed by grasp-sensing
        styles on wrist views).
    """

    world_from_ee: Any
    is_open: Any
    gripper_width_m: Any = None

    @staticmethod
    def of(ee: EndEffector) -> EndEffectorBatch:
        """The batch of an :class:`aimbot.EndEffector` (one frame or ``F``)."""
        return EndEffectorBatch(ee.world_from_ee, ee.is_open, ee.gripper_width_m)


def _batches(camera: Any, ee: Any) -> tuple[CameraBatch, EndEffectorBatch]:
    """``camera`` and ``ee`` as the tensor batches, from the batches themselves or the core's objects."""
    batches: list[Any] = []
    roles: tuple[tuple[str, Any, Any, type], ...] = (
        ("camera", camera, CameraBatch, Camera),
        ("ee", ee, EndEffectorBatch, EndEffector),
    )
    for name, value, batch_type, core_type in roles:
        if type(value) is batch_type:
            batches.append(value)
        elif isinstance(value, core_type):
            batches.append(batch_type.of(value))
        else:
            raise wrong_type(name, value, f"an aimbot.torch.{batch_type.__name__} or an aimbot.{core_type.__name__}")
    return batches[0], batches[1]


def _six_tensor_form(*options: str) -> Callable[[F], F]:
    """Accept the old form ``f(images?, depth, K, cam_from_world, world_from_ee[, is_open], *options)`` of
    :func:`render` / :func:`trace` (raw tensors where the core takes objects), with a DeprecationWarning.

    ``options``: the parameters the old form took positionally after the tensors, now keyword-only.
    """

    def decorate(function: F) -> F:
        name = function.__name__
        leading = 2 if name == "render" else 1  # images and depth, or depth alone
        tensors = 4 if name == "render" else 3  # K, cam_from_world, world_from_ee(, is_open)

        @functools.wraps(function)
        def wrapper(*args: Any, **kwargs: Any) -> Any:
            if len(args) <= leading + 2:
                return function(*args, **kwargs)
            raw, rest = args[leading : leading + tensors], args[leading + tensors :]
            if len(raw) < tensors or len(rest) > len(options):
                raise TypeError(
                    f"{name}() takes {leading + 2} positional arguments ({', '.join(NEW_FORMS[name])}) "
                    f"({len(args)} given)"
                )
            for key, value in zip(options, rest, strict=False):
                if key in kwargs:
                    raise TypeError(f"{name}() got multiple values for argument {key!r}")
                kwargs[key] = value
            camera = CameraBatch(raw[0], raw[1])
            if name == "render":
                ee = EndEffectorBatch(raw[2], raw[3], kwargs.pop("gripper_width_m", None))
            else:
                ee = EndEffectorBatch(raw[2], True)  # a march reads the pose alone
            warn_deprecated(
                f"aimbot.torch.{name}() with raw K, cam_from_world, world_from_ee tensors",
                f"call {name}({', '.join(NEW_FORMS[name])}, kind=..., ...) with an aimbot.torch.CameraBatch and "
                "EndEffectorBatch (or an aimbot.Camera and EndEffector)",
            )
            return function(*args[:leading], camera, ee, **kwargs)

        return wrapper  # type: ignore[return-value]

    return decorate


NEW_FORMS = {"render": ("images", "depth", "camera", "ee"), "trace": ("depth", "camera", "ee")}


def _pose_inputs(
    depth: torch.Tensor, K: Any, cam_from_world: Any, world_from_ee: Any, dtype: torch.dtype
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    batch = depth.shape[0]
    like = torch.empty(0, dtype=dtype, device=depth.device)
    inputs = (
        _batched(K, "K", (3, 3), batch, like),
        _batched(cam_from_world, "cam_from_world", (4, 4), batch, like),
        _batched(world_from_ee, "world_from_ee", (4, 4), batch, like),
    )
    for tensor, name in zip(inputs, ("K", "cam_from_world", "world_from_ee"), strict=True):
        check_finite_rows(tensor, name, (batch,), "pass finite values (repair or drop that view)")
    return inputs


@_six_tensor_form("kind", "config")
def trace(
    depth: torch.Tensor,
    camera: CameraBatch | Camera,
    ee: EndEffectorBatch | EndEffector,
    *,
    kind: ViewKind = "fixed",
    config: TraceConfig | None = None,
    depth_scale: float | None = None,
    dtype: torch.dtype = torch.float32,
) -> RayMarch:
    """March the pointing rays of ``B`` views, each through its own depth image and camera.

    Convention:
        ``depth`` ``(B, H, W)`` (or with a singleton channel) metric z-depth, metres (integer with
        ``depth_scale``); ``camera`` and ``ee`` as :class:`CameraBatch` / :class:`EndEffectorBatch` (or an
        :class:`aimbot.Camera` / :class:`aimbot.EndEffector`) of ``B`` views or one shared by all; OpenCV
        camera axes; pixel centres at integers. The ray runs along ``config.pointing_axis`` of the
        end-effector frame.

    Args:
        kind: ``"fixed"`` or ``"wrist"``: picks the end-effector occlusion slack.
        config: march settings (default :class:`aimbot.TraceConfig`).
        dtype: compute precision; float32 matches the core's float64 traces within a small fraction of a
            pixel, float64 to rounding.

    Returns:
        A :class:`RayMarch` of tensors on ``depth``'s device.
    """
    check_view_kind(kind)
    cameras, ees = _batches(camera, ee)
    cfg = config if config is not None else DEFAULT_TRACE_CONFIG
    depth_m = metric_depth(depth, depth_scale, dtype)
    K, cam_from_world, world_from_ee = _pose_inputs(
        depth_m, cameras.K, cameras.cam_from_world, ees.world_from_ee, dtype
    )
    axis = torch.tensor(cfg.pointing_axis, dtype=dtype, device=depth_m.device)
    direction = world_from_ee[:, :3, :3] @ axis
    return march(depth_m, projection_matrices(K, cam_from_world), world_from_ee[:, :3, 3], direction, cfg, kind)


@_six_tensor_form("kind", "style")
def render(
    images: torch.Tensor,
    depth: torch.Tensor,
    camera: CameraBatch | Camera,
    ee: EndEffectorBatch | EndEffector,
    *,
    kind: ViewKind = "fixed",
    style: Style | str | None = None,
    depth_scale: float | None = None,
    jitter_keys: torch.Tensor | None = None,
    channels_last: bool | None = None,
    dtype: torch.dtype = torch.float32,
    inplace: bool = False,
) -> torch.Tensor:
    """Cues on ``B`` views of one kind in one batch of tensor operations; returns new images.

    Shooting lines on ``"fixed"`` views, reticles on ``"wrist"`` views, by the rules of
    :func:`aimbot.render_batch`; a view whose end-effector origin is hidden comes back unchanged.

    Convention:
        ``images`` ``(B, H, W, 3)`` or ``(B, 3, H, W)``, RGB, uint8 (0..255) or float (``[0, 1]``);
        ``depth`` ``(B, H, W)`` (or with a singleton channel) metric z-depth aligned to the images,
        metres (integer with ``depth_scale``); ``camera`` a :class:`CameraBatch` (``K`` ``(B, 3, 3)``,
        ``cam_from_world`` ``(B, 4, 4)`` rigid, metres; one ``(3, 3)`` / ``(4, 4)`` is shared by all views)
        or an :class:`aimbot.Camera`; ``ee`` an :class:`EndEffectorBatch` (``world_from_ee`` ``(B, 4, 4)``,
        ``is_open`` ``(B,)`` bools, ``gripper_width_m`` ``(B,)`` metres) or an :class:`aimbot.EndEffector`.
        OpenCV camera axes; pixel centres at integers.

    Args:
        kind: ``"fixed"`` (shooting line) or ``"wrist"`` (reticle).
        style: a :class:`aimbot.Style`, a preset name, or None for the default.
        depth_scale: metres per unit of integer depth.
        jitter_keys: ``(B,)`` per-sample keys of the ``"random"`` control's noise
            (:func:`aimbot.torch.sample_keys`); by default the keys of the poses ``world_from_ee`` as given,
            in float64, which are the core's (:func:`aimbot.render.jittered` draws the same noise). Pass
            the same keys for every camera of a sample: they then see the same misaligned pose.
        channels_last: the image layout, inferred from the shape when None.
        dtype: compute precision of the geometry (the images keep their own dtype).
        inplace: draw into ``images`` itself (its elements in one block of memory, in any axis order)
            instead of a copy: spares copying every image, e.g. of a batch the collate function has just
            made, or of a decoded ``(H, W, 3)`` frame permuted to ``(3, H, W)``.

    Returns:
        The images with cues: a new tensor of the input's shape, dtype and device (``images`` itself
        when ``inplace``).
    """
    last = channels_last_of(images, channels_last)
    return _draw(images, last, inplace, depth, camera, ee, kind, style, depth_scale, jitter_keys, dtype)


def cue_layer(
    depth: torch.Tensor,
    camera: CameraBatch | Camera,
    ee: EndEffectorBatch | EndEffector,
    *,
    kind: ViewKind = "fixed",
    style: Style | str | None = None,
    depth_scale: float | None = None,
    jitter_keys: torch.Tensor | None = None,
    channels_last: bool = False,
    dtype: torch.dtype = torch.float32,
) -> torch.Tensor:
    """The cues of ``B`` views as layers of their own, beside the images rather than in them (e.g. as extra
    input channels, AxisGuide's way).

    The shapes :func:`render` draws, drawn by the same operations onto transparent layers: premultiplied
    RGBA, zero wherever nothing is drawn. ``torch.cat([images, layers], dim=1)`` feeds them to a model;
    :func:`composite` blends them over later, giving :func:`render`'s pixels within 1 level (uint8) or
    float rounding (float images).

    Convention:
        As :func:`render`, without the images: ``depth`` ``(B, H, W)`` (or with a singleton channel) metric
        z-depth, metres (integer with ``depth_scale``); ``camera`` / ``ee`` batches or core objects; OpenCV
        camera axes; pixel centres at integers.

    Args:
        channels_last: the layers' layout, ``(B, H, W, 4)`` (True) or ``(B, 4, H, W)`` (False, PyTorch's).
        kind, style, depth_scale, jitter_keys, dtype: as :func:`render`.

    Returns:
        ``(B, 4, H, W)`` (or ``(B, H, W, 4)``) float32 in ``[0, 1]`` on ``depth``'s device: premultiplied RGB
        (colour times coverage), then alpha (the coverage; the straight colour is ``rgb / alpha`` where
        alpha > 0).
    """
    depth_m = metric_depth(depth, depth_scale, dtype)
    batch, height, width = depth_m.shape
    shape = (batch, height, width, 4) if channels_last else (batch, 4, height, width)
    layers = torch.zeros(shape, dtype=torch.float32, device=depth_m.device)
    return _draw(layers, channels_last, True, depth_m, camera, ee, kind, style, None, jitter_keys, dtype)


def composite(images: torch.Tensor, layers: torch.Tensor, channels_last: bool | None = None) -> torch.Tensor:
    """``layers`` blended over ``images``: new images, what :func:`render` draws into them.

    Premultiplied "over", ``images * (1 - alpha) + rgb``, in the images' scale and dtype (uint8 rounded half
    up: within 1 level of :func:`render`, which rounds each blend to whole levels).

    Convention:
        ``images`` ``(B, 3, H, W)`` or ``(B, H, W, 3)``, uint8 or float in ``[0, 1]``; ``layers`` in the same
        layout with 4 channels, premultiplied RGBA in ``[0, 1]`` (:func:`cue_layer`).
    """
    last = channels_last_of(images, channels_last)
    channel = 3 if last else 1
    if layers.ndim != 4 or layers.shape[channel] != 4 or not layers.is_floating_point():
        raise fail("layers", f"is {tuple(layers.shape)} {layers.dtype}", "pass cue_layer's float layers in the "
                   "images' layout")  # fmt: skip
    expected = list(images.shape)
    expected[channel] = 4
    if list(layers.shape) != expected:
        raise fail("layers", f"has shape {tuple(layers.shape)} for images {tuple(images.shape)}",
                   f"pass layers of shape {tuple(expected)}")  # fmt: skip
    colour, alpha = layers.narrow(channel, 0, 3), layers.narrow(channel, 3, 1)
    if images.is_floating_point():
        return (images * (1 - alpha) + colour).to(images.dtype)
    blended = images.to(torch.float32) * (1 - alpha) + colour * 255.0
    return torch.floor(blended + 0.5).clamp(0, 255).to(images.dtype)


def _draw(
    images: torch.Tensor,
    last: bool,
    inplace: bool,
    depth: torch.Tensor,
    camera: CameraBatch | Camera,
    ee: EndEffectorBatch | EndEffector,
    kind: ViewKind,
    style: Style | str | None,
    depth_scale: float | None,
    jitter_keys: torch.Tensor | None,
    dtype: torch.dtype,
) -> torch.Tensor:
    """:func:`render`'s work on ``images`` (channels ``last`` or first; RGB, or 4-channel cue layers)."""
    check_view_kind(kind)
    cameras, ees = _batches(camera, ee)
    gripper_width_m = ees.gripper_width_m
    style = Style.resolve(style)
    batch = images.shape[0]
    height, width = (images.shape[1], images.shape[2]) if last else (images.shape[2], images.shape[3])
    depth_m = metric_depth(depth.to(images.device), depth_scale, dtype)
    if tuple(depth_m.shape) != (batch, height, width):
        raise fail(
            "depth",
            f"is {tuple(depth_m.shape)} for images of {batch} views of {width}x{height} (WxH)",
            "pass one depth image per view, aligned to it",
        )
    world_from_ee = ees.world_from_ee
    if style.jitter is not None:  # in float64 on the CPU, as the core misaligns the same poses
        like = torch.empty(0, dtype=torch.float64)
        given_pose = _batched(world_from_ee, "world_from_ee", (4, 4), batch, like)
        given_camera = _batched(cameras.cam_from_world, "cam_from_world", (4, 4), batch, like)
        keys = jitter_keys.cpu().expand(batch) if jitter_keys is not None else sample_keys(given_pose[:, :3, :])
        world_from_ee = jittered(given_pose, style.jitter, keys, given_camera)
    if style.trace.rules != "paper":
        return _render_by_core(images, depth_m, cameras.K, cameras.cam_from_world, world_from_ee, ees.is_open, kind,
                               style, gripper_width_m, last, inplace)  # fmt: skip
    K, cam_from_world, pose = _pose_inputs(depth_m, cameras.K, cameras.cam_from_world, world_from_ee, dtype)
    is_open = _flags(ees.is_open, "is_open", batch, images.device)
    holding = torch.zeros_like(is_open)
    if style.grasp is not None and kind == "wrist":
        if gripper_width_m is None:
            raise fail(
                "gripper_width_m",
                "is None but the style senses grasps",
                "pass the finger opening in metres (robosuite: sum of robot0_gripper_qpos magnitudes)",
            )
        width_m = _batched(gripper_width_m, "gripper_width_m", (), batch, depth_m)
        check_finite_rows(width_m, "gripper_width_m", (batch,), "pass finite finger openings in metres")
        holding = ~is_open & (width_m > style.grasp.min_width_m)
    axis = torch.tensor(style.trace.pointing_axis, dtype=dtype, device=images.device)
    direction = pose[:, :3, :3] @ axis
    origin = pose[:, :3, 3]
    projection = projection_matrices(K, cam_from_world)
    ray = march(depth_m, projection, origin, direction, style.trace, kind)
    if batch == 0:
        return images if inplace else images.clone()
    if inplace and dense_elements(images) is None:
        raise fail(
            "images", "leave gaps in memory (a slice?)", "pass images.contiguous() to draw in place, or inplace=False"
        )
    canvas = Canvas(images, last, inplace)
    scale = style.scale_for(height, width)
    if kind == "fixed":
        _draw_shooting_line(canvas, ray, is_open, style, scale, style.trace.tolerance)
    else:
        x_axis = pose[:, :3, 0]
        _draw_reticle(
            canvas, ray, projection, cam_from_world, origin, direction, x_axis, is_open, holding, style, scale
        )
    return canvas.images
