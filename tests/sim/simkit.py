"""Shared helpers of the simulator tests: small robosuite envs, random arm poses, MuJoCo ray casts."""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "osmesa")

from dataclasses import dataclass
from typing import Any

import numpy as np

from aimbot.sim import compat

# Non-square and small so that a render of two cameras with depth takes ~0.1 s with OSMesa.
WIDTH, HEIGHT = 80, 64
CAMERAS = ("agentview", "robot0_eye_in_hand")
PANDA_OPEN_QPOS = (0.04, -0.04)


def make_env(task: str, width: int = WIDTH, height: int = HEIGHT, cameras: tuple[str, ...] = CAMERAS, **kw: Any) -> Any:
    """:func:`aimbot.sim.make_env` at the tests' small non-square size, seeded."""
    from aimbot.sim.envs import make_env as make_sim_env

    return make_sim_env(task, cameras, width, height, seed=0, **kw)


def set_random_arm_pose(env: Any, rng: np.random.Generator, spread_rad: float = 0.5) -> dict[str, Any]:
    """Set the Panda's 7 joints to its home pose plus uniform noise (clipped to the joint limits), open the
    gripper, run ``mj_forward`` and return fresh observations (cameras re-rendered)."""
    import mujoco

    robot = env.robots[0]
    model, data = env.sim.model._model, env.sim.data._data
    low, high = model.jnt_range[robot._ref_joint_indexes].T
    qpos = np.clip(robot.init_qpos + rng.uniform(-spread_rad, spread_rad, 7), low, high)
    data.qpos[robot._ref_joint_pos_indexes] = qpos
    data.qpos[compat.gripper_joint_pos_indexes(robot)] = PANDA_OPEN_QPOS
    mujoco.mj_forward(model, data)
    return dict(env._get_observations(force_update=True))


def rendered_geomgroup(env: Any) -> np.ndarray:
    """The geom groups the offscreen renderer draws (``vopt.geomgroup``): robosuite renders groups 1
    (visual meshes) and 2, not group 0 (collision geoms). A ray must see what the camera sees."""
    return np.array(env.sim._render_context_offscreen.vopt.geomgroup, dtype=np.uint8)


@dataclass(frozen=True)
class RayHit:
    """A MuJoCo ray hit: distance (metres, inf when nothing is hit) and the hit geom / body names."""

    distance_m: float
    geom: str | None
    body: str | None


def cast_ray(
    env: Any, origin: np.ndarray, direction: np.ndarray, exclude_bodies: frozenset[str] = frozenset()
) -> RayHit:
    """``mujoco.mj_ray`` from ``origin`` along unit ``direction`` against the rendered geom groups.

    Hits on bodies in ``exclude_bodies`` are skipped by re-casting from just past the hit (``mj_ray``
    itself can exclude only one body).
    """
    import mujoco

    model, data = env.sim.model._model, env.sim.data._data
    groups = rendered_geomgroup(env)
    geom_id = np.zeros(1, np.int32)
    travelled = 0.0
    start = np.asarray(origin, dtype=np.float64)
    direction = np.asarray(direction, dtype=np.float64)
    for _ in range(32):
        distance = mujoco.mj_ray(model, data, start, direction, groups, 1, -1, geom_id)
        if distance < 0 or geom_id[0] < 0:
            return RayHit(np.inf, None, None)
        body = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, int(model.geom_bodyid[geom_id[0]]))
        if body not in exclude_bodies:
            geom = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, int(geom_id[0]))
            return RayHit(travelled + distance, geom, body)
        step = distance + 1e-4
        travelled += step
        start = start + step * direction
    return RayHit(np.inf, None, None)


def gripper_bodies(env: Any) -> frozenset[str]:
    """Names of the gripper's bodies (hand and fingers: ``gripper0_*``)."""
    import mujoco

    model = env.sim.model._model
    names = [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, i) for i in range(model.nbody)]
    return frozenset(n for n in names if n and n.startswith("gripper0_"))


def set_multisampling(env: Any, samples: int) -> int:
    """Render with ``samples`` MSAA samples (``vis.quality.offsamples``; 0 disables it) by rebuilding the
    offscreen MuJoCo context; returns the previous count.

    With multisampling (MuJoCo's default: 4 samples) the depth of a pixel is that of one sample, not of the
    pixel centre: with OSMesa it matches rays through ``(u - 0.125, v + 0.375)`` (the standard 4x sample
    pattern), a few millimetres on surfaces seen at a slant at 80x64. Colour is the average of the samples.
    """
    context = env.sim._render_context_offscreen
    previous = int(env.sim.model._model.vis.quality.offsamples)
    env.sim.model._model.vis.quality.offsamples = samples
    context.con.free()
    del context.con
    context._set_mujoco_context_and_buffers()
    return previous
