"""Drawing the cues: what is drawn where, copies vs in place, batch, several views, bad input."""

import numpy as np
import pytest

from aimbot import (
    DEFAULT_STYLE,
    PRESETS,
    Camera,
    EndEffector,
    InputError,
    View,
    augment,
    render_batch,
    reticle,
    shooting_line,
    shooting_line_inplace,
    trace,
)
from aimbot.style import BLUE, GRAY, LIGHT_GREEN, PURPLE, RED, YELLOW
from aimbot.synthetic import gripper_pose, wrist_camera

K = np.array([[200.0, 0.0, 79.5], [0.0, 200.0, 59.5], [0.0, 0.0, 1.0]])
W, H = 160, 120


def changed(a, b):
    return np.any(a != b, axis=-1)


def has_color(image, color, tolerance=10):
    return np.any(np.all(np.abs(image.astype(int) - color.as_rgb()) <= tolerance, axis=-1))


def test_shooting_line_returns_a_new_image_and_leaves_input_untouched(fixed_view, ee_open):
    rgb, depth, camera = fixed_view
    before = rgb.copy()
    out = shooting_line(rgb, depth, camera, ee_open)
    assert out is not rgb and np.array_equal(rgb, before)
    assert changed(out, rgb).sum() > 20
    assert has_color(out, LIGHT_GREEN) and has_color(out, RED)
    assert not has_color(out, PURPLE) and not has_color(out, BLUE)


def test_closed_gripper_is_purple_with_blue_dot(fixed_view):
    rgb, depth, camera = fixed_view
    out = shooting_line(rgb, depth, camera, gripper_pose(is_open=False))
    assert has_color(out, PURPLE) and has_color(out, BLUE) and not has_color(out, LIGHT_GREEN)


def test_inplace_variant_draws_into_the_array_and_returns_the_trace(fixed_view, ee_open):
    rgb, depth, camera = fixed_view
    expected = shooting_line(rgb, depth, camera, ee_open)
    target = rgb.copy()
    result = shooting_line_inplace(target, depth, camera, ee_open)
    assert np.array_equal(target, expected)
    reference = trace(depth, camera, ee_open)
    assert result.distance_m == reference.distance_m
    np.testing.assert_allclose(result.stop_uv, reference.stop_uv)
    with pytest.raises(InputError, match="read-only"):
        frozen = rgb.copy()
        frozen.setflags(write=False)
        shooting_line_inplace(frozen, depth, camera, ee_open)


def test_line_ends_at_the_stop_point(fixed_view, ee_open):
    rgb, depth, camera = fixed_view
    out = shooting_line(rgb, depth, camera, ee_open)
    result = trace(depth, camera, ee_open)
    ys, xs = np.nonzero(changed(out, rgb))
    start, stop = result.start_uv, result.stop_uv
    direction = (stop - start) / np.linalg.norm(stop - start)
    along = (np.column_stack([xs, ys]) - start) @ direction
    scale = min(camera.width, camera.height) / 256
    reach = DEFAULT_STYLE.dot_radius_px * scale + 1.5
    assert along.min() >= -reach and along.max() <= np.linalg.norm(stop - start) + reach


def test_hidden_end_effector_leaves_the_image_unchanged(fixed_view):
    rgb, depth, camera = fixed_view
    inside_box = gripper_pose(position=(0.06, 0.0, 0.04))  # the origin is inside the box: occluded
    assert not trace(depth, camera, inside_box).start_visible
    assert np.array_equal(shooting_line(rgb, depth, camera, inside_box), rgb)
    behind = EndEffector([0.3, -0.7, 0.5], [0, 0, 0, 1], True, "xyzw")  # behind the fixed camera
    assert np.array_equal(shooting_line(rgb, depth, camera, behind), rgb)


def spans_scene():
    """A top-down camera, a ray along +x with a thin occluder over it: two visible spans."""
    camera = Camera.look_at(K, (0.0, 0.0, 1.0), (0.0, 0.0, 0.0), W, H, up=(0.0, 1.0, 0.0))
    ee = EndEffector.from_euler([-0.15, 0.0, 0.3], [0.0, 95.0, 0.0], True, degrees=True)
    depth = np.full((H, W), 1.0, np.float32)
    start_u = trace(depth, camera, ee).start_uv[0]
    depth[:, int(start_u) + 12 : int(start_u) + 15] = 0.5
    return camera, depth, int(start_u)


