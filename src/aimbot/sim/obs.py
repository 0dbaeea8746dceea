"""robosuite / LIBERO observation dicts in, aimbot views, end-effectors and augmented dicts out."""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from aimbot.errors import InputError, fail
from aimbot.sim.camera import camera_from_sim, metric_depth
from aimbot.sim.compat import inner_env
from aimbot.sim.orientation import Orientation

WRIST_CAMERA_MARKERS = ("eye_in_hand", "wrist")


@dataclass(frozen=True)
class WidthOpenRule:
    """Gripper open rule from finger width: open when ``gripper_width_m > min_open_width_m``.

    robosuite's Panda gripper is fully open at 0.08 m and starts episodes at 0.042 m; a grasped Lift cube
    holds it at about 0.04 m. Width alone cannot tell "closed on a wide object" from "open", so closed-loop
    code that knows the commanded gripper action should prefer it (the wrappers' ``open_rule="action"``).
    """

    min_open_width_m: float = 0.06

    def __call__(self, width_m: np.ndarray) -> np.ndarray:
        """``(...)`` bools, True where the width (metres) says open."""
        return np.asarray(width_m) > self.min_open_width_m


DEFAULT_OPEN_RULE = WidthOpenRule()


def aimbot_libero_open_rule(obs: Mapping[str, Any], prefix: str = "robot0_") -> Any:
    """The official AimBot LIBERO pipeline's gripper state: open when both finger joints have
    ``|qpos| > 0.035`` m (``robot0_gripper_qpos``); ``(F,)`` bools for stacked frames."""
    qpos = np.abs(obs_key(obs, f"{prefix}gripper_qpos", "pass a robosuite/LIBERO observation").astype(np.float64))
    if qpos.shape[-1:] != (2,):
        raise fail(
            f"obs[{prefix + 'gripper_qpos'!r}]", f"has shape {qpos.shape}", "pass the two finger joints, (..., 2)"
        )
    return np.all(qpos > OFFICIAL_OPEN_QPOS_M, axis=-1)


# The official pipeline's finger-joint threshold, metres (robosuite's Panda fingers: 0.04 m each fully open).
OFFICIAL_OPEN_QPOS_M = 0.035

#: Names of the open rules the wrappers and ``aimbot libero-eval`` take as strings: ``"action"`` (the last
#: commanded gripper action), ``"finger_qpos"`` (:func:`aimbot_libero_open_rule`, the official LIBERO rule).
ACTION_OPEN_RULE = "action"
FINGER_QPOS_OPEN_RULE = "finger_qpos"
#: The open rule each style preset was published with, where it differs from ``"action"``.
STYLE_OPEN_RULES = {"official_libero": FINGER_QPOS_OPEN_RULE, "official_libero_regen": FINGER_QPOS_OPEN_RULE}


def open_rule_for_style(style: Any) -> str:
    """The open rule name to pair with ``style`` (a preset name, ``+``-combination, Style or CueStack):
    ``"finger_qpos"`` for ``official_libero`` and ``official_libero_regen`` (``official_libero+trajectory`` too),
    else ``"action"``."""
    name = style if isinstance(style, str) else getattr(style, "name", None)
    rules = [STYLE_OPEN_RULES[part] for part in (name or "").split("+") if part in STYLE_OPEN_RULES]
    return rules[0] if rules else ACTION_OPEN_RULE


# An open rule: a width threshold in metres, a WidthOpenRule, or a callable taking the observation dict and
# returning a bool (or (F,) bools for batched observations).
OpenRule = float | WidthOpenRule | Callable[[Mapping[str, Any]], Any]


def open_from_gripper_action(action: float | None) -> bool:
    """The ``"action"`` open rule: open while the last commanded gripper action is ``< 0`` (robosuite/LIBERO's
    sign: -1 opens, +1 closes), and open before the episode's first action (robosuite and LIBERO grippers start
    open at reset)."""
    return action is None or action < 0


def check_open_rule(open_rule: Any) -> None:
    """Raise naming ``open_rule`` when it is a string other than ``"action"`` and ``"finger_qpos"``."""
    if isinstance(open_rule, str) and open_rule not in (ACTION_OPEN_RULE, FINGER_QPOS_OPEN_RULE):
        raise fail("open_rule", f"is {open_rule!r}",
                   f'pass "{ACTION_OPEN_RULE}", "{FINGER_QPOS_OPEN_RULE}", metres, or a callable')  # fmt: skip


