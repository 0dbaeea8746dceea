"""Shared fixtures: the analytic synthetic scene of aimbot.synthetic at a non-square size."""

import os
import subprocess
import sys
from pathlib import Path

import pytest
from hypothesis import settings

# The suite tests the compiled kernels (tests/test_kernels.py runs the twins in processes of their own), all
# compiled (or loaded from numba's cache) before the first test, in this process: no background compile, and the
# one compile notice is printed before any test captures stderr. Set before aimbot is imported, which reads it.
# AIMBOT_TEST_WARMUP=0 (`make test-py312`: a small subset on a cache of its own) compiles each kernel at its first
# call instead, only those the subset calls: 93 instead of 207 s from a cold cache on 2 idle cores.
os.environ.setdefault("AIMBOT_KERNELS", "compiled")

import aimbot  # noqa: E402
from aimbot import synthetic  # noqa: E402

if os.environ.get("AIMBOT_TEST_WARMUP", "1") != "0":
    aimbot.warmup()

ROOT = Path(__file__).resolve().parents[1]
# The paper transcription in benchmarks/ is the reference for the compiled march; tests/official_source.py, the
# official LIBERO renderer's, for the official_libero rules (tests/ and tests/sim/ import it).
sys.path.insert(0, str(ROOT / "benchmarks"))
sys.path.insert(0, str(ROOT / "tests"))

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


#: LeRobot 0.4 (torch 2.7) plus aimbot's runtime dependencies: where aimbot.torch runs beside LeRobot.
LEROBOT_CUES_VENV = ".venv-lerobot-v30-cues"


@pytest.fixture
def run_in_lerobot(tmp_path):
    """``run(args)``: ``python ARGS`` in LeRobot 0.4's environment with aimbot's source on the path, offline
    (asserting it exits 0); skips, naming the make target, when that environment is not built."""

    def run(args: list[str]) -> subprocess.CompletedProcess:
        if not (ROOT / LEROBOT_CUES_VENV / ".installed").is_file():
            pytest.skip(f"LeRobot 0.4's environment with aimbot's dependencies is not built: make {LEROBOT_CUES_VENV}")
        env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV", "PYTHONHOME")}
        env |= {
            "PYTHONPATH": str(ROOT / "src"),
            "HF_HUB_OFFLINE": "1",
            "HF_DATASETS_OFFLINE": "1",
            "HF_HOME": str(tmp_path / "hf-home"),
            "NUMBA_CACHE_DIR": str(tmp_path / "numba-cache"),
        }
        python = str(ROOT / LEROBOT_CUES_VENV / "bin/python")
        done = subprocess.run([python, *args], env=env, capture_output=True, text=True, timeout=900)
        assert done.returncode == 0, (
            f"{args[0]} failed in {LEROBOT_CUES_VENV}:\n{done.stdout[-2000:]}\n{done.stderr[-4000:]}"
        )
        return done

    return run