def test_open_draws_longest_span_closed_draws_every_span():
    camera, depth, start_u = spans_scene()
    rgb = np.full((H, W, 3), 255, np.uint8)
    result = trace(depth, camera, EndEffector.from_euler([-0.15, 0.0, 0.3], [0.0, 95.0, 0.0], True, degrees=True))
    runs = np.diff(np.flatnonzero(np.diff(np.r_[0, result.visible.astype(int), 0])))[::2]
    assert len(runs) >= 2 and runs[0] < runs[1:].max()  # the first span (from the EE) is not the longest
    opened = shooting_line(
        rgb, depth, camera, EndEffector.from_euler([-0.15, 0.0, 0.3], [0.0, 95.0, 0.0], True, degrees=True)
    )
    closed = shooting_line(
        rgb, depth, camera, EndEffector.from_euler([-0.15, 0.0, 0.3], [0.0, 95.0, 0.0], False, degrees=True)
    )
    row = int(round(result.start_uv[1]))
    first_span = slice(start_u + 5, start_u + 10)  # between the EE dot and the occluder
    assert changed(closed, rgb)[row - 1 : row + 2, first_span].any()
    assert not changed(opened, rgb)[row - 1 : row + 2, first_span].any()
    beyond = slice(start_u + 20, start_u + 30)
    assert (
        changed(opened, rgb)[row - 1 : row + 2, beyond].any() and changed(closed, rgb)[row - 1 : row + 2, beyond].any()
    )


def test_line_leaving_the_image_is_clipped_not_clamped():
    camera = Camera.look_at(K, (0.0, 0.0, 1.0), (0.0, 0.0, 0.0), W, H, up=(0.0, 1.0, 0.0))
    depth = np.full((H, W), 5.0, np.float32)  # far floor: the ray leaves the image before hitting it
    ee = EndEffector.from_euler([0.15, 0.0, 0.5], [0.0, 90.0, 0.0], True, degrees=True)  # along +x, out of view
    rgb = np.zeros((H, W, 3), np.uint8)
    out = shooting_line(rgb, depth, camera, ee)
    ys, xs = np.nonzero(changed(out, rgb))
    assert xs.max() >= W - 3  # reaches the border (its last visible point lies within a step of it) ...
    row = trace(depth, camera, ee).start_uv[1]
    assert np.abs(ys - row).max() <= 4  # ... only along its own row: no smear down the border column


def test_reticle_sits_at_stop_point_and_grows_nearer_the_surface(scene):
    arm_lengths = []
    for height in (0.12, 0.3):
        ee = gripper_pose(position=(0.06, 0.0, height + 0.08), tilt_deg=0.0)  # straight down onto the box
        camera = wrist_camera(ee, W, H)
        rgb, depth = scene.render(camera)
        out = reticle(rgb, depth, camera, ee)
        result = trace(depth, camera, ee)
        mask = np.all(np.abs(out.astype(int) - LIGHT_GREEN.as_rgb()) <= 60, axis=-1) & changed(out, rgb)
        ys, xs = np.nonzero(mask)
        centre = result.stop_uv
        assert abs(np.median(xs) - centre[0]) < 1.5 and abs(np.median(ys) - centre[1]) < 1.5
        arm_lengths.append(np.abs(xs - centre[0]).max())
    near, far = arm_lengths
    assert near > far
    scale = min(W, H) / 256
    expected_near = (8 + (0.4 - 0.12) / 0.4 * 22) * scale
    assert near == pytest.approx(expected_near, abs=1.5)


@pytest.mark.parametrize("size", [(128, 128), (224, 224), (256, 256), (640, 480), (200, 120)])
def test_cue_size_is_relative_to_the_image(scene, size):
    width, height = size
    ee = gripper_pose(position=(0.06, 0.0, 0.28), tilt_deg=0.0)
    camera = wrist_camera(ee, width, height)
    rgb, depth = scene.render(camera)
    out = reticle(rgb, depth, camera, ee)
    ys, xs = np.nonzero(changed(out, rgb))
    scale = min(width, height) / 256
    # Arms of 8 + 0.5 * 22 px at 256 px (the surface is 0.2 m away), round caps of half the 2 px stroke.
    expected_px = 2 * (8 + 0.5 * 22 + 1) * scale + 1
    assert (xs.max() - xs.min() + 1) / min(width, height) == pytest.approx(
        expected_px / min(width, height), abs=2.5 / min(size)
    )


