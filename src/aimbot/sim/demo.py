"""``aimbot demo``: a scripted approach-grasp-lift in robosuite with AimBot cues on every frame.

Writes an mp4 (top row raw, bottom row augmented; fixed camera left, wrist camera right) and a contact
sheet PNG (raw vs augmented at several time steps).
"""

from __future__ import annotations

import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from aimbot.errors import fail
from aimbot.sim.envs import make_env

# The runtime at the defaults is stated once, in aimbot.sim.cli.DEFAULT_RUNTIME; the scripted grasp lifts the
# cube by step ~60 and holds it.
DEFAULT_STEPS = 100
DEFAULT_CAMERAS = ("agentview", "robot0_eye_in_hand")
# OSC_POSE maps an action of 1 to 0.05 m / 0.5 rad per step (robosuite's default Panda controller).
OSC_MAX_TRANSLATION_M = 0.05
OSC_MAX_ROTATION_RAD = 0.5
# Hand-body orientation with the gripper's +z pointing straight down (robosuite's Panda home pose).
POINT_DOWN = np.array([[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]])


@dataclass(frozen=True)
class DemoConfig:
    """Settings of :func:`run_demo`.

    Attributes:
        task: robosuite environment (``Lift``, ``Stack``, ``PickPlaceCan``, ...); Panda robot.
        scene: a LIBERO scene instead, ``"<suite>:<task_id>"`` (e.g. ``"libero_spatial:0"``; needs LIBERO):
            the task's first benchmark initial state, the script grasps its first object of interest.
        style: a style preset name or ``+``-combination with extra cues (``"default+trajectory+axes"``,
            ``aimbot styles`` lists them), drawn by the closed-loop wrappers' augmenter: the trajectory cue
            draws the episode's past end-effector positions; a chunk cue draws nothing (the scripted
            controller predicts no action chunk).
        width, height: render size of both cameras, pixels.
        steps: control steps (20 Hz).
        out: output folder.
        cameras: fixed camera then wrist camera.
        sheet_frames: time steps shown in the contact sheet.
        seed: scene seed.
        view: also log the run to a rerun recording ``<out>/<stem>.rrd`` (:mod:`aimbot.viewer`; needs rerun-sdk).
    """

    task: str = "Lift"
    scene: str | None = None
    style: str = "default"
    width: int = 256
    height: int = 256
    steps: int = DEFAULT_STEPS
    out: str | Path = "aimbot_demo"
    cameras: tuple[str, str] = DEFAULT_CAMERAS
    sheet_frames: int = 5
    seed: int = 0
    view: bool = False


@dataclass(frozen=True)
class DemoResult:
    """Files written by :func:`run_demo`, steps run, whether the task's own success check passed at the end
    (Lift: the cube is lifted; the script does not stack or place), wall seconds, the rerun recording (``view``),
    the phase the scripted controller ended in (``approach``, ``descend``, ``grasp`` or ``lift``)."""

    video: Path
    sheet: Path
    steps: int
    success: bool
    seconds: float
    recording: Path | None = None
    final_phase: str = "lift"


def object_position(obs: Mapping[str, Any], key: str | None = None) -> np.ndarray:
    """Position ``(3,)`` of the object to grasp: ``obs[key]``, or the first ``<object>_pos`` key that is not
    the robot's."""
    if key is not None:
        return np.asarray(obs[key], dtype=np.float64)
    for key, value in obs.items():
        if key.endswith("_pos") and not key.startswith(("robot", "gripper_to")) and np.shape(value) == (3,):
            return np.asarray(value, dtype=np.float64)
    raise fail("obs", "has no <object>_pos key", "use a task with an object (Lift, Stack, PickPlaceCan)")


def rotation_error(current: np.ndarray, target: np.ndarray) -> np.ndarray:
    """Axis-angle ``(3,)`` (world frame, radians) rotating ``current`` onto ``target`` (both ``(3, 3)``)."""
    from robosuite.utils.transform_utils import mat2quat, quat2axisangle

    return np.asarray(quat2axisangle(mat2quat(target @ current.T)))


