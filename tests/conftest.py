"""Shared fixtures: the analytic synthetic scene of aimbot.synthetic at a non-square size."""

import sys
from pathlib import Path

import pytest
from hypothesis import settings

from aimbot import synthetic

ROOT = Path(__file__).resolve().parents[1]
# The paper transcription in benchmarks/ is the reference for the compiled march.
sys.path.insert(0, str(ROOT / "benchmarks"))

# The first call of a compiled kernel may compile it (a fresh clone has no numba cache): no per-example deadline.
settings.register_profile("aimbot", deadline=None)
settings.load_profile("aimbot")

WIDTH, HEIGHT = 320, 240


@pytest.fixture(scope="session")
def scene():
    return synthetic.Scene()


@pytest.fixture(scope="session")
def fixed_view(scene):
    camera = synthetic.fixed_camera(WIDTH, HEIGHT)
    rgb, depth = scene.render(camera)
    return rgb, depth, camera


@pytest.fixture(scope="session")
def ee_open():
    return synthetic.gripper_pose(is_open=True)


@pytest.fixture(scope="session")
def wrist_view(scene, ee_open):
    camera = synthetic.wrist_camera(ee_open, WIDTH, HEIGHT)
    rgb, depth = scene.render(camera)
    return rgb, depth, camera
