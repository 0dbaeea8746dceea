"""Where the presets ``official_libero`` and ``official_libero_regen`` put each cue, against the official AimBot
LIBERO renderer (openvla-mini's ``experiments/robot/libero/reticle_builder.py``, transcribed in
tests/official_source.py), on real libero_spatial frames (issue 21 item 6).

Runs in the LIBERO venv:

    MUJOCO_GL=osmesa nice -n 10 .venv-libero/bin/python benchmarks/bench_official_agreement.py
        [--tasks 0 1 2 3 4 5] [--frames-per-task 14] [--refresh]

Frames: for each task, the scripted expert (:func:`aimbot.sim.libero_expert.run_expert`, physics only, from the
task's first benchmark initial state after the 10 settle steps) picks, grasps, carries and places; its
states at ``--frames-per-task`` evenly spaced steps from the last settle step to the end are rendered at
256x256 (``set_init_state``: one render per frame). Each frame keeps both inputs: aimbot's (``views_from_obs``,
``ee_from_obs`` with ``aimbot_libero_open_rule``) and the official ones, prepared as
``regenerate_libero_dataset_reticle.py`` prepares them (``np.flipud`` of the observations,
``get_real_depth_map``, ``inv(get_camera_extrinsic_matrix)``, ``get_camera_intrinsic_matrix``, the eef pose and
finger qpos). They are cached in benchmarks/cache/ (git-ignored); ``--refresh`` records them again.

Each frame's agentview and wrist view are drawn by each preset (``aimbot.shooting_line`` / ``aimbot.reticle``)
and by the transcription at the constants the preset names (below), on a black image so that every cue is
read off the pixels the same way for both drawings: the EE dot and the reticle's centre dot as the centroid of
the pixels of exactly the dot colour, the line end as the line-coloured pixel (at least half strength) farthest
from the dot, each reticle arm's two ends as its nearest and farthest arm pixels from the centre. The same
reading of the transcription's drawing is checked against the points it drew with (``reader error``).
"""

from __future__ import annotations

import argparse
import datetime
import os
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent / "tests"))

from official_source import (  # noqa: E402
    OFFICIAL_CONSTANTS,
    TIE_PX,
    FixedReading,
    WristReading,
    distance,
    exact_fixed,
    exact_wrist,
    official_fixed_cue,
    official_gripper_open,
    official_inputs,
    official_wrist_cue,
    read_fixed,
    read_wrist,
)

CACHE_DIR = HERE / "cache"
SUITE = "libero_spatial"
SIZE = 256
FIXED, WRIST = "agentview", "robot0_eye_in_hand"
SETTLE_STEPS = 10  # the regeneration script's settle steps
# Criteria of the issue: (quantity, pixels); a quantity agrees on a frame when both drawings lack it or both
# have it within that distance.
CRITERIA = (("EE dot", 1.0), ("line end", 2.0), ("reticle centre", 1.0), ("reticle arm ends", 1.0))
OFFICIAL_PARTS = ("rgb", "depth", "extrinsics", "intrinsics")  # official_inputs' order
POSE_KEYS = ("robot0_eef_pos", "robot0_eef_quat", "robot0_gripper_qpos")


# ------------------------------------------------------------------------------------------------ frames


def record_frames(task_ids: list[int], per_task: int) -> dict[str, np.ndarray]:
    """Render the frames (see the module docstring); arrays stacked over frames."""
    from aimbot.sim.gl import configure_headless_gl
    from aimbot.sim.libero import LIBERO_CAMERAS, libero_tasks
    from aimbot.sim.libero_data import bddl_path
    from aimbot.sim.libero_expert import make_physics_env, run_expert
    from aimbot.sim.obs import views_from_obs

    configure_headless_gl()
    columns: dict[str, list[np.ndarray]] = {}

    def keep(name: str, value: np.ndarray) -> None:
        columns.setdefault(name, []).append(np.asarray(value))

    for task in libero_tasks(SUITE, task_ids=task_ids, resolution=SIZE):
        started = time.perf_counter()
        physics = make_physics_env(str(bddl_path(SUITE, task.task_id)))
        try:
            episode = run_expert(physics, task.initial_states[0], settle_steps=SETTLE_STEPS)
            physics.reset()
            physics.set_init_state(task.initial_states[0])
            states = []
            for action in episode.actions:
                physics.step(action.tolist())
                states.append(physics.sim.get_state().flatten())
        finally:
            physics.close()
        chosen = np.linspace(SETTLE_STEPS - 1, len(states) - 1, per_task).round().astype(int)
        env = task.make_env()
        try:
            env.reset()
            for step in chosen:
                obs = env.set_init_state(states[step])
                views = views_from_obs(env, obs, LIBERO_CAMERAS)
                keep("task", task.task_id)
                keep("step", step)
                for key in POSE_KEYS:
                    keep(key, obs[key])
                for name in (FIXED, WRIST):
                    view = views[name]
                    keep(f"{name}/depth", view.depth)
                    keep(f"{name}/K", view.camera.K)
                    keep(f"{name}/cam_from_world", view.camera.cam_from_world)
                    for part, value in zip(OFFICIAL_PARTS, official_inputs(env, obs, name), strict=True):
                        keep(f"{name}/official_{part}", value)
                    keep(f"{name}/rgb", view.rgb)
        finally:
            env.close()
        print(f"  task {task.task_id}: {len(states)} steps (expert success {episode.success}), "
              f"frames at steps {chosen.tolist()}, {time.perf_counter() - started:.0f} s", flush=True)  # fmt: skip
    return {name: np.stack(values) for name, values in columns.items()}


