"""The official AimBot LIBERO renderer's rules, transcribed for the tests and benchmarks/bench_official_agreement.py
(written to mirror openvla-mini's experiments/robot/libero/reticle_builder.py, cited by line; no code of it is
copied): what aimbot's ``TraceConfig(rules="official_libero")`` and the presets ``official_libero*`` are held to.

Two levels. :func:`official_visible`, :func:`official_march` and :func:`official_centre_sample` take aimbot's
objects (an aimbot :class:`aimbot.Camera`, pixel centres at integers) and check single rules.
:func:`official_fixed_cue` and :func:`official_wrist_cue` are whole ``render_on_fix_camera`` /
``render_on_wst_camera`` calls on the official inputs, as ``regenerate_libero_dataset_reticle.py`` prepares
them: the ``np.flipud`` RGB ``(H, W, 3)`` uint8 and metric depth ``(H, W)`` (``get_real_depth_map``),
``extrinsics = inv(get_camera_extrinsic_matrix)`` ``(4, 4)`` (camera from world, OpenCV axes),
``intrinsics = get_camera_intrinsic_matrix`` ``(3, 3)`` (robosuite pixels: edges at integers) and the pose
``robot0_eef_pos`` ``(3,)`` m, ``robot0_eef_quat`` ``(4,)`` xyzw, ``robot0_gripper_qpos`` ``(2,)`` m. They draw
with OpenCV as the source does (``cv2.line`` 8-connected, ``cv2.circle`` filled) and return what they drew.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

# Pose.__post_init__ (L36-L41): open when both finger joints are beyond this, metres.
OPEN_QPOS_M = 0.035
# Colours (L57-L64), RGB as the observations are.
LINE_OPEN, LINE_CLOSED = (0, 255, 0), (255, 0, 255)
DOT_OPEN, DOT_CLOSED = (255, 0, 0), (0, 0, 255)
RETICLE_ARMS = (0, 255, 0)
FIXED_STEP_M, WRIST_STEP_M = 0.01, 0.003  # _find_stop_point's default (L122); render_on_wst_camera's (L336)
# The source marches until a sample stops it (L138); this many samples is far past any LIBERO surface.
MAX_SAMPLES = 2000
# (fixed-view tolerance, wrist tolerance, arm-law distance in m) of the official code each preset follows: the
# LIBERO evaluation code's, and the regeneration script's (tolerance=10; render_on_wst_camera's default 15,
# L314; reticle_builder.py L362's 0.7 m).
OFFICIAL_CONSTANTS = {"official_libero": (18, 12, 0.4), "official_libero_regen": (10, 15, 0.7)}
# aimbot's PIXEL_SNAP: ``tie_px`` that breaks the source's pixel-edge ties as aimbot does.
TIE_PX = 1e-9


def official_inputs(env, obs, camera: str) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``(rgb, depth, extrinsics, intrinsics)`` of ``camera`` as ``regenerate_libero_dataset_reticle.py`` prepares
    them from a LIBERO env and its observation at the observation's size."""
    from robosuite.utils.camera_utils import (
        get_camera_extrinsic_matrix,
        get_camera_intrinsic_matrix,
        get_real_depth_map,
    )

    rgb = np.flipud(obs[f"{camera}_image"]).astype(np.uint8)
    depth = get_real_depth_map(env.sim, np.flipud(obs[f"{camera}_depth"]).squeeze())
    extrinsics = np.linalg.inv(get_camera_extrinsic_matrix(env.sim, camera))
    intrinsics = get_camera_intrinsic_matrix(env.sim, camera, rgb.shape[0], rgb.shape[1])
    return rgb, depth, extrinsics, intrinsics


def official_gripper_open(qpos) -> bool:
    """``Pose.__post_init__`` (L36-L41) of ``robot0_gripper_qpos``: open when both |q| exceed 0.035 m."""
    return bool(abs(qpos[0]) > OPEN_QPOS_M and abs(qpos[1]) > OPEN_QPOS_M)


