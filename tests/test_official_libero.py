"""The official AimBot LIBERO rendering's rules (preset ``official_libero``), each as a general option of
Style / TraceConfig, against transcriptions of the published formulas."""

from dataclasses import replace

import numpy as np
import pytest

from aimbot import (
    PRESETS,
    Camera,
    CenterDotSizes,
    EndEffector,
    InputError,
    Style,
    TraceConfig,
    reticle,
    shooting_line,
    trace,
)
from aimbot.geometry import euler_to_matrix
from aimbot.render import camera_frame_roll, center_gap, center_radius, reticle_length
from aimbot.settings import core_settings
from aimbot.trace import _is_visible

OFFICIAL = PRESETS["official_libero"]
# 256x256, the official size: pixel sizes hold unscaled.
SIZE = 256
# the principal point on a pixel centre: 1 px strokes through it keep their full colour
K = np.array([[300.0, 0.0, 128.0], [0.0, 300.0, 128.0], [0.0, 0.0, 1.0]])


def changed(a, b):
    return np.any(a != b, axis=-1)


def settings_record(style=OFFICIAL, size=SIZE):
    """The record of kernel settings the reticle kernels read for ``style`` at ``size x size``."""
    return core_settings(style, (size, size)).record[0]


def official_occluded(depth, u, v, z):
    """The official test, transcribed: robosuite's rounded pixel index (aimbot's coordinate + 0.5) and
    ``D[v-1:v+1, u-1:u+1].min() < z``."""
    col, row = int(np.round(u + 0.5)), int(np.round(v + 0.5))
    return depth[row - 1 : row + 1, col - 1 : col + 1].min() < z


def test_preset_holds_the_published_values():
    t = OFFICIAL.trace
    assert (t.step_for("fixed"), t.tolerance_for("fixed")) == (0.01, 18)
    assert (t.step_for("wrist"), t.tolerance_for("wrist")) == (0.003, 12)
    assert t.occlusion_patch_px == 2 and t.depth_epsilon_m == 0.0
    assert (OFFICIAL.line_width_px, OFFICIAL.reticle_width_px, OFFICIAL.dot_radius_px) == (1, 1, 3)
    assert (OFFICIAL.line_open.as_rgb(), OFFICIAL.line_closed.as_rgb()) == ((0, 255, 0), (255, 0, 255))
    assert (OFFICIAL.dot_open.as_rgb(), OFFICIAL.dot_closed.as_rgb()) == ((255, 0, 0), (0, 0, 255))
    assert OFFICIAL.rotate_with_roll and OFFICIAL.roll_angle == "camera_frame"
    assert OFFICIAL.reticle_distance == "camera_z" and OFFICIAL.reticle_gap_divisor == 6
    assert OFFICIAL.reticle_center_sizes == CenterDotSizes(30, 50, 1, 2, 3)
    # the paper's default keeps one step, one tolerance, one pixel
    default = PRESETS["default"].trace
    assert default.step_for("wrist") == default.step_m and default.tolerance_for("wrist") == default.tolerance
    assert default.occlusion_patch_px == 1


def test_2x2_patch_equals_the_official_occlusion_test():
    rng = np.random.default_rng(0)
    depth = rng.uniform(0.5, 1.5, (24, 32)).astype(np.float32)
    for _ in range(3000):
        u, v = rng.uniform(1.0, 30.0), rng.uniform(1.0, 22.0)
        z = rng.uniform(0.4, 1.6)
        visible = _is_visible(depth, 1.0, u, v, z, 0.0, False, 2)
        assert visible == (not official_occluded(depth, u, v, z)), (u, v, z)


def test_patch_reads_the_pixels_whose_centres_are_nearest():
    depth = np.ones((9, 9), np.float32)
    depth[4, 5] = 0.5  # one near pixel, right of centre
    # between the centres of columns 4 and 5: the 2x2 patch sees column 5, one pixel does not
    assert not _is_visible(depth, 1.0, 4.3, 4.2, 0.8, 0.0, False, 2)
    assert _is_visible(depth, 1.0, 4.3, 4.2, 0.8, 0.0, False, 1)
    # between columns 3 and 4: the near pixel is outside the patch
    assert _is_visible(depth, 1.0, 3.7, 4.2, 0.8, 0.0, False, 2)
    # a 3x3 patch around column 4 reaches it
    assert not _is_visible(depth, 1.0, 3.9, 4.2, 0.8, 0.0, False, 3)
    # a patch over the border reads the pixels inside the image only
    assert _is_visible(np.ones((9, 9), np.float32), 1.0, 0.2, 0.1, 0.8, 0.0, False, 4)
    holes = np.ones((9, 9), np.float32)
    holes[4, 5] = np.nan
    assert _is_visible(holes, 1.0, 4.3, 4.2, 0.8, 0.0, False, 2)
    assert not _is_visible(holes, 1.0, 4.3, 4.2, 0.8, 0.0, True, 2)


