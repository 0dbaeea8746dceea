"""aimbot.sim against the simulator itself: robosuite's projection, MuJoCo ray casts, the gripper model.

Arm poses are set directly (joint qpos + ``mj_forward``), not stepped through the controller, so each
pose costs one render of two 80x64 cameras with depth (~0.1 s with OSMesa).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

pytest.importorskip("robosuite", reason="robosuite (aimbot[sim]) is not installed")
pytest.importorskip("mujoco", reason="mujoco (aimbot[sim]) is not installed")

from simkit import (  # noqa: E402
    HEIGHT,
    WIDTH,
    cast_ray,
    gripper_bodies,
    make_env,
    set_multisampling,
    set_random_arm_pose,
)

import aimbot  # noqa: E402
import aimbot.sim as sim  # noqa: E402
from aimbot.sim import compat  # noqa: E402

# Holds on robosuite 1.4 (LIBERO's, in .venv-libero) and 1.5: runs in both environments.
pytestmark = pytest.mark.sim_both


TASKS = ("Lift", "Stack")
FAST_POSES = 12
SLOW_POSES = 150


@pytest.fixture(scope="module", params=TASKS)
def env(request: pytest.FixtureRequest):
    environment = make_env(request.param)
    environment.reset()
    yield environment
    environment.close()


def robosuite_pixels(env, camera: str, point: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """robosuite's own projection of ``point``: continuous ``(u, v)`` before its rounding, and its pixel
    index ``(row, col)`` from ``project_points_from_world_to_camera`` (rounded, clipped)."""
    from robosuite.utils import camera_utils

    world_to_pixels = camera_utils.get_camera_transform_matrix(env.sim, camera, HEIGHT, WIDTH)
    homogeneous = world_to_pixels @ np.append(point, 1.0)
    continuous = homogeneous[:2] / homogeneous[2]
    index = camera_utils.project_points_from_world_to_camera(point[None], world_to_pixels, HEIGHT, WIDTH)[0]
    return continuous, index


def check_ee_pixels(env, rng: np.random.Generator, poses: int) -> int:
    """EE pixel of aimbot's camera vs robosuite's camera_utils for ``poses`` random arm poses; returns the
    number of (pose, camera) pairs compared against robosuite's rounded pixel.

    Half-pixel mapping: robosuite's intrinsics put the principal point at ``(W / 2, H / 2)``, i.e. its
    continuous coordinates have pixel *edges* at integers, and it rounds them to get an index. aimbot puts
    pixel *centres* at integers (``cx = (W - 1) / 2``), so ``u_aimbot = u_robosuite - 0.5`` exactly.
    robosuite's index ``col = round(u_robosuite)`` covers ``u_robosuite`` in ``[col - 0.5, col + 0.5)``,
    i.e. ``u_aimbot`` in ``[col - 1, col)``: within 0.5 px of ``col - 0.5`` (likewise rows). (Under its own
    edge convention the pixel containing the point would be ``floor(u_robosuite)``; robosuite's rounding
    is half a pixel off, which is why the comparison is against ``col - 0.5`` and not ``col``.)
    """
    compared = 0
    for _ in range(poses):
        obs = set_random_arm_pose(env, rng)
        grip_site = env.sim.data.site_xpos[compat.eef_site_id(env.robots[0])]
        np.testing.assert_allclose(obs["robot0_eef_pos"], grip_site)
        for camera in ("agentview", "robot0_eye_in_hand"):
            cam = sim.camera_from_sim(env.sim, camera, WIDTH, HEIGHT)
            uv, z = cam.project(np.asarray(obs["robot0_eef_pos"])[None])
            continuous, (row, col) = robosuite_pixels(env, camera, np.asarray(obs["robot0_eef_pos"]))
            assert z[0] > 0
            np.testing.assert_allclose(uv[0], continuous - 0.5, atol=1e-6)
            inside = -0.5 <= continuous[0] < WIDTH - 0.5 and -0.5 <= continuous[1] < HEIGHT - 0.5
            if inside:
                assert abs(uv[0, 0] - (col - 0.5)) <= 0.5 + 1e-9, (camera, uv, col)
                assert abs(uv[0, 1] - (row - 0.5)) <= 0.5 + 1e-9, (camera, uv, row)
                compared += 1
    return compared


def test_ee_pixel_matches_robosuite_projection(env) -> None:
    compared = check_ee_pixels(env, np.random.default_rng(0), FAST_POSES)
    assert compared >= FAST_POSES  # the EE is inside at least one camera's image in each pose


@pytest.mark.slow
def test_ee_pixel_matches_robosuite_projection_sweep(env) -> None:
    compared = check_ee_pixels(env, np.random.default_rng(1), SLOW_POSES)
    assert compared >= SLOW_POSES


def wrist_ray_errors(env, rng: np.random.Generator, poses: int, config: aimbot.TraceConfig) -> tuple[np.ndarray, int]:
    """Trace ``distance_m`` minus the MuJoCo ray distance, for poses whose ray hit is measurable.

    The reference is ``mujoco.mj_ray`` from the EE (grip site) along its +z axis, against the geom groups
    the camera renders (robosuite draws groups 1-2, its invisible collision geoms are group 0), skipping
    the gripper's own bodies (``gripper0_*``): the ray starts between the finger pads, and a closed or
    grazing finger would otherwise be "hit" at distance ~0 although the cue is about what lies ahead.
    Not excluded: the arm, its mount, the table, objects -- the wrist camera sees those too.

    A hit is measurable when it lies within the trace's range (``max_distance_m``), inside the wrist
    image, and the wrist camera sees it: the rendered depth at its pixel equals its z within 1 cm. The
    camera sits ~10 cm off the ray, so by parallax part of the ray can be hidden from it (e.g. behind the
    table edge, or the robot's pedestal); no depth-image method can measure those, so they are counted
    (returned) but not scored.

    Returns:
        errors ``(M,)`` in metres (inf where the trace found no surface) and the number of ray hits in
        range (measurable or not).
    """
    exclude = gripper_bodies(env)
    errors = []
    hits = 0
    for _ in range(poses):
        obs = set_random_arm_pose(env, rng)
        ee = sim.ee_from_obs(obs)
        view = sim.views_from_obs(env, obs)["robot0_eye_in_hand"]
        direction = ee.rotation @ np.array(config.pointing_axis)
        hit = cast_ray(env, ee.position, direction, exclude)
        if not hit.distance_m <= config.max_distance_m:
            continue
        hits += 1
        uv, z = view.camera.project((ee.position + hit.distance_m * direction)[None])
        u, v = uv[0]
        if not (z[0] > 0 and -0.5 <= u < WIDTH - 0.5 and -0.5 <= v < HEIGHT - 0.5):
            continue
        if abs(view.depth[int(np.floor(v + 0.5)), int(np.floor(u + 0.5))] - z[0]) > 0.01:
            continue
        traced = aimbot.trace(view.depth, view.camera, ee, kind="wrist", config=config)
        errors.append(np.inf if traced.distance_m is None else traced.distance_m - hit.distance_m)
    return np.array(errors), hits


# A march finer than the 1 cm tolerance: the stop point is the last point clearly (depth_epsilon_m) in
# front of the surface, so it sits depth_epsilon_m / cos(angle) + U(0, step_m) before the surface.
FINE = replace(aimbot.TraceConfig(), step_m=0.002, depth_epsilon_m=0.002)


def check_wrist_distance(env, seed: int, poses: int) -> None:
    fine, hits = wrist_ray_errors(env, np.random.default_rng(seed), poses, FINE)
    assert hits >= poses // 2, f"only {hits} of {poses} rays hit anything within range"
    assert len(fine) >= 0.6 * hits, f"only {len(fine)} of {hits} hits are visible to the wrist camera"
    assert np.mean(np.abs(fine) <= 0.01) >= 0.9, np.sort(fine)
    # The core's default march (5 mm steps, 5 mm epsilon, as used by aimbot.sim on wrist views): the stop
    # point lies before the surface by epsilon plus up to one step, so: within [-15 mm, +5 mm].
    default_config = aimbot.Style().trace
    default, _ = wrist_ray_errors(env, np.random.default_rng(seed), poses, default_config)
    assert np.mean((default >= -0.015) & (default <= 0.005)) >= 0.9, np.sort(default)


def test_wrist_trace_distance_matches_mj_ray(env) -> None:
    check_wrist_distance(env, seed=2, poses=25)


@pytest.mark.slow
def test_wrist_trace_distance_matches_mj_ray_sweep(env) -> None:
    check_wrist_distance(env, seed=3, poses=SLOW_POSES)


def test_gripper_points_along_plus_z_of_both_eef_quats(env) -> None:
    """In robosuite 1.5 ``robot0_eef_quat`` is the hand body's and ``robot0_eef_quat_site`` the grip site's
    orientation (1.4 has only the first). Both +z axes coincide and point from the hand out between the two
    fingertips."""
    import mujoco

    rng = np.random.default_rng(4)
    model, data = env.sim.model._model, env.sim.data._data
    hand_name = compat.single_arm(env.robots[0].robot_model.eef_name)
    hand = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, hand_name)
    bodies = [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, i) for i in range(model.nbody)]
    # robosuite 1.5: gripper0_right_finger_joint1_tip; 1.4: gripper0_finger_joint1_tip
    tips = [next(i for i, n in enumerate(bodies) if n and n.endswith(f"finger_joint{k}_tip")) for k in (1, 2)]
    for _ in range(5):
        obs = set_random_arm_pose(env, rng)
        body_z = sim.ee_from_obs(obs, quat_key="eef_quat").rotation[:, 2]
        if "robot0_eef_quat_site" in obs:
            site_z = sim.ee_from_obs(obs, quat_key="eef_quat_site").rotation[:, 2]
            assert body_z @ site_z > 1 - 1e-6
        hand_pos = data.xpos[hand]
        to_site = np.asarray(obs["robot0_eef_pos"]) - hand_pos
        assert to_site @ body_z / np.linalg.norm(to_site) > 0.9999  # grip site straight ahead of the hand
        tip_a, tip_b = data.xpos[tips[0]], data.xpos[tips[1]]
        to_mid = (tip_a + tip_b) / 2 - hand_pos
        assert to_mid @ body_z / np.linalg.norm(to_mid) > 0.999  # between the fingertips
        off_axis = [np.linalg.norm(np.cross(t - hand_pos, body_z)) for t in (tip_a, tip_b)]
        assert off_axis[0] == pytest.approx(off_axis[1], abs=1e-3)  # symmetric about the axis
        assert off_axis[0] > 0.02  # the fingers are open, beside the axis, not on it


def test_metric_depth_matches_mj_ray_through_pixel_centres(env) -> None:
    """Rendered depth (converted) equals the z of ``mj_ray`` hits through pixel centres of the fixed camera.

    Rendered without multisampling, which otherwise takes a pixel's depth off its centre (see
    ``simkit.set_multisampling``); the camera model and the z-buffer conversion are what is tested.
    """
    previous = set_multisampling(env, 0)
    try:
        obs = set_random_arm_pose(env, np.random.default_rng(5))
    finally:
        set_multisampling(env, previous)
    errors = []
    for camera in ("agentview", "robot0_eye_in_hand"):
        view = sim.views_from_obs(env, obs)[camera]
        world_from_cam, K = view.camera.world_from_cam, view.camera.K
        for v in range(1, HEIGHT, 3):
            for u in range(2, WIDTH, 4):
                direction = world_from_cam[:3, :3] @ np.array([(u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1], 1])
                length = np.linalg.norm(direction)
                hit = cast_ray(env, world_from_cam[:3, 3], direction / length)
                if np.isfinite(hit.distance_m):
                    errors.append(view.depth[v, u] - hit.distance_m / length)
    errors = np.abs(np.array(errors))
    assert len(errors) > 500
    # Pixels on object silhouettes differ (the centre ray vs the rasterised edge): allow 5 %.
    assert np.mean(errors < 0.002) >= 0.95, np.sort(errors)[-20:]


def test_images_stay_valid_after_hard_resets_and_garbage_collection() -> None:
    """robosuite's hard reset orphans the old render context; freeing it (gc) would delete the new context's
    framebuffer unless ``fix_robosuite_render_contexts`` (applied by simkit.make_env) binds contexts first.
    Without the fix the depth read back here is garbage (values around 1e26)."""
    import gc

    environment = make_env("Lift")
    try:
        for _ in range(2):
            environment.reset()  # hard_reset=True: a new MjSim and render context each time
        gc.collect()
        obs = set_random_arm_pose(environment, np.random.default_rng(6))
        view = sim.views_from_obs(environment, obs)["agentview"]
        assert np.all((view.depth > 0.01) & (view.depth < 20.0))
        world_from_cam, K = view.camera.world_from_cam, view.camera.K
        u, v = WIDTH // 2, HEIGHT // 2
        direction = world_from_cam[:3, :3] @ np.array([(u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1], 1.0])
        hit = cast_ray(environment, world_from_cam[:3, 3], direction / np.linalg.norm(direction))
        assert view.depth[v, u] == pytest.approx(hit.distance_m / np.linalg.norm(direction), abs=0.02)
    finally:
        environment.close()
