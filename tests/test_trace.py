"""The ray march: analytic cases, equivalence with the paper transcription, batch form."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from aimbot import Camera, EndEffector, InputError, TraceConfig, trace, trace_batch
from aimbot.synthetic import gripper_pose
from baseline import find_stop_point

K = np.array([[200.0, 0.0, 79.5], [0.0, 200.0, 59.5], [0.0, 0.0, 1.0]])
W, H = 160, 120


def top_down_camera(height_m: float = 1.0) -> Camera:
    """A camera at (0, 0, height) looking straight down at the table z = 0."""
    return Camera.look_at(K, (0.0, 0.0, height_m), (0.0, 0.0, 0.0), W, H, up=(0.0, 1.0, 0.0))


def pointing_down(position, is_open=True) -> EndEffector:
    return EndEffector(np.asarray(position, float), [1.0, 0.0, 0.0, 0.0], is_open, "xyzw")  # 180 deg about x: +z down


def test_point_on_optical_axis_lands_at_principal_point():
    camera = top_down_camera()
    result = trace(np.full((H, W), 1.0, np.float32), camera, pointing_down([0.0, 0.0, 0.4]))
    np.testing.assert_allclose(result.start_uv, [79.5, 59.5], atol=1e-9)
    assert result.start_visible


@pytest.mark.parametrize("ee_height", [0.1, 0.25, 0.5])
def test_plane_at_known_depth_gives_known_stop_distance(ee_height):
    camera = top_down_camera(1.0)
    depth = np.full((H, W), 1.0, np.float32)  # the table, 1 m below the camera everywhere (z-depth)
    config = TraceConfig(step_m=0.002, depth_epsilon_m=0.001)
    result = trace(depth, camera, pointing_down([0.05, -0.03, ee_height]), config=config)
    # The last visible point is the last step whose z + eps stays in front of the table.
    assert result.distance_m == pytest.approx(ee_height - 0.002, abs=0.002 + 1e-9)
    assert result.distance_m < ee_height
    stop_world = np.array([0.05, -0.03, ee_height - result.distance_m])
    np.testing.assert_allclose(result.stop_uv, top_down_camera(1.0).project(stop_world[None])[0][0], atol=1e-9)


@pytest.mark.parametrize("offset_m", [-1e-12, 0.0, 1e-12])
def test_ray_on_a_pixel_boundary_reads_the_pixel_after_it(offset_m):
    """cx = 79.5 lies between columns 79 and 80: a ray down the optical axis reads column 80, whatever the
    rounding noise of the projection (here a picometre of end-effector position, ~1e-10 px)."""
    camera = top_down_camera(1.0)
    depth = np.full((H, W), 1.0, np.float32)
    depth[:, 80:] = 0.7  # a box top 0.2 m below the end-effector, right of the boundary only
    for axis in range(2):
        position = np.array([0.0, 0.0, 0.5])
        position[axis] += offset_m
        result = trace(depth, camera, pointing_down(position))
        assert result.start_uv[0] == pytest.approx(79.5, abs=1e-8)
        # Points at camera depth 0.5 + (i + 1) 5 mm stay visible while z + 5 mm < 0.7 m.
        assert result.distance_m == pytest.approx(0.19)


def test_march_ends_after_tolerance_invisible_points():
    camera = top_down_camera(1.0)
    depth = np.full((H, W), 1.0, np.float32)
    result = trace(depth, camera, pointing_down([0.0, 0.0, 0.2]), step_m=0.01, tolerance=4, depth_epsilon_m=0.0)
    visible = result.visible
    # 19 visible points (10 cm .. 19 cm below the EE stay above the table), then 4 hidden, then stop.
    assert visible[:19].all() and not visible[19:].any() and len(visible) == 23


def test_occluder_in_front_cuts_the_ray():
    camera = top_down_camera(1.0)
    depth = np.full((H, W), 1.0, np.float32)
    ee = EndEffector.from_euler([-0.1, 0.0, 0.3], [0.0, 100.0, 0.0], True, degrees=True)  # points +x, slightly down
    free = trace(depth, camera, ee)
    wall = depth.copy()
    u_wall = int(free.start_uv[0]) + 20
    wall[:, u_wall : u_wall + 40] = 0.5  # an obstacle 0.5 m under the camera, nearer than the ray
    cut = trace(wall, camera, ee)
    assert cut.distance_m is not None and free.distance_m is not None
    assert cut.stop_uv[0] < u_wall - 0.5 <= free.stop_uv[0]
    assert cut.distance_m < free.distance_m
    # A thin occluder hides a few points (fewer than the tolerance): the ray is seen again behind it.
    post = depth.copy()
    post[:, u_wall : u_wall + 4] = 0.5
    gapped = trace(post, camera, ee)
    hidden = np.flatnonzero(~gapped.visible[: len(cut.visible) + 5])
    assert len(hidden) > 0 and gapped.visible[hidden[-1] + 1 :][:3].all()
    assert gapped.distance_m == free.distance_m


def test_behind_camera_gives_no_start_pixel():
    result = trace(np.ones((H, W), np.float32), top_down_camera(1.0), pointing_down([0.0, 0.0, 1.5]))
    assert result.start_uv is None and not result.start_visible


@pytest.mark.parametrize("holes, expect_visible", [("pass", True), ("block", False)])
def test_hole_policy(holes, expect_visible):
    depth = np.full((H, W), 1.0, np.float32)
    depth[:, :] = 0.0  # a sensor that saw nothing at all
    result = trace(depth, top_down_camera(1.0), pointing_down([0.0, 0.0, 0.3]), holes=holes, tolerance=3)
    assert result.start_visible is expect_visible
    if expect_visible:  # holes are free space: the ray runs its full 2 m (it leaves the image first)
        assert result.visible[:60].all()
    else:  # holes occlude: three hidden points, then the march stops
        assert len(result.visible) == 3 and not result.visible.any()


def test_integer_depth_with_scale_equals_metres():
    camera = top_down_camera(1.0)
    metres = np.full((H, W), 1.0, np.float32)
    ee = pointing_down([0.02, 0.01, 0.3])
    a = trace(metres, camera, ee)
    b = trace((metres * 1000).astype(np.uint16), camera, ee, depth_scale=0.001)
    assert a.distance_m == b.distance_m
    with pytest.raises(InputError, match="depth: has integer dtype uint16 but no depth_scale"):
        trace((metres * 1000).astype(np.uint16), camera, ee)


def random_pose(rng: np.random.Generator) -> EndEffector:
    position = rng.uniform([-0.15, -0.25, 0.05], [0.2, 0.1, 0.35])
    return EndEffector(position, rng.normal(size=4), bool(rng.integers(2)), "xyzw")


@given(st.integers(0, 10_000))
@settings(max_examples=40, deadline=None)
def test_march_equals_the_paper_transcription(fixed_view, wrist_view, seed):
    rng = np.random.default_rng(seed)
    ee = random_pose(rng)
    for _, depth, camera in (fixed_view, wrist_view):
        result = trace(depth, camera, ee)
        _, points2d, visibility = find_stop_point(
            ee.position,
            ee.rotation,
            camera.cam_from_world,
            camera.K,
            depth,
            camera.height,
            camera.width,
            0.005,
            10,
            0.005,
        )
        assert result.visible.tolist() == visibility
        uv = np.array([(np.nan, np.nan) if u is None else (u, v) for u, v in points2d]).reshape(-1, 2)
        np.testing.assert_allclose(result.points_uv, uv, atol=1e-6)


def test_batch_equals_single_frames(fixed_view):
    _, depth, camera = fixed_view
    rng = np.random.default_rng(3)
    poses = [random_pose(rng) for _ in range(12)] + [gripper_pose()]
    batch_ee = EndEffector(
        np.stack([p.position for p in poses]),
        np.stack([p.quat for p in poses]),
        np.array([p.is_open for p in poses]),
        "xyzw",
    )
    batch = trace_batch(np.broadcast_to(depth, (len(poses),) + depth.shape), camera, batch_ee)
    for f, pose in enumerate(poses):
        single = trace(depth, camera, pose)
        assert batch.num_points[f] == len(single.visible)
        assert batch.visible[f, : batch.num_points[f]].tolist() == single.visible.tolist()
        assert bool(batch.start_visible[f]) == single.start_visible
        assert bool(batch.surface_at_origin[f]) == single.surface_at_origin
        if single.distance_m is None:
            assert np.isnan(batch.distance_m[f]) and np.isnan(batch.stop_uv[f]).all()
        else:
            assert batch.distance_m[f] == pytest.approx(single.distance_m)
            np.testing.assert_allclose(batch.stop_uv[f], single.stop_uv, atol=1e-9)


def test_batch_with_moving_camera(scene):
    from aimbot.synthetic import wrist_camera

    poses = [gripper_pose(position=(0.06, -0.12 + 0.02 * i, 0.22)) for i in range(4)]
    cameras = [wrist_camera(p, W, H) for p in poses]
    depths = np.stack([scene.render(c)[1] for c in cameras])
    moving = Camera(K=cameras[0].K, cam_from_world=np.stack([c.cam_from_world for c in cameras]), width=W, height=H)
    batch_ee = EndEffector(
        np.stack([p.position for p in poses]), np.stack([p.quat for p in poses]), np.ones(4, bool), "xyzw"
    )
    batch = trace_batch(depths, moving, batch_ee)
    for f in range(4):
        assert batch.distance_m[f] == pytest.approx(trace(depths[f], cameras[f], poses[f]).distance_m)


@pytest.mark.parametrize(
    "depth, message",
    [
        (np.ones((H, W, 2), np.float32), "depth: has shape"),
        (np.ones((H + 1, W), np.float32), "depth: is 160x121"),
        (np.ones((H, W), np.complex64), "dtype complex64"),
        (np.ones((H, W), bool), "dtype bool"),
    ],
)
def test_bad_depth_is_rejected(depth, message):
    with pytest.raises(InputError, match=message):
        trace(depth, top_down_camera(), pointing_down([0, 0, 0.3]))


def test_unknown_view_kind_is_rejected():
    """A misspelt kind would otherwise march with the fixed view's occlusion slack, silently."""
    depth = np.ones((H, W), np.float32)
    with pytest.raises(InputError, match="kind: is 'wirst'"):
        trace(depth, top_down_camera(), pointing_down([0, 0, 0.3]), kind="wirst")  # type: ignore[arg-type]
    with pytest.raises(InputError, match="kind: is 'wirst'"):
        ee = EndEffector([[0, 0, 0.3]], [[1.0, 0, 0, 0]], [True], "xyzw")
        trace_batch(depth[None], top_down_camera(), ee, kind="wirst")  # type: ignore[arg-type]


