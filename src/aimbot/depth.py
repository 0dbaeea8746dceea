"""Depth images: validation and conversion to metres."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from aimbot.deprecation import old_positional
from aimbot.errors import check_real, fail


def _as_depth_array(depth: ArrayLike, name: str) -> np.ndarray:
    """``np.asarray(depth)``; raises naming ``name`` when it cannot be read as an array (ragged nesting)."""
    try:
        return np.asarray(depth)
    except (TypeError, ValueError) as error:
        raise fail(name, f"cannot be read as an array ({error})", "pass depth images of numbers") from None


def depth_view(
    depth: ArrayLike, depth_scale: float | None, name: str = "depth", batched: bool = False
) -> tuple[np.ndarray, float]:
    """Validate a depth image (or a stack of them) without copying it.

    Convention:
        Metric z-depth along the optical axis, metres, pixel-aligned with the RGB image; shape
        ``(H, W)`` or ``(H, W, 1)`` (``(F, H, W)`` / ``(F, H, W, 1)`` when ``batched``). Float depth is
        in metres unless ``depth_scale`` is given; integer depth (uint16 from RGB-D sensors) needs
        ``depth_scale`` in metres per unit (RealSense: 0.001). Non-finite or ``<= 0`` values are holes.

    Returns:
        The depth as a ``(H, W)`` (or ``(F, H, W)``) array view in its own dtype and the scale to
        multiply it by to get metres.

    Raises:
        InputError: wrong shape or dtype, or integer depth without ``depth_scale``.
    """
    array = _as_depth_array(depth, name)
    want = 3 if batched else 2
    if array.ndim == want + 1 and array.shape[-1] == 1:
        array = array[..., 0]
    if array.ndim != want:
        shape = "(F, H, W)" if batched else "(H, W)"
        raise fail(name, f"has shape {array.shape}", f"pass a depth image of shape {shape} (or with a trailing 1)")
    kind = array.dtype.kind
    if kind not in "fiu":
        raise fail(name, f"has dtype {array.dtype}", "pass float metres or integer depth with depth_scale")
    if depth_scale is None:
        if kind != "f":
            raise fail(
                name,
                f"has integer dtype {array.dtype} but no depth_scale was given",
                "pass depth_scale= in metres per unit (RealSense: 0.001) or convert to metres",
            )
        return array, 1.0
    scale = check_real(
        depth_scale, "depth_scale", "pass metres per depth unit, > 0 (RealSense: 0.001)", minimum=0, above=True
    )
    return array, scale


_KERNEL_DEPTH = np.dtype(np.float32)  # native byte order


def kernel_depth(
    depth: ArrayLike, depth_scale: float | None, name: str = "depth", batched: bool = False
) -> tuple[NDArray[np.float32], float]:
    """:func:`depth_view`, then the depth in the one layout the compiled kernels take.

    That layout is aligned, native-byte-order float32, flagged read-only, and C-contiguous for one image:
    numba compiles a copy of each kernel per argument type (dtype, byte order, layout and the read-only
    flag are all part of it, 20-60 s each), and reads big-endian data as native without this. Native
    float32 depth is not copied (a read-only view of it is) unless it is one non-contiguous image; any
    other dtype is converted, exactly for float16 and integer depth up to 2**24 units. A non-contiguous
    stack of native float32 images (a broadcast static depth, say) is read in place: copying it could
    take gigabytes, so stacks have two compiled layouts. Float values beyond float32's range (3.4e38 m)
    read as holes.

    Returns:
        The ``(H, W)`` (or ``(F, H, W)``) float32 depth and the scale to multiply it by to get metres.
    """
    # dtype identity is the cheap test; equality catches the equal dtype objects unpickling makes (arrays
    # sent to worker processes, Ray tasks), which would otherwise be copied for nothing.
    if (
        type(depth) is np.ndarray
        and (depth.dtype is _KERNEL_DEPTH or depth.dtype == _KERNEL_DEPTH)
        and depth_scale is None
    ):
        flags = depth.flags  # the common case first, per view: float32 metres, C-contiguous
        if depth.ndim == (3 if batched else 2) and flags.c_contiguous and flags.aligned:
            if not flags.writeable:
                return depth, 1.0
            view = depth.view()
            view.setflags(write=False)
            return view, 1.0
    array, scale = depth_view(depth, depth_scale, name, batched)
    flags = array.flags
    if array.dtype != _KERNEL_DEPTH or not flags.aligned:
        with np.errstate(over="ignore"):
            array = np.array(array, dtype=np.float32, order="C")
    elif not flags.c_contiguous and not batched:  # one image: a copy is cheaper than a second compiled layout
        array = np.ascontiguousarray(array)
    else:  # a stack is read where it lies, e.g. np.broadcast_to(depth, (F, H, W)) of a static scene
        array = array.view()
    array.flags.writeable = False
    return array, scale


@old_positional("depth_scale")
def metric_depth(depth: ArrayLike, *, depth_scale: float | None = None) -> NDArray[np.float32]:
    """Depth in metres as float32 ``(*, H, W)``, holes (non-finite or ``<= 0``) set to NaN.

    Convention:
        ``depth_scale`` is metres per unit of integer depth (RealSense: 0.001); float depth is taken
        as metres unless a scale is given.
    """
    array = _as_depth_array(depth, "depth")
    if array.ndim >= 3 and array.shape[-1] == 1:
        array = array[..., 0]
    if array.dtype.kind not in "fiu" or array.ndim < 2:
        raise fail(
            "depth", f"has dtype {array.dtype} and shape {array.shape}", "pass depth images (*, H, W) of numbers"
        )
    if depth_scale is not None:
        depth_scale = check_real(depth_scale, "depth_scale", "pass metres per depth unit, > 0", minimum=0, above=True)
    if array.dtype.kind in "iu" and depth_scale is None:
        raise fail(
            "depth",
            f"has integer dtype {array.dtype} but no depth_scale was given",
            "pass depth_scale= in metres per unit (RealSense: 0.001)",
        )
    with np.errstate(over="ignore", invalid="ignore"):
        metres = array.astype(np.float32) * np.float32(1.0 if depth_scale is None else depth_scale)
        metres[~(metres > 0) | ~np.isfinite(metres)] = np.nan
    return metres
