"""Per-view speed of the extra cues (aimbot.cues) beside the core shooting line and reticle, in one run.

Frames: the analytic table-top scene of aimbot.synthetic (not a simulator), the poses of bench_core.py; per
frame a 30-position history (synthetic.approach_history) and a 16-step delta chunk (synthetic.approach_chunk).
Each extra-cue case times what a user pays per view: building CueInputs from the raw arrays (validation
included), resolving the preset by name, checking the view and drawing into a new image; the core cases time
aimbot.shooting_line / aimbot.reticle (new image) on the same frames. AxisGuide reports about 5 ms per
inference for its axes.

    python benchmarks/bench_extra_cues.py [--frames 100] [--size 256]
"""

from __future__ import annotations

import argparse
import os

os.environ.setdefault("NUMBA_NUM_THREADS", "1")

import aimbot  # noqa: E402
from aimbot import synthetic  # noqa: E402
from bench_core import per_view_seconds, scene_frames  # noqa: E402

HISTORY_POINTS, CHUNK_STEPS = 30, 16
STACKS = ("trajectory", "axes", "chunk", "default+trajectory", "default+trajectory+axes+chunk")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--frames", type=int, default=100)
    parser.add_argument("--size", type=int, default=256)
    args = parser.parse_args()
    size = args.size
    fixed, fixed_rgb, fixed_depth, wrist_frames = scene_frames(size, args.frames)
    chunk = synthetic.approach_chunk(CHUNK_STEPS)
    frames = [(*f, synthetic.approach_history(f[0], HISTORY_POINTS)) for f in wrist_frames]
    views = {
        "fixed": (lambda f: (fixed_rgb, fixed_depth, fixed), aimbot.shooting_line, "shooting_line"),
        "wrist": (lambda f: (f[2], f[3], f[1]), aimbot.reticle, "reticle"),
    }
    print(
        f"aimbot extra cues benchmark: synthetic scene, {size}x{size}, {len(frames)} frames, one core; "
        f"history {HISTORY_POINTS} positions, chunk {CHUNK_STEPS} steps"
    )
    for kind, (view, core, core_name) in views.items():
        core_seconds = per_view_seconds(lambda f, core=core, view=view: core(*view(f), f[0]), frames)
        print(f"  {kind:5s} {core_name:31s}: {core_seconds * 1e6:8.1f} us/view  (core, the reference)")
        for name in STACKS:

            def draw(f, name=name, view=view, kind=kind):
                inputs = aimbot.CueInputs(history=f[4], chunk=chunk)
                return aimbot.draw_cues(*view(f), f[0], kind=kind, style=name, inputs=inputs)

            seconds = per_view_seconds(draw, frames)
            print(f"  {kind:5s} {name:31s}: {seconds * 1e6:8.1f} us/view  {seconds / core_seconds:5.2f}x the core")


if __name__ == "__main__":
    main()
