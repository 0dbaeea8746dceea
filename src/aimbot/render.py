"""Drawing the cues: shooting lines on fixed views, reticles on wrist views (RenderOnFixedCamera and
RenderOnWristCamera of the paper's Appendix A.1), for one view, several views of a frame, or a batch."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from aimbot.camera import Camera, projection_into
from aimbot.deprecation import old_positional
from aimbot.depth import kernel_depth
from aimbot.draw import blend_ring, blend_segment, check_rgb, new_layers
from aimbot.end_effector import EndEffector, rotation_into
from aimbot.errors import check_instance, check_real, fail
from aimbot.geometry import invert_rigid, rigid_transform
from aimbot.kernels import kernel
from aimbot.noise import camera_values, frame_keys, motions, pose_values
from aimbot.settings import core_settings
from aimbot.style import DEFAULT_STYLE, Style
from aimbot.trace import (
    PIXEL_SNAP,
    Trace,
    ViewKind,
    _project,
    check_camera_and_ee,
    check_depth_size,
    check_frame_counts,
    check_single_frame,
    check_view_kind,
    march_ray,
    official_pixel,
)

LINE, RETICLE = 0, 1
Image = NDArray[np.uint8]
#: What the kernels draw into: uint8 RGB, float32 RGB in [0, 1], or a float32 cue layer (premultiplied RGBA).
Canvas = np.ndarray

# The official LIBERO code's spans (``_find_span``): a fixed view's line spans at least 3 visible samples; the
# wrist view's centre moves to the second span when it is more than 8 samples longer than the first.
OFFICIAL_MIN_LINE_SPAN = 3
OFFICIAL_SECOND_SPAN_MARGIN = 8


@kernel(inline=True)
def _ray_uv(projection, origin, direction, distance):
    u, v, _ = _project(projection, origin, direction, distance)
    return u, v


@kernel
def _draw_line_cue(image, projection, origin, direction, visible, count, su, sv, is_open, p):
    """Green line over the longest visible span (open) or purple through every span (closed), then the dot.

    Point -1 is the end-effector origin (visible: the caller checked), point i lies (i + 1) * step along.
    """
    line_color = p.line_rgb[is_open]
    best_first, best_last = -1, -1
    run_first = -1
    in_run = True
    for i in range(count + 1):
        visible_i = visible[i] if i < count else False
        if visible_i and not in_run:
            run_first = i
            in_run = True
        elif not visible_i and in_run:
            run_last = i - 1
            in_run = False
            if not is_open:
                _draw_span(image, projection, origin, direction, run_first, run_last, su, sv, line_color, p)
            elif run_last - run_first > best_last - best_first:
                best_first, best_last = run_first, run_last
    if is_open:
        _draw_span(image, projection, origin, direction, best_first, best_last, su, sv, line_color, p)
    blend_segment(image, su, sv, su, sv, p.dot_radius_px, p.dot_rgb[is_open], 1.0)


@kernel
def _draw_span(image, projection, origin, direction, first, last, su, sv, color, p):
    step = p.step_m
    if first == -1:
        u0, v0 = su, sv
    else:
        u0, v0 = _ray_uv(projection, origin, direction, (first + 1) * step)
    if last == -1:
        u1, v1 = su, sv
    else:
        u1, v1 = _ray_uv(projection, origin, direction, (last + 1) * step)
    blend_segment(image, u0, v0, u1, v1, p.line_half_width_px, color, 1.0)


@kernel(inline=True)
def reticle_length(distance, p):
    """Arm length in pixels (centre to tip) for the surface ``distance`` (metres) the style's law reads:
    ``FIXED_LENGTH`` when set, else from ``MAX_LENGTH`` at 0 m down to ``MIN_LENGTH`` at and beyond
    ``MAX_DISTANCE``, linearly (with 20 / 40 px and 0.4 m: the official ``max((0.4 - z) 50, 0) + 20``)."""
    if p.fixed_length_px > 0.0:
        return p.fixed_length_px
    scaling = max((p.max_distance_m - distance) / p.max_distance_m, 0.0)
    return p.min_length_px + scaling * (p.max_length_px - p.min_length_px)


@kernel(inline=True)
def center_radius(length, p):
    """Reticle centre-dot radius in pixels for arms of ``length`` pixels (``Style.reticle_center_sizes``)."""
    if p.center_steps:
        if length < p.short_below_px:
            return p.short_radius_px
        if length > p.long_above_px:
            return p.long_radius_px
    return p.center_radius_px


@kernel(inline=True)
def center_gap(length, p):
    """Pixels the crosshair arms leave free around the centre: ``floor(length / GAP_DIVISOR)``, or 0."""
    return np.floor(length / p.gap_divisor) if p.gap_divisor > 0 else 0.0


@kernel(inline=True)
def camera_frame_roll(cam_from_world, x_axis):
    """``atan2(R[1, 0], R[0, 0])`` of ``R = R_cam_from_world @ R_world_from_ee``: the end-effector's world
    x axis ``x_axis`` ``(3,)`` turned into camera axes by ``cam_from_world`` ``(4, 4)``."""
    r00 = cam_from_world[0, 0] * x_axis[0] + cam_from_world[0, 1] * x_axis[1] + cam_from_world[0, 2] * x_axis[2]
    r10 = cam_from_world[1, 0] * x_axis[0] + cam_from_world[1, 1] * x_axis[1] + cam_from_world[1, 2] * x_axis[2]
    return np.arctan2(r10, r00)


@kernel
def _draw_reticle_cue(
    image, projection, cam_from_world, origin, direction, x_axis, last_visible, su, sv, is_open, holding, p
):
    """Crosshair (or bullseye) at the last visible ray point, arms longer the nearer the surface.

    With no visible ray point the stop point is the (visible) origin, at distance 0: the gripper touches a
    surface or holds an object, and the arms are longest (the paper's centre falls back to the origin).
    """
    distance = (last_visible + 1) * p.wrist_step_m  # 0 when last_visible is -1
    if last_visible >= 0:
        cu, cv = _ray_uv(projection, origin, direction, distance)
    else:
        cu, cv = su, sv
    if p.camera_z_distance:
        _, _, depth_z = _project(projection, origin, direction, distance)
        length = reticle_length(depth_z, p)
    else:
        length = reticle_length(distance, p)
    angle = 0.0
    if p.roll and p.roll_camera_frame:
        angle = camera_frame_roll(cam_from_world, x_axis)
    elif p.roll:
        centre = origin + distance * direction
        tip_u, tip_v = _ray_uv(projection, centre, x_axis, 0.01)
        if np.isfinite(tip_u) and np.isfinite(tip_v) and (tip_u != cu or tip_v != cv):
            angle = np.arctan2(tip_v - cv, tip_u - cu)
    arm_color = p.arms_rgb[holding]
    if p.bullseye:
        blend_ring(image, cu, cv, length, p.reticle_half_width_px, arm_color, 1.0)
        blend_ring(image, cu, cv, length / 2, p.reticle_half_width_px, arm_color, 1.0)
    else:
        cos, sin = np.cos(angle), np.sin(angle)
        du, dv = length * cos, length * sin
        gap = center_gap(length, p)
        if gap > 0.0:  # four arms from the gap out, each pair on one side of the centre
            gu, gv = gap * cos, gap * sin
            half = p.reticle_half_width_px
            blend_segment(image, cu + gu, cv + gv, cu + du, cv + dv, half, arm_color, 1.0)
            blend_segment(image, cu - gu, cv - gv, cu - du, cv - dv, half, arm_color, 1.0)
            blend_segment(image, cu - gv, cv + gu, cu - dv, cv + du, half, arm_color, 1.0)
            blend_segment(image, cu + gv, cv - gu, cu + dv, cv - du, half, arm_color, 1.0)
        else:
            blend_segment(image, cu - du, cv - dv, cu + du, cv + dv, p.reticle_half_width_px, arm_color, 1.0)
            blend_segment(image, cu + dv, cv - du, cu - dv, cv + du, p.reticle_half_width_px, arm_color, 1.0)
    blend_segment(image, cu, cv, cu, cv, center_radius(length, p), p.dot_rgb[is_open], 1.0)


@kernel(inline=True)
def _official_runs(visible, count, min_length, most, runs):
    """``_find_span`` (reticle_builder.py L174-L197): the first ``most`` runs of at least ``min_length``
    visible samples among ``visible[:count]``, as ``(first, last)`` sample indices in ``runs[:n]``; returns n."""
    found = 0
    run_first = -1
    for i in range(count + 1):
        if i < count and visible[i]:
            if run_first < 0:
                run_first = i
            continue
        if run_first >= 0 and i - run_first >= min_length:
            runs[found, 0], runs[found, 1] = run_first, i - 1
            found += 1
            if found == most:
                break
        run_first = -1
    return found


@kernel(inline=True)
def _official_sample_pixel(projection, origin, direction, index, step):
    """The truncated pixel (:func:`aimbot.trace.official_pixel`) of ray sample ``index``, as floats."""
    u, v = _ray_uv(projection, origin, direction, (index + 1) * step)
    col, row = official_pixel(u, v)
    return float(col), float(row)


@kernel
def _draw_official_line_cue(image, projection, origin, direction, visible, count, su, sv, is_open, p):
    """The official fixed-view cue (``render_on_fix_camera``): lines over the runs of at least
    :data:`OFFICIAL_MIN_LINE_SPAN` visible samples, from a run's first sample to its last (the end-effector is
    no sample), the first such run when open (``spans[:1]``), every run when closed; then the end-effector
    dot, all at truncated pixels."""
    line_color = p.line_rgb[is_open]
    runs = np.empty((count // 2 + 1, 2), dtype=np.int64)
    for n in range(_official_runs(visible, count, OFFICIAL_MIN_LINE_SPAN, 1 if is_open else len(runs), runs)):
        u0, v0 = _official_sample_pixel(projection, origin, direction, runs[n, 0], p.step_m)
        u1, v1 = _official_sample_pixel(projection, origin, direction, runs[n, 1], p.step_m)
        blend_segment(image, u0, v0, u1, v1, p.line_half_width_px, line_color, 1.0)
    col, row = official_pixel(su, sv)
    blend_segment(image, float(col), float(row), float(col), float(row), p.dot_radius_px, p.dot_rgb[is_open], 1.0)


@kernel
def _draw_official_reticle_cue(
    image, depth, scale, projection, cam_from_world, origin, direction, x_axis, visible, count, start, is_open,
    holding, p
):  # fmt: skip
    """The official wrist-view cue (``render_on_wst_camera``): the centre is the last sample of the first
    visible run, or of the second when it is more than :data:`OFFICIAL_SECOND_SPAN_MARGIN` samples longer,
    at its truncated pixel, and the arm law reads the depth map there; with no visible sample, the
    end-effector's pixel and camera-frame depth. Arms ``int(centre + r (cos a, sin a))`` from
    ``r = length // 6`` to ``length`` at ``a = theta, theta + pi, theta + pi / 2, theta - pi / 2``."""
    runs = np.empty((2, 2), dtype=np.int64)
    found = _official_runs(visible, count, 1, 2, runs)
    col, row = official_pixel(start[0], start[1])
    distance = start[2]
    if found:
        end = runs[0, 1]
        if found == 2 and runs[1, 1] - runs[1, 0] > runs[0, 1] - runs[0, 0] + OFFICIAL_SECOND_SPAN_MARGIN:
            end = runs[1, 1]
        u, v = _ray_uv(projection, origin, direction, (end + 1) * p.wrist_step_m)
        col, row = official_pixel(u, v)
        distance = depth[row, col] * scale
    length = reticle_length(distance, p)
    theta = camera_frame_roll(cam_from_world, x_axis)
    gap = center_gap(length, p)
    arm_color = p.arms_rgb[holding]
    for angle in (theta, theta + np.pi, theta + np.pi / 2, theta - np.pi / 2):
        cos, sin = np.cos(angle), np.sin(angle)
        # snapped as official_pixel: an arm along the image axes ends on its centre's column or row whatever
        # the rounding noise of cos and sin (LIBERO's wrist reticle does, every frame)
        blend_segment(
            image,
            float(int(col + gap * cos + PIXEL_SNAP)),
            float(int(row + gap * sin + PIXEL_SNAP)),
            float(int(col + length * cos + PIXEL_SNAP)),
            float(int(row + length * sin + PIXEL_SNAP)),
            p.reticle_half_width_px,
            arm_color,
            1.0,
        )
    centre_u, centre_v = float(col), float(row)
    blend_segment(image, centre_u, centre_v, centre_u, centre_v, center_radius(length, p), p.dot_rgb[is_open], 1.0)