def load_frames(task_ids: list[int], per_task: int, refresh: bool) -> dict[str, np.ndarray]:
    """The cached frames when they were recorded with these settings, else recorded now and cached."""
    cache = CACHE_DIR / f"official_agreement_{SUITE}_{SIZE}px_tasks{'-'.join(map(str, task_ids))}_{per_task}.npz"
    if cache.exists() and not refresh:
        print(f"frames: {cache} (cached; --refresh records them again)")
        with np.load(cache) as cached:
            return {name: cached[name] for name in cached.files}
    print(f"recording {per_task} frames of each of {SUITE} tasks {task_ids} at {SIZE}x{SIZE} ...", flush=True)
    frames = record_frames(task_ids, per_task)
    cache.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(cache, **frames)
    return frames


# ----------------------------------------------------------------------------------------------- figures


def distances(
    fixed: tuple[FixedReading, FixedReading], wrist: tuple[WristReading, WristReading], unchecked_nan: bool = False
) -> list[float]:
    """Per criterion of :data:`CRITERIA`, the distance between two readings of one frame
    (:func:`official_source.distance`)."""
    (fa, fb), (wa, wb) = fixed, wrist
    return [distance(fa.dot, fb.dot), distance(fa.line_end, fb.line_end), distance(wa.centre, wb.centre),
            distance(wa.arm_ends, wb.arm_ends, unchecked_nan)]  # fmt: skip


def colours(fixed: tuple[FixedReading, FixedReading], wrist: tuple[WristReading, WristReading]) -> list[bool]:
    """Whether the line, the EE dot and the reticle centre have the same colour in both readings."""
    (fa, fb), (wa, wb) = fixed, wrist
    return [fa.line_rgb == fb.line_rgb, fa.dot_rgb == fb.dot_rgb, wa.centre_rgb == wb.centre_rgb]


def frame_inputs(frames: dict[str, np.ndarray], i: int, name: str) -> tuple:
    """The official inputs of frame ``i``'s camera ``name`` on a black image, then the pose."""
    black = np.zeros((SIZE, SIZE, 3), np.uint8)
    pose = [frames[key][i] for key in POSE_KEYS]
    prefix = f"{name}/official_"
    return (black, frames[prefix + "depth"][i], frames[prefix + "extrinsics"][i], frames[prefix + "intrinsics"][i],
            *pose)  # fmt: skip


def compare(
    frames: dict[str, np.ndarray], preset: str, tie_px: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[str]]:
    """Distances ``(F, 4)`` and colour agreement ``(F, 3)`` between the preset's and the transcription's
    drawings, the reader's error on the transcription's drawings ``(F, 4)``, and a line per disagreeing frame.
    ``tie_px``: the transcription's (:func:`official_source.official_project`)."""
    import aimbot
    from aimbot.sim.obs import aimbot_libero_open_rule, ee_from_obs

    fixed_tolerance, wrist_tolerance, law_m = OFFICIAL_CONSTANTS[preset]
    style = aimbot.Style.preset(preset)
    black = np.zeros((SIZE, SIZE, 3), np.uint8)
    found, agree, reader, notes = [], [], [], []
    for i in range(len(frames["task"])):
        ee = ee_from_obs({key: frames[key][i] for key in POSE_KEYS}, open_rule=aimbot_libero_open_rule)
        drawn = {}
        for name in (FIXED, WRIST):
            camera = aimbot.Camera(frames[f"{name}/K"][i], frames[f"{name}/cam_from_world"][i], SIZE, SIZE)
            draw = aimbot.shooting_line if name == FIXED else aimbot.reticle
            drawn[name] = draw(black, frames[f"{name}/depth"][i], camera, ee, style=style)
        official_fixed = official_fixed_cue(*frame_inputs(frames, i, FIXED), fixed_tolerance, tie_px)
        official_wrist = official_wrist_cue(*frame_inputs(frames, i, WRIST), wrist_tolerance, law_m, tie_px)
        fixed = (read_fixed(drawn[FIXED]), read_fixed(official_fixed.image))
        wrist = (read_wrist(drawn[WRIST], official_wrist.theta), read_wrist(official_wrist.image, official_wrist.theta))
        found.append(distances(fixed, wrist))
        agree.append(colours(fixed, wrist))
        exact = (fixed[1], exact_fixed(official_fixed)), (wrist[1], exact_wrist(official_wrist, SIZE))
        reader.append(distances(*exact, unchecked_nan=True))  # arm ends off the image are not drawn
        failed = [label for (label, limit), value in zip(CRITERIA, found[-1], strict=True) if not value <= limit]
        failed += [label for label, same in zip(("line colour", "dot colour", "centre colour"), agree[-1],
                                                strict=True) if not same]  # fmt: skip
        if failed:
            notes.append(f"  task {frames['task'][i]} step {frames['step'][i]}: {', '.join(failed)} "
                         f"({', '.join(f'{v:.2f}' for v in found[-1])} px)")  # fmt: skip
    return np.array(found), np.array(agree), np.array(reader), notes


