"""Per-view speed of the core beside the per-point Python transcription of the paper (benchmarks/baseline.py).

Same frames, same process. Frames: the analytic table-top scene of aimbot.synthetic at 256x256, with
end-effector poses drawn around the box so rays hit the box or the table. Prints per-view times and
ratios, and the batch form's throughput on one core.

    python benchmarks/bench_core.py [--frames 200] [--size 256]
"""

from __future__ import annotations

import argparse
import os
import time

os.environ.setdefault("NUMBA_NUM_THREADS", "1")

import numpy as np  # noqa: E402

import aimbot  # noqa: E402
from aimbot import synthetic  # noqa: E402
from baseline import render_on_fixed_camera, render_on_wrist_camera  # noqa: E402

TARGETS = {"new image": 20.0, "in place": 50.0}


def poses(count: int, seed: int = 0) -> list[aimbot.EndEffector]:
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(count):
        position = rng.uniform([-0.05, -0.2, 0.12], [0.15, 0.05, 0.35])
        out.append(
            synthetic.gripper_pose(tuple(position), tilt_deg=float(rng.uniform(-40, 40)), is_open=bool(rng.integers(2)))
        )
    return out


def stacked(frame_poses: list[aimbot.EndEffector]) -> aimbot.EndEffector:
    """One batched :class:`aimbot.EndEffector` ``(F, ...)`` of single poses (those of :func:`poses`), in order."""
    return aimbot.EndEffector(
        np.stack([p.position for p in frame_poses]),
        np.stack([p.quat for p in frame_poses]),
        np.array([p.is_open for p in frame_poses]),
        "xyzw",
    )


SceneFrames = tuple[aimbot.Camera, np.ndarray, np.ndarray, list[tuple]]


def scene_frames(size: int, count: int) -> SceneFrames:
    """The fixed camera, its RGB and depth, and ``count`` wrist frames ``(ee, wrist camera, rgb, depth)`` of
    the synthetic scene at ``size x size``, one per pose of :func:`poses`."""
    scene = synthetic.Scene()
    fixed = synthetic.fixed_camera(size, size)
    fixed_rgb, fixed_depth = scene.render(fixed)
    frames = []
    for ee in poses(count):
        wrist = synthetic.wrist_camera(ee, size, size)
        frames.append((ee, wrist, *scene.render(wrist)))
    return fixed, fixed_rgb, fixed_depth, frames


def per_view_seconds(fn, items, repeats: int = 5) -> float:
    """Mean over frames of each frame's fastest of ``repeats`` back-to-back calls, after one untimed call on the
    first frame (it compiles or loads the kernels).

    Each frame is timed warm, as it is right after the camera, renderer or decoder wrote it (a loop over
    hundreds of distinct 256x256 frames otherwise times DRAM reads of cold images, not the code); the
    baseline is timed the same way.
    """
    fn(items[0])
    total = 0.0
    for item in items:
        best = float("inf")
        for _ in range(repeats):
            start = time.perf_counter()
            fn(item)
            best = min(best, time.perf_counter() - start)
        total += best
    return total / len(items)


def measure(scene: SceneFrames) -> dict[str, dict[str, float]]:
    """Seconds per view of each cue (``shooting_line``, ``reticle``) for the paper transcription
    (``"baseline"``) and aimbot (``"new image"``, ``"in place"``), timed on the frames of ``scene``
    (:func:`scene_frames`) in one run."""
    fixed, fixed_rgb, fixed_depth, items = scene

    scratch = fixed_rgb.copy()
    cases = {
        "shooting_line": {
            "baseline": lambda f: render_on_fixed_camera(
                fixed_rgb, fixed_depth, fixed.cam_from_world, fixed.K, f[0].position, f[0].rotation, f[0].is_open
            ),
            "new image": lambda f: aimbot.shooting_line(fixed_rgb, fixed_depth, fixed, f[0]),
            "in place": lambda f: aimbot.shooting_line_inplace(scratch, fixed_depth, fixed, f[0]),
        },
        "reticle": {
            "baseline": lambda f: render_on_wrist_camera(
                f[2], f[3], f[1].cam_from_world, f[1].K, f[0].position, f[0].rotation, f[0].is_open
            ),
            "new image": lambda f: aimbot.reticle(f[2], f[3], f[1], f[0]),
            "in place": lambda f: aimbot.reticle_inplace(scratch, f[3], f[1], f[0]),
        },
    }
    return {
        cue: {variant: per_view_seconds(fn, items) for variant, fn in variants.items()}
        for cue, variants in cases.items()
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--frames", type=int, default=200)
    parser.add_argument("--size", type=int, default=256)
    parser.add_argument("--batch", type=int, default=20_000)
    args = parser.parse_args()
    size = args.size
    scene = scene_frames(size, args.frames)
    fixed, fixed_rgb, fixed_depth, frames = scene
    visible = np.mean([aimbot.trace(fixed_depth, fixed, ee).start_visible for ee, *_ in frames])
    lengths = np.mean([len(aimbot.trace(fixed_depth, fixed, ee).visible) for ee, *_ in frames])
    print(
        f"aimbot core benchmark: {size}x{size}, {args.frames} frames, one core; EE visible on the fixed view in "
        f"{visible:.0%} of frames, {lengths:.0f} ray points marched on average"
    )
    for cue, seconds in measure(scene).items():
        baseline = seconds["baseline"]
        print(f"  {cue:14s} baseline (paper transcription, Python loop + PIL): {baseline * 1e6:9.1f} us/view")
        for variant in ("new image", "in place"):
            ratio = baseline / seconds[variant]
            verdict = "ok" if ratio >= TARGETS[variant] else "BELOW TARGET"
            print(
                f"  {cue:14s} aimbot {variant:9s}: {seconds[variant] * 1e6:9.1f} us/view  {ratio:7.1f}x faster "
                f"(target >= {TARGETS[variant]:.0f}x: {verdict})"
            )

    batch_poses = poses(args.batch, seed=1)
    ee = stacked(batch_poses)
    depths = np.broadcast_to(fixed_depth, (args.batch, size, size))
    aimbot.trace_batch(depths[:10], fixed, stacked(batch_poses[:10]))
    start = time.perf_counter()
    batch = aimbot.trace_batch(depths, fixed, ee)
    seconds = time.perf_counter() - start
    rate = args.batch / seconds
    print(
        f"  trace_batch    {args.batch} frames in {seconds * 1e3:.1f} ms: {rate:,.0f} traces/s "
        f"(target >= 100,000: {'ok' if rate >= 1e5 else 'BELOW TARGET'}); "
        f"mean {batch.num_points.mean():.0f} points/ray"
    )
    images = np.broadcast_to(fixed_rgb, (1000, size, size, 3)).copy()
    aimbot.render_batch(images[:2], depths[:2], fixed, stacked(batch_poses[:2]), kind="fixed", inplace=True)
    sub = stacked(batch_poses[:1000])
    start = time.perf_counter()
    aimbot.render_batch(images, depths[:1000], fixed, sub, kind="fixed", inplace=True)
    seconds = time.perf_counter() - start
    print(f"  render_batch   1000 frames in place in {seconds * 1e3:.1f} ms: {1000 / seconds:,.0f} frames/s")


if __name__ == "__main__":
    main()
