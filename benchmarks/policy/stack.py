"""robosuite "Stack-place" through aimbot's sim layer: the scene, a scripted privileged expert that grasps and lifts
cube A with the cameras off, the hand-off to the policy (carry, align, lower, release), demonstrations and probe
episodes with the cues of every condition drawn by the project's wrappers, and closed-loop evaluation.

The policy sees images only and acts with 4-D actions (end-effector translation, gripper); the orientation part of
OSC_POSE's 7-D action stays 0 for the expert and the policy alike.
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import time
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

os.environ.setdefault("MUJOCO_GL", "osmesa")
os.environ.setdefault("PYOPENGL_PLATFORM", "osmesa")

TASK = "Stack"
FIXED_CAMERA, WRIST_CAMERA = "agentview", "robot0_eye_in_hand"
CAMERAS = (FIXED_CAMERA, WRIST_CAMERA)
IMAGE_KEYS = tuple(f"{c}_image" for c in CAMERAS)
# Which views carry cues in each condition: the same style on the same frames, only the views differ.
CONDITION_VIEWS: dict[str, dict[str, str]] = {
    "plain": {},
    "aimbot": {FIXED_CAMERA: "fixed", WRIST_CAMERA: "wrist"},
    "random": {FIXED_CAMERA: "fixed", WRIST_CAMERA: "wrist"},
    "fixed_only": {FIXED_CAMERA: "fixed"},
    "wrist_only": {WRIST_CAMERA: "wrist"},
}
CONDITIONS = tuple(CONDITION_VIEWS)
# OSC_POSE maps an action of 1 to 0.05 m per control step (robosuite's default Panda controller).
OSC_MAX_TRANSLATION_M = 0.05
# Stack's cube half sizes (robosuite 1.5: cubeA 0.02 m, cubeB 0.025 m).
CUBE_A_HALF_M, CUBE_B_HALF_M = 0.02, 0.025
# Cube A's centre below this height above the table: it lies on the table again (dropped, the episode ends).
DROPPED_BELOW_M = CUBE_A_HALF_M + 0.01
# Expert phases the policy takes over at and those of the probe's two targets.
POLICY_PHASES = ("carry", "lower", "release", "retreat")
APPROACH_PHASES = ("approach", "descend")
PLACE_PHASES = ("carry", "lower")


@dataclass(frozen=True)
class SceneConfig:
    """The simulated scene.

    Attributes:
        size: square render size of both cameras, pixels.
        control_freq: control steps per second (10 Hz halves the steps of robosuite's 20 Hz default: the
            rendering, not the physics, costs the time).
        horizon: policy steps per episode after the hand-off.
        success_hold_steps: Stack's success check must hold this many consecutive steps.
        cue_reference_px: ``Style.reference_size_px`` of the drawn cues: the default style's pixel sizes hold at
            this image size and scale with ``size / cue_reference_px``.
    """

    size: int = 64
    control_freq: int = 10
    horizon: int = 40
    success_hold_steps: int = 5
    cue_reference_px: int = 80


def condition_style(condition: str, scene: SceneConfig) -> Any:
    """The aimbot Style of a condition (None for ``plain``): the misaligned ``random`` control preset for
    ``random``, else the default preset, both rescaled to the training resolution through ``reference_size_px``."""
    import aimbot

    if condition == "plain":
        return None
    preset = "random" if condition == "random" else "default"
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


def camera_observables(env: Any) -> list[str]:
    """Names of the env's camera observables (RGB and depth of every camera)."""
    return [f"{c}_{kind}" for c in CAMERAS for kind in ("image", "depth") if f"{c}_{kind}" in env._observables]


@contextlib.contextmanager
def cameras_off(env: Any) -> Iterator[None]:
    """Within the block, ``env.step`` renders no camera (the expert's part of an episode needs none, and
    rendering is what costs the time); the cameras are on again after it."""
    names = camera_observables(env)
    for name in names:
        env.modify_observable(name, "enabled", False)
    try:
        yield
    finally:
        for name in names:
            env.modify_observable(name, "enabled", True)