def test_bad_config_is_rejected():
    with pytest.raises(InputError, match="step_m"):
        TraceConfig(step_m=0)
    with pytest.raises(InputError, match="holes"):
        TraceConfig(holes="ignore")  # type: ignore[arg-type]
    with pytest.raises(InputError, match="pointing_axis"):
        TraceConfig(pointing_axis=(0.0, 0.0, 0.0))


def test_occlusion_slack_of_the_end_effector_depends_on_the_view_kind():
    camera = top_down_camera(1.0)
    depth = np.full((H, W), 1.0, np.float32)
    ee = pointing_down([0.0, 0.0, 0.3])  # 0.7 m from the camera
    depth[:, :] = 0.7 - 0.055  # something 5.5 cm in front of the origin, e.g. the palm
    assert not trace(depth, camera, ee).start_visible  # fixed views: 5 cm slack
    assert trace(depth, camera, ee, kind="wrist").start_visible  # wrist views: 6 cm slack
    assert not trace(depth, camera, ee, kind="wrist", wrist_ee_occlusion_slack_m=0.02).start_visible


@pytest.mark.parametrize("kind", ["fixed", "wrist"])
@pytest.mark.parametrize("slack_m", [0.01, 0.03, 0.05, 0.06])
def test_origin_counts_as_visible_exactly_up_to_the_slack_behind_the_surface(kind, slack_m):
    """The slack is the whole distance behind the observed surface, not the slack less depth_epsilon_m."""
    camera = top_down_camera(1.0)
    ee = pointing_down([0.0, 0.0, 0.3])  # 0.7 m from the camera
    overrides = {"ee_occlusion_slack_m" if kind == "fixed" else "wrist_ee_occlusion_slack_m": slack_m}
    for behind_m, expect in ((slack_m - 5e-4, True), (slack_m + 5e-4, False)):
        depth = np.full((H, W), 0.7 - behind_m)  # float64: the 0.5 mm margin is not lost to rounding
        assert trace(depth, camera, ee, kind=kind, **overrides).start_visible is expect, behind_m


