"""robosuite Stack through aimbot's sim layer: the scene, a scripted privileged expert, demonstrations
with the cues of every condition drawn by the project's wrappers, and closed-loop evaluation.

The policy sees images only and acts with 4-D actions (end-effector translation, gripper); the orientation
part of OSC_POSE's 7-D action stays 0 for the expert and the policy alike.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

os.environ.setdefault("MUJOCO_GL", "osmesa")
os.environ.setdefault("PYOPENGL_PLATFORM", "osmesa")

TASK = "Stack"
FIXED_CAMERA, WRIST_CAMERA = "agentview", "robot0_eye_in_hand"
CAMERAS = (FIXED_CAMERA, WRIST_CAMERA)
VIEWS = {FIXED_CAMERA: "fixed", WRIST_CAMERA: "wrist"}
IMAGE_KEYS = tuple(f"{c}_image" for c in CAMERAS)
CONDITIONS = ("plain", "aimbot", "random")
# OSC_POSE maps an action of 1 to 0.05 m per control step (robosuite's default Panda controller).
OSC_MAX_TRANSLATION_M = 0.05
# Stack's cube half sizes (robosuite 1.5: cubeA 0.02 m, cubeB 0.025 m).
CUBE_A_HALF_M, CUBE_B_HALF_M = 0.02, 0.025


@dataclass(frozen=True)
class SceneConfig:
    """The simulated scene.

    Attributes:
        size: square render size of both cameras, pixels.
        control_freq: control steps per second (10 Hz halves the steps of robosuite's 20 Hz default: the
            rendering, not the physics, costs the time).
        horizon: evaluation step limit per episode.
        cue_reference_px: ``Style.reference_size_px`` of the drawn cues: the default style's pixel sizes hold
            at this image size and scale with ``size / cue_reference_px`` (256 would give 0.5 px lines at 64 px).
    """

    size: int = 64
    control_freq: int = 10
    horizon: int = 80
    cue_reference_px: int = 96


def condition_style(condition: str, scene: SceneConfig) -> Any:
    """The aimbot Style of a condition (None for ``plain``): the default preset or the misaligned ``random``
    control preset, both rescaled to the training resolution through ``reference_size_px``."""
    import aimbot

    if condition == "plain":
        return None
    preset = {"aimbot": "default", "random": "random"}[condition]
    return replace(aimbot.PRESETS[preset], reference_size_px=scene.cue_reference_px)


def make_scene(scene: SceneConfig) -> Any:
    """The robosuite Stack env (Panda, OSC_POSE, both cameras with depth) made by ``aimbot.sim.make_env``,
    with soft resets (episodes are seeded through the env's generator) and shadows/reflections off: software
    (OSMesa) rendering is ~3x faster without them, and depth, which the cues use, is unchanged."""
    import mujoco

    from aimbot.sim import make_env

    env = make_env(TASK, CAMERAS, scene.size, scene.size, seed=0, control_freq=scene.control_freq, hard_reset=False)
    env.reset()
    flags = env.sim._render_context_offscreen.scn.flags
    for flag in (mujoco.mjtRndFlag.mjRND_SHADOW, mujoco.mjtRndFlag.mjRND_REFLECTION):
        flags[flag] = 0
    return env


def seed_next_reset(env: Any, episode_seed: int) -> None:
    """Make the next ``reset`` of the robosuite env draw its cube placements and robot joint noise from
    ``episode_seed``: the same initial state in every condition."""
    rng = np.random.default_rng(episode_seed)
    env.rng = rng
    env.placement_initializer.rng = rng


def gym_env(env: Any) -> Any:
    """robosuite's GymWrapper keeping the two camera images (the policy's whole input)."""
    from robosuite.wrappers import GymWrapper

    return GymWrapper(env, keys=list(IMAGE_KEYS), flatten_obs=False)


def condition_env(env: Any, condition: str, scene: SceneConfig) -> Any:
    """The env a condition's policy is evaluated in: the GymWrapper (plain) or aimbot's
    ``AimBotObservationWrapper`` over it drawing that condition's style on both views every step."""
    from aimbot.sim import AimBotObservationWrapper, AugmentConfig

    base = gym_env(env)
    if condition == "plain":
        return base
    return AimBotObservationWrapper(base, AugmentConfig(views=VIEWS, style=condition_style(condition, scene)))


