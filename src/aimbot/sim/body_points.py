"""The robot's visible surface from kinematics: world points on the link meshes at the current joint angles."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from aimbot.errors import fail
from aimbot.geometry import FloatArray
from aimbot.sim.camera import model_and_data

ROBOT_BODY_PREFIXES = ("robot0_", "gripper0_")


def body_surface_points(
    sim: Any,
    body_prefixes: Sequence[str] = ROBOT_BODY_PREFIXES,
    groups: Sequence[int] = (1,),
    max_points: int | None = 6000,
    seed: int = 0,
) -> FloatArray:
    """World points ``(N, 3)`` on the mesh surfaces of the bodies whose names start with ``body_prefixes``.

    The vertices of every mesh geom in ``groups`` (robosuite: group 1 holds the visual meshes the cameras
    render; group 0 the collision proxies they do not) of those bodies, posed by the current
    ``data.geom_xpos`` / ``geom_xmat`` (valid after ``mj_forward`` / a step). Used as the robot's known
    surface by :func:`aimbot.calibration_refine.refine_extrinsics`.

    Convention:
        World frame, metres. MuJoCo stores mesh vertices in the geom's frame.

    Args:
        sim: robosuite ``MjSim`` or ``(MjModel, MjData)``.
        max_points: keep at most this many (a random subset fixed by ``seed``: the same vertices every call,
            so points correspond across frames); None keeps all.
    """
    import mujoco

    model, data = model_and_data(sim)
    chunks = []
    for geom in range(model.ngeom):
        if model.geom_type[geom] != mujoco.mjtGeom.mjGEOM_MESH or int(model.geom_group[geom]) not in groups:
            continue
        body = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, int(model.geom_bodyid[geom])) or ""
        if not body.startswith(tuple(body_prefixes)) or model.geom_rgba[geom, 3] == 0:
            continue
        mesh = int(model.geom_dataid[geom])
        start, count = int(model.mesh_vertadr[mesh]), int(model.mesh_vertnum[mesh])
        vertices = np.asarray(model.mesh_vert[start : start + count], dtype=np.float64)
        rotation = np.asarray(data.geom_xmat[geom], dtype=np.float64).reshape(3, 3)
        chunks.append(vertices @ rotation.T + np.asarray(data.geom_xpos[geom]))
    if not chunks:
        raise fail("body_prefixes", f"{list(body_prefixes)} match no mesh geom", "pass the robot's body name prefixes")
    points = np.concatenate(chunks)
    if max_points is not None and len(points) > max_points:
        points = points[np.random.default_rng(seed).choice(len(points), max_points, replace=False)]
    return points