def resolved_open_rule(open_rule: OpenRule | str, prefix: str, gripper_action: Callable[[], float | None]) -> OpenRule:
    """The rule :func:`ee_from_obs` takes for ``open_rule``: ``"action"`` becomes the state
    :func:`open_from_gripper_action` gives for ``gripper_action()`` (the last commanded gripper action, None
    before the first), ``"finger_qpos"`` :func:`aimbot_libero_open_rule` for ``prefix``; other rules unchanged."""
    check_open_rule(open_rule)
    if open_rule == ACTION_OPEN_RULE:
        is_open = open_from_gripper_action(gripper_action())
        return lambda _obs: is_open
    if open_rule == FINGER_QPOS_OPEN_RULE:
        return lambda obs: aimbot_libero_open_rule(obs, prefix)
    assert not isinstance(open_rule, str)
    return open_rule


def last_gripper_action(env: Any, prefix: str = "robot0_") -> float | None:
    """The gripper entry (the last) of the action the robot named by ``prefix`` was last commanded, read from the
    robosuite env behind ``env`` (``robots[i].recent_actions``); None when the env has not stepped since its reset.

    Raises:
        InputError: naming ``open_rule`` when ``env`` keeps no robots' recent actions (not robosuite or LIBERO).
    """
    current = inner_env(env, lambda e: hasattr(e, "robots") and hasattr(e, "timestep"))
    digits = "".join(c for c in prefix if c.isdigit())
    robots = getattr(current, "robots", None)
    index = int(digits) if digits else 0
    recent = getattr(robots[index], "recent_actions", None) if robots is not None and len(robots) > index else None
    if current is None or recent is None:
        raise fail("open_rule", f"is {ACTION_OPEN_RULE!r} (the last commanded gripper action) but "
                   f"{type(env).__name__} keeps no robots[{index}].recent_actions",
                   f"pass open_rule={FINGER_QPOS_OPEN_RULE!r}, a finger width in metres or a callable")  # fmt: skip
    if current.timestep == 0:
        return None
    action = np.asarray(recent.current, dtype=np.float64).reshape(-1)
    return float(action[-1]) if action.size else None


def obs_key(obs: Mapping[str, Any], key: str, hint: str) -> np.ndarray:
    """``np.asarray(obs[key])``; a missing key raises InputError naming it and ``hint`` (the fix)."""
    if key not in obs:
        present = sorted(k for k in obs if not k.endswith(("_image", "_depth")))
        raise InputError(f"obs[{key!r}]: missing (present: {present}); {hint}")
    return np.asarray(obs[key])


def gripper_width_from_qpos(qpos: np.ndarray) -> np.ndarray:
    """Finger opening in metres from two-finger slide-joint positions ``(..., 2)``.

    Convention:
        robosuite/LIBERO Panda gripper: ``robot0_gripper_qpos = [q_left, q_right]`` with ``q_left >= 0`` and
        ``q_right <= 0`` (metres each finger has moved out), so the opening is ``|q_left| + |q_right|``
        (0.08 m fully open). Other grippers with hinge joints do not give metres; pass ``open_rule`` and
        set ``gripper_width_m`` yourself there.
    """
    q = np.asarray(qpos, dtype=np.float64)
    if q.shape[-1:] != (2,):
        raise fail("gripper_qpos", f"has shape {q.shape}", "pass the two finger joint positions, (..., 2)")
    return np.abs(q).sum(axis=-1)


