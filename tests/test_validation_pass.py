"""One validation pass: a view is checked once at the public entry point, and the layers below trust it.

The checks are counted on a dataset job's draw (``aimbot.datasets.job.draw_upright``, a cue stack drawn frame
by frame through ``aimbot.augment``, a core style through ``aimbot.render_batch``) and on the one-view
functions: each view's depth is validated once, its camera and end-effector types at most once.
"""

from __future__ import annotations

import collections

import numpy as np
import pytest

import aimbot
import aimbot.cues
import aimbot.render
from aimbot import synthetic
from aimbot.datasets.episode import Episode
from aimbot.datasets.job import draw_upright
from aimbot.datasets.spec import CameraInputs

FRAMES = 3
#: The validations of one view's arguments, by the module whose name the layers call them by.
CHECKS = {
    "kernel_depth": (aimbot.render, aimbot.cues),
    "check_camera_and_ee": (aimbot.render, aimbot.cues),
    "check_single_frame": (aimbot.render, aimbot.cues),
}


@pytest.fixture
def counted(monkeypatch):
    """How often each check of :data:`CHECKS` ran, over every module that calls it."""
    calls: collections.Counter[str] = collections.Counter()
    for name, modules in CHECKS.items():
        for module in modules:
            if not hasattr(module, name):
                continue
            check = getattr(module, name)

            def counting(*args, _check=check, _name=name, **kwargs):
                calls[_name] += 1
                return _check(*args, **kwargs)

            monkeypatch.setattr(module, name, counting)
    return calls


def episode_cameras(scene) -> tuple[dict[str, CameraInputs], aimbot.EndEffector]:
    ees = [synthetic.gripper_pose(position=(0.05 + 0.01 * t, -0.12, 0.22)) for t in range(FRAMES)]
    ee = aimbot.EndEffector(
        np.stack([e.position for e in ees]), np.stack([e.quat for e in ees]), np.ones(FRAMES, dtype=bool), "xyzw"
    )
    fixed = synthetic.fixed_camera(64, 48)
    wrists = [synthetic.wrist_camera(e, 64, 48) for e in ees]
    fixed_rgb, fixed_depth = scene.render(fixed)
    wrist_views = [scene.render(camera) for camera in wrists]
    moving = aimbot.Camera(wrists[0].K, np.stack([c.cam_from_world for c in wrists]), 64, 48)
    cameras = {
        "front": CameraInputs(
            np.stack([fixed_rgb] * FRAMES), np.stack([fixed_depth] * FRAMES), fixed, "fixed", None, "upright"
        ),
        "wrist": CameraInputs(
            np.stack([v[0] for v in wrist_views]),
            np.stack([v[1] for v in wrist_views]),
            moving,
            "wrist",
            None,
            "upright",
        ),
    }
    return cameras, ee


def test_a_jobs_stack_draw_validates_each_view_once(scene, counted):
    cameras, ee = episode_cameras(scene)
    episode = Episode(0, {"rgb": cameras["front"].rgb})
    stack = aimbot.cues.cue_preset("default+trajectory")
    drawn = draw_upright(cameras, ee, stack, None, episode, None, inplace=False)
    views = FRAMES * len(cameras)
    assert counted["kernel_depth"] == views, "each view's depth is validated once"
    assert counted["check_camera_and_ee"] + counted["check_single_frame"] <= views
    assert all(not np.array_equal(drawn[name], c.rgb) for name, c in cameras.items())


def test_a_jobs_core_style_draw_validates_each_camera_once(scene, counted):
    cameras, ee = episode_cameras(scene)
    episode = Episode(0, {"rgb": cameras["front"].rgb})
    draw_upright(cameras, ee, aimbot.DEFAULT_STYLE, None, episode, None, inplace=False)
    assert counted["kernel_depth"] == len(cameras) and counted["check_camera_and_ee"] == len(cameras)


@pytest.mark.parametrize("style", ["default", "default+trajectory", "random"])
def test_one_view_calls_validate_once(fixed_view, ee_open, counted, style):
    rgb, depth, camera = fixed_view
    inputs = aimbot.CueInputs(history=np.zeros((0, 3)))
    aimbot.draw_cues(rgb, depth, camera, ee_open, style=style, inputs=inputs)
    if "+" not in style:
        aimbot.shooting_line(rgb, depth, camera, ee_open, style=style)
        aimbot.shooting_line_inplace(rgb.copy(), depth, camera, ee_open, style=style)
    calls = 1 if "+" in style else 3
    assert counted["kernel_depth"] == calls and counted["check_camera_and_ee"] == calls
    assert counted["check_single_frame"] == 0  # called to raise only: no frame axis here