@kernel
def _cue_frame(
    kind, image, depth, scale, k, cam_from_world, origin, quat, wxyz, settings, is_open, holding, visible, ray
):
    """March one ray and, if the end-effector origin is visible, draw the cue; returns the march result.

    ``settings`` is the style's :class:`aimbot.settings.CoreSettings` ``record`` (its one record is read by name).

    The camera is ``k`` ``(3, 3)`` and ``cam_from_world`` ``(4, 4)``, the end-effector ``origin`` ``(3,)``
    and its unit quaternion ``quat`` ``(4,)`` (``wxyz`` or xyzw order): the kernel derives the projection
    and the rotation itself, which costs less than the objects building them per frame.
    Writes ``visible[:count]`` and ``ray``: ``(u, v, z)`` of the origin, then the world pointing direction.
    """
    projection = np.empty((3, 4))
    projection_into(k, cam_from_world, projection)
    ee_rotation = np.empty((3, 3))
    rotation_into(quat, wxyz, ee_rotation)
    p = settings[0]
    axis = p.pointing_axis
    direction = ray[3:6]
    for i in range(3):
        direction[i] = ee_rotation[i, 0] * axis[0] + ee_rotation[i, 1] * axis[1] + ee_rotation[i, 2] * axis[2]
    count, last, start_visible = march_ray(
        depth,
        scale,
        projection,
        origin,
        direction,
        p.step_m if kind == LINE else p.wrist_step_m,
        p.tolerance if kind == LINE else p.wrist_tolerance,
        p.epsilon_m,
        p.slack_m if kind == LINE else p.wrist_slack_m,
        p.holes_block,
        visible,
        ray,
        True,
        p.patch_px,
        p.official_rules,
    )
    if start_visible and p.official_rules:
        if kind == LINE:
            _draw_official_line_cue(
                image, projection, origin, direction, visible, count, ray[0], ray[1], int(is_open), p
            )
        else:
            x_axis = ee_rotation[:, 0].copy()
            _draw_official_reticle_cue(
                image, depth, scale, projection, cam_from_world, origin, direction, x_axis, visible, count, ray,
                int(is_open), int(holding), p
            )  # fmt: skip
    elif start_visible:
        if kind == LINE:
            _draw_line_cue(image, projection, origin, direction, visible, count, ray[0], ray[1], int(is_open), p)
        else:
            x_axis = ee_rotation[:, 0].copy()
            _draw_reticle_cue(
                image,
                projection,
                cam_from_world,
                origin,
                direction,
                x_axis,
                last,
                ray[0],
                ray[1],
                int(is_open),
                int(holding),
                p,
            )
    return count, last, start_visible