def top_down(height_m=1.0):
    return Camera.look_at(K, (0.0, 0.0, height_m), (0.0, 0.0, 0.0), SIZE, SIZE, up=(0.0, 1.0, 0.0))


def test_patch_cuts_a_ray_that_passes_beside_a_thin_occluder():
    """A ray along +x beside a 1 px wall on the next pixel row: the paper's one-pixel test sees past the wall,
    the 2x2 patch does not."""
    camera = top_down()
    ee = EndEffector.from_euler([-0.2, 0.0, 0.3], [0.0, 90.0, 0.0], True, degrees=True)
    depth = np.ones((SIZE, SIZE), np.float32)
    plain = trace(depth, camera, ee, step_m=0.01, tolerance=30)
    u, v = plain.start_uv
    # the patch's rows are floor(v) and floor(v) + 1; one pixel reads the nearer (the later on a boundary)
    wall_row = int(np.floor(v)) + (1 if v - np.floor(v) < 0.5 else 0)
    depth[wall_row, int(u) + 10 : int(u) + 60] = 0.5
    one = trace(depth, camera, ee, step_m=0.01, tolerance=30)
    two = trace(depth, camera, ee, step_m=0.01, tolerance=30, occlusion_patch_px=2)
    wall = (u + 11 <= one.points_uv[:, 0]) & (one.points_uv[:, 0] < u + 59)
    beside = wall[: len(two.visible)]
    assert wall.sum() > 5 and one.visible[wall].all() and beside.any() and not two.visible[beside].any()


def test_views_march_with_their_own_step_and_tolerance():
    camera = top_down()
    ee = EndEffector([0.0, 0.0, 0.3], [1.0, 0.0, 0.0, 0.0], True)  # pointing down at the table, 0.3 m below
    depth = np.ones((SIZE, SIZE), np.float32)
    fixed = trace(depth, camera, ee, kind="fixed", config=OFFICIAL.trace)
    wrist = trace(depth, camera, ee, kind="wrist", config=OFFICIAL.trace)
    assert (fixed.step_m, (~fixed.visible).sum()) == (0.01, 18)
    assert (wrist.step_m, (~wrist.visible).sum()) == (0.003, 12)
    assert fixed.distance_m == pytest.approx(0.29, abs=1e-9) and wrist.distance_m == pytest.approx(0.297, abs=1e-9)
    assert TraceConfig(step_m=0.01, wrist_step_m=None).step_for("wrist") == 0.01


def tilted_ee(is_open):
    return EndEffector.from_euler([-0.2, 0.0, 0.3], [0.0, 95.0, 0.0], is_open, degrees=True)


def spans_scene():
    """A top-down camera, a ray along +x with a thin occluder over it: two visible spans."""
    camera = top_down()
    ee = tilted_ee(True)
    depth = np.ones((SIZE, SIZE), np.float32)
    start_u = trace(depth, camera, ee).start_uv[0]
    depth[:, int(start_u) + 10 : int(start_u) + 13] = 0.25
    return camera, depth, ee


def test_open_line_covers_the_longest_span_closed_every_span():
    camera, depth, ee = spans_scene()
    result = trace(depth, camera, ee, config=OFFICIAL.trace)
    runs = np.diff(np.flatnonzero(np.diff(np.r_[0, result.visible.astype(int), 0])))[::2]
    assert len(runs) >= 2 and runs[0] < runs[1:].max()
    rgb = np.full((SIZE, SIZE, 3), 128, np.uint8)
    opened = shooting_line(rgb, depth, camera, ee, style=OFFICIAL)
    closed = shooting_line(rgb, depth, camera, tilted_ee(False), style=OFFICIAL)
    u, v = np.round(result.start_uv).astype(int)
    first_span = (slice(v - 1, v + 2), slice(u + 5, u + 9))  # between the EE dot and the occluder
    beyond = (slice(v - 1, v + 2), slice(u + 16, u + 30))
    assert changed(closed, rgb)[first_span].any() and not changed(opened, rgb)[first_span].any()
    assert changed(opened, rgb)[beyond].any() and changed(closed, rgb)[beyond].any()
    assert (opened[beyond][changed(opened, rgb)[beyond]] == (0, 255, 0)).all(axis=-1).any()
    assert (closed[beyond][changed(closed, rgb)[beyond]] == (255, 0, 255)).all(axis=-1).any()