def test_render_batch_equals_single_views(fixed_view):
    rgb, depth, camera = fixed_view
    poses = [gripper_pose(position=(0.02 * i, -0.12, 0.22), is_open=i % 2 == 0) for i in range(5)]
    batch_ee = EndEffector(
        np.stack([p.position for p in poses]),
        np.stack([p.quat for p in poses]),
        np.array([p.is_open for p in poses]),
        "xyzw",
    )
    images = np.repeat(rgb[None], 5, axis=0)
    depths = np.repeat(depth[None], 5, axis=0)
    out = render_batch(images, depths, camera, batch_ee, kind="fixed")
    assert np.array_equal(images, np.repeat(rgb[None], 5, axis=0))  # input untouched
    for f, pose in enumerate(poses):
        assert np.array_equal(out[f], shooting_line(rgb, depth, camera, pose))
    inplace = images.copy()
    assert render_batch(inplace, depths, camera, batch_ee, kind="fixed", inplace=True) is inplace
    assert np.array_equal(inplace, out)


def test_augment_several_views(fixed_view, wrist_view, ee_open):
    views = {"front": View(*fixed_view, kind="fixed"), "wrist": View(*wrist_view, kind="wrist")}
    result = augment(views, ee_open)
    assert np.array_equal(result.images["front"], shooting_line(*fixed_view, ee_open))
    assert np.array_equal(result.images["wrist"], reticle(*wrist_view, ee_open))
    assert result.errors == {} and result.traces["wrist"].distance_m is not None


def test_augment_non_strict_reports_bad_views(fixed_view, wrist_view, ee_open):
    rgb, depth, camera = wrist_view
    views = {"front": View(*fixed_view), "wrist": View(rgb, depth[:-2], camera, kind="wrist")}
    with pytest.raises(InputError, match=r"views\['wrist'\]: depth: is 320x238"):
        augment(views, ee_open)
    result = augment(views, ee_open, strict=False)
    assert result.images["wrist"] is rgb and "depth" in result.errors["wrist"]
    assert "front" not in result.errors and changed(result.images["front"], fixed_view[0]).any()


@pytest.mark.parametrize(
    "mutate, message",
    [
        (lambda rgb, depth: (rgb[..., :2], depth), "rgb: has shape"),
        (lambda rgb, depth: (rgb.astype(np.float32), depth), "rgb: has dtype float32"),
        (lambda rgb, depth: (rgb[:, :-1], depth), "rgb: is 319x240"),
        (lambda rgb, depth: (rgb, depth[:-1]), "depth: is 320x239"),
        (lambda rgb, depth: (rgb, (depth * 1000).astype(np.uint16)), "no depth_scale"),
    ],
)
def test_bad_images_are_rejected(fixed_view, ee_open, mutate, message):
    rgb, depth, camera = fixed_view
    bad_rgb, bad_depth = mutate(rgb, depth)
    with pytest.raises(InputError, match=message):
        shooting_line(bad_rgb, bad_depth, camera, ee_open)


def test_every_preset_draws_something_different(fixed_view, wrist_view):
    ee = gripper_pose(is_open=False, gripper_width_m=0.04)
    outputs = {}
    for name, style in PRESETS.items():
        fixed = shooting_line(*fixed_view, ee, style=style)
        wrist = reticle(*wrist_view, ee, style=style)
        outputs[name] = np.concatenate([fixed, wrist], axis=1)
    names = list(outputs)
    for i, a in enumerate(names):
        for b in names[i + 1 :]:
            assert not np.array_equal(outputs[a], outputs[b]), f"{a} and {b} draw the same picture"


