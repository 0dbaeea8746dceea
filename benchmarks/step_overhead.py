"""Shared by the wrapper benchmarks: time env steps of two variants interleaved, print the overhead."""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable, Mapping, Sequence
from typing import Any


def interleaved_times(variants: Mapping[str, Callable[[], Any]], steps: int, warmup: int) -> dict[str, list[float]]:
    """Seconds per call of each variant, the variants called in turn (machine load hits all alike);
    the first ``warmup`` rounds (numba compilation) are not kept."""
    times: dict[str, list[float]] = {name: [] for name in variants}
    for i in range(warmup + steps):
        for name, step in variants.items():
            start = time.perf_counter()
            step()
            elapsed = time.perf_counter() - start
            if i >= warmup:
                times[name].append(elapsed)
    return times


def print_overhead(plain: Sequence[float], wrapped: Sequence[float], alone: Sequence[float], target: float) -> None:
    """Print medians (and means) of plain and wrapped steps, the wrapper's own work and the ratio vs ``target``."""
    plain_s, wrapped_s, alone_s = statistics.median(plain), statistics.median(wrapped), statistics.median(alone)
    ratio = wrapped_s / plain_s
    print(f"  env.step            : {1000 * plain_s:8.1f} ms  (mean {1000 * statistics.mean(plain):.1f})")
    print(f"  env.step + AimBot   : {1000 * wrapped_s:8.1f} ms  (mean {1000 * statistics.mean(wrapped):.1f})")
    print(f"  wrapper work alone  : {1000 * alone_s:8.2f} ms  ({100 * alone_s / plain_s:.2f} % of env.step)")
    print(f"  ratio wrapped/plain : {ratio:.4f}  (overhead {100 * (ratio - 1):+.2f} %, target <= "
          f"{100 * target:.0f} %: {'met' if ratio - 1 <= target else 'NOT met'})")  # fmt: skip
