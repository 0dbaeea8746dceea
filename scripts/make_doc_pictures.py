"""The pictures of the README and docs/ that come from a real simulator (robosuite Lift, Panda, OSMesa).

    MUJOCO_GL=osmesa python scripts/make_doc_pictures.py [presets] [gif] [calibration] [pipeline] [speed]
    MUJOCO_GL=osmesa .venv-libero/bin/python scripts/make_doc_pictures.py libero

With no argument every picture but ``libero`` is made. Each one is written to docs/images/ and shown in the
README or docs:

- ``presets``: docs/images/presets.png, every preset of ``aimbot.PRESETS`` on one robosuite Lift episode,
  one labelled row each (raw first): fixed and wrist view with the gripper open above the cube, then
  with the gripper closed holding the lifted cube.
- ``gif``: docs/images/demo.gif, the scripted grasp of ``aimbot demo`` (default style), fixed | wrist.
- ``calibration``: docs/images/calibration_check.png, ``aimbot check-calibration``'s overlay on the same
  agentview frame with the true extrinsics and with extrinsics off by 2 cm and 3 degrees.
- ``pipeline``: docs/images/pipeline.png, regenerate -> augment -> train as a diagram (matplotlib).
- ``speed``: docs/images/speed.png, the core benchmark (benchmarks/bench_core.py, measured now) beside the
  paper's per-point transcription (benchmarks/baseline.py).

- ``viewer``: docs/images/viewer.png, the rerun viewer on ``aimbot demo --view``'s recording (needs Xvfb).
- ``libero``: docs/images/official_libero.png, ``default`` beside the ``official_libero`` presets on a real
  LIBERO scene (libero_spatial task 0), in LIBERO's own venv.
"""

from __future__ import annotations

import argparse
import functools
import os
import sys
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from datetime import date
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
IMAGES = ROOT / "docs" / "images"
CAMERAS = {"agentview": "fixed", "robot0_eye_in_hand": "wrist"}
#: Steps of the scripted grasp (seed 0) shown: the gripper open high above the cube (a long line to the cube),
#: then closed holding it up; the episode every picture comes from runs to STEPS.
OPEN_STEP, CLOSED_STEP, STEPS = 2, 80, 90
SIZE = 256
#: The file in docs/images/ of each picture.
FILES = {
    "presets": "presets.png",
    "gif": "demo.gif",
    "calibration": "calibration_check.png",
    "pipeline": "pipeline.png",
    "speed": "speed.png",
    "viewer": "viewer.png",
    "libero": "official_libero.png",
}
LIFT_TABLE_Z = 0.8  # robosuite Lift's table top, metres (world frame)
COLUMNS = ("fixed view, gripper open", "wrist view, gripper open", "fixed view, gripper closed",
           "wrist view, gripper closed")  # fmt: skip


@dataclass(frozen=True)
class Frame:
    """One simulator frame as aimbot reads it: the views (rgb, depth, camera, kind) and the end-effector."""

    views: Mapping[str, Any]
    ee: Any


def font(size: int) -> Any:
    """PIL's built-in scalable font at ``size`` pixels (Pillow >= 10.1), legible at any panel size."""
    from PIL import ImageFont

    return ImageFont.load_default(size=size)


def label(image: np.ndarray, text: str, size: int = 15) -> np.ndarray:
    """A copy of ``image`` with ``text`` in white on a dark strip at its top left corner."""
    from PIL import Image, ImageDraw

    tile = Image.fromarray(image)
    draw = ImageDraw.Draw(tile)
    left, top, right, bottom = draw.textbbox((6, 4), text, font=font(size))
    draw.rectangle((left - 4, top - 3, right + 4, bottom + 3), fill=(0, 0, 0))
    draw.text((6, 4), text, fill=(255, 255, 255), font=font(size))
    return np.asarray(tile)