@dataclass
class StackExpert:
    """Scripted privileged expert: reads the cube positions from the simulator state.

    Phases: above cube A, down, close, up, above cube B, down until A rests just above B, open, up. Each
    phase drives the grip site to a target with ``clip(gain * error / 0.05 m, -1, 1)``.
    """

    gain: float = 0.8
    hover_m: float = 0.05
    close_steps: int = 5
    open_steps: int = 4
    phase: str = "approach"
    phase_steps: int = 0

    @property
    def gripper_closed(self) -> bool:
        return self.phase in ("grasp", "lift", "carry", "lower")

    def _next(self, phase: str) -> None:
        self.phase, self.phase_steps = phase, 0

    def __call__(self, obs: Mapping[str, Any]) -> np.ndarray:
        """The 4-D action ``[dx, dy, dz, gripper]`` (gripper -1 open, +1 close) for the state in ``obs``."""
        grip = np.asarray(obs["robot0_eef_pos"], dtype=np.float64)
        cube_a = np.asarray(obs["cubeA_pos"], dtype=np.float64)
        cube_b = np.asarray(obs["cubeB_pos"], dtype=np.float64)
        carry_z = cube_b[2] + CUBE_B_HALF_M + 2 * CUBE_A_HALF_M + 0.04
        place_z = cube_b[2] + CUBE_B_HALF_M + CUBE_A_HALF_M + 0.008
        self.phase_steps += 1
        target = grip
        if self.phase == "approach":
            target = cube_a + [0.0, 0.0, self.hover_m]
            if np.linalg.norm(target - grip) < 0.012 or self.phase_steps > 30:
                self._next("descend")
        if self.phase == "descend":
            target = cube_a + [0.0, 0.0, -0.003]
            if abs(grip[2] - target[2]) < 0.008 or self.phase_steps > 20:
                self._next("grasp")
        if self.phase == "grasp":
            target = grip
            if self.phase_steps > self.close_steps:
                self._next("lift")
        if self.phase == "lift":
            target = np.array([grip[0], grip[1], carry_z])
            if abs(grip[2] - carry_z) < 0.015 or self.phase_steps > 20:
                self._next("carry")
        if self.phase == "carry":
            target = np.array([cube_b[0], cube_b[1], carry_z])
            if np.linalg.norm(target[:2] - grip[:2]) < 0.006 or self.phase_steps > 30:
                self._next("lower")
        if self.phase == "lower":
            target = np.array([cube_b[0], cube_b[1], place_z])
            if abs(grip[2] - place_z) < 0.006 or self.phase_steps > 20:
                self._next("release")
        if self.phase == "release":
            target = grip
            if self.phase_steps > self.open_steps:
                self._next("retreat")
        if self.phase == "retreat":
            target = np.array([grip[0], grip[1], carry_z + 0.05])
        translation = np.clip(self.gain * (target - grip) / OSC_MAX_TRANSLATION_M, -1.0, 1.0)
        return np.concatenate([translation, [1.0 if self.gripper_closed else -1.0]])


def env_action(action4: np.ndarray) -> np.ndarray:
    """OSC_POSE's 7-D action from a 4-D ``[dx, dy, dz, gripper]`` one (orientation deltas 0)."""
    a = np.asarray(action4, dtype=np.float64)
    return np.concatenate([np.clip(a[:3], -1, 1), np.zeros(3), [1.0 if a[3] > 0 else -1.0]])