def official_project(point, extrinsics, intrinsics, tie_px=0.0) -> tuple[int, int, float]:
    """``_3d_to_2d`` (L67-L86): the camera-frame point by ``extrinsics``, projected with ``fx, fy, cx, cy`` and
    truncated by ``int()``: ``(column, row, z)``. ``tie_px`` is added before truncating (0: the source; 1e-9, as
    aimbot's ``PIXEL_SNAP``: a coordinate on a pixel edge up to rounding noise goes to the pixel after it)."""
    x, y, z = extrinsics[:3, :3] @ np.asarray(point, dtype=np.float64) + extrinsics[:3, 3]
    fx, fy, cx, cy = intrinsics[0, 0], intrinsics[1, 1], intrinsics[0, 2], intrinsics[1, 2]
    return int(fx * x / z + cx + tie_px), int(fy * y / z + cy + tie_px), float(z)


def official_visibility(col: int, row: int, z: float, depth) -> int:
    """``_check_visibility`` (L89-L110, ``threshold=0``) of the truncated pixel ``(col, row)`` at depth ``z``:
    1 visible, -1 behind the camera, -2 outside the image (or an empty 2x2 slice), -3 occluded (the slice
    ending at the pixel holds a nearer depth). The source's image size is 256 for every camera; here the
    depth map's own."""
    if z <= 0:
        return -1
    height, width = depth.shape
    if not (0 <= col < width and 0 <= row < height):
        return -2
    region = depth[row - 1 : row + 1, col - 1 : col + 1]
    if region.size == 0:
        return -2
    return -3 if region.min() < z else 1


def official_visible(depth, u, v, z):
    """``_check_visibility`` of a point at aimbot pixel ``(u, v)``, camera-frame depth ``z``: robosuite's
    coordinate is aimbot's + 0.5, truncated by ``int()`` in ``_3d_to_2d`` (L84-L85)."""
    return z > 0 and official_visibility(int(u + 0.5), int(v + 0.5), z, depth) == 1


def _stop(visibility: list, visible: bool, tolerance: int) -> bool:
    """Whether ``_find_stop_point`` (L150-L166) ends before recording a sample: with tolerance 0 at the first
    invisible one; else at an invisible one once more than ``2N`` are recorded, or at any once more than
    ``N`` of the first ``2N`` are invisible."""
    if tolerance == 0:
        return not visible
    if not visible and len(visibility) > 2 * tolerance:
        return True
    return sum(1 for seen in visibility[: 2 * tolerance] if not seen) > tolerance


def official_march(depth, camera, origin, direction, step, tolerance, limit):
    """``_find_stop_point`` (L112-L171) with an aimbot camera: the visibility of each recorded sample, ``limit``
    samples at most."""
    visibility: list[bool] = []
    for i in range(limit):
        uv, z = camera.project((origin + (i + 1) * step * direction)[None])
        visible = official_visible(depth, uv[0, 0], uv[0, 1], z[0])
        if _stop(visibility, visible, tolerance):
            break
        visibility.append(visible)
    return np.array(visibility, dtype=bool)


def official_stop_point(position, quat_xyzw, extrinsics, intrinsics, depth, tolerance, step, tie_px=0.0):
    """``_find_stop_point`` (L112-L171) on the official inputs: the truncated pixels of the recorded samples and
    their visibility. The samples are accumulated (``next_p += step_width * orientation``) along the end-effector's
    +z axis."""
    from scipy.spatial.transform import Rotation

    direction = Rotation.from_quat(quat_xyzw).as_matrix() @ np.array([0.0, 0.0, 1.0])
    point = np.array(position, dtype=np.float64)
    pixels: list[tuple[int, int]] = []
    visibility: list[bool] = []
    for _ in range(MAX_SAMPLES):
        point += step * direction
        col, row, z = official_project(point, extrinsics, intrinsics, tie_px)
        visible = official_visibility(col, row, z, depth) == 1
        if _stop(visibility, visible, tolerance):
            break
        pixels.append((col, row))
        visibility.append(visible)
    return pixels, visibility


