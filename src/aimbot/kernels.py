"""How the core's compiled kernels are built: one decorator, so every kernel shares the same options."""

from __future__ import annotations

import sys
from collections.abc import Callable
from typing import Any, TextIO, TypeVar

import numba
import numpy as np

F = TypeVar("F", bound=Callable[..., Any])


def kernel(function: F | None = None, *, inline: bool = False) -> Any:
    """Compile ``function`` with numba (``@kernel`` or ``@kernel(inline=True)`` for small helpers).

    Options: cached on disk (no recompilation per process), the GIL released (threads can run kernels
    side by side), and NumPy's error model: float division follows IEEE (the kernels guard every
    divisor), which spares a zero check per division in the inner loops (about a tenth of the time
    of a shooting line).
    """
    decorate = numba.njit(cache=True, nogil=True, error_model="numpy", inline="always" if inline else "never")
    return decorate if function is None else decorate(function)


def compiled_on_disk(*dispatchers: Any) -> bool:
    """Whether the next call of each kernel loads compiled code (from this process or numba's on-disk
    cache) instead of compiling it (see :data:`COMPILE_SECONDS`).

    Reads numba's cache index of each dispatcher (microseconds; the index is keyed on the source file's
    timestamp, so an edited kernel reads as not compiled). A dispatcher without a cache, or a numba whose
    internals differ, counts as compiled: the check only decides whether to print a notice.
    """
    for dispatcher in dispatchers:
        if getattr(dispatcher, "overloads", None):
            continue
        load_index = getattr(getattr(getattr(dispatcher, "_cache", None), "_cache_file", None), "_load_index", None)
        try:
            if load_index is not None and not load_index():
                return False
        except Exception:  # noqa: BLE001 - a damaged or foreign index: numba recompiles, the notice is optional
            continue
    return True


@kernel(inline=True)
def all_finite(values: Any) -> bool:
    """Whether every entry of the array ``values`` is finite (no NaN, no infinity).

    A loop rather than ``np.all(np.isfinite(values))``, which allocates a temporary array per call.
    """
    for value in values.flat:
        if not np.isfinite(value):
            return False
    return True


def per_item(
    kernel_function: Callable[..., None], items: np.ndarray, item_ndim: int, out_item: tuple[int, ...], *args: Any
) -> np.ndarray:
    """Run ``kernel_function(*args, items, out)`` on ``items`` flattened to ``(N, *item)`` and a new ``out``
    ``(N, *out_item)``; returns ``out`` shaped like ``items`` (leading axes kept), flagged read-only.

    For the derived attributes (a camera's projection, an end-effector's rotation) computed on first access.
    """
    split = items.ndim - item_ndim  # leading axes before it, one item's axes after
    out = np.empty(items.shape[:split] + out_item)
    kernel_function(*args, items.reshape((-1, *items.shape[split:])), out.reshape((-1, *out_item)))
    out.setflags(write=False)
    return out


#: Printed once when a command is about to compile the kernels (a fresh install or an edited kernel).
COMPILE_NOTICE = "aimbot: compiling the cue kernels once ({seconds}; cached on disk afterwards)..."
#: Measured for one ``aimbot render`` with an empty cache: 17.6 s on 2 cores, 121 s with ~13 busy processes on them.
COMPILE_SECONDS = "about 20 s on idle cores, minutes on a busy machine"


def announce_compilation(batched: bool = False, stream: TextIO | None = None, seconds: str = COMPILE_SECONDS) -> bool:
    """Print :data:`COMPILE_NOTICE` to ``stream`` (default stderr) when the next cue call compiles.

    Args:
        batched: the call is :func:`aimbot.render_batch` (else a single-frame cue: ``shooting_line``,
            ``reticle``, ``augment``).
        stream: where to print.
        seconds: the expected compile time, as stated.

    Returns:
        Whether the notice was printed.
    """
    from aimbot import render

    if compiled_on_disk(render._cue_frames if batched else render._cue_frame):
        return False
    print(COMPILE_NOTICE.format(seconds=seconds), file=stream or sys.stderr, flush=True)
    return True
