"""How the core's compiled kernels are built: one decorator, so every kernel shares the same options."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, TypeVar

import numba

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