def official_spans(visibility, min_length: int) -> list[tuple[int, int]]:
    """``_find_span`` (L174-L197): ``(first, last)`` sample indices of every run of at least ``min_length``
    visible samples, in order."""
    edges = np.flatnonzero(np.diff(np.r_[0, np.asarray(visibility, dtype=int), 0]))
    runs = [(int(start), int(end) - 1) for start, end in zip(edges[::2], edges[1::2], strict=True)]
    return [(first, last) for first, last in runs if last - first + 1 >= min_length]


def official_centre_sample(visible):
    """The wrist reticle's sample by ``render_on_wst_camera`` (L345-L352): the last sample of the first run of
    visible samples, or of the second when it is more than 8 samples longer; None when none is visible."""
    runs = official_spans(visible, 1)
    if not runs:
        return None
    if len(runs) > 1 and runs[1][1] - runs[1][0] > runs[0][1] - runs[0][0] + 8:
        return runs[1][1]
    return runs[0][1]


@dataclass
class OfficialCue:
    """What one official call drew, in array indices ``(column, row)`` (OpenCV's point order).

    ``dot``: the end-effector dot (fixed view) or the reticle's centre dot (wrist view), None when the call
    returned early (the end-effector behind the camera or outside the image); ``segments``: the lines drawn
    (fixed: the spans; wrist: the four arms, ``theta, theta + pi, theta + pi / 2, theta - pi / 2``), each
    ``((col0, row0), (col1, row1))``; ``theta``: the wrist reticle's roll, radians."""

    image: np.ndarray
    dot: tuple[int, int] | None = None
    dot_radius: int = 0
    dot_rgb: tuple[int, int, int] | None = None
    segments: list[tuple[tuple[int, int], tuple[int, int]]] = field(default_factory=list)
    segment_rgb: tuple[int, int, int] | None = None
    theta: float = 0.0


def _canvas(rgb) -> np.ndarray:
    return np.ascontiguousarray(rgb, dtype=np.uint8).copy()


def official_fixed_cue(rgb, depth, extrinsics, intrinsics, position, quat_xyzw, gripper_qpos, tolerance, tie_px=0.0):
    """``render_on_fix_camera`` (L209-L303, continuous control): spans of at least 3 visible samples, the first
    one green when open (``spans[:1]``), every one magenta when closed, then the end-effector dot of radius 3
    at its truncated pixel, drawn even when the end-effector fails its depth test (code -3). ``tie_px``: as
    :func:`official_project`'s."""
    import cv2

    image = _canvas(rgb)
    col, row, z = official_project(position, extrinsics, intrinsics, tie_px)
    if official_visibility(col, row, z, depth) in (-1, -2):
        return OfficialCue(image)
    is_open = official_gripper_open(gripper_qpos)
    pixels, visibility = official_stop_point(position, quat_xyzw, extrinsics, intrinsics, depth, tolerance,
                                             FIXED_STEP_M, tie_px)  # fmt: skip
    spans = official_spans(visibility, 3) if pixels else []
    colour = LINE_OPEN if is_open else LINE_CLOSED
    segments = [(pixels[first], pixels[last]) for first, last in (spans[:1] if is_open else spans)]
    for start, end in segments:
        cv2.line(image, start, end, colour, 1)
    dot_rgb = DOT_OPEN if is_open else DOT_CLOSED
    cv2.circle(image, (col, row), 3, dot_rgb, -1)
    return OfficialCue(image, (col, row), 3, dot_rgb, segments, colour)