@dataclass
class ScriptedGrasp:
    """Proportional controller for OSC_POSE: approach above the object, descend, close, lift.

    Each phase drives the grip site to a target with ``action = clip(gain * error / max_step, -1, 1)`` and
    keeps the gripper pointing straight down; the gripper command is -1 (open) until the grasp phase.
    """

    gain: float = 0.6
    hover_m: float = 0.08
    lift_m: float = 0.15
    close_steps: int = 8
    object_key: str | None = None
    phase: str = "approach"
    phase_steps: int = 0
    grasp_target: np.ndarray | None = None

    @property
    def gripper_open(self) -> bool:
        """Whether the last command opened the gripper."""
        return self.phase in ("approach", "descend")

    def __call__(self, obs: Mapping[str, Any]) -> np.ndarray:
        """The 7-vector action for ``obs``; advances the phase."""
        from robosuite.utils.transform_utils import quat2mat

        position = np.asarray(obs["robot0_eef_pos"], dtype=np.float64)
        target_object = object_position(obs, self.object_key)
        self.phase_steps += 1
        if self.phase == "approach":
            target = target_object + [0.0, 0.0, self.hover_m]
            if np.linalg.norm(target - position) < 0.015 or self.phase_steps > 40:
                self.phase, self.phase_steps = "descend", 0
        if self.phase == "descend":
            target = target_object + [0.0, 0.0, -0.005]
            if abs(position[2] - target[2]) < 0.01 or self.phase_steps > 30:
                self.phase, self.phase_steps = "grasp", 0
                self.grasp_target = position.copy()
        if self.phase == "grasp":
            target = self.grasp_target if self.grasp_target is not None else position
            if self.phase_steps > self.close_steps:
                self.phase, self.phase_steps = "lift", 0
        if self.phase == "lift":
            base = self.grasp_target if self.grasp_target is not None else position
            target = base + [0.0, 0.0, self.lift_m]
        translation = np.clip(self.gain * (target - position) / OSC_MAX_TRANSLATION_M, -1.0, 1.0)
        current = quat2mat(np.asarray(obs["robot0_eef_quat"], dtype=np.float64))
        rotation = np.clip(self.gain * rotation_error(current, POINT_DOWN) / OSC_MAX_ROTATION_RAD, -1.0, 1.0)
        return np.concatenate([translation, rotation, [-1.0 if self.gripper_open else 1.0]])


@dataclass(frozen=True)
class OpenAs:
    """Open rule of a scripted run: the gripper state the script last commanded."""

    is_open: bool

    def __call__(self, obs: Mapping[str, Any]) -> bool:
        """``is_open``, whatever ``obs`` says."""
        return self.is_open


def contact_sheet(raw: Sequence[Sequence[np.ndarray]], augmented: Sequence[Sequence[np.ndarray]],
                  labels: Sequence[str], cameras: Sequence[str]) -> np.ndarray:  # fmt: skip
    """Grid image: one row per time step, ``raw[i][c] | augmented[i][c]`` per camera ``c``, labelled.

    Convention:
        Top-down ``(H, W, 3)`` uint8 images; the label (e.g. ``"t=12"``) is written in the row's
        first cell, the column headers in a strip above.
    """
    from PIL import Image, ImageDraw

    from aimbot.sim.video import tile

    rows = []
    for i, label in enumerate(labels):
        cells = []
        for raw_image, aug_image in zip(raw[i], augmented[i], strict=True):
            cells += [raw_image, aug_image]
        row = Image.fromarray(tile([cells], gap=4))
        ImageDraw.Draw(row).text((4, 4), label, fill=(255, 255, 255))
        rows.append([np.asarray(row)])
    grid = tile(rows, gap=4)
    header = Image.new("RGB", (grid.shape[1], 16), (0, 0, 0))
    draw = ImageDraw.Draw(header)
    cell_w = raw[0][0].shape[1] + 4
    for c, camera in enumerate(cameras):
        draw.text(((2 * c) * cell_w + 4, 2), f"{camera} raw", fill=(255, 255, 255))
        draw.text(((2 * c + 1) * cell_w + 4, 2), f"{camera} AimBot", fill=(255, 255, 255))
    return np.concatenate([np.asarray(header), grid], axis=0)