def success(env: Any) -> bool:
    """Stack's own success check (cube A on cube B, released), through aimbot.sim.compat."""
    from aimbot.sim.compat import check_success

    return check_success(env)


EXPERT_KEYS = ("robot0_eef_pos", "cubeA_pos", "cubeB_pos")


def expert_state(env: Any) -> dict[str, np.ndarray]:
    """The privileged state the expert reads: the current values of robosuite's observables (no render)."""
    return {key: np.asarray(env._observables[key].obs) for key in EXPERT_KEYS}


def stacked_images(obs: Mapping[str, Any]) -> np.ndarray:
    """``(2, H, W, 3)`` uint8: the fixed then the wrist camera image, as the env lays them out."""
    return np.stack([np.asarray(obs[key]) for key in IMAGE_KEYS])


@dataclass(frozen=True)
class Demos:
    """Demonstrations: per frame the images of every condition, the expert's 4-D action and its episode.

    Attributes:
        images: ``{condition: (N, 2, H, W, 3) uint8}``.
        actions: ``(N, 4)`` float32, the clean expert action (labels; the executed one may be perturbed).
        episode: ``(N,)`` int, demo index of each frame.
        successes: per recorded attempt, whether the expert stacked (failed attempts are dropped).
        seconds: wall seconds of recording.
    """

    images: dict[str, np.ndarray]
    actions: np.ndarray
    episode: np.ndarray
    successes: list[bool]
    seconds: float


def begin_episode(augmenter: Any) -> None:
    """What ``AimBotObservationWrapper.reset`` does to its augmenter: ``new_episode()`` where the wrapper has
    it (it also clears the trajectory and chunk of the extra cues), else forgetting the last gripper action."""
    if hasattr(augmenter, "new_episode"):
        augmenter.new_episode()
    else:
        augmenter.last_gripper_action = None


def record_demos(
    scene: SceneConfig,
    n_demos: int,
    seed: int = 10_000,
    noise_std: float = 0.3,
    max_steps: int = 90,
    log: Callable[[str], None] = print,
) -> Demos:
    """Record ``n_demos`` successful expert episodes (initial states from seeds ``seed, seed+1, ...``).

    Executed translations get Gaussian noise of ``noise_std`` (action units) on every other episode (DART-style
    recovery data); labels stay the expert's clean action. Each frame's cues are drawn for the ``aimbot`` and
    ``random`` conditions by ``AimBotObservationWrapper.observation`` of wrappers around the same env (the
    code that draws them at evaluation), after ``augmenter.record_action`` of the executed action, exactly as
    the wrapper's ``step`` does.
    """
    start = time.perf_counter()
    env = make_scene(scene)
    base = gym_env(env)
    drawers = {c: condition_env(env, c, scene) for c in CONDITIONS if c != "plain"}
    images: dict[str, list[np.ndarray]] = {c: [] for c in CONDITIONS}
    actions: list[np.ndarray] = []
    episode: list[int] = []
    successes: list[bool] = []
    attempt = 0
    noise_rng = np.random.default_rng(seed)
    try:
        while sum(successes) < n_demos:
            if attempt > 3 * n_demos + 10:
                raise RuntimeError(f"the expert stacked only {sum(successes)} of {attempt} attempts")
            seed_next_reset(env, seed + attempt)
            raw, _ = base.reset()
            full = expert_state(env)
            for drawer in drawers.values():
                begin_episode(drawer.augmenter)
            expert = StackExpert()
            noisy = attempt % 2 == 1
            ep_images: dict[str, list[np.ndarray]] = {c: [] for c in CONDITIONS}
            ep_actions: list[np.ndarray] = []
            done = False
            for _ in range(max_steps):
                ep_images["plain"].append(stacked_images(raw))
                for condition, drawer in drawers.items():
                    ep_images[condition].append(stacked_images(drawer.observation(raw)))
                label = expert(full)
                ep_actions.append(label.astype(np.float32))
                executed = label.copy()
                if noisy:
                    executed[:3] += noise_rng.normal(0.0, noise_std, 3)
                action = env_action(executed)
                for drawer in drawers.values():
                    drawer.augmenter.record_action(action)
                raw, _, _, _, _ = base.step(action)
                full = expert_state(env)
                if success(env) and expert.phase == "retreat":
                    done = True
                    break
            successes.append(done)
            if done:
                for condition in CONDITIONS:
                    images[condition] += ep_images[condition]
                actions += ep_actions
                episode += [sum(successes) - 1] * len(ep_actions)
            attempt += 1
            log(f"demo attempt {attempt}: {'ok' if done else 'FAILED'} ({len(ep_actions)} steps, "
                f"{sum(successes)}/{n_demos} kept, {time.perf_counter() - start:.0f} s)")  # fmt: skip
    finally:
        env.close()
    return Demos(
        images={c: np.stack(v) for c, v in images.items()},
        actions=np.stack(actions),
        episode=np.asarray(episode),
        successes=successes,
        seconds=time.perf_counter() - start,
    )


