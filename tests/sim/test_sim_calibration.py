"""Calibration error and the depth-free fallback on real robosuite Lift frames.

The extrinsic refinement must recover most of an injected 2 cm + 2 degree error of the agentview camera
from the robot's own visual meshes; the table plane's depth must match the rendered depth of the table,
and the cue traced against it must match the cue on true depth where the ray ends on the table.
"""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("robosuite", reason="robosuite (aimbot[sim]) is not installed")
pytest.importorskip("mujoco", reason="mujoco (aimbot[sim]) is not installed")

from simkit import make_env, set_random_arm_pose  # noqa: E402

import aimbot  # noqa: E402
import aimbot.sim as sim  # noqa: E402
from aimbot.calibration_refine import (  # noqa: E402
    extrinsic_difference,
    miscalibrated,
    random_extrinsic_error,
    refine_extrinsics,
)
from aimbot.depth_free import Plane, plane_depth  # noqa: E402
from aimbot.sim.body_points import body_surface_points  # noqa: E402

SIZE = 128
LIFT_TABLE = Plane.horizontal(0.8)  # robosuite Lift: table_offset z = 0.8 m is the table top


@pytest.fixture(scope="module")
def lift():
    env = make_env("Lift", SIZE, SIZE, cameras=("agentview",))
    env.reset()
    yield env
    env.close()


def agentview(env, obs):
    orientation = sim.obs.resolve_orientation(None)
    depth = sim.metric_depth(orientation.to_top_down(obs["agentview_depth"]), sim=sim.sim_of(env))
    return depth, sim.camera_from_sim(sim.sim_of(env), "agentview", SIZE, SIZE)


def test_refinement_recovers_an_injected_extrinsic_error(lift):
    assert np.allclose(lift.table_offset, (0, 0, 0.8))
    obs = lift.reset()
    depths, bodies, grips = [], [], []
    # The gripper driven (OSC) to four places low over the table, spread across agentview's image.
    for target in ((-0.1, -0.2, 0.95), (0.1, 0.2, 0.9), (0.1, -0.2, 1.05), (0.0, 0.0, 0.88)):
        for _ in range(20):
            action = np.zeros(7)
            action[:3] = np.clip(8.0 * (np.asarray(target) - obs["robot0_eef_pos"]), -1, 1)
            obs, *_ = lift.step(action)
        depth, camera = agentview(lift, obs)
        ee = sim.ee_from_obs(obs)
        assert aimbot.trace(depth, camera, ee).start_visible  # the gripper is in view
        depths.append(depth)
        bodies.append(body_surface_points(sim.sim_of(lift)))
        grips.append(ee.position)
    wrong = miscalibrated(camera, random_extrinsic_error(0.02, 2.0, np.random.default_rng(1)))
    before = max(np.linalg.norm(wrong.project(p)[0] - camera.project(p)[0]) for p in grips)
    result = refine_extrinsics(wrong, depths, bodies)
    distance, angle = extrinsic_difference(result.camera, camera)
    after = max(np.linalg.norm(result.camera.project(p)[0] - camera.project(p)[0]) for p in grips)
    # Most of the error is recovered, and the gripper lands within a pixel of where the true camera puts it.
    assert distance < 0.25 * 0.02 and angle < 0.25 * 2.0, (distance, angle)
    assert before > 3.0 and after < 1.0, (before, after)


def place_cube(env, xy) -> dict:
    """Put Lift's cube on the table at ``xy`` (world metres), upright; fresh observations (cameras re-rendered)."""
    import mujoco

    model, data = sim.model_and_data(sim.sim_of(env))
    joint = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, env.cube.joints[0])
    address = model.jnt_qposadr[joint]
    half_height = float(np.max(env.cube.size))
    data.qpos[address : address + 7] = [xy[0], xy[1], 0.8 + half_height, 1, 0, 0, 0]
    data.qvel[model.jnt_dofadr[joint] : model.jnt_dofadr[joint] + 6] = 0
    mujoco.mj_forward(model, data)
    return dict(env._get_observations(force_update=True))


def test_table_plane_depth_and_cue_match_true_depth_on_the_table(lift):
    lift.reset()
    rng = np.random.default_rng(5)
    obs = set_random_arm_pose(lift, rng)
    depth, camera = agentview(lift, obs)
    plane = plane_depth(camera, LIFT_TABLE)
    on_table = np.abs(depth - plane) < 0.01
    assert on_table.mean() > 0.3  # the table fills much of agentview
    # Rendered depth puts the table top 1-2 mm nearer than z = 0.8 (depth-buffer resolution at near = 1 cm).
    assert np.median(np.abs(depth - plane)[on_table]) < 0.003

    table_stops = through_cube = 0
    for _ in range(30):
        obs = set_random_arm_pose(lift, rng)
        obs = place_cube(lift, (0.4, 0.4))  # out of the way
        depth, camera = agentview(lift, obs)
        plane = plane_depth(camera, LIFT_TABLE)
        ee = sim.ee_from_obs(obs)
        true_trace = aimbot.trace(depth, camera, ee)
        plane_trace = aimbot.trace(plane, camera, ee)
        blocked = true_trace.last_visible + 1  # the first hidden ray point: what the true ray ran into
        if true_trace.last_visible < 0 or blocked >= len(true_trace.visible):
            continue
        column, row = np.rint(true_trace.points_uv[blocked]).astype(int)
        hit = true_trace.points_world[blocked]
        on_table = abs(hit[2] - 0.8) < 0.015  # not beyond the table's edge
        if not (
            0 <= column < SIZE and 0 <= row < SIZE and on_table and abs(depth[row, column] - plane[row, column]) < 0.01
        ):
            continue  # the ray left the image, passed the table's edge or ran into the robot
        table_stops += 1  # it ran into the table: the plane gives the same cue
        assert np.linalg.norm(true_trace.stop_uv - plane_trace.stop_uv) < 2.0
        # The cube put where that ray meets the table: true depth ends the line on the cube, the plane runs through.
        obs = place_cube(lift, hit[:2])
        depth, _ = agentview(lift, obs)
        on_cube = aimbot.trace(depth, camera, ee)
        if on_cube.distance_m is not None and aimbot.trace(plane, camera, ee).distance_m is not None:
            through_cube += 1
            assert on_cube.distance_m < plane_trace.distance_m - 0.02
    assert table_stops >= 3 and through_cube >= 3, (table_stops, through_cube)
