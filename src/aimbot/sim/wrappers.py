"""Closed-loop wrappers: AimBot cues drawn on every observation of a robosuite or LIBERO env."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import gymnasium
import numpy as np

from aimbot.errors import fail
from aimbot.sim.obs import (
    ACTION_OPEN_RULE,
    DEFAULT_OPEN_RULE,
    FINGER_QPOS_OPEN_RULE,
    OpenRule,
    aimbot_libero_open_rule,
    augment_obs,
    ee_from_obs,
)
from aimbot.sim.orientation import Orientation
from aimbot.style import Style


@dataclass(frozen=True)
class AugmentConfig:
    """What the wrappers draw.

    Attributes:
        views: ``{camera_name: "fixed" | "wrist"}``; None: every camera with image and depth
            (``aimbot.sim.default_views``).
        style: an ``aimbot.Style`` or preset name; None: default style.
        orientation: layout of the env's images; None: robosuite's ``macros.IMAGE_CONVENTION``.
        prefix: robot key prefix.
        open_rule: ``"action"`` (open while the last commanded gripper action is < 0, robosuite/LIBERO's
            sign; the width rule until the first action), ``"finger_qpos"`` (the official LIBERO rule:
            both finger joints ``|qpos| > 0.035``, :func:`aimbot.sim.obs.aimbot_libero_open_rule`; pair it
            with the ``official_libero`` style), a width threshold in metres, a ``WidthOpenRule`` or a
            callable ``obs -> bool``.
        strict: False leaves an image raw instead of raising when its cue cannot be drawn.
    """

    views: Mapping[str, str] | None = None
    style: Any = None
    orientation: Orientation | None = None
    prefix: str = "robot0_"
    open_rule: OpenRule | str = ACTION_OPEN_RULE
    strict: bool = True


@dataclass
class _Augmenter:
    """Shared state of both wrappers: the config, the resolved style, the last gripper action."""

    config: AugmentConfig
    style: Any = None
    last_gripper_action: float | None = field(default=None)

    def __post_init__(self) -> None:
        _fix_render_contexts()
        self.style = Style.resolve(self.config.style)
        rule = self.config.open_rule
        if isinstance(rule, str) and rule not in (ACTION_OPEN_RULE, FINGER_QPOS_OPEN_RULE):
            raise fail(
                "open_rule",
                f"is {rule!r}",
                f'pass "{ACTION_OPEN_RULE}", "{FINGER_QPOS_OPEN_RULE}", metres, or a callable',
            )

    def record_action(self, action: Any) -> None:
        flat = np.asarray(action, dtype=np.float64).reshape(-1)
        self.last_gripper_action = float(flat[-1]) if flat.size else None

    def __call__(self, env: Any, obs: Mapping[str, Any]) -> dict[str, Any]:
        rule = self.config.open_rule
        if rule == FINGER_QPOS_OPEN_RULE:
            rule = aimbot_libero_open_rule
        ee = None
        if rule == ACTION_OPEN_RULE:
            if self.last_gripper_action is None:
                ee = ee_from_obs(obs, prefix=self.config.prefix, open_rule=DEFAULT_OPEN_RULE)
            else:
                is_open = self.last_gripper_action < 0
                ee = ee_from_obs(obs, prefix=self.config.prefix, open_rule=lambda _obs: is_open)
        return augment_obs(
            env,
            obs,
            views=self.config.views,
            style=self.style,
            orientation=self.config.orientation,
            ee=ee,
            prefix=self.config.prefix,
            open_rule=DEFAULT_OPEN_RULE if isinstance(rule, str) else rule,
            strict=self.config.strict,
        )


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
        self.augmenter = _Augmenter(config or AugmentConfig())

    def _needed_keys(self, obs: Mapping[str, Any]) -> list[str]:
        cfg = self.augmenter.config
        names = (
            cfg.views.keys() if cfg.views is not None else [k[: -len("_image")] for k in obs if k.endswith("_image")]
        )
        keys = [f"{cfg.prefix}eef_pos", f"{cfg.prefix}eef_quat", f"{cfg.prefix}gripper_qpos"]
        return keys + [f"{n}_depth" for n in names]

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> Any:
        """Reset the env (forgetting the last gripper action) and return the augmented observation."""
        self.augmenter.last_gripper_action = None
        return super().reset(seed=seed, options=options)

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
        self.augmenter = _Augmenter(config or AugmentConfig())

    def reset(self) -> dict[str, Any]:
        """Reset and return the augmented observation."""
        self.augmenter.last_gripper_action = None
        return self.augmenter(self.env, self.env.reset())

    def set_init_state(self, init_state: np.ndarray) -> dict[str, Any]:
        """Set a benchmark initial state (flattened MuJoCo state) and return the augmented observation."""
        self.augmenter.last_gripper_action = None
        return self.augmenter(self.env, self.env.set_init_state(init_state))

    def step(self, action: Any) -> tuple[dict[str, Any], float, bool, dict[str, Any]]:
        """Step with ``action`` (7-vector, last entry the gripper: -1 open, +1 close); LIBERO's 4-tuple."""
        self.augmenter.record_action(action)
        obs, reward, done, info = self.env.step(action)
        return self.augmenter(self.env, obs), reward, done, info

    def __getattr__(self, name: str) -> Any:
        return getattr(self.env, name)