@dataclass(frozen=True)
class EpisodeResult:
    """One closed-loop episode.

    Attributes:
        seed: initial-state seed.
        success: Stack's success check passed (the episode stops there).
        steps: control steps run.
        grasped: cube A was ever held between the fingers (robosuite's grasp check).
        lifted: cube A was ever more than 4 cm above the table (Stack's lift stage).
        min_lifted_xy_m: smallest horizontal distance of cube A's centre from cube B's while lifted, metres
            (None when never lifted): how well the policy aligned the cube above the target.
    """

    seed: int
    success: bool
    steps: int
    grasped: bool = False
    lifted: bool = False
    min_lifted_xy_m: float | None = None


def progress(env: Any) -> tuple[bool, bool, float | None]:
    """``(grasped, lifted, xy distance of A from B if lifted)`` of Stack's current state (its reward stages)."""
    grasped = bool(env._check_grasp(gripper=env.robots[0].gripper, object_geoms=env.cubeA))
    cube_a = env.sim.data.body_xpos[env.cubeA_body_id]
    cube_b = env.sim.data.body_xpos[env.cubeB_body_id]
    lifted = bool(cube_a[2] > env.table_offset[2] + 0.04)
    return grasped, lifted, float(np.linalg.norm(cube_a[:2] - cube_b[:2])) if lifted else None


def evaluate(
    env: Any,
    condition: str,
    scene: SceneConfig,
    act: Callable[[np.ndarray], np.ndarray],
    episode_seeds: list[int],
    log: Callable[[str], None] = print,
) -> list[EpisodeResult]:
    """Run ``act`` (``(2, H, W, 3)`` uint8 images -> 4-D action) closed loop in the condition's env for each
    initial-state seed; an episode ends on Stack's success check or at ``scene.horizon`` steps."""
    wrapped = condition_env(env, condition, scene)
    results = []
    for episode_seed in episode_seeds:
        seed_next_reset(env, episode_seed)
        obs, _ = wrapped.reset()
        ok, steps, grasped, lifted, min_xy = False, 0, False, False, None
        for steps in range(1, scene.horizon + 1):  # noqa: B007 - steps is reported
            obs, _, _, _, _ = wrapped.step(env_action(act(stacked_images(obs))))
            now_grasped, now_lifted, xy = progress(env)
            grasped, lifted = grasped or now_grasped, lifted or now_lifted
            if xy is not None:
                min_xy = xy if min_xy is None else min(min_xy, xy)
            if success(env):
                ok = True
                break
        results.append(EpisodeResult(episode_seed, ok, steps, grasped, lifted, min_xy))
        distance = "-" if min_xy is None else f"{min_xy * 100:.1f} cm"
        log(f"  {condition} episode seed {episode_seed}: {'success' if ok else 'fail'} in {steps} steps "
            f"(grasped {grasped}, lifted {lifted}, min xy {distance})")  # fmt: skip
    return results
