"""Simulator tests: make tests/sim/simkit.py importable and pick a headless GL backend before mujoco loads."""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from aimbot.sim.gl import GLUnavailableError, configure_headless_gl  # noqa: E402

try:
    configure_headless_gl()
except GLUnavailableError:
    pass  # tests that render skip or fail with the install hint in their own message
