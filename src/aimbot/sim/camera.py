"""Cameras and depth from a live MuJoCo simulation (robosuite's ``MjSim`` or a raw ``(MjModel, MjData)``)."""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import Any

import numpy as np

from aimbot.camera import Camera, intrinsics_from_fov
from aimbot.deprecation import warn_deprecated
from aimbot.errors import InputError, fail
from aimbot.geometry import rigid_transform

# MuJoCo/OpenGL camera axes (x right, y up, z backward) -> OpenCV axes (x right, y down, z forward).
OPENCV_FROM_OPENGL = np.diag([1.0, -1.0, -1.0])


def model_and_data(sim: Any) -> tuple[Any, Any]:
    """The raw ``(mujoco.MjModel, mujoco.MjData)`` behind ``sim``.

    ``sim`` is robosuite's ``MjSim`` (``env.sim``; its ``.model._model`` and ``.data._data`` are the raw
    structs), anything with raw ``.model`` / ``.data`` attributes, or a ``(MjModel, MjData)`` pair.
    """
    if isinstance(sim, tuple | list) and len(sim) == 2:
        model, data = sim
    elif hasattr(sim, "model") and hasattr(sim, "data"):
        model, data = sim.model, sim.data
    else:
        raise fail("sim", f"is a {type(sim).__name__}", "pass robosuite's env.sim or a (MjModel, MjData) pair")
    model = getattr(model, "_model", model)
    data = getattr(data, "_data", data)
    if not hasattr(model, "cam_fovy") or not hasattr(data, "cam_xmat"):
        raise fail("sim", "has no MuJoCo model/data", "pass robosuite's env.sim or a (MjModel, MjData) pair")
    return model, data


def camera_id(model: Any, camera_name: str) -> int:
    """Index of the camera called ``camera_name`` in ``model``; raises InputError listing the cameras."""
    import mujoco

    index = int(mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, camera_name))
    if index < 0:
        names = [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_CAMERA, i) for i in range(model.ncam)]
        raise InputError(f"camera_name: no camera {camera_name!r} in the model; pick one of {names}")
    return index


def camera_from_sim(sim: Any, camera_name: str, width: int, height: int) -> Camera:
    """The aimbot camera of MuJoCo camera ``camera_name`` rendering at ``width`` x ``height``, now.

    Reads the pose from ``data.cam_xpos`` / ``data.cam_xmat`` (valid after ``mj_forward`` / a step), so
    call it again every step for a moving (wrist) camera.

    Convention:
        ``K`` from the vertical field of view ``cam_fovy`` (square pixels) with pixel centres at integer
        coordinates: ``f = H / (2 tan(fovy / 2))``, ``cx = (W - 1) / 2``, ``cy = (H - 1) / 2``.
        robosuite's ``camera_utils`` puts the principal point at ``(W / 2, H / 2)`` instead, i.e. its pixel
        coordinates are aimbot's plus 0.5 (pixel edges at integers).
        ``cam_from_world`` uses OpenCV axes (x right, y down, z forward): MuJoCo's camera frame (x right,
        y up, z backward) times ``diag(1, -1, -1)``. The camera describes the **top-down** image (row 0 at
        the top); convert observation images with :mod:`aimbot.sim.orientation`. Metres.

    Args:
        sim: robosuite ``MjSim`` or ``(MjModel, MjData)``.
        camera_name: MuJoCo camera name, e.g. ``"agentview"``, ``"robot0_eye_in_hand"``.
        width, height: render size in pixels.
    """
    model, data = model_and_data(sim)
    index = camera_id(model, camera_name)
    K = intrinsics_from_fov(float(model.cam_fovy[index]), width, height)
    world_from_glcam = np.asarray(data.cam_xmat[index], dtype=np.float64).reshape(3, 3)
    world_from_cam = rigid_transform(world_from_glcam @ OPENCV_FROM_OPENGL, np.asarray(data.cam_xpos[index]))
    return Camera.from_world_from_cam(K, world_from_cam, width, height)


def near_far(sim: Any) -> tuple[float, float]:
    """MuJoCo's clip planes ``(near, far)`` in metres: ``vis.map.znear/zfar`` times ``stat.extent``."""
    model, _ = model_and_data(sim)
    extent = float(model.stat.extent)
    return float(model.vis.map.znear) * extent, float(model.vis.map.zfar) * extent


def _old_sim_first(function: Callable[..., np.ndarray]) -> Callable[..., np.ndarray]:
    """Accept the old form ``metric_depth(sim, depth_buffer)`` with a DeprecationWarning."""

    @functools.wraps(function)
    def wrapper(*args: Any, **kwargs: Any) -> np.ndarray:
        if len(args) == 2:
            warn_deprecated(
                "aimbot.sim.metric_depth(sim, depth_buffer)",
                "call metric_depth(depth_buffer, sim=sim): the depth first, as aimbot.metric_depth",
            )
            return function(args[1], sim=args[0], **kwargs)
        return function(*args, **kwargs)

    return wrapper


@_old_sim_first
def metric_depth(depth_buffer: np.ndarray, *, sim: Any) -> np.ndarray:
    """Metric z-depth ``(H, W)`` (or ``(F, H, W)``) float32 metres from MuJoCo's normalised depth buffer.

    The shape of :func:`aimbot.metric_depth`: the depth positionally, what converts it to metres by keyword
    (here the simulation whose near and far planes it was rendered with).

    ``depth_buffer`` is what ``sim.render(..., depth=True)`` or robosuite's ``<camera>_depth`` observation
    holds: ``(H, W)`` or ``(H, W, 1)`` values in ``[0, 1]`` (a leading frame axis is kept). Values
    slightly outside ``[0, 1]`` (EGL drivers produce them; robosuite's own ``get_real_depth_map`` asserts
    on them) are clipped; non-finite values become NaN (a hole). The array's orientation is kept as given.

    Convention:
        Standard OpenGL perspective depth: ``z = near / (1 - d (1 - near / far))`` with ``near``/``far``
        from :func:`near_far`; ``d = 1`` gives ``far``. z is along the optical axis, not along the ray.
    """
    buffer = np.asarray(depth_buffer)
    if buffer.ndim >= 3 and buffer.shape[-1] == 1:
        buffer = buffer[..., 0]
    if buffer.ndim < 2 or buffer.dtype.kind != "f":
        raise fail(
            "depth_buffer",
            f"has shape {np.shape(depth_buffer)} and dtype {buffer.dtype}",
            "pass MuJoCo's float depth buffer, (H, W) or (H, W, 1) in [0, 1] (render with depth=True)",
        )
    near, far = near_far(sim)
    d = np.clip(buffer.astype(np.float64), 0.0, 1.0)  # float64: 1 - d is tiny far away
    depth = (near / (1.0 - d * (1.0 - near / far))).astype(np.float32)
    depth[~np.isfinite(buffer)] = np.nan
    return depth
