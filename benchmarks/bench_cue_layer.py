"""The cost of the cues as a layer of their own beside drawing them into the image, same frames, same run.

Frames: the analytic table-top scene of aimbot.synthetic (those of bench_core.py), end-effector poses around
the box, both view kinds. For each path it prints the time per view of the drawn-in path, of the layer alone
and of the layer blended over the image afterwards (``composite``), and their ratios to the drawn-in path:

- core, one view: ``shooting_line`` / ``reticle`` (a new image) vs ``cue_layer`` (+ ``composite``);
- core, a batch of ``F`` frames of one camera: ``render_batch`` vs ``cue_layer_batch`` (+ ``composite``);
- the tensor engine on the CPU, a batch: ``aimbot.torch.render`` vs ``aimbot.torch.cue_layer`` (+ ``composite``).

    python benchmarks/bench_cue_layer.py [--size 256] [--frames 100] [--batch 64]
"""

from __future__ import annotations

import argparse
import os
import time
from collections.abc import Callable

os.environ.setdefault("NUMBA_NUM_THREADS", "1")

import numpy as np  # noqa: E402

import aimbot  # noqa: E402
from bench_core import per_view_seconds, scene_frames, stacked  # noqa: E402


def batch_seconds(run: Callable[[], object], repeats: int = 5) -> float:
    """The fastest of ``repeats`` calls of ``run`` after one warm-up call."""
    run()
    best = float("inf")
    for _ in range(repeats):
        start = time.perf_counter()
        run()
        best = min(best, time.perf_counter() - start)
    return best


def report(label: str, drawn: float, layer: float, blended: float, unit: str = "us/view") -> None:
    print(
        f"  {label:34s} drawn in {drawn * 1e6:8.1f} {unit}   layer {layer * 1e6:8.1f} ({layer / drawn:4.2f}x)   "
        f"layer + composite {blended * 1e6:8.1f} ({blended / drawn:4.2f}x)"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--size", type=int, default=256)
    parser.add_argument("--frames", type=int, default=100)
    parser.add_argument("--batch", type=int, default=64)
    args = parser.parse_args()
    size = args.size
    fixed, fixed_rgb, fixed_depth, frames = scene_frames(size, args.frames)
    print(
        f"aimbot cue-layer benchmark: {size}x{size}, {len(frames)} poses, one core; drawn-in path and layer path "
        "timed side by side in this run"
    )

    one_view = {
        "core fixed view (shooting line)": (
            lambda f: aimbot.shooting_line(fixed_rgb, fixed_depth, fixed, f[0]),
            lambda f: aimbot.cue_layer(fixed_depth, fixed, f[0]),
            lambda f: aimbot.composite(fixed_rgb, aimbot.cue_layer(fixed_depth, fixed, f[0])),
        ),
        "core wrist view (reticle)": (
            lambda f: aimbot.reticle(f[2], f[3], f[1], f[0]),
            lambda f: aimbot.cue_layer(f[3], f[1], f[0], kind="wrist"),
            lambda f: aimbot.composite(f[2], aimbot.cue_layer(f[3], f[1], f[0], kind="wrist")),
        ),
    }
    for label, calls in one_view.items():
        drawn, layer, blended = (per_view_seconds(call, frames) for call in calls)
        report(label, drawn, layer, blended)

    count = len(frames)
    ees = stacked([f[0] for f in frames])
    batches = {
        "fixed": (np.broadcast_to(fixed_rgb, (count, size, size, 3)), np.stack([fixed_depth] * count), fixed),
        "wrist": (
            np.stack([f[2] for f in frames]),
            np.stack([f[3] for f in frames]),
            aimbot.Camera(frames[0][1].K, np.stack([f[1].cam_from_world for f in frames]), size, size),
        ),
    }
    for kind, (rgb, depth, camera) in batches.items():
        report(f"core batch of {count}, {kind}", *core_batch(kind, rgb, depth, camera, ees))

    try:
        import torch
    except ImportError:
        print("  tensor engine: torch is not installed (pip install 'aimbot[torch]'); skipped")
        return
    import aimbot.torch as engine

    torch.set_num_threads(1)
    batch = min(args.batch, count)
    for kind, (rgb, depth, camera) in batches.items():
        images = torch.from_numpy(np.ascontiguousarray(rgb[:batch])).permute(0, 3, 1, 2).float() / 255
        depths = torch.from_numpy(np.ascontiguousarray(depth[:batch]))
        poses_of_camera = camera.cam_from_world[:batch] if kind == "wrist" else camera.cam_from_world
        cameras = engine.CameraBatch(camera.K, poses_of_camera)
        ee = engine.EndEffectorBatch(ees.world_from_ee[:batch], ees.is_open[:batch])
        report(f"torch engine (CPU) batch of {batch}, {kind}", *engine_batch(kind, images, depths, cameras, ee))


def core_batch(kind: str, rgb: np.ndarray, depth: np.ndarray, camera: aimbot.Camera, ees: aimbot.EndEffector):
    """Seconds per frame of ``render_batch``, ``cue_layer_batch`` and ``cue_layer_batch`` + ``composite``."""
    count = len(depth)
    drawn = batch_seconds(lambda: aimbot.render_batch(rgb, depth, camera, ees, kind=kind))
    layer = batch_seconds(lambda: aimbot.cue_layer_batch(depth, camera, ees, kind=kind))
    blended = batch_seconds(lambda: aimbot.composite(rgb, aimbot.cue_layer_batch(depth, camera, ees, kind=kind)))
    return drawn / count, layer / count, blended / count


def engine_batch(kind: str, images, depths, cameras, ee):
    """Seconds per view of the tensor engine's ``render``, ``cue_layer`` and ``cue_layer`` + ``composite``."""
    import aimbot.torch as engine

    count = len(images)
    drawn = batch_seconds(lambda: engine.render(images, depths, cameras, ee, kind=kind))
    layer = batch_seconds(lambda: engine.cue_layer(depths, cameras, ee, kind=kind))
    blended = batch_seconds(lambda: engine.composite(images, engine.cue_layer(depths, cameras, ee, kind=kind)))
    return drawn / count, layer / count, blended / count


if __name__ == "__main__":
    main()
