"""The official AimBot LIBERO rendering's rules (presets ``official_libero`` and ``official_libero_regen``), each
against the source it follows (openvla-mini, experiments/robot/libero/reticle_builder.py, cited by function and
line) and, where a rule decides the outcome, a probe: a small synthetic scene on which the former reading of
the rule (``FORMER``: the preset before it followed the source, on the paper's march) draws something else."""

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
from aimbot.trace import _is_visible, _official_visible
from official_source import official_centre_sample, official_march, official_visible

OFFICIAL = PRESETS["official_libero"]
REGEN = PRESETS["official_libero_regen"]
# The preset as it read the rules before: the paper's march and cues with the official options on top.
FORMER = replace(
    OFFICIAL, reticle_distance="camera_z", trace=replace(OFFICIAL.trace, rules="paper", max_distance_m=2.0)
)
# 256x256, the official size: pixel sizes hold unscaled.
SIZE = 256
# the principal point on a pixel centre: 1 px strokes through it keep their full colour
K = np.array([[300.0, 0.0, 128.0], [0.0, 300.0, 128.0], [0.0, 0.0, 1.0]])


def changed(a, b):
    return np.any(a != b, axis=-1)


def settings_record(style=OFFICIAL, size=SIZE):
    """The record of kernel settings the reticle kernels read for ``style`` at ``size x size``."""
    return core_settings(style, (size, size)).record[0]


def test_preset_holds_the_published_values():
    t = OFFICIAL.trace
    assert (t.step_for("fixed"), t.tolerance_for("fixed")) == (0.01, 18)
    assert (t.step_for("wrist"), t.tolerance_for("wrist")) == (0.003, 12)
    assert t.occlusion_patch_px == 2 and t.depth_epsilon_m == 0.0 and t.rules == "official_libero"
    # the regeneration script's constants: tolerance=10 (fixed), render_on_wst_camera's default 15, 0.7 m law
    assert (REGEN.trace.tolerance_for("fixed"), REGEN.trace.tolerance_for("wrist")) == (10, 15)
    assert (REGEN.max_surface_distance_m, REGEN.reticle_max_length_px) == (0.7, 55.0)
    assert replace(REGEN, name="x", max_surface_distance_m=0.4, reticle_max_length_px=40.0, trace=t) == replace(
        OFFICIAL, name="x"
    )
    assert (OFFICIAL.line_width_px, OFFICIAL.reticle_width_px, OFFICIAL.dot_radius_px) == (1, 1, 3)
    assert (OFFICIAL.line_open.as_rgb(), OFFICIAL.line_closed.as_rgb()) == ((0, 255, 0), (255, 0, 255))
    assert (OFFICIAL.dot_open.as_rgb(), OFFICIAL.dot_closed.as_rgb()) == ((255, 0, 0), (0, 0, 255))
    assert OFFICIAL.rotate_with_roll and OFFICIAL.roll_angle == "camera_frame"
    assert OFFICIAL.reticle_distance == "depth_map" and OFFICIAL.reticle_gap_divisor == 6
    assert OFFICIAL.reticle_center_sizes == CenterDotSizes(30, 50, 1, 2, 3)
    # the paper's default keeps one step, one tolerance, one pixel
    default = PRESETS["default"].trace
    assert default.step_for("wrist") == default.step_m and default.tolerance_for("wrist") == default.tolerance
    assert default.occlusion_patch_px == 1


def test_official_depth_test_equals_the_source_everywhere_in_the_image():
    rng = np.random.default_rng(0)
    depth = rng.uniform(0.5, 1.5, (24, 32)).astype(np.float32)
    for _ in range(3000):
        u, v = rng.uniform(-2.0, 33.0), rng.uniform(-2.0, 25.0)
        z = rng.uniform(0.4, 1.6)
        visible = _official_visible(depth, 1.0, u, v, z, 0.0, False, 2)
        assert visible == official_visible(depth, u, v, z), (u, v, z)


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
    ee = EndEffector([0.0, 0.0, 0.295], [1.0, 0.0, 0.0, 0.0], True, "xyzw")  # pointing down at the table below
    depth = np.ones((SIZE, SIZE), np.float32)
    fixed = trace(depth, camera, ee, kind="fixed", config=OFFICIAL.trace)
    wrist = trace(depth, camera, ee, kind="wrist", config=OFFICIAL.trace)
    # 29 visible samples, then the invisible ones up to index 2N = 36 (_find_stop_point, L161-L166)
    assert (fixed.step_m, len(fixed.visible), (~fixed.visible).sum()) == (0.01, 37, 8)
    # 98 visible samples: past 2N = 24 the first invisible one ends the march
    assert (wrist.step_m, len(wrist.visible), (~wrist.visible).sum()) == (0.003, 98, 0)
    assert fixed.distance_m == pytest.approx(0.29, abs=1e-9) and wrist.distance_m == pytest.approx(0.294, abs=1e-9)
    assert TraceConfig(step_m=0.01, wrist_step_m=None).step_for("wrist") == 0.01