def ee_from_obs(
    obs: Mapping[str, Any],
    prefix: str = "robot0_",
    open_rule: OpenRule = DEFAULT_OPEN_RULE,
    quat_key: str = "eef_quat",
) -> Any:
    """The :class:`aimbot.EndEffector` of a robosuite/LIBERO observation (one frame or ``F`` stacked frames).

    Reads ``{prefix}eef_pos`` ``(3,)``/``(F, 3)``, ``{prefix}{quat_key}`` ``(4,)``/``(F, 4)`` and
    ``{prefix}gripper_qpos`` ``(2,)``/``(F, 2)``.

    Convention:
        World frame, metres. ``robot0_eef_pos`` is the grip site (between the finger pads).
        ``robot0_eef_quat`` is xyzw; in robosuite 1.5 it is the hand *body* orientation and
        ``robot0_eef_quat_site`` the grip *site* orientation: they differ by 90 degrees about z but share
        the +z axis, which points out between the fingers (checked against the model in tests/sim), so
        either gives the same shooting direction (``TraceConfig.pointing_axis="+z"``). Datasets from
        robosuite <= 1.4 and LIBERO only have ``eef_quat``, hence the default.
        ``gripper_width_m`` from :func:`gripper_width_from_qpos`.

    Args:
        obs: observation dict.
        prefix: robot prefix, ``"robot0_"`` for the first robot.
        open_rule: width threshold in metres (open when wider), a :class:`WidthOpenRule`, or a callable
            ``obs -> bool`` (``(F,)`` bools for stacked frames).
        quat_key: ``"eef_quat"`` or ``"eef_quat_site"``.
    """
    from aimbot import EndEffector

    hint = "pass a robosuite/LIBERO observation dict (or set prefix= for another robot)"
    position = obs_key(obs, f"{prefix}eef_pos", hint)
    quat = obs_key(obs, f"{prefix}{quat_key}", hint)
    width = gripper_width_from_qpos(obs_key(obs, f"{prefix}gripper_qpos", hint))
    if isinstance(open_rule, int | float) and not isinstance(open_rule, bool):
        open_rule = WidthOpenRule(float(open_rule))
    if isinstance(open_rule, WidthOpenRule):
        is_open = open_rule(width)
    elif callable(open_rule):
        is_open = np.asarray(open_rule(obs), dtype=bool)
    else:
        raise fail("open_rule", f"is {open_rule!r}", "pass a width in metres or a callable obs -> bool")
    is_open = np.broadcast_to(is_open, width.shape)
    batch = width.shape
    return EndEffector(
        position,
        quat,
        bool(is_open) if not batch else is_open.copy(),
        quat_order="xyzw",
        gripper_width_m=float(width) if not batch else width,
    )


def sim_of(env: Any) -> Any:
    """The MuJoCo sim behind ``env``: a robosuite env, robosuite's GymWrapper, LIBERO's env, or a gymnasium
    wrapper stack around one of them."""
    found = inner_env(env, lambda e: getattr(e, "sim", None) is not None)
    if found is not None:
        return found.sim
    raise fail("env", f"is a {type(env).__name__} without a MuJoCo sim", "pass a robosuite or LIBERO env")


def default_views(obs: Mapping[str, Any]) -> dict[str, str]:
    """Cameras of ``obs`` that have both ``<name>_image`` and ``<name>_depth``: wrist cameras (names with
    ``eye_in_hand`` or ``wrist``) as ``"wrist"``, the others as ``"fixed"``."""
    views = {}
    for key in obs:
        if key.endswith("_image") and f"{key[: -len('_image')]}_depth" in obs:
            name = key[: -len("_image")]
            views[name] = "wrist" if any(m in name for m in WRIST_CAMERA_MARKERS) else "fixed"
    return views


def chosen_views(obs: Mapping[str, Any], views: Mapping[str, str] | None, argument: str) -> Mapping[str, str]:
    """``views``, or :func:`default_views` of ``obs`` when None; raises naming ``argument`` (the caller's parameter)
    when that leaves no camera."""
    chosen = default_views(obs) if views is None else views
    if not chosen:
        raise fail(argument, "is empty and obs has no <camera>_image with <camera>_depth",
                   f"create the env with camera_depths=True or pass {argument}={{name: 'fixed'|'wrist'}}")  # fmt: skip
    return chosen


def resolve_orientation(orientation: Orientation | None) -> Orientation:
    """``orientation``, or the running robosuite's ``macros.IMAGE_CONVENTION`` without rotation."""
    if orientation is not None:
        return orientation
    from aimbot.sim.orientation import robosuite_orientation

    return robosuite_orientation(rotate_180=False)