@kernel
def _untraced_cue_frame(
    kind, image, depth, scale, k, cam_from_world, origin, quat, wxyz, settings, is_open, holding, max_steps
):
    """:func:`_cue_frame` for a call that drops the trace (a new image, a float canvas): the march's buffers
    (``max_steps`` visibility flags, the ray) are allocated here. Allocating them in Python and passing them
    in cost more: two ``np.empty`` calls and two more arguments for the dispatcher to type per view
    (benchmarks/bench_raw_arrays.py, "parts")."""
    _cue_frame(
        kind,
        image,
        depth,
        scale,
        k,
        cam_from_world,
        origin,
        quat,
        wxyz,
        settings,
        is_open,
        holding,
        np.empty(max_steps, dtype=np.bool_),
        np.empty(6),
    )


@kernel
def _cue_frames(kind, images, depth, scale, k, poses, origins, quats, wxyz, settings, is_open, holding, max_steps,
                drawn):  # fmt: skip
    """:func:`_cue_frame` over ``F`` frames; ``poses`` ``(C, 4, 4)``, C = 1 (static camera) or ``F``; writes
    ``drawn`` ``(F,)``: whether each frame's cue was drawn (its end-effector origin visible)."""
    moving = poses.shape[0] > 1
    visible = np.empty(max_steps, dtype=np.bool_)
    ray = np.empty(6)
    for f in range(images.shape[0]):
        _, _, drawn[f] = _cue_frame(
            kind,
            images[f],
            depth[f],
            scale,
            k,
            poses[f if moving else 0],
            origins[f],
            quats[f],
            wxyz,
            settings,
            is_open[f],
            holding[f],
            visible,
            ray,
        )


