"""The tensor engine's views/s on a CUDA GPU beside the numba core on one CPU core, when a GPU is there.

Target: >= 1,000,000 views/s at 256x256 on one H100 for B >= 256. Without a CUDA device this script
says so and measures nothing (exit status 0: not a failure of the code).

    python benchmarks/bench_torch_gpu.py [--size 256] [--batches 256 1024 4096]
"""

from __future__ import annotations

import argparse
import sys

import torch

from bench_torch import compare

TARGET = 1e6


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--size", type=int, default=256)
    parser.add_argument("--batches", type=int, nargs="+", default=[256, 1024, 4096])
    parser.add_argument("--styles", nargs="+", default=["default", "random"])
    args = parser.parse_args()
    if not torch.cuda.is_available():
        print(
            f"no CUDA GPU on this machine (torch {torch.__version__}, CUDA build: {torch.version.cuda or 'no'}): "
            "the GPU benchmark measured nothing"
        )
        sys.exit(0)
    print(
        f"aimbot.torch GPU benchmark: {args.size}x{args.size} on {torch.cuda.get_device_name()}, numba core on one core"
    )
    compare(args.size, args.batches, "cuda", args.styles, target=TARGET)


if __name__ == "__main__":
    main()