def official_wrist_cue(
    rgb, depth, extrinsics, intrinsics, position, quat_xyzw, gripper_qpos, tolerance, law_m, tie_px=0.0
):
    """``render_on_wst_camera`` (L306-L412): the centre at :func:`official_centre_sample`'s sample (the
    end-effector's pixel when none is visible), arms ``max((law_m - Z_c) 50, 0) + 20`` px long with ``Z_c`` the
    depth map at the centre (the end-effector's camera-frame depth when no sample is visible) turned by
    ``theta = atan2(R[1, 0], R[0, 0])`` of ``R = R_extrinsics R_ee``, each from ``length // 6`` out
    (``get_rotated_line``, L200-L206, truncated), the centre dot 1 / 2 / 3 px by the length. ``tie_px``: as
    :func:`official_project`'s, for every truncation."""
    import cv2
    from scipy.spatial.transform import Rotation

    image = _canvas(rgb)
    col, row, z = official_project(position, extrinsics, intrinsics, tie_px)
    if official_visibility(col, row, z, depth) in (-1, -2):
        return OfficialCue(image)
    pixels, visibility = official_stop_point(position, quat_xyzw, extrinsics, intrinsics, depth, tolerance,
                                             WRIST_STEP_M, tie_px)  # fmt: skip
    centre, surface_z = (col, row), z
    sample = official_centre_sample(visibility) if pixels else None
    if sample is not None:
        centre = pixels[sample]
        surface_z = float(depth[centre[1], centre[0]])
    rotation = extrinsics[:3, :3] @ Rotation.from_quat(quat_xyzw).as_matrix()
    theta = math.atan2(rotation[1, 0], rotation[0, 0])
    length = max((law_m - surface_z) * 50, 0) + 20
    radius = 3 if length > 50 else 1 if length < 30 else 2
    segments = []
    for angle in (theta, theta + np.pi, theta + np.pi / 2, theta - np.pi / 2):
        cos, sin = np.cos(angle), np.sin(angle)
        gap = length // 6
        start = (int(centre[0] + gap * cos + tie_px), int(centre[1] + gap * sin + tie_px))
        end = (int(centre[0] + length * cos + tie_px), int(centre[1] + length * sin + tie_px))
        cv2.line(image, start, end, RETICLE_ARMS, 1)
        segments.append((start, end))
    dot_rgb = DOT_OPEN if official_gripper_open(gripper_qpos) else DOT_CLOSED
    cv2.circle(image, centre, radius, dot_rgb, -1)
    return OfficialCue(image, centre, radius, dot_rgb, segments, RETICLE_ARMS, theta)


# ---- Reading a cue drawn on black back off its pixels, the same way for aimbot's drawing and the source's -----

# A line or arm pixel is one of its colour's hue at least at this level (half strength on black).
HALF_STRENGTH = 128


def colour_mask(image: np.ndarray, rgb: tuple[int, int, int], exact: bool) -> np.ndarray:
    """Pixels of exactly ``rgb`` or, unless ``exact``, of its hue on black at least at half strength
    (channels where ``rgb`` is 0 are 0, the others equal and >= 128)."""
    if exact:
        return np.all(image == rgb, axis=-1)
    on = np.array(rgb) > 0
    level = image[..., np.flatnonzero(on)[0]].astype(int)
    same = np.all(image[..., on] == level[..., None], axis=-1) & np.all(image[..., ~on] == 0, axis=-1)
    return same & (level >= HALF_STRENGTH)


def dot_of(image: np.ndarray) -> tuple[np.ndarray | None, tuple[int, int, int] | None]:
    """Centroid ``(column, row)`` of the pixels of exactly an end-effector dot colour, and that colour (the one
    with more pixels); ``(None, None)`` when there are none."""
    counts = [(int(colour_mask(image, rgb, True).sum()), rgb) for rgb in (DOT_OPEN, DOT_CLOSED)]
    count, rgb = max(counts)
    if count == 0:
        return None, None
    rows, cols = np.nonzero(colour_mask(image, rgb, True))
    return np.array([cols.mean(), rows.mean()]), rgb


def pixels_of(mask: np.ndarray) -> np.ndarray:
    rows, cols = np.nonzero(mask)
    return np.stack([cols, rows], axis=1).astype(np.float64)