def grasped(ee: EndEffector, style: Style) -> NDArray[np.bool_]:
    """``(F,)`` (or ``(1,)``) whether an object is held, by the rule of :class:`aimbot.GraspSense`."""
    if style.grasp is None:
        return np.zeros(ee.num_frames or 1, dtype=bool)
    if ee.gripper_width_m is None:
        raise fail(
            "ee.gripper_width_m",
            "is None but the style senses grasps",
            "pass the finger opening in metres (robosuite: sum of robot0_gripper_qpos magnitudes)",
        )
    width = np.atleast_1d(np.asarray(ee.gripper_width_m, dtype=float))
    return ~np.atleast_1d(ee.is_open) & (width > style.grasp.min_width_m)


def jittered(ee: EndEffector, style: Style, camera: Camera | None = None) -> EndEffector:
    """The end-effector misaligned by ``style.jitter`` (itself when the style has none).

    The noise of a frame is drawn from its key (:mod:`aimbot.noise`): the jitter seed and the pose, its
    position and rotation matrix rounded to :data:`aimbot.noise.KEY_RESOLUTION`, so one frame is always
    perturbed the same way, on every machine and by either engine; with ``frame="ee"`` all its cameras see
    the same misaligned pose. With ``frame="camera"`` the noise ``D`` is a camera-frame pose error of
    ``camera`` (whose ``cam_from_world``, rounded alike, joins the key) and the end-effector becomes
    ``world_from_cam @ D @ cam_from_world @ world_from_ee``: projected by the true camera, it lands exactly
    where the miscalibrated camera ``D @ cam_from_world`` would put the true pose, at the same camera-frame
    depth, so the unchanged trace draws that camera's cue.
    """
    if style.jitter is None:
        return ee
    j = style.jitter
    if j.frame == "camera" and camera is None:
        raise fail("camera", "is needed by Jitter(frame='camera')", "jitter per view, with that view's camera")
    positions = np.atleast_2d(ee.position)
    rotations = ee.rotation.reshape(-1, 3, 3)
    keys = frame_keys(pose_values(rotations, positions))
    if j.frame == "camera":
        assert camera is not None
        poses = np.broadcast_to(camera.cam_from_world.reshape(-1, 4, 4), (len(positions), 4, 4))
        keys = frame_keys(camera_values(poses), keys)
    turns, shifts = motions(keys, j.seed, j.position_std_m, j.rotation_std_deg)
    if j.frame == "ee":
        new_positions = positions + shifts
        new_rotations = turns @ rotations
    else:  # world_from_cam @ D @ cam_from_world: a rigid motion of the world about the camera
        motion = invert_rigid(poses) @ rigid_transform(turns, shifts) @ poses
        new_positions = np.einsum("fij,fj->fi", motion[:, :3, :3], positions) + motion[:, :3, 3]
        new_rotations = motion[:, :3, :3] @ rotations
    shape = ee.position.shape
    return EndEffector.from_rotation_matrix(
        new_positions.reshape(shape), new_rotations.reshape(shape[:-1] + (3, 3)), ee.is_open, ee.gripper_width_m
    )