def scripted_episode(env: Any, steps: int, keep: Sequence[int], object_key: str | None = None,
                     initial_state: Any = None) -> tuple[list[Frame], list[np.ndarray]]:  # fmt: skip
    """Run the scripted grasp of ``aimbot demo`` in ``env`` (a robosuite or LIBERO env rendering the
    agentview and wrist cameras with depth) for ``steps`` steps, then close it.

    Returns the frames at the steps in ``keep`` and, for every step, the default-style augmented
    fixed | wrist image ``(H, 2W, 3)`` top-down (what the demo video shows below the raw row).
    """
    from aimbot.sim.demo import OpenAs, ScriptedGrasp
    from aimbot.sim.obs import ee_from_obs, views_from_obs
    from aimbot.sim.orientation import robosuite_orientation
    from aimbot.sim.wrappers import AugmentConfig, ObservationAugmenter

    orientation = robosuite_orientation()
    controller = ScriptedGrasp(object_key=object_key)
    augmenter = ObservationAugmenter(
        AugmentConfig(views=CAMERAS, orientation=orientation, open_rule=lambda _obs: controller.gripper_open)
    )
    frames, video = [], []
    try:
        obs = env.reset()
        if initial_state is not None:
            obs = env.set_init_state(initial_state)
        for t in range(steps + 1):
            if t in keep:
                ee = ee_from_obs(obs, open_rule=OpenAs(controller.gripper_open))
                frames.append(Frame(views_from_obs(env, obs, CAMERAS, orientation), ee))
            augmented = augmenter(env, obs)
            video.append(np.concatenate([orientation.to_top_down(augmented[f"{c}_image"]) for c in CAMERAS], 1))
            if t < steps:
                obs, _, _, _ = env.step(controller(obs))
    finally:
        env.close()
    return frames, video


@functools.cache
def lift_episode() -> tuple[list[Frame], list[np.ndarray]]:
    """:func:`scripted_episode` on robosuite Lift (seed 0, 256x256) to ``STEPS``, keeping the open and the
    closed frame; run once per process, every Lift picture comes from it."""
    from aimbot.sim import make_env

    return scripted_episode(make_env("Lift", tuple(CAMERAS), SIZE, SIZE, seed=0), STEPS, (OPEN_STEP, CLOSED_STEP))


def preset_row(frames: Sequence[Frame], name: str | None) -> np.ndarray:
    """Fixed and wrist views of every frame side by side, drawn in preset ``name`` (``None``: raw)."""
    from aimbot import PRESETS, augment

    tiles = []
    for frame in frames:
        images = (
            {c: v.rgb for c, v in frame.views.items()}
            if name is None
            else augment(frame.views, frame.ee, style=PRESETS[name]).images
        )
        tiles += [np.asarray(images[c]) for c in CAMERAS]
    return np.concatenate(tiles, axis=1)


def gallery(rows: Sequence[tuple[str, np.ndarray]], columns: Sequence[str], gap: int = 4) -> np.ndarray:
    """Rows of equal tiles stacked with ``gap`` white pixels between them, each labelled, under a header
    strip naming the ``columns`` (one per tile of a row)."""
    from PIL import Image, ImageDraw

    width = rows[0][1].shape[1]
    tile_width = width // len(columns)
    header = Image.new("RGB", (width, 28), (255, 255, 255))
    draw = ImageDraw.Draw(header)
    for i, text in enumerate(columns):
        draw.text((i * tile_width + 6, 6), text, fill=(0, 0, 0), font=font(15))
    parts = [np.asarray(header)]
    for text, row in rows:
        parts += [np.full((gap, width, 3), 255, np.uint8), label(row, text, 18) if text else row]
    return np.concatenate(parts, axis=0)


def make_presets() -> Path:
    """docs/images/presets.png: raw, then each preset, on the open and the closed frame of one episode."""
    from aimbot import PRESETS
    from aimbot.io import save_png

    frames, _ = lift_episode()
    rows = [("raw (no cues)", preset_row(frames, None))] + [(name, preset_row(frames, name)) for name in PRESETS]
    return save_png(IMAGES / FILES["presets"], gallery(rows, COLUMNS))


