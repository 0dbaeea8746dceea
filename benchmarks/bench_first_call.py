"""The first cue of a fresh process on a fresh install (an empty numba cache), before and after aimbot.kernels.

    python benchmarks/bench_first_call.py            # about 2 compiles: minutes on 2 idle cores

Each row is a fresh ``python`` process drawing, in order, the first ``aimbot.shooting_line`` of a 256x256
synthetic frame, then the first ``reticle``, ``render_batch`` (4 frames), ``draw_cues`` (default+trajectory+
axes+chunk) and ``aimbot.torch.DrawCues`` call (when torch is installed); each time is measured from the
process's start (so it includes Python's start and ``import aimbot``), the step in brackets from the call before.

- ``before``: ``AIMBOT_KERNELS=compiled``, numba's plain behaviour, an empty cache: each call compiles first.
- ``after``: the default (``auto``), another empty cache: the calls draw with the uncompiled twins while one
  background process compiles into the cache; ``compiled after`` is when that process had finished.
- ``warm``: a fresh process on the cache the background compile filled.

The load average is printed with the figures: timings on a busy machine are slower alike for every row.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))

from aimbot.kernels import MODE_VARIABLE  # noqa: E402

CHILD = r"""
import json, sys, time
marks = {}
import numpy as np
import aimbot
from aimbot import synthetic
marks["import aimbot"] = time.time()
scene = synthetic.Scene()
camera = synthetic.fixed_camera(256, 256)
ee = synthetic.gripper_pose(is_open=True, gripper_width_m=0.08)
wrist = synthetic.wrist_camera(ee, 256, 256)
rgb, depth = scene.render(camera)
wrist_rgb, wrist_depth = scene.render(wrist)
marks["scene"] = time.time()
aimbot.shooting_line(rgb, depth, camera, ee)
marks["shooting_line"] = time.time()
aimbot.reticle(wrist_rgb, wrist_depth, wrist, ee)
marks["reticle"] = time.time()
frames = aimbot.EndEffector(np.stack([ee.position] * 4), np.stack([ee.quat] * 4), np.array([True] * 4), ee.quat_order)
aimbot.render_batch(np.stack([rgb] * 4), np.stack([depth] * 4), camera, frames, kind="fixed")
marks["render_batch"] = time.time()
inputs = aimbot.CueInputs(history=synthetic.approach_history(ee), chunk=synthetic.approach_chunk())
aimbot.draw_cues(rgb, depth, camera, ee, style="default+trajectory+axes+chunk", inputs=inputs)
marks["draw_cues"] = time.time()
try:
    from aimbot.torch.synthetic import SyntheticFrames
except ImportError:
    pass
else:
    marks["import aimbot.torch"] = time.time()
    sample = SyntheticFrames(width=256, height=256)[0]
    marks["sample"] = time.time()
    SyntheticFrames.draw_cues()(sample)
    marks["torch.DrawCues"] = time.time()
start = time.perf_counter()
aimbot.shooting_line(rgb, depth, camera, ee)
marks["(next shooting_line, s)"] = time.perf_counter() - start
print(json.dumps(marks))
"""


def child_env(mode: str, cache: str) -> dict[str, str]:
    """The environment of a fresh process on the kernel cache ``cache``."""
    return {**os.environ, MODE_VARIABLE: mode, "NUMBA_CACHE_DIR": cache, "PYTHONPATH": str(ROOT / "src")}


def wait_for_background_compile(cache: str) -> None:
    """Wait until the background compile into ``cache`` has finished: take and release its lock, in a process
    on that cache (the lock's path is keyed on the cache, so this process's own lock is another file)."""
    wait = "from aimbot.kernels import MACHINE_LOCK; MACHINE_LOCK.release(MACHINE_LOCK.acquire())"
    subprocess.run([sys.executable, "-c", wait], env=child_env("auto", cache), check=True)


def run(mode: str, cache: str) -> dict[str, float]:
    """One fresh process: its marks as seconds since it was started."""
    env = child_env(mode, cache)
    started = time.time()
    result = subprocess.run([sys.executable, "-c", CHILD], env=env, capture_output=True, text=True)
    if result.returncode != 0:
        raise SystemExit(f"the {mode} run failed:\n{result.stderr}")
    marks = json.loads(result.stdout.strip().splitlines()[-1])
    return {name: value if name.startswith("(") else value - started for name, value in marks.items()}


def show(label: str, marks: dict[str, float]) -> None:
    previous = 0.0
    cells = []
    for name, at in marks.items():
        if name.startswith("("):
            cells.append(f"{name[1:-1]} {at * 1e3:.1f} ms")
            continue
        cells.append(f"{name} {at:.2f} s (+{at - previous:.2f})")
        previous = at
    print(f"{label:8s} " + "; ".join(cells), flush=True)


def main() -> None:
    print(f"load average at start: {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores", flush=True)
    with tempfile.TemporaryDirectory() as before_cache, tempfile.TemporaryDirectory() as after_cache:
        show("before", run("compiled", before_cache))
        started = time.time()
        show("after", run("auto", after_cache))
        wait_for_background_compile(after_cache)
        print(f"{'':8s} compiled after {time.time() - started:.1f} s (the background process's end)", flush=True)
        show("warm", run("auto", after_cache))
    print(f"load average at end: {os.getloadavg()[0]:.2f}", flush=True)


if __name__ == "__main__":
    main()