def check_view(
    image: Canvas,
    depth: ArrayLike,
    camera: Camera,
    ee: EndEffector,
    depth_scale: float | None,
    several_frames: str = "render_batch",
) -> tuple[NDArray[np.float32], float]:
    """The one validation of a single view at a public entry point, after the caller's type check of
    ``camera`` and ``ee`` (:func:`aimbot.trace.check_camera_and_ee`, or a :class:`View` and an
    :class:`EndEffector` checked once per frame): the depth (:func:`aimbot.depth.kernel_depth`), the sizes
    of the image and the depth against the camera, a writable image, one pose and one frame (else the error
    names the ``several_frames`` function). Returns the kernel depth ``(H, W)`` and its scale, which
    :func:`draw_view_trusted` takes as they are."""
    depth_array, scale = kernel_depth(depth, depth_scale)
    _check_sizes(image, depth_array, camera)
    if camera.num_frames is not None or ee.num_frames is not None:
        check_single_frame(camera, ee, several_frames)
    return depth_array, scale


def _check_sizes(images: Canvas, depth: np.ndarray, camera: Camera) -> None:
    """Raise unless ``depth`` and ``images`` ``(..., H, W, 3)`` match the camera's size and ``images`` is writable."""
    check_depth_size(depth, camera)
    if images.shape[-3:-1] != camera.shape:
        height, width = images.shape[-3:-1]
        raise fail(
            "rgb",
            f"is {width}x{height} (WxH) but the camera images {camera.width}x{camera.height}",
            "pass the image the camera took, or use camera.resized(w, h)",
        )
    if not images.flags.writeable:
        raise fail("rgb", "is read-only", "pass a writable array to the in-place variant (or use the copying one)")


def render_view(
    kind: ViewKind,
    image: Canvas,
    depth: ArrayLike,
    camera: Camera,
    ee: EndEffector,
    style: Style,
    depth_scale: float | None,
    traced: bool = True,
    float_canvas: bool = False,
) -> Trace | None:
    """The single-view entry below the public functions: check ``camera`` and ``ee`` and the view once
    (:func:`check_view`), misalign the end-effector by ``style.jitter``, then draw with
    :func:`draw_view_trusted`. ``image`` is checked by the caller (:func:`aimbot.draw.check_rgb`, or a
    float canvas, see :func:`draw_view_trusted`); ``style`` is resolved."""
    check_camera_and_ee(camera, ee)
    depth_array, scale = check_view(image, depth, camera, ee, depth_scale)
    holding = style.grasp is not None and bool(grasped(ee, style)[0])
    if style.jitter is not None:
        ee = jittered(ee, style, camera)
    return draw_view_trusted(kind, image, depth_array, scale, camera, ee, style, holding, traced, float_canvas)