@pytest.mark.parametrize("z", [0.0, 0.05, 0.1, 0.2, 0.3, 0.39, 0.4, 0.5, 1.7])
def test_arm_length_law(z):
    assert reticle_length(z, settings_record()) == pytest.approx(max((0.4 - z) * 50, 0) + 20, abs=1e-9)


@pytest.mark.parametrize("length", [12.0, 20.0, 23.9, 24.0, 29.5, 36.0, 40.0, 59.99])
def test_centre_gap_is_length_floor_divided_by_six(length):
    assert center_gap(length, settings_record()) == length // 6
    assert center_gap(length, settings_record(PRESETS["default"])) == 0.0


@pytest.mark.parametrize(
    ("length", "radius"), [(20.0, 1.0), (29.9, 1.0), (30.0, 2.0), (40.0, 2.0), (50.0, 2.0), (50.1, 3.0), (80.0, 3.0)]
)
def test_centre_dot_steps_with_the_arm_length(length, radius):
    assert center_radius(length, settings_record()) == radius
    half = settings_record(OFFICIAL, SIZE // 2)  # 128x128: every pixel size halves
    assert center_radius(length / 2, half) == radius / 2
    assert center_radius(length, settings_record(PRESETS["default"])) == PRESETS["default"].reticle_center_radius_px


def test_camera_frame_roll_is_atan2_of_the_camera_from_ee_rotation():
    rng = np.random.default_rng(1)
    for _ in range(50):
        intrinsics = np.array(
            [[rng.uniform(100, 400), rng.uniform(-5, 5), rng.uniform(50, 200)], [0.0, rng.uniform(100, 400),
             rng.uniform(50, 200)], [0.0, 0.0, 1.0]]
        )  # fmt: skip
        cam_rotation = euler_to_matrix(rng.uniform(-180, 180, 3), degrees=True)
        cam_from_world = np.eye(4)
        cam_from_world[:3, :3], cam_from_world[:3, 3] = cam_rotation, rng.normal(size=3)
        camera = Camera(intrinsics, cam_from_world, 320, 240)
        world_from_ee = euler_to_matrix(rng.uniform(-180, 180, 3), degrees=True)
        R = cam_rotation @ world_from_ee
        angle = camera_frame_roll(camera.cam_from_world, np.ascontiguousarray(world_from_ee[:, 0]))
        assert angle == pytest.approx(np.arctan2(R[1, 0], R[0, 0]), abs=1e-9)


def wrist_scene(roll_deg=0.0, camera_height_m=0.35, ee_height_m=0.25):
    """A camera looking straight down from ``camera_height_m``, the gripper below it pointing down at the
    table (z = 0), rolled by ``roll_deg`` about its pointing axis."""
    camera = top_down(camera_height_m)
    ee = EndEffector.from_euler([0.0, 0.0, ee_height_m], [180.0, 0.0, roll_deg], True, axes="xyz", degrees=True)
    depth = np.full((SIZE, SIZE), camera_height_m, np.float32)
    return camera, ee, depth


def arm_mask(out, rgb):
    """Pixels the green arms touch on a black image (anti-aliased edges included)."""
    return (out[..., 1] > 0) & (out[..., 0] == 0) & (out[..., 2] == 0) & changed(out, rgb)


def test_reticle_length_reads_the_stop_points_camera_depth():
    camera, ee, depth = wrist_scene()
    rgb = np.zeros((SIZE, SIZE, 3), np.uint8)
    result = trace(depth, camera, ee, kind="wrist", config=OFFICIAL.trace)
    (cu, cv), z = result.stop_uv, camera.project(result.points_world[result.last_visible])[1][0]
    ray_style = replace(OFFICIAL, reticle_distance="ray")
    for style, reading in ((OFFICIAL, z), (ray_style, result.distance_m)):
        expected = max((0.4 - reading) * 50, 0) + 20
        row = arm_mask(reticle(rgb, depth, camera, ee, style=style), rgb)[int(round(cv))]
        extent = np.abs(np.flatnonzero(row) - cu).max()
        assert extent == pytest.approx(expected, abs=1.0), style.reticle_distance
    assert abs((0.4 - z) * 50 - (0.4 - result.distance_m) * 50) > 3  # the two laws are told apart


def test_reticle_arms_leave_the_centre_gap():
    camera, ee, depth = wrist_scene()
    rgb = np.zeros((SIZE, SIZE, 3), np.uint8)
    result = trace(depth, camera, ee, kind="wrist", config=OFFICIAL.trace)
    cu, cv = np.round(result.stop_uv).astype(int)
    z = camera.project(result.points_world[result.last_visible])[1][0]
    length = max((0.4 - z) * 50, 0) + 20
    gap = int(length // 6)
    assert gap >= 3
    for style, gapped in ((OFFICIAL, True), (replace(OFFICIAL, reticle_gap_divisor=None), False)):
        arms = arm_mask(reticle(rgb, depth, camera, ee, style=style), rgb)
        for sign in (-1, 1):
            inner = [arms[cv, cu + sign * d] or arms[cv + sign * d, cu] for d in range(2, gap)]
            assert not any(inner) if gapped else all(inner)
            assert all(arms[cv, cu + sign * d] and arms[cv + sign * d, cu] for d in range(gap + 1, int(length) - 1))


@pytest.mark.parametrize("roll_deg", [0.0, 20.0, 35.0, -60.0])
def test_reticle_turns_by_the_camera_frame_angle(roll_deg):
    camera, ee, depth = wrist_scene(roll_deg)
    rgb = np.zeros((SIZE, SIZE, 3), np.uint8)
    arms = arm_mask(reticle(rgb, depth, camera, ee, style=OFFICIAL), rgb)
    R = camera.cam_from_world[:3, :3] @ ee.rotation
    angle = np.arctan2(R[1, 0], R[0, 0])
    cu, cv = trace(depth, camera, ee, kind="wrist", config=OFFICIAL.trace).stop_uv
    for quarter in range(4):
        a = angle + quarter * np.pi / 2
        for r in (8.0, 14.0):
            assert arms[int(round(cv + r * np.sin(a))), int(round(cu + r * np.cos(a)))], (quarter, r)
    assert not arms[int(round(cv + 11 * np.sin(angle + np.pi / 4))), int(round(cu + 11 * np.cos(angle + np.pi / 4)))]


def test_existing_presets_keep_the_paper_rules():
    for name, style in PRESETS.items():
        if name == "official_libero":
            continue
        assert style.roll_angle == "projected" and style.reticle_distance == "ray", name
        assert style.reticle_gap_divisor is None and style.reticle_center_sizes is None, name
        assert style.trace.wrist_step_m is None and style.trace.wrist_tolerance is None, name
        assert style.trace.occlusion_patch_px == 1, name


@pytest.mark.parametrize(
    ("make", "error", "message"),
    [
        (lambda: TraceConfig(wrist_step_m=0.0), InputError, "wrist_step_m: is 0.0"),
        (lambda: TraceConfig(wrist_step_m=1e-9), InputError, "wrist_step_m: is 1e-09: 2e\\+09 points"),
        (lambda: TraceConfig(wrist_step_m="0.003"), TypeError, "wrist_step_m: is a str"),
        (lambda: TraceConfig(wrist_tolerance=-1), InputError, "wrist_tolerance: is -1"),
        (lambda: TraceConfig(wrist_tolerance=12.0), TypeError, "wrist_tolerance: is a float"),
        (lambda: TraceConfig(occlusion_patch_px=0), InputError, "occlusion_patch_px: is 0"),
        (lambda: TraceConfig(occlusion_patch_px=17), InputError, "occlusion_patch_px: is 17"),
        (lambda: TraceConfig(occlusion_patch_px=True), TypeError, "occlusion_patch_px: is a bool"),
        (lambda: Style(roll_angle="image"), InputError, "Style.roll_angle: is 'image'"),
        (lambda: Style(reticle_distance="z"), InputError, "Style.reticle_distance: is 'z'"),
        (lambda: Style(reticle_gap_divisor=0), InputError, "Style.reticle_gap_divisor: is 0"),
        (lambda: Style(reticle_gap_divisor=6.0), TypeError, "Style.reticle_gap_divisor: is a float"),
        (lambda: Style(reticle_gap_divisor=6, reticle_shape="bullseye"), InputError, "is set for a bullseye"),
        (lambda: Style(reticle_center_sizes=(30, 50)), TypeError, "Style.reticle_center_sizes: is a tuple"),
        (lambda: CenterDotSizes(short_radius_px=0), InputError, "CenterDotSizes.short_radius_px: is 0"),
        (lambda: CenterDotSizes(short_below_px=60), InputError, "long_above_px: is below short_below_px"),
    ],
)
def test_bad_official_options_are_rejected(make, error, message):
    with pytest.raises(error, match=message):
        make()


def test_numpy_scalars_are_accepted_and_scaled_styles_scale_the_dot_sizes():
    config = TraceConfig(wrist_step_m=np.float32(0.003), wrist_tolerance=np.int64(12), occlusion_patch_px=np.int64(2))
    assert type(config.wrist_step_m) is float and type(config.wrist_tolerance) is int
    assert type(config.occlusion_patch_px) is int
    half = OFFICIAL.scaled(0.5)
    assert half.reticle_center_sizes == CenterDotSizes(15, 25, 0.5, 1, 1.5) and half.reticle_gap_divisor == 6