def test_plain_color_uses_gray_only(fixed_view):
    out = shooting_line(*fixed_view, gripper_pose(), style=PRESETS["plain_color"])
    drawn = out[changed(out, fixed_view[0])][:, None, :]
    assert len(drawn) > 10
    assert (
        has_color(drawn, GRAY, tolerance=0) and not has_color(drawn, RED, 60) and not has_color(drawn, LIGHT_GREEN, 60)
    )


def test_grasp_sense_recolours_reticle_only_when_holding(wrist_view):
    style = PRESETS["grasp_sense"]
    holding = reticle(*wrist_view, gripper_pose(is_open=False, gripper_width_m=0.04), style=style)
    empty = reticle(*wrist_view, gripper_pose(is_open=False, gripper_width_m=0.001), style=style)
    opened = reticle(*wrist_view, gripper_pose(is_open=True, gripper_width_m=0.08), style=style)
    assert has_color(holding, YELLOW, 5) and not has_color(empty, YELLOW, 5) and not has_color(opened, YELLOW, 5)
    with pytest.raises(InputError, match="gripper_width_m"):
        reticle(*wrist_view, EndEffector([0.06, -0.12, 0.22], [1, 0, 0, 0], False, "xyzw"), style=style)


def test_random_style_is_misaligned_and_reproducible(fixed_view, wrist_view):
    ee = gripper_pose()
    style = PRESETS["random"]
    a = augment({"front": View(*fixed_view), "wrist": View(*wrist_view, kind="wrist")}, ee, style=style)
    b = augment({"front": View(*fixed_view), "wrist": View(*wrist_view, kind="wrist")}, ee, style=style)
    assert np.array_equal(a.images["front"], b.images["front"])
    aligned = trace(fixed_view[1], fixed_view[2], ee)
    assert np.linalg.norm(a.traces["front"].start_uv - aligned.start_uv) > 0.5
    # Both views see the same misaligned pose.
    np.testing.assert_allclose(a.traces["front"].origin, a.traces["wrist"].origin)
    other = augment({"front": View(*fixed_view)}, gripper_pose(position=(0.07, -0.12, 0.22)), style=style)
    assert not np.allclose(
        other.traces["front"].origin - np.array([0.07, -0.12, 0.22]), a.traces["front"].origin - ee.position
    )


def test_reticle_turns_with_the_gripper_roll_when_asked():
    from dataclasses import replace

    camera = Camera.look_at(K, (0.0, 0.0, 1.0), (0.0, 0.0, 0.0), W, H, up=(0.0, 1.0, 0.0))
    depth = np.full((H, W), 1.0, np.float32)
    rgb = np.zeros((H, W, 3), np.uint8)
    rolled = EndEffector.from_euler([0.0, 0.0, 0.1], [180.0, 0.0, 45.0], True, axes="xyz", degrees=True)
    upright = reticle(rgb, depth, camera, rolled)
    turned = reticle(rgb, depth, camera, rolled, style=replace(DEFAULT_STYLE, rotate_with_roll=True))
    centre = trace(depth, camera, rolled).stop_uv.round().astype(int)
    arm = 6
    u, v = centre
    assert changed(upright, rgb)[v, u + arm] and not changed(upright, rgb)[v + arm, u + arm]
    assert changed(turned, rgb)[v + arm, u + arm] or changed(turned, rgb)[v - arm, u + arm]
    assert not changed(turned, rgb)[v, u + arm]


def test_style_resolve_returns_the_shared_presets():
    from aimbot import Style

    assert Style.resolve(None) is DEFAULT_STYLE
    assert Style.resolve("bullseye") is PRESETS["bullseye"]
    custom = Style(line_width_px=3.0)
    assert Style.resolve(custom) is custom
    with pytest.raises(InputError, match="style: is 'nope'"):
        Style.resolve("nope")
    with pytest.raises(InputError, match="style: is a int"):
        Style.resolve(3)  # type: ignore[arg-type]


# 320x256: the style's reference size, so strokes are their full 2 px and keep their colour.
BIG_K, BIG_W, BIG_H = np.array([[400.0, 0.0, 159.5], [0.0, 400.0, 127.5], [0.0, 0.0, 1.0]]), 320, 256


def top_down_camera() -> Camera:
    """A camera 1 m above the table z = 0, looking straight down."""
    return Camera.look_at(BIG_K, (0.0, 0.0, 1.0), (0.0, 0.0, 0.0), BIG_W, BIG_H, up=(0.0, 1.0, 0.0))