def draw_view_trusted(
    kind: ViewKind,
    image: Image,
    depth: NDArray[np.float32],
    scale: float,
    camera: Camera,
    ee: EndEffector,
    style: Style,
    holding: bool,
    traced: bool = True,
    float_canvas: bool = False,
) -> Trace | None:
    """Draw one view's cue for ``ee`` as given into ``image`` in place; trusts every input, checks none.

    What the caller has checked once (:func:`check_view` at a public entry point): ``kind`` is
    ``"fixed"`` or ``"wrist"``; ``image`` a writable ``(H, W, 3)`` uint8 array of the camera's size (any
    layout: a non-contiguous one is drawn on a copy written back); ``depth`` and ``scale`` what
    :func:`aimbot.depth.kernel_depth` returned for it; ``camera`` and ``ee`` single-frame; ``style`` a
    :class:`Style` (its ``jitter`` is not applied here); ``holding`` the grasp state of :func:`grasped`.
    Returns the :class:`Trace`, or ``None`` unless ``traced`` (building it is a tenth of a call that then
    drops it).

    ``float_canvas``: ``image`` is a float32 ``(H, W, 3)`` array in ``[0, 1]``, in any memory layout,
    drawn where it lies (:mod:`aimbot.torch`'s per-sample route: a tensor's own memory, e.g. a
    ``(3, H, W)`` LeRobot image seen as ``(H, W, 3)``)."""
    # The kernels take C-contiguous uint8 images: draw on a copy, write it back.
    if not image.flags.c_contiguous and not float_canvas:
        contiguous = np.ascontiguousarray(image)
        trace = draw_view_trusted(kind, contiguous, depth, scale, camera, ee, style, holding, traced)
        image[...] = contiguous
        return trace
    settings = core_settings(style, camera.shape)
    view = (
        LINE if kind == "fixed" else RETICLE,
        image,
        depth,
        scale,
        camera.K,
        camera.cam_from_world,
        ee.position,
        ee.quat,
        ee.quat_order == "wxyz",
        settings.record,
        ee.is_open,
        holding,
    )
    if not traced:
        _untraced_cue_frame(*view, settings.max_steps)
        return None
    visible = np.empty(settings.max_steps, dtype=np.bool_)  # the kernel writes the first `count` entries
    ray = np.empty(6)
    count, last, start_visible = _cue_frame(*view, visible, ray)
    step_m = settings.step_m if kind == "fixed" else settings.wrist_step_m
    return Trace(ray, start_visible, visible[:count], last, camera, ee.position, step_m)


def _render_frames(
    kind: ViewKind,
    images: Canvas,
    depth: ArrayLike,
    camera: Camera,
    ee: EndEffector,
    style: Style,
    depth_scale: float | None,
    drawn: NDArray[np.bool_] | None = None,
) -> None:
    """Check ``F`` frames of one camera once, then draw their cues into ``images`` ``(F, H, W, 3)`` (or cue
    layers ``(F, H, W, 4)``) in place; ``drawn`` ``(F,)``, when given, says which frames got their cue."""
    check_camera_and_ee(camera, ee)
    depth_array, scale = kernel_depth(depth, depth_scale, batched=True)
    _check_sizes(images, depth_array, camera)
    frames = images.shape[0]
    if depth_array.shape[0] != frames:
        raise fail("depth", f"holds {depth_array.shape[0]} frames for {frames} images", "pass one depth per image")
    check_frame_counts(frames, camera, ee)
    holding = grasped(ee, style) if kind == "wrist" else np.zeros(frames, dtype=np.bool_)
    ee = jittered(ee, style, camera)
    # The kernels take C-contiguous images: draw on a copy, write it back.
    target = images if images.flags.c_contiguous else np.ascontiguousarray(images)
    settings = core_settings(style, camera.shape)
    _cue_frames(
        LINE if kind == "fixed" else RETICLE,
        target,
        depth_array,
        scale,
        camera.K,
        camera.cam_from_world.reshape(-1, 4, 4),
        np.ascontiguousarray(ee.position),
        np.ascontiguousarray(ee.quat),
        ee.quat_order == "wxyz",
        settings.record,
        np.asarray(ee.is_open, dtype=np.bool_),
        holding,
        settings.max_steps,
        np.empty(frames, dtype=np.bool_) if drawn is None else drawn,
    )
    if target is not images:
        images[...] = target