@pytest.mark.parametrize("kind", ["fixed", "wrist"])
def test_surface_within_a_step_of_the_origin_is_at_distance_zero(kind):
    """Contact: the table 9 mm below the gripper hides the first ray point (5 mm + epsilon 5 mm). The stop
    point is the origin itself, at distance 0, flagged as a surface at the origin."""
    camera = top_down_camera(1.0)
    depth = np.full((H, W), 1.0, np.float32)
    result = trace(depth, camera, pointing_down([0.02, 0.01, 0.009]), kind=kind)
    assert result.start_visible and result.last_visible == -1
    assert result.distance_m == 0.0
    assert result.surface_at_origin
    np.testing.assert_allclose(result.stop_uv, result.start_uv)
    # One step further away the first point is visible: a positive distance, no flag.
    apart = trace(depth, camera, pointing_down([0.02, 0.01, 0.012]), kind=kind)
    assert apart.distance_m == pytest.approx(0.005) and not apart.surface_at_origin


def held_object_depth(camera: Camera, ee: EndEffector, in_front_m: float, half_px: int = 12) -> np.ndarray:
    """The table 1 m under the camera with a held object around the end-effector's pixel whose visible
    face lies ``in_front_m`` in front of the origin (the Lift cube's: 2.5-3 cm in robosuite's agentview)."""
    depth = np.full((H, W), 1.0, np.float32)
    u, v = np.round(camera.project(ee.position[None])[0][0]).astype(int)
    origin_z = camera.project(ee.position[None])[1][0]
    depth[v - half_px : v + half_px + 1, u - half_px : u + half_px + 1] = origin_z - in_front_m
    return depth