def print_figures(
    preset: str, tie_px: float, found: np.ndarray, agree: np.ndarray, reader: np.ndarray, notes: list[str]
) -> None:
    frames = len(found)
    tolerance = OFFICIAL_CONSTANTS[preset]
    ties = "as the source breaks them" if tie_px == 0 else f"broken upward (+{tie_px:g} px before int())"
    print(f"\n{preset} vs the transcription at tolerance {tolerance[0]} / {tolerance[1]}, arm law "
          f"{tolerance[2]} m, pixel-edge ties {ties} ({frames} frames):")  # fmt: skip
    print(f"  {'quantity':<18} {'within':>7} {'agree':>12} {'exact':>12} {'worst px':>9} {'reader worst':>13}")
    for column, (label, limit) in enumerate(CRITERIA):
        values = found[:, column]
        within = int((values <= limit).sum())
        exact = int((values == 0).sum())
        print(f"  {label:<18} {limit:>5.0f}px {within:>4}/{frames} {within / frames:>4.0%} {exact:>4}/{frames} "
              f"{exact / frames:>4.0%} {values.max():>9.2f} {reader[:, column].max():>13.2f}")  # fmt: skip
    print(f"  {'gripper colours':<18} {'':>7} {int(agree.sum()):>4}/{agree.size} {agree.mean():>4.0%}"
          f"   (line, EE dot, reticle centre of each frame)")  # fmt: skip
    for line in notes:
        print(line)


def wrist_ray_offset_m(frames: dict[str, np.ndarray]) -> float:
    """Largest camera-frame ``|x|`` of the gripper's ray within 1 m of the end-effector over the wrist views, in
    metres (the official inputs): the LIBERO wrist camera sits in the plane of the ray."""
    from scipy.spatial.transform import Rotation

    extrinsics = frames[f"{WRIST}/official_extrinsics"]
    origins = np.einsum("fij,fj->fi", extrinsics[:, :3, :3], frames["robot0_eef_pos"]) + extrinsics[:, :3, 3]
    axes = Rotation.from_quat(frames["robot0_eef_quat"]).as_matrix()[:, :, 2]
    directions = np.einsum("fij,fj->fi", extrinsics[:, :3, :3], axes)
    return float(np.max(np.abs(origins[:, 0]) + np.abs(directions[:, 0])))


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--tasks", type=int, nargs="+", default=[0, 1, 2, 3, 4, 5], help="libero_spatial tasks")
    parser.add_argument("--frames-per-task", type=int, default=14, help="frames of each task (default 14)")
    parser.add_argument("--refresh", action="store_true", help="record the frames again")
    args = parser.parse_args()

    load = ", ".join(f"{value:.1f}" for value in os.getloadavg())
    print(f"{datetime.datetime.now(datetime.timezone.utc):%Y-%m-%d %H:%M} UTC, load average {load}, "
          f"{os.cpu_count()} cores")  # fmt: skip
    frames = load_frames(args.tasks, args.frames_per_task, args.refresh)
    same_rgb = all(np.array_equal(frames[f"{n}/rgb"], frames[f"{n}/official_rgb"]) for n in (FIXED, WRIST))
    opened = sum(official_gripper_open(qpos) for qpos in frames["robot0_gripper_qpos"])
    print(f"{len(frames['task'])} frames, {opened} open by the official rule; aimbot's views hold the official "
          f"(flipud) images: {same_rgb}")  # fmt: skip
    print(f"the gripper's ray in the wrist camera's frame: |x| <= {wrist_ray_offset_m(frames):.1e} m, i.e. on the "
          "pixel edge u = cx (robosuite) up to rounding noise in every frame")  # fmt: skip
    for tie_px in (0.0, TIE_PX):
        for preset in OFFICIAL_CONSTANTS:
            print_figures(preset, tie_px, *compare(frames, preset, tie_px))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