@pytest.mark.parametrize("z", [0.0, 0.05, 0.1, 0.2, 0.3, 0.39, 0.4, 0.5, 0.69, 0.7, 1.7])
def test_arm_length_law(z):
    assert reticle_length(z, settings_record()) == pytest.approx(max((0.4 - z) * 50, 0) + 20, abs=1e-9)
    # reticle_builder.py L362 hard-codes 0.7
    assert reticle_length(z, settings_record(REGEN)) == pytest.approx(max((0.7 - z) * 50, 0) + 20, abs=1e-9)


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
    """theta = atan2(R[1, 0], R[0, 0]) of R = R_extrinsics @ R_ee (L356-L358); arms from get_rotated_line."""
    camera, ee, depth = wrist_scene(roll_deg)
    rgb = np.zeros((SIZE, SIZE, 3), np.uint8)
    arms = arm_mask(reticle(rgb, depth, camera, ee, style=OFFICIAL), rgb)
    R = camera.cam_from_world[:3, :3] @ ee.rotation
    angle = np.arctan2(R[1, 0], R[0, 0])
    cu, cv = (trace(depth, camera, ee, kind="wrist", config=OFFICIAL.trace).stop_uv + 0.5).astype(int)
    length = max((0.4 - depth[cv, cu]) * 50, 0) + 20
    for a in (angle, angle + np.pi, angle + np.pi / 2, angle - np.pi / 2):
        start = np.array([int(cu + length // 6 * np.cos(a)), int(cv + length // 6 * np.sin(a))])
        end = np.array([int(cu + length * np.cos(a)), int(cv + length * np.sin(a))])
        for t in (0.2, 0.5, 0.8):
            u, v = np.round(start + t * (end - start)).astype(int)
            assert arms[v, u], (a, t)
    diagonal = angle + np.pi / 4
    assert not arms[int(round(cv + 11 * np.sin(diagonal))), int(round(cu + 11 * np.cos(diagonal)))]


def test_existing_presets_keep_the_paper_rules():
    for name, style in PRESETS.items():
        if name.startswith("official_libero"):
            continue
        assert style.trace.rules == "paper", name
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


# ---- Probes: one per rule of the source, on a scene where the rule decides what is drawn ----------------------


def sideways_ee(x=-0.2, is_open=True):
    """Below the top-down camera, 0.7 m from it, pointing along +x (the image's +u): 4.3 px per 1 cm sample."""
    return EndEffector.from_euler([x, 0.0, 0.3], [0.0, 90.0, 0.0], is_open, degrees=True)


def samples_uv(camera, ee, config):
    """Pixels of the ray samples on an empty table (every one visible) and their truncated pixels."""
    uv = trace(np.ones((SIZE, SIZE), np.float32), camera, ee, config=config).points_uv
    return uv, (uv + 0.5).astype(int)


def gray():
    return np.full((SIZE, SIZE, 3), 128, np.uint8)


def test_probe_a_depth_test_indexes_pixels_by_truncation():
    """_3d_to_2d truncates (L84-L85): a sample at u = c + 0.1..0.4 reads columns c - 1 and c
    (``D[v-1:v+1, u-1:u+1]``, L103), where rounding read c and c + 1."""
    camera, ee = top_down(), sideways_ee()
    uv, _ = samples_uv(camera, ee, OFFICIAL.trace)
    i = next(i for i in range(2, 30) if 0.1 <= uv[i, 0] % 1 <= 0.4)
    depth = np.ones((SIZE, SIZE), np.float32)
    depth[:, int(uv[i, 0]) - 1] = 0.5  # a near column just left of the sample's pixel
    official = trace(depth, camera, ee, config=OFFICIAL.trace).visible
    former = trace(depth, camera, ee, config=FORMER.trace).visible
    assert official[:i].all() and not official[i]
    assert former[i]


def occlude_samples(depth, columns, indices):
    """Near columns over the truncated pixels of the given samples (each sample's 2x2 patch contains its own
    column; the neighbouring samples, 4 px away, read other columns)."""
    for i in indices:
        depth[:, columns[i, 0]] = 0.5


def test_probe_b_open_line_is_the_first_run_of_three_visible_samples():
    """render_on_fix_camera draws ``spans[:1]`` of ``_find_span(vis)`` (L277-L286), runs of at least 3
    (L174-L197), when open; every run of 3 when closed (L289-L298)."""
    camera = top_down()
    ee = sideways_ee()
    uv, columns = samples_uv(camera, ee, OFFICIAL.trace)
    depth = np.ones((SIZE, SIZE), np.float32)
    occlude_samples(depth, columns, [2, 7])  # runs: 0-1 (too short), 3-6, 8 on (the longest)
    visible = trace(depth, camera, ee, config=OFFICIAL.trace).visible
    assert visible[[0, 1, 3, 4, 5, 6, 8, 9, 10, 11, 12]].all() and not visible[[2, 7]].any()
    row = int(round(uv[0, 1]))
    short, second, longest = [(slice(row - 1, row + 2), slice(int(uv[a, 0]) + 1, int(uv[b, 0]))) for a, b in
                              ((0, 1), (3, 6), (9, 12))]  # fmt: skip
    opened = changed(shooting_line(gray(), depth, camera, ee, style=OFFICIAL), gray())
    closed = changed(shooting_line(gray(), depth, camera, sideways_ee(is_open=False), style=OFFICIAL), gray())
    assert opened[second].any() and not opened[longest].any() and not opened[short].any()
    assert closed[second].any() and closed[longest].any() and not closed[short].any()
    former = changed(shooting_line(gray(), depth, camera, ee, style=FORMER), gray())
    assert former[longest].any() and not former[second].any()  # the former rule: the longest run


def test_probe_c_invisible_samples_count_only_within_the_first_2n():
    """_find_stop_point (L161-L166): past 2N recorded samples the first invisible one ends the march; within
    them, the march ends once more than N are invisible."""
    camera, ee = top_down(), sideways_ee()
    config = replace(OFFICIAL.trace, tolerance=3)  # 2N = 6
    _, columns = samples_uv(camera, ee, config)
    late = np.ones((SIZE, SIZE), np.float32)
    occlude_samples(late, columns, [8])  # one invisible sample after the first 2N
    assert len(trace(late, camera, ee, config=config).visible) == 8
    assert len(trace(late, camera, ee, config=replace(config, rules="paper")).visible) > 9
    early = np.ones((SIZE, SIZE), np.float32)
    occlude_samples(early, columns, [0, 1, 2, 3])  # N + 1 invisible within the first 2N: recorded, then stop
    assert len(trace(early, camera, ee, config=config).visible) == 4
    assert len(trace(early, camera, ee, config=replace(config, rules="paper")).visible) == 3
    zero = trace(late, camera, ee, config=replace(config, tolerance=0))  # tolerance 0: L154-L159
    assert len(zero.visible) == 8 and zero.visible.all()


def test_probe_d_line_starts_at_the_first_visible_sample():
    """The line runs from ``points_uv[start_id]`` (L282), a sample, never from the end-effector's pixel."""
    camera, ee = top_down(), sideways_ee()
    style = replace(OFFICIAL, trace=replace(OFFICIAL.trace, step_m=0.03))  # 13 px from the EE to sample 0
    former_style = replace(FORMER, trace=replace(FORMER.trace, step_m=0.03))
    uv, _ = samples_uv(camera, ee, style.trace)
    depth = np.ones((SIZE, SIZE), np.float32)
    start = trace(depth, camera, ee, config=style.trace).start_uv
    row = int(round(start[1]))
    between = (slice(row - 1, row + 2), slice(int(start[0]) + 5, int(uv[0, 0]) - 1))
    assert not changed(shooting_line(gray(), depth, camera, ee, style=style), gray())[between].any()
    assert changed(shooting_line(gray(), depth, camera, ee, style=former_style), gray())[between].any()


def test_probe_e_cue_is_drawn_when_the_end_effector_fails_its_depth_test():
    """render_on_fix_camera returns early only for codes -1 and -2 (L260-L261): an occluded end-effector
    (-3) still gets its line and dot."""
    camera, ee = top_down(), sideways_ee()
    start = trace(np.ones((SIZE, SIZE), np.float32), camera, ee).start_uv
    depth = np.ones((SIZE, SIZE), np.float32)
    col, row = (start + 0.5).astype(int)
    depth[row - 3 : row + 3, col - 3 : col + 3] = 0.3  # 0.4 m in front of the end-effector
    drawn = shooting_line(gray(), depth, camera, ee, style=OFFICIAL)
    assert (drawn[row, col] == (255, 0, 0)).all() and changed(drawn, gray()).sum() > 30
    assert not changed(shooting_line(gray(), depth, camera, ee, style=FORMER), gray()).any()
    assert trace(depth, camera, ee, config=OFFICIAL.trace).start_visible


def down_the_wrist(depth_at):
    """A wrist camera 0.35 m above the table looking straight down along the gripper's ray: every sample
    projects onto pixel (128, 128); ``depth_at(depth)`` edits the table's depth map."""
    camera, ee, depth = wrist_scene()
    depth_at(depth)
    return camera, ee, depth


def arm_extents(image):
    """Right and left extents of the green arms along the centre row 128, in pixels from column 128."""
    row = arm_mask(image, np.zeros_like(image))[128]
    columns = np.flatnonzero(row)
    return columns.max() - 128, 128 - columns.min()


def test_probe_f_arm_law_reads_the_depth_map_at_the_centre_pixel():
    """``Z_c = wrist_camera_depth[center[1], center[0]]`` (L353) is read at the centre's pixel, not the
    sample's own depth: a near pixel in the 2x2 patch ends the march at z = 0.30 m while the centre pixel
    itself sees 1 m (a hole in the table), so the arms are the shortest, 20 px."""

    def edit(depth):
        depth[127:129, 127] = 0.30
        depth[128, 128] = 1.0

    camera, ee, depth = down_the_wrist(edit)
    result = trace(depth, camera, ee, kind="wrist", config=OFFICIAL.trace)
    assert result.distance_m == pytest.approx(0.198, abs=1e-9)  # EE 0.1 m below the camera: z = 0.298 m
    rgb = np.zeros((SIZE, SIZE, 3), np.uint8)
    assert arm_extents(reticle(rgb, depth, camera, ee, style=OFFICIAL)) == (20, 20)
    right, left = arm_extents(reticle(rgb, depth, camera, ee, style=FORMER))  # the stop point's depth, 0.35 m
    assert right >= 22 and left >= 22


def test_probe_g_reticle_arms_split_one_pixel_apart_by_truncation():
    """get_rotated_line (L201-L206) truncates both ends with ``int()``: at the length 22.5 px the arm towards +u
    ends at 128 + 22, the arm towards -u at int(105.5) = 105, 23 px away."""
    camera, ee, depth = wrist_scene()  # the table at 0.35 m: length (0.4 - 0.35) 50 + 20 = 22.5
    R = camera.cam_from_world[:3, :3] @ ee.rotation
    assert abs(R[1, 0]) < 1e-12  # the arms lie along the centre row and column
    rgb = np.zeros((SIZE, SIZE, 3), np.uint8)
    assert arm_extents(reticle(rgb, depth, camera, ee, style=OFFICIAL)) == (22, 23)
    right, left = arm_extents(reticle(rgb, depth, camera, ee, style=FORMER))  # sub-pixel arms: symmetric
    assert right == left


@pytest.mark.parametrize("roll_deg", [1e-11, -1e-11])
def test_arm_ends_on_a_pixel_edge_are_snapped_as_the_centre(roll_deg):
    """A roll of ~1e-13 rad, the rounding noise of LIBERO's wrist reticle (its arms lie along the image axes in
    every frame, bench_official_agreement.py), puts the truncated arm ends ``int(centre + r cos a)`` 1e-12 px
    below a pixel edge: snapped as :func:`aimbot.trace.official_pixel` they stay where the unrolled arms end
    (unsnapped, two arms moved by one pixel)."""
    rgb = np.zeros((SIZE, SIZE, 3), np.uint8)
    camera, ee, depth = wrist_scene()
    unrolled = reticle(rgb, depth, camera, ee, style=OFFICIAL)
    camera, ee, depth = wrist_scene(roll_deg)
    assert np.array_equal(reticle(rgb, depth, camera, ee, style=OFFICIAL), unrolled)
    arms = arm_mask(unrolled, rgb)
    assert arms[107:125, 128].all() and not arms[107:125, 127].any()  # the upward arm on the centre's column


@pytest.mark.parametrize("wall_sample", [14, 34])
def test_probe_h_reticle_centre_is_the_end_of_the_first_run_unless_the_second_is_much_longer(wall_sample):
    """A wrist view across a thin occluder (sample 6) and a wall further on: the centre is the first run's
    end while the second run is at most 8 samples longer, the second's once it is longer."""
    camera = top_down()
    ee = sideways_ee()
    steps = replace(OFFICIAL.trace, step_m=OFFICIAL.trace.wrist_step_m)
    uv, columns = samples_uv(camera, ee, steps)
    depth = np.ones((SIZE, SIZE), np.float32)
    depth[:, columns[6, 0]] = 0.5
    depth[:, columns[wall_sample, 0] :] = 0.5
    result = trace(depth, camera, ee, kind="wrist", config=OFFICIAL.trace)
    centre = official_centre_sample(result.visible)
    assert (centre < result.last_visible) == (wall_sample == 14)
    drawn = reticle(np.zeros((SIZE, SIZE, 3), np.uint8), depth, camera, ee, style=OFFICIAL)
    red = np.argwhere(np.all(drawn == (255, 0, 0), axis=-1))
    assert red.tolist() == [[columns[centre, 1], columns[centre, 0]]]


@pytest.mark.parametrize("kind", ["fixed", "wrist"])
def test_march_equals_the_transcribed_source_on_random_scenes(kind):
    rng = np.random.default_rng(7)
    camera = top_down()
    config = replace(OFFICIAL.trace, tolerance=4, wrist_tolerance=3)
    checked = 0
    for _ in range(60):
        depth = np.ones((SIZE, SIZE), np.float32)
        for _ in range(12):  # near boxes and thin walls the rays run into and past
            u0, v0 = rng.integers(0, SIZE, 2)
            depth[v0 : v0 + rng.integers(1, 12), u0 : u0 + rng.integers(1, 12)] = rng.uniform(0.4, 0.9)
        ee = EndEffector.from_euler(
            [rng.uniform(-0.3, 0.3), rng.uniform(-0.3, 0.3), rng.uniform(0.2, 0.5)],
            [rng.uniform(60, 120), rng.uniform(-30, 30), rng.uniform(-180, 180)],
            True,
            degrees=True,
        )
        result = trace(depth, camera, ee, kind=kind, config=config)
        if not result.start_visible:
            continue
        step, tolerance = config.step_for(kind), config.tolerance_for(kind)
        expected = official_march(
            depth, camera, ee.position, result.direction, step, tolerance, len(result.visible) + 5
        )
        assert result.visible.tolist() == expected.tolist()
        checked += 1
    assert checked > 30


@pytest.mark.parametrize(
    ("make", "message"),
    [
        (lambda: TraceConfig(rules="official"), "rules: is 'official'"),
        (lambda: Style(reticle_distance="depth_map"), "Style.reticle_distance: is 'depth_map' with TraceConfig.rules"),
        (lambda: replace(OFFICIAL, reticle_distance="camera_z"), 'pair reticle_distance="depth_map"'),
        (lambda: replace(OFFICIAL, roll_angle="projected"), "Style.trace.rules: is 'official_libero'"),
        (lambda: replace(OFFICIAL, rotate_with_roll=False), "draws a crosshair turned by the camera-frame roll"),
    ],
)
def test_official_rules_refuse_what_they_do_not_draw(make, message):
    with pytest.raises(InputError, match=message):
        make()