def gym_env(env: Any) -> Any:
    """robosuite's GymWrapper keeping the two camera images (the policy's whole input)."""
    from robosuite.wrappers import GymWrapper

    return GymWrapper(env, keys=list(IMAGE_KEYS), flatten_obs=False)


def condition_env(base: Any, condition: str, scene: SceneConfig) -> Any:
    """The env a condition's policy sees: the GymWrapper ``base`` (plain) or aimbot's ``AimBotObservationWrapper``
    over it drawing that condition's style on that condition's views every step."""
    from aimbot.sim import AimBotObservationWrapper, AugmentConfig

    if condition == "plain":
        return base
    config = AugmentConfig(views=CONDITION_VIEWS[condition], style=condition_style(condition, scene))
    return AimBotObservationWrapper(base, config)


@dataclass
class StackExpert:
    """Scripted privileged expert: reads the cube positions from the simulator state.

    Phases: above cube A, down, close, up, above cube B (carry), down until A rests just above B (lower), open
    (release), up (retreat). Each phase drives the grip site to a target with ``clip(gain * error / 0.05 m, -1, 1)``.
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


def sim_positions(env: Any) -> dict[str, np.ndarray]:
    """World positions (metres) of the grip site and both cube centres, read from the simulator now."""
    data = env.sim.data
    return {
        "eef": np.array(data.site_xpos[env.robots[0].eef_site_id["right"]], dtype=np.float64),
        "cube_a": np.array(data.body_xpos[env.cubeA_body_id], dtype=np.float64),
        "cube_b": np.array(data.body_xpos[env.cubeB_body_id], dtype=np.float64),
    }


def state_hash(env: Any) -> str:
    """SHA-256 (first 16 hex digits) of the simulator's full state (time, qpos, qvel, act): equal hashes are the
    same initial state, bit for bit."""
    return hashlib.sha256(np.asarray(env.sim.get_state().flatten(), dtype=np.float64).tobytes()).hexdigest()[:16]


def stacked_images(obs: Mapping[str, Any]) -> np.ndarray:
    """``(2, H, W, 3)`` uint8: the fixed then the wrist camera image, as the env lays them out."""
    return np.stack([np.asarray(obs[key]) for key in IMAGE_KEYS])


def cube_a_dropped(env: Any) -> bool:
    """Cube A lies on the table again (its centre within ``DROPPED_BELOW_M`` of the table top)."""
    return bool(env.sim.data.body_xpos[env.cubeA_body_id][2] < env.table_offset[2] + DROPPED_BELOW_M)


@dataclass
class Handoff:
    """The state at which the policy takes over: the expert has grasped cube A and lifted it to carry height.

    Attributes:
        ok: the expert got there with cube A held (False: the state is not usable).
        state_hash: :func:`state_hash` at the hand-off.
        expert: the expert, in its ``carry`` phase (demonstrations continue with it).
        last_action: the expert's last executed 7-D action (the gripper command the cues' open rule reads).
        obs: the first observation with images (GymWrapper keys).
        steps: expert steps before the hand-off.
    """

    ok: bool
    state_hash: str
    expert: StackExpert
    last_action: np.ndarray
    obs: dict[str, Any] = field(default_factory=dict)
    steps: int = 0


def run_to_handoff(env: Any, episode_seed: int, max_steps: int = 80) -> Handoff:
    """Reset to the initial state of ``episode_seed`` and let the expert grasp and lift cube A, cameras off; then
    render the first observation."""
    seed_next_reset(env, episode_seed)
    expert = StackExpert()
    action = env_action(np.array([0.0, 0.0, 0.0, -1.0]))
    steps = 0
    with cameras_off(env):
        env.reset()
        while expert.phase not in POLICY_PHASES and steps < max_steps:
            action = env_action(expert(expert_state(env)))
            env.step(action)
            steps += 1
    held = bool(env._check_grasp(gripper=env.robots[0].gripper, object_geoms=env.cubeA))
    ok = expert.phase == "carry" and held and not cube_a_dropped(env)
    obs = env._get_observations(force_update=True)
    return Handoff(ok, state_hash(env), expert, action, {k: obs[k] for k in IMAGE_KEYS}, steps)


@dataclass(frozen=True)
class Frames:
    """Frames of expert episodes: per frame the images of every condition and what the labels need.

    Attributes:
        images: ``{condition: (N, 2, H, W, 3) uint8}``, fixed then wrist camera.
        actions: ``(N, 4)`` float32, the clean expert action (labels; the executed one may be perturbed).
        episode: ``(N,)`` int, episode index of each frame (0, 1, ... in recording order).
        phase: ``(N,)`` str, the expert's phase at the frame.
        eef, cube_a, cube_b: ``(N, 3)`` float32 world positions (metres) at the frame.
        seeds: initial-state seed of each kept episode.
        state_hashes: :func:`state_hash` of each kept episode at its first frame.
        attempts: episodes tried (failed ones are dropped).
        seconds: wall seconds of recording.
    """

    images: dict[str, np.ndarray]
    actions: np.ndarray
    episode: np.ndarray
    phase: np.ndarray
    eef: np.ndarray
    cube_a: np.ndarray
    cube_b: np.ndarray
    seeds: list[int]
    state_hashes: list[str]
    attempts: int
    seconds: float


def record_frames(
    scene: SceneConfig,
    n_episodes: int,
    seed: int,
    full_episode: bool,
    noisy_every: int = 0,
    noise_std: float = 0.3,
    max_steps: int = 90,
    log: Callable[[str], None] = print,
) -> Frames:
    """Record ``n_episodes`` successful expert episodes (initial states from seeds ``seed, seed+1, ...``).

    ``full_episode`` False (demonstrations): the expert grasps and lifts cube A with the cameras off and frames are
    recorded from the hand-off on, until Stack's success check has held ``scene.success_hold_steps`` steps.
    ``full_episode`` True (probe episodes): every frame from the reset, approach included. With ``noisy_every`` k > 0,
    every k-th episode adds Gaussian noise of ``noise_std`` (action units) to the executed translation after the
    hand-off (DART-style recovery data); labels stay the expert's clean action. Each frame's cues are drawn for
    every condition by ``AimBotObservationWrapper.observation`` of wrappers around the same env (the code that
    draws them at evaluation), after ``augmenter.record_action`` of the executed action, as its ``step`` does.
    """
    start = time.perf_counter()
    env = make_scene(scene)
    base = gym_env(env)
    drawers = {c: condition_env(base, c, scene) for c in CONDITIONS if c != "plain"}
    columns: dict[str, list[Any]] = {k: [] for k in ("actions", "episode", "phase", "eef", "cube_a", "cube_b")}
    images: dict[str, list[np.ndarray]] = {c: [] for c in CONDITIONS}
    seeds: list[int] = []
    hashes: list[str] = []
    attempt = 0
    noise_rng = np.random.default_rng(seed)
    try:
        while len(seeds) < n_episodes:
            if attempt > 3 * n_episodes + 10:
                raise RuntimeError(f"the expert succeeded in only {len(seeds)} of {attempt} attempts")
            episode_seed = seed + attempt
            attempt += 1
            for drawer in drawers.values():
                drawer.augmenter.new_episode()
            if full_episode:
                seed_next_reset(env, episode_seed)
                raw, _ = base.reset()
                expert = StackExpert()
                first_hash = state_hash(env)
            else:
                handoff = run_to_handoff(env, episode_seed)
                if not handoff.ok:
                    log(f"  seed {episode_seed}: expert lost cube A before the hand-off, skipped")
                    continue
                raw, expert, first_hash = handoff.obs, handoff.expert, handoff.state_hash
                for drawer in drawers.values():
                    drawer.augmenter.record_action(handoff.last_action)
            noisy = noisy_every > 0 and attempt % noisy_every == 0
            episode: dict[str, list[Any]] = {k: [] for k in [*columns, *CONDITIONS]}
            held = 0
            for _ in range(max_steps):
                episode["plain"].append(stacked_images(raw))
                for condition, drawer in drawers.items():
                    episode[condition].append(stacked_images(drawer.observation(raw)))
                positions = sim_positions(env)
                label = expert(expert_state(env))
                episode["phase"].append(expert.phase)  # the phase the label was chosen in
                episode["actions"].append(label.astype(np.float32))
                for key in ("eef", "cube_a", "cube_b"):
                    episode[key].append(positions[key].astype(np.float32))
                executed = label.copy()
                if noisy and expert.phase in POLICY_PHASES:
                    executed[:3] += noise_rng.normal(0.0, noise_std, 3)
                action = env_action(executed)
                for drawer in drawers.values():
                    drawer.augmenter.record_action(action)
                raw, _, _, _, _ = base.step(action)
                held = held + 1 if success(env) else 0
                if held >= scene.success_hold_steps or (expert.phase in POLICY_PHASES and cube_a_dropped(env)):
                    break
            done = held >= scene.success_hold_steps
            if done:
                index = len(seeds)
                seeds.append(episode_seed)
                hashes.append(first_hash)
                for condition in CONDITIONS:
                    images[condition] += episode[condition]
                for key in columns:
                    columns[key] += episode[key] if key != "episode" else [index] * len(episode["actions"])
            log(f"  episode seed {episode_seed}{' (noisy)' if noisy else ''}: {'ok' if done else 'FAILED'} "
                f"({len(episode['actions'])} frames, {len(seeds)}/{n_episodes} kept, "
                f"{time.perf_counter() - start:.0f} s)")  # fmt: skip
    finally:
        env.close()
    return Frames(
        images={c: np.stack(v) for c, v in images.items()},
        actions=np.stack(columns["actions"]),
        episode=np.asarray(columns["episode"], dtype=np.int64),
        phase=np.asarray(columns["phase"]),
        eef=np.stack(columns["eef"]),
        cube_a=np.stack(columns["cube_a"]),
        cube_b=np.stack(columns["cube_b"]),
        seeds=seeds,
        state_hashes=hashes,
        attempts=attempt,
        seconds=time.perf_counter() - start,
    )


def usable_states(env: Any, base_seed: int, count: int, log: Callable[[str], None] = print) -> list[int]:
    """The first ``count`` initial-state seeds from ``base_seed`` on at which the expert hands over with cube A
    held: evaluation and calibration states (the same list in every cell)."""
    seeds: list[int] = []
    candidate = base_seed
    while len(seeds) < count:
        if candidate > base_seed + 3 * count + 10:
            raise RuntimeError(f"the expert handed over only {len(seeds)} of {candidate - base_seed} states")
        if run_to_handoff(env, candidate).ok:
            seeds.append(candidate)
        else:
            log(f"  state seed {candidate}: expert lost cube A before the hand-off, not used")
        candidate += 1
    return seeds


@dataclass(frozen=True)
class EpisodeResult:
    """One closed-loop episode after the hand-off.

    Attributes:
        seed: initial-state seed.
        state_hash: :func:`state_hash` at the hand-off (equal across cells: checked in the analysis).
        success: Stack's success check held ``success_hold_steps`` consecutive steps (the episode stops there).
        steps: policy steps run.
        dropped: cube A fell back onto the table (the episode stops there).
        min_xy_m: smallest horizontal distance of cube A's centre from cube B's while A was above the table,
            metres: how well the policy aligned the cube over the target.
        released_xy_m: horizontal A-B distance when the gripper first opened, metres (None if it never did).
    """

    seed: int
    state_hash: str
    success: bool
    steps: int
    dropped: bool
    min_xy_m: float
    released_xy_m: float | None


def evaluate(
    env: Any,
    condition: str,
    scene: SceneConfig,
    actor: Any,
    episode_seeds: list[int],
    log: Callable[[str], None] = print,
) -> list[EpisodeResult]:
    """Run ``actor`` (``(2, H, W, 3)`` uint8 images -> 4-D action, ``reset()`` per episode) closed loop in the
    condition's env from the hand-off of each initial-state seed; an episode ends when the success check has held
    ``scene.success_hold_steps`` steps, when cube A is dropped or at ``scene.horizon`` steps."""
    base = gym_env(env)
    wrapped = condition_env(base, condition, scene)
    results = []
    for episode_seed in episode_seeds:
        handoff = run_to_handoff(env, episode_seed)
        if not handoff.ok:
            raise RuntimeError(f"initial state {episode_seed}: the expert no longer hands over (not deterministic)")
        obs = handoff.obs
        if condition != "plain":
            wrapped.augmenter.new_episode()
            wrapped.augmenter.record_action(handoff.last_action)
            obs = wrapped.observation(obs)
        actor.reset()
        held, steps, dropped, min_xy, released_xy = 0, 0, False, float("inf"), None
        for steps in range(1, scene.horizon + 1):  # noqa: B007 - steps is reported
            action = env_action(actor(stacked_images(obs)))
            obs, _, _, _, _ = wrapped.step(action)
            positions = sim_positions(env)
            xy = float(np.linalg.norm(positions["cube_a"][:2] - positions["cube_b"][:2]))
            min_xy = min(min_xy, xy)
            if released_xy is None and action[-1] < 0:
                released_xy = xy
            held = held + 1 if success(env) else 0
            dropped = cube_a_dropped(env)
            if held >= scene.success_hold_steps or dropped:
                break
        ok = held >= scene.success_hold_steps
        results.append(EpisodeResult(episode_seed, handoff.state_hash, ok, steps, dropped, min_xy, released_xy))
        log(f"  {condition} state {episode_seed}: {'success' if ok else 'dropped' if dropped else 'fail'} in "
            f"{steps} steps (closest A-B {min_xy * 100:.1f} cm)")  # fmt: skip
    return results


FRAME_COLUMNS = ("actions", "episode", "phase", "eef", "cube_a", "cube_b")


def save_frames(frames: Frames, path: Any) -> None:
    """Write ``frames`` to the ``.npz`` file ``path`` atomically (a temporary file renamed at the end)."""
    import json
    from pathlib import Path

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    meta = {"seeds": frames.seeds, "state_hashes": frames.state_hashes, "attempts": frames.attempts,
            "seconds": frames.seconds}  # fmt: skip
    tmp = path.with_name(path.stem + ".tmp.npz")
    np.savez(tmp, meta=json.dumps(meta), **{k: getattr(frames, k) for k in FRAME_COLUMNS},
             **{f"images_{c}": v for c, v in frames.images.items()})  # fmt: skip
    tmp.replace(path)


def load_frames(paths: list[Any], conditions: tuple[str, ...] = CONDITIONS) -> Frames:
    """The frames of one or more :func:`save_frames` files, concatenated in order (episode indices renumbered
    to follow on), with the images of ``conditions`` only (each condition's are large)."""
    import json

    parts = [np.load(p) for p in paths]
    metas = [json.loads(str(part["meta"])) for part in parts]
    offsets = np.cumsum([0] + [len(m["seeds"]) for m in metas])
    return Frames(
        images={c: np.concatenate([part[f"images_{c}"] for part in parts]) for c in conditions},
        actions=np.concatenate([part["actions"] for part in parts]),
        episode=np.concatenate([part["episode"] + offset for part, offset in zip(parts, offsets, strict=False)]),
        phase=np.concatenate([part["phase"] for part in parts]),
        eef=np.concatenate([part["eef"] for part in parts]),
        cube_a=np.concatenate([part["cube_a"] for part in parts]),
        cube_b=np.concatenate([part["cube_b"] for part in parts]),
        seeds=[s for m in metas for s in m["seeds"]],
        state_hashes=[h for m in metas for h in m["state_hashes"]],
        attempts=sum(m["attempts"] for m in metas),
        seconds=sum(m["seconds"] for m in metas),
    )