def arm_length_px(out, rgb, centre, color=LIGHT_GREEN):
    """Half the horizontal extent of the reticle's arms of ``color`` around ``centre`` (its centre row)."""
    mask = np.all(np.abs(out.astype(int) - color.as_rgb()) <= 60, axis=-1) & changed(out, rgb)
    ys, xs = np.nonzero(mask)
    assert len(xs) > 0, "no reticle arms drawn"
    assert abs(np.median(xs) - centre[0]) < 1.5 and abs(np.median(ys) - centre[1]) < 1.5
    row = mask[int(round(centre[1]))]
    return np.abs(np.flatnonzero(row) - centre[0]).max()


def test_reticle_is_largest_at_contact():
    """The table 9 mm under the gripper hides the first ray point: the stop point is the origin, at
    distance 0, and the arms reach their "near" length, not their "far" one."""
    camera = top_down_camera()
    depth = np.full((BIG_H, BIG_W), 1.0, np.float32)
    rgb = np.zeros((BIG_H, BIG_W, 3), np.uint8)
    lengths = {}
    for height in (0.009, 0.012, 0.2):
        ee = EndEffector([0.02, 0.01, height], [1.0, 0.0, 0.0, 0.0], True, "xyzw")
        result = trace(depth, camera, ee, kind="wrist")
        lengths[height] = arm_length_px(reticle(rgb, depth, camera, ee), rgb, result.stop_uv)
    contact, five_mm, far = lengths[0.009], lengths[0.012], lengths[0.2]
    assert contact == pytest.approx(DEFAULT_STYLE.reticle_max_length_px, abs=1.0)
    assert contact >= five_mm > far


def held_object(camera, ee, in_front_m, half_px):
    """Depth of the table 1 m under ``camera`` with a held object's face ``in_front_m`` in front of the
    end-effector origin over ``half_px`` pixels around its pixel; returns the depth and that pixel."""
    depth = np.full((BIG_H, BIG_W), 1.0, np.float32)
    uv, z = camera.project(ee.position[None])
    u, v = np.round(uv[0]).astype(int)
    depth[v - half_px : v + half_px + 1, u - half_px : u + half_px + 1] = z[0] - in_front_m
    return depth, uv[0]


def test_reticle_while_holding_is_largest_at_the_end_effector():
    style = PRESETS["grasp_sense"]
    camera = top_down_camera()
    ee = EndEffector([0.02, 0.01, 0.3], [1.0, 0.0, 0.0, 0.0], False, "xyzw", gripper_width_m=0.04)  # closed on a cube
    depth, ee_uv = held_object(camera, ee, in_front_m=0.02, half_px=15)
    rgb = np.zeros((BIG_H, BIG_W, 3), np.uint8)
    out = reticle(rgb, depth, camera, ee, style=style)
    length = arm_length_px(out, rgb, ee_uv, color=YELLOW)
    assert length == pytest.approx(style.reticle_max_length_px, abs=1.0)
    assert has_color(out, BLUE, 20)  # the closed gripper's centre dot


@pytest.mark.parametrize("in_front_m", [0.025, 0.029, 0.035])
def test_closed_line_is_drawn_while_holding_an_object(in_front_m):
    """The end-effector inside a held object whose face is a few centimetres in front of it (the Lift
    cube's face: 2.5-3 cm in robosuite's agentview): blue dot at the end-effector, purple line beyond."""
    camera = top_down_camera()
    ee = EndEffector.from_euler([0.0, 0.0, 0.3], [0.0, 95.0, 0.0], False, degrees=True)  # along +x, a bit down
    depth, ee_uv = held_object(camera, ee, in_front_m, half_px=12)
    rgb = np.zeros((BIG_H, BIG_W, 3), np.uint8)
    out = shooting_line(rgb, depth, camera, ee)
    assert trace(depth, camera, ee).start_visible
    assert has_color(out, BLUE, 20)
    row = int(round(ee_uv[1]))
    beyond = out[row - 2 : row + 3, int(ee_uv[0]) + 20 : int(ee_uv[0]) + 60].reshape(-1, 1, 3)
    assert has_color(beyond, PURPLE, 20)