def run_demo(config: DemoConfig, progress: bool = True) -> DemoResult:
    """Run the scripted episode, augment both cameras every step, write the mp4 and the contact sheet."""
    from aimbot.cues import CueStack
    from aimbot.io import output_file

    if config.steps < 1:
        raise fail("--steps", f"is {config.steps}", "pass at least 1")
    if config.width < 8 or config.height < 8:
        raise fail("--size", f"is {config.width}x{config.height}", "pass at least 8x8 pixels")
    CueStack.resolve(config.style)  # an unknown preset or combination stops here, before the simulator starts
    start = time.perf_counter()
    out = Path(config.out)
    name = config.task if config.scene is None else config.scene.replace(":", "_")
    stem = f"{name.lower()}_{config.style}"
    video_path, sheet_path = out / f"{stem}.mp4", out / f"{stem}_sheet.png"
    output_file(video_path, "--out", (".mp4",))  # a file, a path under a file, a too-long name: before any work
    output_file(sheet_path, "--out")
    recording_path = out / f"{stem}.rrd"
    if config.view:
        from aimbot.viewer.recording import import_rerun

        output_file(recording_path, "--out", (".rrd",))
        import_rerun("--view")
    # The simulator comes in only once the arguments are known good: importing robosuite prints its own
    # warnings, which must not stand before a one-line error.
    from tqdm import tqdm

    from aimbot.kernels import announce_compilation
    from aimbot.sim.compat import check_success
    from aimbot.sim.orientation import robosuite_orientation
    from aimbot.sim.video import VideoWriter, tile, write_png
    from aimbot.sim.wrappers import AugmentConfig, ObservationAugmenter

    out.mkdir(parents=True, exist_ok=True)
    if config.scene is None:
        env = make_env(config.task, config.cameras, config.width, config.height, seed=config.seed)
        object_key, initial_state = None, None
    else:
        env, object_key, initial_state = libero_scene(config)
    orientation = robosuite_orientation()
    views = {config.cameras[0]: "fixed", config.cameras[1]: "wrist"}
    controller = ScriptedGrasp(object_key=object_key)
    # The wrappers' augmenter keeps the episode's pose history for a stack's trajectory cue; the gripper is
    # drawn as the script last commanded it.
    augmenter = ObservationAugmenter(
        AugmentConfig(views=views, style=config.style, orientation=orientation,
                      open_rule=lambda _obs: controller.gripper_open)
    )  # fmt: skip
    sheet_steps = set(np.linspace(0, config.steps, max(1, config.sheet_frames)).round().astype(int).tolist())
    sheet_raw: list[list[np.ndarray]] = []
    sheet_aug: list[list[np.ndarray]] = []
    labels: list[str] = []
    success = False
    recorder = None
    if config.view:
        from aimbot.sim.obs import ee_from_obs, views_from_obs
        from aimbot.viewer.episode import TrackRecorder

        recorder = TrackRecorder(f"aimbot demo {name}", f"drawn by aimbot demo with style {config.style!r}")
    if progress:
        announce_compilation()  # before the bar, which would otherwise sit at 0 while the first frame compiles
    bar = tqdm(total=config.steps, desc=f"aimbot demo {name}", unit="step", disable=not progress)
    try:
        obs = env.reset()
        if initial_state is not None:
            obs = env.set_init_state(initial_state)
        with VideoWriter(video_path, fps=20) as writer:
            for t in range(config.steps + 1):  # frames 0..steps: the first before any step, one after each
                augmented = augmenter(env, obs)
                raw = [np.ascontiguousarray(orientation.to_top_down(obs[f"{c}_image"])) for c in config.cameras]
                aug = [np.ascontiguousarray(orientation.to_top_down(augmented[f"{c}_image"])) for c in config.cameras]
                writer.write(tile([raw, aug]))
                if recorder is not None:  # before the step: the views read the camera poses from the sim now
                    recorder.add(views_from_obs(env, obs, views, orientation),
                                 ee_from_obs(obs, open_rule=OpenAs(controller.gripper_open)),
                                 dict(zip(config.cameras, aug, strict=True)))  # fmt: skip
                if t in sheet_steps:
                    sheet_raw.append(raw)
                    sheet_aug.append(aug)
                    labels.append(f"t={t} {controller.phase}")
                if t == config.steps:
                    break
                obs, _, _, _ = env.step(controller(obs))
                bar.update(1)
        success = check_success(env)
    finally:
        bar.close()
        env.close()
    write_png(sheet_path, contact_sheet(sheet_raw, sheet_aug, labels, config.cameras))
    recording = None
    if recorder is not None:
        from aimbot.viewer.recording import write_recording

        recording = write_recording(recorder.track(), recording_path)
    return DemoResult(video_path, sheet_path, config.steps, success, time.perf_counter() - start, recording,
                      controller.phase)  # fmt: skip


def libero_scene(config: DemoConfig) -> tuple[Any, str, np.ndarray]:
    """LIBERO env of ``config.scene`` (``"<suite>:<task_id>"``) rendering ``config.cameras`` with depth, the
    ``<object>_pos`` key of its first object of interest, and the task's first benchmark initial state."""
    from aimbot.sim.libero import libero_tasks

    suite, _, task_id = str(config.scene).partition(":")
    if not task_id.isdigit():
        raise fail("--task", f"is {config.scene!r}", "pass <suite>:<task id>, e.g. libero_spatial:0")
    if config.width != config.height:
        raise fail("--size", f"is {config.width}x{config.height}", "LIBERO scenes render square images, e.g. 256")
    task = libero_tasks(suite, [int(task_id)], resolution=config.width)[0]
    env = task.make_env()
    env.seed(config.seed)
    return env, f"{env.obj_of_interest[0]}_pos", np.asarray(task.initial_states[0])