def make_gif(height: int = 160, every: int = 2) -> Path:
    """docs/images/demo.gif: every ``every``-th frame of the scripted grasp, fixed | wrist, default style,
    scaled to ``height`` pixels."""
    from PIL import Image

    _, video = lift_episode()
    images = []
    for t in range(0, len(video), every):
        frame = Image.fromarray(video[t])
        frame = frame.resize((frame.width * height // frame.height, height), Image.Resampling.LANCZOS)
        images.append(Image.fromarray(label(np.asarray(frame), f"t={t}", 12)))
    path = IMAGES / FILES["gif"]
    images[0].save(path, save_all=True, append_images=images[1:], duration=100, loop=0, optimize=True)
    return path


def make_calibration(offset_m: float = 0.02, offset_deg: float = 3.0) -> Path:
    """docs/images/calibration_check.png: the check-calibration overlay with the true extrinsics and with
    ``world_from_cam`` moved by ``offset_m`` along x and turned ``offset_deg`` about its own y axis."""
    from aimbot import Camera
    from aimbot.geometry import axis_angle_to_matrix
    from aimbot.io import save_png
    from aimbot.robot.overlay import OverlayConfig, calibration_overlay

    frame = lift_episode()[0][0]
    view = frame.views["agentview"]
    true = view.camera
    error = np.eye(4)
    error[:3, :3] = axis_angle_to_matrix(np.array([0.0, np.deg2rad(offset_deg), 0.0]))
    error[:3, 3] = [offset_m, 0.0, 0.0]
    wrong = Camera.from_world_from_cam(true.K, true.world_from_cam @ error, width=true.width, height=true.height)
    config = OverlayConfig(table_z=LIFT_TABLE_Z)
    world_from_ee = frame.ee.world_from_ee
    tiles = [calibration_overlay(view.rgb, camera, world_from_ee, config) for camera in (true, wrong)]
    columns = ("right calibration: axes on the gripper", f"off by {offset_m * 100:.0f} cm, {offset_deg:.0f} deg")
    return save_png(IMAGES / FILES["calibration"], gallery([("", np.concatenate(tiles, 1))],
                                                               columns))  # fmt: skip


def make_pipeline() -> Path:
    """docs/images/pipeline.png: the dataset pipeline, released demos to a trained policy, with the commands."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import FancyBboxPatch

    boxes = [
        ("released demos\nLIBERO / robomimic HDF5,\nyour LeRobot dataset", "#e8e8e8"),
        ("aimbot regenerate\nreplay in MuJoCo:\nRGB + metric depth,\nK, cam_from_world", "#cfe8cf"),
        ("aimbot inspect\nthe spec maps keys\nto cameras, EE, gripper", "#cfe0f0"),
        ("aimbot augment\ndraws the cues;\nLeRobot v2.1 / v3.0,\nLIBERO HDF5, robomimic", "#cfe8cf"),
        ("train\nopenpi (pi0, pi0-FAST),\nOpenVLA-OFT, LeRobot", "#f0e0c8"),
    ]
    figure, axes = plt.subplots(figsize=(12.5, 2.6), dpi=100)
    axes.set_xlim(0, len(boxes) * 2.5)
    axes.set_ylim(0, 2.6)
    axes.axis("off")
    for i, (text, color) in enumerate(boxes):
        x = i * 2.5 + 0.1
        axes.add_patch(FancyBboxPatch((x, 0.35), 2.0, 1.9, boxstyle="round,pad=0.05", fc=color, ec="#444444"))
        title, _, body = text.partition("\n")
        axes.text(x + 1.0, 1.95, title, ha="center", va="center", fontsize=11, weight="bold", family="monospace")
        axes.text(x + 1.0, 1.1, body, ha="center", va="center", fontsize=9)
        if i + 1 < len(boxes):
            axes.annotate("", xy=(x + 2.38, 1.3), xytext=(x + 2.12, 1.3), arrowprops={"arrowstyle": "->", "lw": 2})
    axes.text(6.25 + 1.0, 0.12, "or draw at training time: aimbot.torch.DrawCues on a drawable dataset",
              ha="center", fontsize=9, style="italic")  # fmt: skip
    path = IMAGES / FILES["pipeline"]
    figure.savefig(path, bbox_inches="tight")
    plt.close(figure)
    return path


def make_speed(frames: int = 100) -> Path:
    """docs/images/speed.png: microseconds per view of the paper transcription and of aimbot, measured now
    by benchmarks/bench_core.py's own timing functions on the same frames, in one run."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    sys.path.insert(0, str(ROOT / "benchmarks"))
    import bench_core

    seconds = bench_core.measure(bench_core.scene_frames(256, frames))
    names = [f"{cue} ({variant})" for cue in seconds for variant in ("new image", "in place")]
    baseline = [seconds[cue]["baseline"] * 1e6 for cue in seconds for _ in range(2)]
    ours = [seconds[cue][variant] * 1e6 for cue in seconds for variant in ("new image", "in place")]
    figure, axes = plt.subplots(figsize=(8, 3.2), dpi=100)
    y = np.arange(len(names))
    axes.barh(y + 0.2, baseline, 0.4, label="paper transcription (Python + PIL)", color="#bbbbbb")
    axes.barh(y - 0.2, ours, 0.4, label="aimbot", color="#3a9a3a")
    for i, (b, o) in enumerate(zip(baseline, ours, strict=True)):
        axes.text(b, i + 0.2, f" {b:.0f} us", va="center", fontsize=9)
        axes.text(o, i - 0.2, f" {o:.1f} us ({b / o:.0f}x)", va="center", fontsize=9)
    axes.set_yticks(y, names)
    axes.invert_yaxis()
    axes.set_xlabel("microseconds per 256x256 view, one core (lower is faster)")
    axes.set_xlim(0, max(baseline) * 1.3)
    axes.legend(loc="upper right", fontsize=9)
    load = os.getloadavg()[0]
    axes.set_title(f"benchmarks/bench_core.py, {frames} frames of the synthetic scene, {date.today()}, load {load:.1f}",
                   fontsize=10)  # fmt: skip
    path = IMAGES / FILES["speed"]
    figure.savefig(path, bbox_inches="tight")
    plt.close(figure)
    return path


def make_libero(scene: str = "libero_spatial:0", steps: int = 70, open_step: int = 12, closed_step: int = 70) -> Path:
    """docs/images/official_libero.png: ``default`` beside every ``official_libero`` variant on a real LIBERO
    scene (the task's first benchmark initial state, the scripted grasp of its first object), open and closed.

    Needs LIBERO (``.venv-libero/bin/python scripts/make_doc_pictures.py libero``). The gripper state is the
    one the script commands, the same for every row, so the rows differ only by the preset.
    """
    from aimbot import PRESETS
    from aimbot.io import save_png
    from aimbot.sim.demo import DemoConfig, libero_scene

    env, object_key, initial_state = libero_scene(
        DemoConfig(scene=scene, width=SIZE, height=SIZE, cameras=tuple(CAMERAS))
    )
    frames, _ = scripted_episode(env, steps, (open_step, closed_step), object_key, initial_state)
    names = ["default", *(name for name in PRESETS if name.startswith("official_libero"))]
    rows = [("raw (no cues)", preset_row(frames, None))] + [(name, preset_row(frames, name)) for name in names]
    return save_png(IMAGES / FILES["libero"], gallery(rows, COLUMNS))


def make_viewer(steps: int = 40, window: str = "1600x1000") -> Path:
    """docs/images/viewer.png: the rerun viewer showing the recording of ``aimbot demo --view`` (Lift, ``steps``
    steps), a screenshot taken by rerun itself (``rerun --screenshot-to``) on a virtual X screen (Xvfb, Debian
    packages ``xvfb xauth``) with Mesa's software Vulkan; its viewer server bound to 127.0.0.1."""
    import shutil
    import subprocess
    import tempfile

    from PIL import Image

    from aimbot.sim.demo import DemoConfig, run_demo

    xvfb_run = shutil.which("xvfb-run")
    if xvfb_run is None:
        raise SystemExit("make_doc_pictures.py viewer: error: xvfb-run: not found; apt-get install xvfb xauth")
    rerun = Path(sys.executable).parent / "rerun"
    path = IMAGES / FILES["viewer"]
    with tempfile.TemporaryDirectory() as folder:
        recording = run_demo(DemoConfig(steps=steps, out=folder, view=True), progress=False).recording
        shot = Path(folder) / "viewer.png"
        width, height = (int(n) for n in window.split("x"))
        subprocess.run([xvfb_run, "-a", "-s", f"-screen 0 {width}x{height}x24", str(rerun), "--bind", "127.0.0.1",
                        "--port", "auto", "--window-size", window, "--screenshot-to", str(shot), str(recording)],
                       check=True, capture_output=True, timeout=600)  # fmt: skip
        image = Image.open(shot).convert("RGB")
        image.resize((width, height), Image.Resampling.LANCZOS).save(path, optimize=True)
    return path


PICTURES = {
    "presets": make_presets,
    "gif": make_gif,
    "calibration": make_calibration,
    "pipeline": make_pipeline,
    "speed": make_speed,
    "viewer": make_viewer,
    "libero": make_libero,
}
#: Made by default (``libero`` needs LIBERO's own venv and is asked for by name).
DEFAULT_PICTURES = ("presets", "gif", "calibration", "pipeline", "speed", "viewer")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument(
        "pictures", nargs="*", help=f"which pictures, of {', '.join(PICTURES)} (default: all but libero)"
    )
    args = parser.parse_args()
    unknown = sorted(set(args.pictures) - set(PICTURES))
    if unknown:
        parser.error(f"unknown picture {unknown[0]!r}; choose from {', '.join(PICTURES)}")
    for name in args.pictures or DEFAULT_PICTURES:
        path = PICTURES[name]()
        print(f"wrote {path.relative_to(ROOT)} ({path.stat().st_size / 1e3:.0f} kB)")


if __name__ == "__main__":
    main()