@pytest.mark.parametrize("in_front_m", [0.025, 0.029, 0.04])
def test_end_effector_inside_a_held_object(in_front_m):
    camera = top_down_camera(1.0)
    ee = pointing_down([0.02, 0.01, 0.3])  # pointing along the optical axis: the ray stays inside the object
    result = trace(held_object_depth(camera, ee, in_front_m), camera, ee, kind="fixed")
    assert result.start_visible  # the object's face is within the fixed views' slack
    assert result.distance_m == 0.0 and result.surface_at_origin
    wrist = trace(held_object_depth(camera, ee, in_front_m), camera, ee, kind="wrist")
    assert wrist.start_visible and wrist.distance_m == 0.0 and wrist.surface_at_origin


def test_ray_leaving_the_image_at_the_origin_is_not_a_surface():
    """An origin on the image border pointing out of it: the stop point is the origin (distance 0) but no
    surface was seen there."""
    camera = top_down_camera(1.0)
    depth = np.full((H, W), 1.0, np.float32)
    edge_x = (W - 1 - 79.5 + 0.3) / 200.0 * 0.7  # the origin's pixel is 0.3 px inside the right border
    ee = EndEffector.from_euler([edge_x, 0.0, 0.3], [0.0, 90.0, 0.0], True, degrees=True)  # along +x
    result = trace(depth, camera, ee)
    assert result.start_visible and result.last_visible == -1
    assert result.distance_m == 0.0 and not result.surface_at_origin


def test_hidden_origin_with_no_visible_point_has_no_distance():
    camera = top_down_camera(1.0)
    depth = np.full((H, W), 0.5, np.float32)  # a wall 20 cm in front of the origin hides everything
    result = trace(depth, camera, pointing_down([0.0, 0.0, 0.3]))
    assert not result.start_visible and result.last_visible == -1
    assert result.distance_m is None and result.stop_uv is None and not result.surface_at_origin


def test_batch_reports_contact_like_single_frames():
    camera = top_down_camera(1.0)
    depth = np.full((H, W), 1.0, np.float32)
    depths = np.stack([depth, depth, np.full((H, W), 0.5, np.float32)])  # the last origin hidden by a wall
    positions = np.array([[0.02, 0.01, 0.009], [0.02, 0.01, 0.3], [0.0, 0.0, 0.3]])  # contact, free, hidden
    ee = EndEffector(positions, np.tile([1.0, 0.0, 0.0, 0.0], (3, 1)), np.ones(3, bool), "xyzw")
    batch = trace_batch(depths, camera, ee)
    assert batch.distance_m[0] == 0.0 and batch.surface_at_origin.tolist() == [True, False, False]
    np.testing.assert_allclose(batch.stop_uv[0], batch.start_uv[0])
    assert batch.distance_m[1] > 0 and np.isnan(batch.distance_m[2]) and np.isnan(batch.stop_uv[2]).all()