@old_positional("style")
def shooting_line_inplace(
    rgb: Image,
    depth: ArrayLike,
    camera: Camera,
    ee: EndEffector,
    *,
    style: Style | str | None = DEFAULT_STYLE,
    depth_scale: float | None = None,
) -> Trace:
    """Draw the shooting line of a fixed (global) camera into ``rgb`` itself; returns the :class:`Trace`.

    Convention:
        ``rgb`` ``(H, W, 3)`` uint8 RGB, modified in place; depth ``(H, W)`` metric z-depth aligned to
        it (metres, or integer with ``depth_scale``); OpenCV camera axes; pixel centres at integers.
        If the end-effector origin is not visible the image is left unchanged.
    """
    trace = render_view("fixed", check_rgb(rgb), depth, camera, ee, Style.resolve(style), depth_scale)
    assert trace is not None  # traced by default
    return trace


@old_positional("style")
def reticle_inplace(
    rgb: Image,
    depth: ArrayLike,
    camera: Camera,
    ee: EndEffector,
    *,
    style: Style | str | None = DEFAULT_STYLE,
    depth_scale: float | None = None,
) -> Trace:
    """Draw the scope reticle of a wrist camera into ``rgb`` itself; returns the :class:`Trace`.

    Convention:
        As :func:`shooting_line_inplace`; ``camera`` is the wrist camera's pose at this frame.
    """
    trace = render_view("wrist", check_rgb(rgb), depth, camera, ee, Style.resolve(style), depth_scale)
    assert trace is not None  # traced by default
    return trace


@old_positional("style")
def shooting_line(
    rgb: ArrayLike,
    depth: ArrayLike,
    camera: Camera,
    ee: EndEffector,
    *,
    style: Style | str | None = DEFAULT_STYLE,
    depth_scale: float | None = None,
) -> Image:
    """A copy of ``rgb`` with the shooting line of a fixed camera; ``rgb`` is left untouched.

    Open gripper: a line over the longest visible span of the ray (green), red dot at the end-effector.
    Closed: through every visible span (purple), blue dot. Unchanged copy when the origin is hidden.

    Convention:
        ``rgb`` ``(H, W, 3)`` uint8 RGB; depth ``(H, W)`` metric z-depth aligned to it (metres, or
        integer with ``depth_scale``); OpenCV camera axes; pixel centres at integers.
    """
    out = check_rgb(rgb).copy()
    render_view("fixed", out, depth, camera, ee, Style.resolve(style), depth_scale, traced=False)
    return out


@old_positional("style")
def reticle(
    rgb: ArrayLike,
    depth: ArrayLike,
    camera: Camera,
    ee: EndEffector,
    *,
    style: Style | str | None = DEFAULT_STYLE,
    depth_scale: float | None = None,
) -> Image:
    """A copy of ``rgb`` with the scope reticle of a wrist camera; ``rgb`` is left untouched.

    The crosshair sits at the last visible point of the pointing ray; its arms run from
    ``reticle_min_length_px`` (surface at or beyond ``max_surface_distance_m``) to
    ``reticle_max_length_px`` (surface at 0 m), interpolated linearly in the distance. When no ray
    point is visible (contact, or the end-effector inside a held object) it sits at the end-effector
    pixel with the longest arms: the stop point is the origin, at distance 0.

    Convention:
        As :func:`shooting_line`; ``camera`` is the wrist camera's pose at this frame.
    """
    out = check_rgb(rgb).copy()
    render_view("wrist", out, depth, camera, ee, Style.resolve(style), depth_scale, traced=False)
    return out


@old_positional("kind", "style")
def render_batch(
    rgb: ArrayLike,
    depth: ArrayLike,
    camera: Camera,
    ee: EndEffector,
    *,
    kind: ViewKind = "fixed",
    style: Style | str | None = DEFAULT_STYLE,
    depth_scale: float | None = None,
    inplace: bool = False,
) -> Image:
    """Cues on ``F`` frames of one camera in one compiled loop.

    Convention:
        ``rgb`` ``(F, H, W, 3)`` uint8 RGB; ``depth`` ``(F, H, W)`` metric z-depth (metres, or integer
        with ``depth_scale``); ``camera.cam_from_world`` ``(4, 4)`` or ``(F, 4, 4)``; ``ee`` holds
        ``F`` frames. OpenCV camera axes; pixel centres at integers.

    Args:
        kind: ``"fixed"`` (shooting line) or ``"wrist"`` (reticle).
        inplace: draw into ``rgb`` (must be a writable uint8 array) instead of a copy.

    Returns:
        The augmented images ``(F, H, W, 3)`` (``rgb`` itself when ``inplace``); :func:`render_batch_drawn` also
        says which frames got their cue.
    """
    return render_batch_drawn(rgb, depth, camera, ee, kind=kind, style=style, depth_scale=depth_scale,
                              inplace=inplace)[0]  # fmt: skip


