"""robosuite 1.4 (LIBERO, openpi's and OpenVLA's LIBERO code; mujoco 2.3.7) and 1.5 (mujoco 3.3): one API.

The two versions differ where aimbot touches them: the controller configuration (1.4 ``load_controller_config``,
1.5 composite controllers), ``robosuite.make(seed=...)`` (1.5 only), per-arm dictionaries on the robot
(1.5 ``robot.eef_site_id["right"]``, 1.4 ``robot.eef_site_id``) and LIBERO's ``OffScreenRenderEnv``, which
wraps a robosuite env instead of being one. Everything version-specific lives here.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from aimbot.errors import fail


def robosuite_version() -> tuple[int, int]:
    """``(major, minor)`` of the installed robosuite, e.g. ``(1, 4)``."""
    import robosuite

    major, minor = (int(part) for part in str(robosuite.__version__).split(".")[:2])
    return major, minor


def osc_pose_controller_config() -> dict[str, Any]:
    """robosuite's default operational-space controller for one arm (7-D delta pose + gripper actions).

    robosuite 1.5: the ``BASIC`` composite controller (``OSC_POSE`` for the arm); 1.4: ``OSC_POSE`` (what
    LIBERO and robomimic use). Without it robosuite 1.4 gives the Panda its joint-velocity default (8-D
    actions).
    """
    if robosuite_version() >= (1, 5):
        from robosuite.controllers import load_composite_controller_config

        return dict(load_composite_controller_config(controller="BASIC"))
    from robosuite.controllers import load_controller_config

    return dict(load_controller_config(default_controller="OSC_POSE"))


def make_kwargs(seed: int | None) -> dict[str, Any]:
    """``robosuite.make`` arguments the running version accepts: OSC_POSE control and, on 1.5, ``seed``
    (1.4 draws its placements from numpy's global generator only)."""
    kwargs: dict[str, Any] = {"controller_configs": osc_pose_controller_config()}
    if seed is not None and robosuite_version() >= (1, 5):
        kwargs["seed"] = seed
    return kwargs


def single_arm(value: Any) -> Any:
    """The value of a per-arm robot attribute for a single-arm robot: robosuite 1.5 keys them by arm name
    (``"right"``), 1.4 stores the value itself."""
    return value["right"] if isinstance(value, dict) else value


def eef_site_id(robot: Any) -> int:
    """MuJoCo site id of the robot's grip site (``robot0_eef_pos`` is its position)."""
    return int(single_arm(robot.eef_site_id))


def gripper_joint_pos_indexes(robot: Any) -> list[int]:
    """``qpos`` indexes of the gripper's finger joints."""
    return list(single_arm(robot._ref_gripper_joint_pos_indexes))


def inner_env(env: Any, holds: Callable[[Any], bool]) -> Any | None:
    """The first of ``env``, ``env.env``, ``env.env.env``, ... (16 at most) for which ``holds`` is true: through
    gymnasium wrappers, robosuite's ``GymWrapper`` and LIBERO's ``OffScreenRenderEnv`` to the env that has what the
    caller needs; None when none has."""
    current = env
    for _ in range(16):
        if holds(current):
            return current
        inner = getattr(current, "env", None)
        if inner is None or inner is current:
            return None
        current = inner
    return None


def robosuite_env(env: Any) -> Any:
    """The robosuite env itself: ``env``, or the one inside LIBERO's ``OffScreenRenderEnv`` (``env.env``).

    LIBERO's wrapper forwards ``sim``, ``robots`` and ``reset_from_xml_string`` but not the observables,
    so the robosuite env is the first one with ``_observables``.
    """
    found = inner_env(env, lambda e: hasattr(e, "_observables") and hasattr(e, "sim"))
    if found is None:
        raise fail("env", f"is a {type(env).__name__} without a robosuite env inside", "pass a robosuite or LIBERO env")
    return found


def is_libero_env(env: Any) -> bool:
    """Whether ``env`` is LIBERO's env wrapper (``OffScreenRenderEnv`` / ``ControlEnv``)."""
    return hasattr(env, "set_init_state") and hasattr(env, "check_success") and hasattr(env, "env")


def current_observations(env: Any) -> dict[str, Any]:
    """The observation dict of the simulator's current state (after ``sim.forward()``), observables refreshed.

    LIBERO env: its public ``regenerate_obs_from_state`` path cannot be used without changing the state, so
    the robosuite env inside it is asked; robosuite 1.4 and 1.5 both name that ``_get_observations``.
    """
    return dict(robosuite_env(env)._get_observations(force_update=True))


def check_success(env: Any) -> bool:
    """The task's success check: LIBERO's ``check_success()`` or robosuite's ``_check_success()``."""
    if is_libero_env(env):
        return bool(env.check_success())
    return bool(robosuite_env(env)._check_success())
