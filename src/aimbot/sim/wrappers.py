"""Closed-loop wrappers: AimBot cues drawn on every observation of a robosuite or LIBERO env.

With a cue stack (``style="default+trajectory+chunk_osc"``, :mod:`aimbot.cues`) the wrappers keep the
end-effector's positions of the episode (a :class:`aimbot.PoseHistory`, cleared at every reset) for the
trajectory cue, and draw the action chunk last given to ``set_chunk`` for the chunk cue.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import gymnasium
import numpy as np

from aimbot.cues import EPISODE_HISTORY_LENGTH, CueInputs, CueStack, PoseHistory
from aimbot.errors import check_integer, fail
from aimbot.sim.obs import (
    ACTION_OPEN_RULE,
    OpenRule,
    check_open_rule,
    draw_obs,
    ee_from_obs,
    resolved_open_rule,
    undrawn_views,
    warn_undrawn,
)
from aimbot.sim.orientation import Orientation


@dataclass(frozen=True)
class AugmentConfig:
    """What the wrappers draw.

    Attributes:
        views: ``{camera_name: "fixed" | "wrist"}``; None: every camera with image and depth
            (``aimbot.sim.default_views``).
        style: an ``aimbot.Style``, an ``aimbot.CueStack``, or a preset name or ``+``-combination such as
            ``"default+trajectory"`` (``aimbot styles`` lists them); None: default style.
        orientation: layout of the env's images; None: robosuite's ``macros.IMAGE_CONVENTION``.
        prefix: robot key prefix.
        open_rule: ``"action"`` (open while the last commanded gripper action is < 0, robosuite/LIBERO's
            sign; open after a reset, until the first action: grippers start open; as ``augment_obs``),
            ``"finger_qpos"`` (the official LIBERO rule: both finger joints ``|qpos| > 0.035``,
            :func:`aimbot.sim.obs.aimbot_libero_open_rule`; pair it with the ``official_libero`` style), a width
            threshold in metres, a ``WidthOpenRule`` or a callable ``obs -> bool``.
        strict: False leaves an image raw instead of raising when its cue cannot be drawn.
        history_length: how many past end-effector positions of the episode the trajectory cue can draw
            (its ``max_points`` may draw fewer).
        world_from_base: ``(4, 4)`` pose of the robot base in the world, the frame of the chunk's actions and
            of the axes cue; None: the identity (robosuite's single-arm tasks: the base is not rotated, so
            delta actions need nothing more; absolute actions need the base's position too).
    """

    views: Mapping[str, str] | None = None
    style: Any = None
    orientation: Orientation | None = None
    prefix: str = "robot0_"
    open_rule: OpenRule | str = ACTION_OPEN_RULE
    strict: bool = True
    history_length: int = EPISODE_HISTORY_LENGTH
    world_from_base: Any = None


@dataclass
class ObservationAugmenter:
    """Augments one robosuite / LIBERO observation dict per call, keeping what a closed loop needs between
    calls: the config, the resolved cue stack, the last gripper action (for ``open_rule="action"``), the
    episode's end-effector positions (trajectory cue) and the action chunk to preview (chunk cue).

    Both wrappers use it; use it directly in a loop of your own (``aimbot demo`` does)::

        augmenter = ObservationAugmenter(AugmentConfig(views={"agentview": "fixed", "robot0_eye_in_hand": "wrist"}))
        augmenter.new_episode()               # after env.reset()
        drawn = augmenter(env, obs)           # obs with the chosen <camera>_image arrays augmented
        augmenter.record_action(action)       # before env.step(action)
    """

    config: AugmentConfig
    style: Any = None
    last_gripper_action: float | None = field(default=None)
    history: PoseHistory = field(init=False)
    chunk: CueInputs = field(init=False)
    #: Per camera, the observations whose cue was not drawn (end-effector behind the camera, outside its image or
    #: hidden in depth; the image is returned as it was), over the augmenter's life; ``frames``: all of them.
    undrawn_frames: dict[str, int] = field(init=False, default_factory=dict)
    frames: int = field(init=False, default=0)

    def __post_init__(self) -> None:
        _fix_render_contexts()
        self.style = CueStack.resolve(self.config.style)
        length = check_integer(
            self.config.history_length, "history_length", "pass how many past positions to keep, >= 1", minimum=1
        )
        self.history = PoseHistory(length)
        # Validated once here; CueInputs checks the pose (rigid, 4x4) and names the argument.
        self._base = CueInputs(world_from_base=self.config.world_from_base).world_from_base
        self.set_chunk(None)
        check_open_rule(self.config.open_rule)

    def record_action(self, action: Any) -> None:
        """Remember the gripper command of ``action`` (its last entry; robosuite: ``< 0`` opens), which
        ``open_rule="action"`` draws on the next observation."""
        flat = np.asarray(action, dtype=np.float64).reshape(-1)
        self.last_gripper_action = float(flat[-1]) if flat.size else None

    def new_episode(self) -> None:
        """Forget the last gripper action, the trajectory and the chunk (an env reset)."""
        self.last_gripper_action = None
        self.history.clear()
        self.set_chunk(None)

    def set_chunk(self, chunk: Any) -> None:
        """The actions ``(T, D)`` the chunk cue previews on the next observations; None: no chunk (draws nothing)."""
        # An empty chunk draws nothing, so a stack with a chunk cue works before the policy's first chunk.
        actions = np.zeros((0, 3)) if chunk is None else chunk
        self.chunk = CueInputs(chunk=actions, world_from_base=self._base)

    def __call__(self, env: Any, obs: Mapping[str, Any]) -> dict[str, Any]:
        """``obs`` (robosuite's dict: ``<camera>_image`` / ``_depth``, ``<prefix>eef_pos`` / ``_quat``, ...) with
        the configured views' images augmented (orientation unchanged; a new dict, the input untouched);
        the camera poses are read from ``env``'s simulator now."""
        prefix = self.config.prefix
        rule = resolved_open_rule(self.config.open_rule, prefix, lambda: self.last_gripper_action)
        ee = ee_from_obs(obs, prefix=prefix, open_rule=rule)
        inputs = None
        if self.style.extras:
            inputs = CueInputs(self.history.positions(), self.chunk.chunk, self.chunk.world_from_base)
        out, result = draw_obs(env, obs, self.config.views, self.style, orientation=self.config.orientation, ee=ee,
                               prefix=prefix, open_rule=rule, strict=self.config.strict, inputs=inputs)  # fmt: skip
        self.frames += 1
        for name in undrawn_views(result):
            self.undrawn_frames[name] = self.undrawn_frames.get(name, 0) + 1
        warn_undrawn(result)
        if inputs is not None:
            self.history.push(ee)  # drawn first, pushed after: the trajectory holds the past frames only
        return out


def _fix_render_contexts() -> None:
    """Apply :func:`aimbot.sim.gl.fix_robosuite_render_contexts` when robosuite is importable (wrong images
    after hard resets would put the cues in wrong places silently)."""
    try:
        from aimbot.sim.gl import fix_robosuite_render_contexts

        fix_robosuite_render_contexts()
    except ImportError:
        pass


def _observable_fallback(env: Any, obs: Mapping[str, Any], needed: list[str]) -> dict[str, Any]:
    """``obs`` plus the current values of robosuite observables in ``needed`` that ``obs`` lacks (robosuite's
    GymWrapper keeps only its ``keys``)."""
    missing = [k for k in needed if k not in obs]
    if not missing:
        return dict(obs)
    observables = getattr(getattr(env, "unwrapped", env), "_observables", None)
    inner = env
    while observables is None and getattr(inner, "env", None) is not None:
        inner = inner.env
        observables = getattr(inner, "_observables", None)
    full = dict(obs)
    for key in missing:
        if observables is not None and key in observables and observables[key].obs is not None:
            full[key] = observables[key].obs
    return full


class AimBotObservationWrapper(gymnasium.ObservationWrapper):
    """gymnasium ``ObservationWrapper`` around robosuite's ``GymWrapper(..., flatten_obs=False)``.

    ``reset``/``step`` return the wrapped env's observation dict with the chosen ``<camera>_image`` arrays
    augmented (orientation unchanged); every other key is the wrapped env's object.
    """

    def __init__(self, env: Any, config: AugmentConfig | None = None) -> None:
        super().__init__(env)
        if getattr(env, "flatten_obs", False):
            raise fail("env", "is a GymWrapper with flatten_obs=True (images flattened into one vector)",
                       "create it with GymWrapper(env, keys=[...], flatten_obs=False)")  # fmt: skip
        self.augmenter = ObservationAugmenter(config or AugmentConfig())

    def _needed_keys(self, obs: Mapping[str, Any]) -> list[str]:
        cfg = self.augmenter.config
        names = (
            cfg.views.keys() if cfg.views is not None else [k[: -len("_image")] for k in obs if k.endswith("_image")]
        )
        keys = [f"{cfg.prefix}eef_pos", f"{cfg.prefix}eef_quat", f"{cfg.prefix}gripper_qpos"]
        return keys + [f"{n}_depth" for n in names]

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> Any:
        """Reset the env (forgetting the last gripper action, the trajectory and the chunk) and return the
        augmented observation."""
        self.augmenter.new_episode()
        return super().reset(seed=seed, options=options)

    def set_chunk(self, chunk: Any) -> None:
        """Preview ``chunk`` (actions ``(T, D)``, :class:`aimbot.ChunkCue`) on the following observations, until
        the next ``set_chunk`` or reset; None stops it. Call it before ``step``: the observation that step
        returns shows the chunk from the end-effector it reaches."""
        self.augmenter.set_chunk(chunk)

    def step(self, action: Any) -> Any:
        """Step the env with ``action`` and return the augmented observation (gymnasium 5-tuple)."""
        self.augmenter.record_action(action)
        return super().step(action)

    def observation(self, observation: Any) -> Any:
        """The augmented observation dict (keys as the wrapped env's)."""
        if not isinstance(observation, Mapping):
            raise fail("observation", f"is a {type(observation).__name__}", "use GymWrapper(..., flatten_obs=False)")
        full = _observable_fallback(self.env, observation, self._needed_keys(observation))
        augmented = self.augmenter(self.env, full)
        return {key: augmented[key] for key in observation}


class LiberoAimBotEnv:
    """Thin wrapper around LIBERO's ``OffScreenRenderEnv`` (or anything with its interface) that augments the
    observations of ``reset``, ``step`` and ``set_init_state``; same observation keys.

    LIBERO's env must be created with ``camera_depths=True``. Every other attribute is the wrapped env's.
    """

    def __init__(self, env: Any, config: AugmentConfig | None = None) -> None:
        self.env = env
        self.augmenter = ObservationAugmenter(config or AugmentConfig())

    def reset(self) -> dict[str, Any]:
        """Reset (a new episode: no trajectory, no chunk) and return the augmented observation."""
        self.augmenter.new_episode()
        return self.augmenter(self.env, self.env.reset())

    def set_init_state(self, init_state: np.ndarray) -> dict[str, Any]:
        """Set a benchmark initial state (flattened MuJoCo state; a new episode) and return the augmented
        observation."""
        self.augmenter.new_episode()
        return self.augmenter(self.env, self.env.set_init_state(init_state))

    def set_chunk(self, chunk: Any) -> None:
        """As :meth:`AimBotObservationWrapper.set_chunk`."""
        self.augmenter.set_chunk(chunk)

    def step(self, action: Any) -> tuple[dict[str, Any], float, bool, dict[str, Any]]:
        """Step with ``action`` (7-vector, last entry the gripper: -1 open, +1 close); LIBERO's 4-tuple."""
        self.augmenter.record_action(action)
        obs, reward, done, info = self.env.step(action)
        return self.augmenter(self.env, obs), reward, done, info

    def __getattr__(self, name: str) -> Any:
        return getattr(self.env, name)