def render_batch_drawn(
    rgb: ArrayLike,
    depth: ArrayLike,
    camera: Camera,
    ee: EndEffector,
    *,
    kind: ViewKind = "fixed",
    style: Style | str | None = DEFAULT_STYLE,
    depth_scale: float | None = None,
    inplace: bool = False,
) -> tuple[Image, NDArray[np.bool_]]:
    """:func:`render_batch`'s images ``(F, H, W, 3)`` and ``(F,)`` bools: whether each frame's cue was drawn (False
    where the end-effector is behind the camera, outside the image or hidden in depth: that frame is left as it
    was).

    Convention:
        As :func:`render_batch`.
    """
    check_view_kind(kind)
    style = Style.resolve(style)
    check_instance(inplace, bool | np.bool_, "inplace", "True or False")
    images = check_rgb(rgb, batched=True)
    drawn = np.empty(len(images), dtype=np.bool_)
    out = images if inplace else images.copy()
    _render_frames(kind, out, depth, camera, ee, style, depth_scale, drawn)
    return out, drawn


def cue_layer_batch(
    depth: ArrayLike,
    camera: Camera,
    ee: EndEffector,
    *,
    kind: ViewKind = "fixed",
    style: Style | str | None = DEFAULT_STYLE,
    depth_scale: float | None = None,
) -> NDArray[np.float32]:
    """The cues of ``F`` frames of one camera as layers of their own, beside the images rather than in them.

    The shapes :func:`render_batch` draws, drawn by the same kernels onto transparent layers: premultiplied
    RGBA, zero wherever nothing is drawn. Concatenate them to the images as extra channels, or blend them
    over later with :func:`aimbot.composite`, which gives :func:`render_batch`'s pixels within 1 level.

    Convention:
        As :func:`render_batch`: ``depth`` ``(F, H, W)`` metric z-depth (metres, or integer with
        ``depth_scale``); ``camera.cam_from_world`` ``(4, 4)`` or ``(F, 4, 4)``; ``ee`` holds ``F`` frames;
        OpenCV camera axes; pixel centres at integers.

    Args:
        kind: ``"fixed"`` (shooting line) or ``"wrist"`` (reticle).
        style: a :class:`~aimbot.Style` or a preset name (core styles).

    Returns:
        ``(F, H, W, 4)`` float32 in ``[0, 1]``: premultiplied RGB (colour times coverage), then alpha (the
        coverage; the straight colour is ``rgb / alpha`` where alpha > 0).
    """
    check_view_kind(kind)
    style = Style.resolve(style)
    check_camera_and_ee(camera, ee)
    frames = np.shape(depth)[0] if np.ndim(depth) == 3 else 0
    layers = new_layers((frames, *camera.shape))
    _render_frames(kind, layers, depth, camera, ee, style, depth_scale)
    return layers


@dataclass(frozen=True, eq=False)
class View:
    """One camera's observation of a frame.

    Attributes:
        rgb: ``(H, W, 3)`` uint8 RGB.
        depth: ``(H, W)`` metric z-depth aligned to ``rgb`` (metres, or integer with ``depth_scale``).
        camera: the camera's intrinsics and pose at this frame.
        kind: ``"fixed"`` (shooting line) or ``"wrist"`` (reticle).
        depth_scale: metres per unit of integer depth.
    """

    rgb: ArrayLike
    depth: ArrayLike
    camera: Camera
    kind: ViewKind = "fixed"
    depth_scale: float | None = None

    def __post_init__(self) -> None:
        check_view_kind(self.kind, "View.kind")
        check_instance(self.camera, Camera, "View.camera", "an aimbot.Camera")
        if self.depth_scale is not None:
            check_real(self.depth_scale, "View.depth_scale", "pass metres per depth unit, > 0", minimum=0, above=True)


@dataclass(frozen=True, eq=False)
class Augmented:
    """Result of :func:`aimbot.augment`: new images, traces, and the reasons views were left unchanged.

    Attributes:
        images: view name -> augmented image (the original image object when the view failed).
        traces: view name -> :class:`Trace` (``None`` for failed views).
        errors: view name -> reason, only when ``strict=False`` and the view's input was bad.
    """

    images: dict[str, Image]
    traces: dict[str, Trace | None] = field(default_factory=dict)
    errors: dict[str, str] = field(default_factory=dict)