def views_from_obs(
    env: Any,
    obs: Mapping[str, Any],
    cameras: Mapping[str, str] | None = None,
    orientation: Orientation | None = None,
) -> dict[str, Any]:
    """:class:`aimbot.View` per camera of a robosuite/LIBERO observation, images turned top-down.

    Needs ``<camera>_image`` ``(H, W, 3)`` uint8 and ``<camera>_depth`` ``(H, W, 1)`` (create the env with
    ``camera_depths=True``). The camera pose is read from ``env``'s sim now, so call this right after the
    ``reset``/``step`` that produced ``obs``.

    Convention:
        ``orientation`` says how the observation images are laid out (default: robosuite's
        ``macros.IMAGE_CONVENTION``, no rotation); the views' RGB and depth are top-down (flipped views of
        the observation arrays), depth metric z in metres, cameras in OpenCV axes.

    Args:
        env: robosuite env / GymWrapper / LIBERO env (anything :func:`sim_of` accepts).
        obs: observation dict.
        cameras: ``{camera_name: "fixed" | "wrist"}``; default :func:`default_views`.
        orientation: layout of the observation images.
    """
    from aimbot import View
    from aimbot.trace import check_view_kind

    orientation = resolve_orientation(orientation)
    cameras = chosen_views(obs, cameras, "cameras")
    sim = sim_of(env)
    views = {}
    for name, requested in cameras.items():
        kind = check_view_kind(requested, f"cameras[{name!r}]")
        hint = f"create the env with camera_names including {name!r} and camera_depths=True"
        rgb = orientation.to_top_down(obs_key(obs, f"{name}_image", hint))
        depth = metric_depth(orientation.to_top_down(obs_key(obs, f"{name}_depth", hint)), sim=sim)
        height, width = rgb.shape[:2]
        views[name] = View(rgb, depth, camera_from_sim(sim, name, width, height), kind=kind)
    return views


def augment_obs(
    env: Any,
    obs: Mapping[str, Any],
    views: Mapping[str, str] | None = None,
    style: Any = None,
    *,
    orientation: Orientation | None = None,
    ee: Any = None,
    prefix: str = "robot0_",
    open_rule: OpenRule | str = ACTION_OPEN_RULE,
    strict: bool = True,
    inputs: Any = None,
) -> dict[str, Any]:
    """The observation dict with AimBot cues drawn on the chosen camera images; other keys untouched.

    Returns a new dict holding the same objects as ``obs`` except ``<camera>_image`` of each camera in
    ``views``, which becomes a new ``(H, W, 3)`` uint8 array laid out like the input (same orientation). A camera
    whose cue cannot be drawn (the end-effector behind it, outside its image or hidden in depth) keeps its image,
    and a :class:`UndrawnCueWarning` says so (once per camera; :class:`~aimbot.sim.ObservationAugmenter` also
    counts such frames).

    Convention:
        As :func:`views_from_obs` (orientation of the observation images) and :func:`ee_from_obs`
        (end-effector from ``robot0_eef_pos``, ``robot0_eef_quat`` xyzw, ``robot0_gripper_qpos``).

    Args:
        env: robosuite env / GymWrapper / LIBERO env.
        obs: observation dict from the ``reset``/``step`` that left ``env`` in its current state.
        views: ``{camera_name: "fixed" | "wrist"}`` (shooting line / reticle); default :func:`default_views`.
        style: an :class:`aimbot.Style`, a :class:`aimbot.CueStack`, a preset name or ``+``-combination
            (``"default+trajectory"``, see ``aimbot styles``), or None for the default style.
        orientation: layout of the observation images (default robosuite's ``macros.IMAGE_CONVENTION``).
        ee: an :class:`aimbot.EndEffector` to use instead of reading it from ``obs``.
        prefix: robot key prefix, ``"robot0_"`` for the first robot.
        open_rule: ``"action"`` (default, as the wrappers': the gripper is open while the last commanded gripper
            action is < 0, read from the env's robot, and open right after a reset), ``"finger_qpos"`` (the
            official LIBERO rule), or a rule :func:`ee_from_obs` takes (metres, ``WidthOpenRule``, callable).
        strict: False leaves a camera's image unaugmented instead of raising when its cue cannot be drawn.
        inputs: the :class:`aimbot.CueInputs` (history, chunk, base pose) of a stack's extra cues.
    """
    out, result = draw_obs(env, obs, views, style, orientation=orientation, ee=ee, prefix=prefix,
                           open_rule=open_rule, strict=strict, inputs=inputs)  # fmt: skip
    warn_undrawn(result)
    return out


