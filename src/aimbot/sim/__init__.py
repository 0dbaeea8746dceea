"""AimBot on simulator observations: robosuite and LIBERO (MuJoCo).

Install with ``pip install aimbot[sim]``. Importing this package needs numpy only; MuJoCo, robosuite and
PyAV are imported by the functions that use them, gymnasium on first access of the wrapper and
evaluation names (their modules load lazily). Set ``MUJOCO_GL`` (or call
:func:`configure_headless_gl`) before the first ``import mujoco`` / ``robosuite`` on a headless machine.

Main entry points:
    make_env                            -- a robosuite scene rendering RGB + depth
    camera_from_sim, metric_depth       -- aimbot.Camera and metric depth from a live sim
    Orientation, to_top_down, from_top_down -- robosuite's bottom-up images and 180-degree rotations
    ee_from_obs, views_from_obs, augment_obs -- observation dicts in, cues drawn
    AimBotObservationWrapper, LiberoAimBotEnv -- closed-loop wrappers (gymnasium / LIBERO)
    evaluate, libero_tasks, robosuite_tasks -- LIBERO-style evaluation loop
"""

from __future__ import annotations

from typing import Any

from aimbot.sim.camera import OPENCV_FROM_OPENGL, camera_from_sim, metric_depth, model_and_data, near_far
from aimbot.sim.envs import make_env
from aimbot.sim.gl import GLUnavailableError, configure_headless_gl, fix_robosuite_render_contexts
from aimbot.sim.obs import (
    DEFAULT_OPEN_RULE,
    WidthOpenRule,
    augment_obs,
    default_views,
    ee_from_obs,
    gripper_width_from_qpos,
    sim_of,
    views_from_obs,
)
from aimbot.sim.orientation import Orientation, from_top_down, robosuite_orientation, to_top_down

# Names whose modules import gymnasium / robosuite at import time; loaded on first access.
_LAZY = {
    "AimBotObservationWrapper": "aimbot.sim.wrappers",
    "LiberoAimBotEnv": "aimbot.sim.wrappers",
    "AugmentConfig": "aimbot.sim.wrappers",
    "ObservationAugmenter": "aimbot.sim.wrappers",
    "EvalConfig": "aimbot.sim.libero",
    "EvalTask": "aimbot.sim.libero",
    "evaluate": "aimbot.sim.libero",
    "libero_tasks": "aimbot.sim.libero",
    "robosuite_tasks": "aimbot.sim.libero",
    "RobosuiteLiberoEnv": "aimbot.sim.libero",
    "openpi_policy": "aimbot.sim.libero",
    "openpi_libero_element": "aimbot.sim.libero",
    "LIBERO_DUMMY_ACTION": "aimbot.sim.libero",
}

__all__ = [
    "OPENCV_FROM_OPENGL",
    "DEFAULT_OPEN_RULE",
    "GLUnavailableError",
    "Orientation",
    "WidthOpenRule",
    "augment_obs",
    "camera_from_sim",
    "configure_headless_gl",
    "default_views",
    "ee_from_obs",
    "fix_robosuite_render_contexts",
    "from_top_down",
    "gripper_width_from_qpos",
    "make_env",
    "metric_depth",
    "model_and_data",
    "near_far",
    "robosuite_orientation",
    "sim_of",
    "to_top_down",
    "views_from_obs",
    *_LAZY,
]


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'aimbot.sim' has no attribute {name!r}")