@dataclass
class FixedReading:
    dot: np.ndarray | None
    dot_rgb: tuple[int, int, int] | None
    line_end: np.ndarray | None
    line_rgb: tuple[int, int, int] | None


@dataclass
class WristReading:
    centre: np.ndarray | None
    centre_rgb: tuple[int, int, int] | None
    arm_ends: np.ndarray | None  # (4, 2, 2): arm, (inner, tip), (column, row)


def read_fixed(image: np.ndarray) -> FixedReading:
    dot, dot_rgb = dot_of(image)
    counts = [(int(colour_mask(image, rgb, False).sum()), rgb) for rgb in (LINE_OPEN, LINE_CLOSED)]
    count, line_rgb = max(counts)
    if count == 0 or dot is None:
        return FixedReading(dot, dot_rgb, None, None)
    line = pixels_of(colour_mask(image, line_rgb, False))
    return FixedReading(dot, dot_rgb, line[np.argmax(np.linalg.norm(line - dot, axis=1))], line_rgb)


def read_wrist(image: np.ndarray, theta: float) -> WristReading:
    """The centre dot and each arm's ends; arm ``k`` is the one nearest the direction ``theta + (0, pi, pi / 2,
    -pi / 2)[k]`` (the transcription's order)."""
    centre, centre_rgb = dot_of(image)
    arms = pixels_of(colour_mask(image, RETICLE_ARMS, False))
    if centre is None or len(arms) == 0:
        return WristReading(centre, centre_rgb, None)
    offsets = arms - centre
    angles = np.arctan2(offsets[:, 1], offsets[:, 0])
    directions = theta + np.array([0.0, np.pi, np.pi / 2, -np.pi / 2])
    nearest = np.argmin(np.abs(np.angle(np.exp(1j * (angles[:, None] - directions[None])))), axis=1)
    ends = np.full((4, 2, 2), np.nan)
    for arm in range(4):
        mine = arms[nearest == arm]
        if len(mine):
            radius = np.linalg.norm(mine - centre, axis=1)
            ends[arm] = mine[np.argmin(radius)], mine[np.argmax(radius)]
    return WristReading(centre, centre_rgb, ends)


def exact_fixed(cue: OfficialCue) -> FixedReading:
    """What the transcription drew with, in the terms of :func:`read_fixed`."""
    if cue.dot is None:
        return FixedReading(None, None, None, None)
    dot = np.array(cue.dot, dtype=np.float64)
    if not cue.segments:
        return FixedReading(dot, cue.dot_rgb, None, None)
    ends = np.array([end for segment in cue.segments for end in segment], dtype=np.float64)
    return FixedReading(dot, cue.dot_rgb, ends[np.argmax(np.linalg.norm(ends - dot, axis=1))], cue.segment_rgb)


def exact_wrist(cue: OfficialCue, size: int) -> WristReading:
    """What the transcription drew with, in the terms of :func:`read_wrist`; arm ends outside the ``size x size``
    image (not drawn) are NaN."""
    if cue.dot is None:
        return WristReading(None, None, None)
    ends = np.array(cue.segments, dtype=np.float64)
    ends[np.any((ends < 0) | (ends >= size), axis=-1)] = np.nan
    return WristReading(np.array(cue.dot, dtype=np.float64), cue.dot_rgb, ends)


def distance(a: np.ndarray | None, b: np.ndarray | None, unchecked_nan: bool = False) -> float:
    """Largest pixel distance between two readings of one quantity: 0 when both lack it, inf when one does. A
    point missing (NaN) on either side counts as infinitely far, or, with ``unchecked_nan``, is not checked."""
    if a is None and b is None:
        return 0.0
    if a is None or b is None:
        return float("inf")
    norms = np.linalg.norm(np.reshape(a - b, (-1, 2)), axis=1)
    if unchecked_nan:
        norms = norms[~np.isnan(norms)]
    return float(np.max(np.where(np.isnan(norms), np.inf, norms), initial=0.0))
