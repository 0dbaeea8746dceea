"""Views/s of the batched tensor engine (aimbot.torch) beside the numba core, same frames, same run.

Frames: the analytic table-top scene of aimbot.synthetic, end-effector poses around the box (those of
bench_core.py). Both engines start from raw arrays each call, as a user would: the core builds its
Camera and EndEffector and validates them, the tensor engine takes tensors already on its device (for
a GPU, the batch a data loader just moved there). Prints views/s per batch size and the ratio.

    python benchmarks/bench_torch.py [--size 256] [--batches 1 32 256] [--device cpu] [--threads 1]

On a GPU: benchmarks/bench_torch_gpu.py (it says so and stops when there is none).
"""

from __future__ import annotations

import argparse
import os
import time

os.environ.setdefault("NUMBA_NUM_THREADS", "1")

import numpy as np  # noqa: E402
import torch  # noqa: E402

import aimbot  # noqa: E402
import aimbot.torch  # noqa: E402
from aimbot import synthetic  # noqa: E402
from aimbot.torch import CameraBatch, EndEffectorBatch  # noqa: E402
from bench_core import poses  # noqa: E402


def frames(size: int, count: int, kind: str) -> dict[str, np.ndarray]:
    """``count`` views of one kind: images, depth, K, cam_from_world, world_from_ee, is_open (raw arrays)."""
    scene = synthetic.Scene()
    ee = poses(count, seed=3)
    if kind == "fixed":
        camera = synthetic.fixed_camera(size, size)
        rgb, depth = scene.render(camera)
        cameras = [camera] * count
        views = [(rgb, depth)] * count
    else:
        cameras = [synthetic.wrist_camera(e, size, size) for e in ee]
        views = [scene.render(c) for c in cameras]
    return {
        "rgb": np.stack([v[0] for v in views]),
        "depth": np.stack([v[1] for v in views]),
        "K": cameras[0].K.copy(),
        "cam_from_world": np.stack([c.cam_from_world for c in cameras]),
        "world_from_ee": np.stack([e.world_from_ee for e in ee]),
        "is_open": np.array([e.is_open for e in ee]),
    }


def core_call(data: dict[str, np.ndarray], kind: str, style: aimbot.Style):
    """The core's batch call from raw arrays (a fixed camera has one pose, a wrist camera one per frame)."""
    size = data["rgb"].shape[1]
    pose = data["cam_from_world"][0] if kind == "fixed" else data["cam_from_world"]

    def run() -> None:
        camera = aimbot.Camera(data["K"], pose, size, size)
        ee = aimbot.EndEffector.from_matrix(data["world_from_ee"], data["is_open"])
        aimbot.render_batch(data["rgb"], data["depth"], camera, ee, kind=kind, style=style)

    return run


def torch_call(data: dict[str, np.ndarray], kind: str, style: aimbot.Style, device: str):
    tensors = {key: torch.from_numpy(np.ascontiguousarray(value)).to(device) for key, value in data.items()}

    def run() -> None:
        aimbot.torch.render(
            tensors["rgb"],
            tensors["depth"],
            CameraBatch(tensors["K"], tensors["cam_from_world"]),
            EndEffectorBatch(tensors["world_from_ee"], tensors["is_open"]),
            kind=kind,
            style=style,
        )
        if device != "cpu":
            torch.cuda.synchronize()

    return run


def views_per_second(run, views: int, min_seconds: float = 1.0, min_calls: int = 3) -> float:
    """Best of repeated timings (after a warm-up call), in views per second."""
    run()
    best = float("inf")
    spent, calls = 0.0, 0
    while spent < min_seconds or calls < min_calls:
        start = time.perf_counter()
        run()
        seconds = time.perf_counter() - start
        best = min(best, seconds)
        spent += seconds
        calls += 1
    return views / best


def compare(size: int, batches: list[int], device: str, styles: list[str], target: float | None = None) -> None:
    """Print the core's and the tensor engine's views/s for each kind, style and batch size."""
    for kind in ("fixed", "wrist"):
        data = frames(size, max(batches), kind)
        for name in styles:
            style = aimbot.Style.preset(name)
            for batch in batches:
                sub = {k: v[:batch] if v.ndim and v.shape[0] == max(batches) else v for k, v in data.items()}
                core = views_per_second(core_call(sub, kind, style), batch)
                tensor = views_per_second(torch_call(sub, kind, style, device), batch)
                verdict = ""
                if target is not None and batch >= 256:
                    verdict = f"  (target >= {target:,.0f} views/s: {'ok' if tensor >= target else 'BELOW TARGET'})"
                print(
                    f"  {kind:5s} {name:12s} B={batch:5d}: numba core {core:11,.0f} views/s | "
                    f"aimbot.torch on {device} {tensor:11,.0f} views/s ({tensor / core:6.2f}x the core){verdict}"
                )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--size", type=int, default=256)
    parser.add_argument("--batches", type=int, nargs="+", default=[1, 32, 256])
    parser.add_argument("--device", default="cpu")
    parser.add_argument("--threads", type=int, default=1, help="torch CPU threads (the core runs on one)")
    parser.add_argument("--styles", nargs="+", default=["default", "random"])
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    print(
        f"aimbot.torch benchmark: {args.size}x{args.size}, torch {torch.__version__} on {args.device} "
        f"({args.threads} CPU thread(s)), numba core on one core"
    )
    compare(args.size, args.batches, args.device, args.styles)


if __name__ == "__main__":
    main()