class UndrawnCueWarning(UserWarning):
    """A camera's cue was not drawn (the end-effector behind it, outside its image or hidden in depth): its image
    is returned as it was."""


def undrawn_views(result: Any) -> dict[str, str]:
    """``{view: reason}`` of the views of an :class:`aimbot.Augmented` whose core cue was not drawn."""
    return {
        name: trace.undrawn_reason
        for name, trace in result.traces.items()
        if trace is not None and trace.undrawn_reason is not None
    }


def warn_undrawn(result: Any) -> None:
    """One :class:`UndrawnCueWarning` per view of ``result`` without its cue (Python shows each camera's once)."""
    import warnings

    for name in undrawn_views(result):
        warnings.warn(f"aimbot.sim: no cue drawn on camera {name!r}: the end-effector is behind the camera, outside "
                      "its image or hidden in depth; its image is left as it was (shown once per camera; "
                      "ObservationAugmenter.undrawn_frames counts them)", UndrawnCueWarning, stacklevel=3)  # fmt: skip


def draw_obs(
    env: Any,
    obs: Mapping[str, Any],
    views: Mapping[str, str] | None,
    style: Any,
    *,
    orientation: Orientation | None,
    ee: Any,
    prefix: str,
    open_rule: OpenRule | str,
    strict: bool,
    inputs: Any,
) -> tuple[dict[str, Any], Any]:
    """:func:`augment_obs`'s dict and the :class:`aimbot.Augmented` it came from (traces, errors)."""
    import aimbot

    stack = aimbot.CueStack.resolve(style)
    orientation = resolve_orientation(orientation)
    aim_views = views_from_obs(env, obs, chosen_views(obs, views, "views"), orientation)
    if ee is not None:
        end_effector = ee
    else:
        rule = resolved_open_rule(open_rule, prefix, lambda: last_gripper_action(env, prefix))
        end_effector = ee_from_obs(obs, prefix=prefix, open_rule=rule)
    result = aimbot.augment(aim_views, end_effector, style=stack, inputs=inputs, strict=strict)
    out = dict(obs)
    for name, image in result.images.items():
        out[f"{name}_image"] = np.ascontiguousarray(orientation.from_top_down(image))
    return out, result


def check_obs_layout(
    env: Any,
    obs: Mapping[str, Any],
    orientation: Orientation | None = None,
    cameras: Mapping[str, str] | None = None,
    prefix: str = "robot0_",
) -> dict[str, list[str]]:
    """Check the declared image layout of an observation against its depth: the projected end-effector must
    land on the gripper (:func:`aimbot.sim.orientation.check_layout`) in every fixed camera.

    Args:
        env: the env whose sim produced ``obs`` (camera poses are read now).
        obs: observation dict with ``<camera>_depth`` and the end-effector keys.
        orientation: the declared layout (default robosuite's ``macros.IMAGE_CONVENTION``, no rotation).
        cameras: ``{name: "fixed" | "wrist"}``; default :func:`default_views`. Wrist cameras are not checked
            (the end-effector sits at a fixed pixel there whatever the layout's row order).
        prefix: robot key prefix.

    Returns:
        ``{camera: consistent layouts}`` (see ``check_layout``).

    Raises:
        aimbot.InputError: a camera's depth puts the gripper where another layout says; names that layout.
    """
    from aimbot.sim.orientation import check_layout

    declared = resolve_orientation(orientation)
    cameras = default_views(obs) if cameras is None else cameras
    sim = sim_of(env)
    hint = "create the env with camera_depths=True"
    ee = ee_from_obs(obs, prefix=prefix)
    found = {}
    for name, kind in cameras.items():
        if kind != "fixed":
            continue
        depth = metric_depth(obs_key(obs, f"{name}_depth", hint), sim=sim)
        camera = camera_from_sim(sim, name, depth.shape[1], depth.shape[0])
        found[name] = check_layout(depth, camera, ee, declared, where=f"obs[{name + '_depth'!r}]")
    return found
