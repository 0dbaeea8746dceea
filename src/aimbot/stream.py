"""One view's cue from the raw arrays a data stream holds: :class:`ViewDrawer`.

A robot loop or a dataset reader holds, per frame and camera, the image, the depth, ``K``, ``cam_from_world``,
the end-effector's position and quaternion and the gripper state: plain arrays. :meth:`ViewDrawer.draw` takes
exactly those and checks them, marches the ray and draws the cue in one compiled call (:func:`_stream_view`),
instead of building an :class:`aimbot.Camera` and an :class:`aimbot.EndEffector` per view and calling
:func:`aimbot.shooting_line` on them (three compiled calls and the Python around each). The style, the view
kind and the quaternion order, which stay the same along a stream, are bound once, when the drawer is made.

The compiled call's checks are those of ``Camera``, ``EndEffector`` and the single-view functions, each a
problem code; when one finds a problem (or the arrays are of another type or layout than the one the call is
compiled for) the drawer runs the general path, the very functions named above, which raises their error, word
for word, or draws what they draw.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from aimbot.camera import Camera, _camera_problem
from aimbot.draw import check_rgb
from aimbot.end_effector import EndEffector, _unit_quat
from aimbot.errors import check_choice, check_instance
from aimbot.geometry import QUAT_ORDERS, RIGID_TOLERANCE
from aimbot.kernels import Refused, kernel
from aimbot.render import LINE, RETICLE, Image, _cue_frame, render_view
from aimbot.settings import CoreSettings, core_settings
from aimbot.style import DEFAULT_STYLE, Style
from aimbot.trace import ViewKind, check_view_kind

_UINT8, _FLOAT32, _FLOAT64 = np.dtype(np.uint8), np.dtype(np.float32), np.dtype(np.float64)  # native byte order
#: The one layout :func:`_stream_view` is compiled for: per array argument after ``kind``, its dtype and ndim;
#: every array C-contiguous, aligned and writable.
_STREAM_ARRAYS = ((_UINT8, 3), (_FLOAT32, 2), (_FLOAT64, 2), (_FLOAT64, 2), (_FLOAT64, 1), (_FLOAT64, 1))


def _stream_layout(args: tuple[Any, ...]) -> bool:
    """Whether ``args`` of :func:`_stream_view` have the types it is compiled for (asked by numba's dispatcher
    only when no compiled version matches them, so never on a warm call of that layout)."""
    arrays, is_open = args[1:7], args[9]
    for array, (dtype, ndim) in zip(arrays, _STREAM_ARRAYS, strict=True):
        if not (type(array) is np.ndarray and array.dtype == dtype and array.ndim == ndim):
            return False
        flags = array.flags
        if not (flags.c_contiguous and flags.aligned and flags.writeable):
            return False
    return type(is_open) is bool or type(is_open) is np.bool_


@kernel(accepts=_stream_layout)
def _stream_view(kind, image, depth, k, cam_from_world, position, quat, wxyz, settings, is_open, max_steps):
    """Check one view's raw arrays as :class:`ViewDrawer` promises, then draw its cue into ``image`` in place;
    returns a problem code: 0 drawn, 1 an input fails a check (nothing written).

    ``image`` ``(H, W, 3)`` uint8; ``depth`` ``(H, W)`` float32 metres; ``k`` ``(3, 3)``; ``cam_from_world``
    ``(4, 4)``; ``position`` ``(3,)`` metres; ``quat`` ``(4,)`` (``wxyz`` or xyzw order, any norm); ``settings``
    the style's :class:`aimbot.settings.CoreSettings` record at ``(H, W)``, ``max_steps`` its longest march.
    The checks are :class:`aimbot.Camera`'s (:func:`aimbot.camera._camera_problem`), :class:`aimbot.EndEffector`'s
    (:func:`aimbot.end_effector._unit_quat`, on a copy of ``quat``) and the sizes the single-view functions
    check; the dtypes and dimensions are the compiled signature's (:func:`_stream_layout`).
    """
    height, width = image.shape[0], image.shape[1]
    if (
        image.shape[2] != 3
        or height == 0
        or width == 0
        or depth.shape[0] != height
        or depth.shape[1] != width
        or k.shape != (3, 3)
        or cam_from_world.shape != (4, 4)
        or position.shape[0] != 3
        or quat.shape[0] != 4
    ):
        return 1
    if _camera_problem(k, cam_from_world, RIGID_TOLERANCE):
        return 1
    unit = quat.copy()
    if _unit_quat(position, unit):
        return 1
    _cue_frame(
        kind,
        image,
        depth,
        1.0,
        k,
        cam_from_world,
        position,
        unit,
        wxyz,
        settings,
        is_open,
        False,
        np.empty(max_steps, dtype=np.bool_),
        np.empty(6),
    )
    return 0


class ViewDrawer:
    """Draws one camera's cue (a shooting line or a reticle, in one style) on each view of a stream, from raw arrays.

    ``ViewDrawer(kind="fixed", style="default", quat_order="xyzw")`` binds what stays the same along a stream;
    :meth:`draw` takes one view's arrays as they come. It draws exactly what :func:`aimbot.shooting_line`
    (``kind="fixed"``) or :func:`aimbot.reticle` (``kind="wrist"``) draw given ``Camera(K, cam_from_world, W, H)``
    and ``EndEffector(position, quat, is_open, quat_order)``, and raises their errors for bad input.

    Convention:
        OpenCV camera axes; ``cam_from_world`` maps world points to camera points (the paper's E); pixel
        centres at integer coordinates; metres; ``quat`` the rotation of ``world_from_ee`` in ``quat_order``
        (``"xyzw"``: robosuite/SciPy, ``"wxyz"``: MuJoCo; required, never assumed).

    Args:
        kind: ``"fixed"`` (shooting line) or ``"wrist"`` (reticle).
        style: a core :class:`aimbot.Style` or a preset name (``None``: the default style).
        quat_order: the order of every ``quat`` passed to :meth:`draw`.

    Speed: one compiled call per view (after the copy of ``rgb`` a new image needs) for a style without
    ``jitter`` or ``grasp`` and arrays in the layout a stream usually holds: uint8 ``rgb`` (C-contiguous and
    writable when drawn in place), float32 ``depth`` in metres, float64 ``K``, ``cam_from_world``, ``position`` and
    ``quat``, all C-contiguous and writable, and a bool ``is_open``. Any other input (other dtypes or layouts,
    read-only or non-contiguous arrays, lists, ``depth_scale``, ``gripper_width_m``) or style takes the general
    path, ``Camera`` + ``EndEffector`` + :func:`aimbot.shooting_line` / :func:`aimbot.reticle`: correct for all of
    them, at the speed of building the objects per view (benchmarks/bench_raw_arrays.py, README "Speed").
    """

    __slots__ = ("_code", "_compiled", "_settings", "_wxyz", "kind", "quat_order", "style")

    def __init__(self, *, kind: ViewKind = "fixed", style: Style | str | None = DEFAULT_STYLE, quat_order: str) -> None:
        self.kind = check_view_kind(kind)
        self.style = Style.resolve(style)
        self.quat_order = check_choice(
            quat_order, QUAT_ORDERS, "quat_order", 'use "xyzw" (robosuite, SciPy) or "wxyz" (MuJoCo)'
        )
        self._code = LINE if kind == "fixed" else RETICLE
        self._wxyz = quat_order == "wxyz"
        # The compiled call draws the core cue of the pose as given: a style that misaligns the pose or senses
        # grasps (which needs the finger opening) draws through the general path.
        self._compiled = self.style.jitter is None and self.style.grasp is None
        self._settings: dict[tuple[int, ...], CoreSettings] = {}  # per image shape (H, W, 3)

    def __repr__(self) -> str:
        return f"ViewDrawer(kind={self.kind!r}, style={self.style.name!r}, quat_order={self.quat_order!r})"

    def draw(
        self,
        rgb: ArrayLike,
        depth: ArrayLike,
        K: ArrayLike,  # noqa: N803 - the intrinsic matrix's name throughout aimbot
        cam_from_world: ArrayLike,
        position: ArrayLike,
        quat: ArrayLike,
        is_open: bool | np.bool_,
        *,
        inplace: bool = False,
        depth_scale: float | None = None,
        gripper_width_m: float | None = None,
    ) -> Image:
        """The cue of this drawer's kind and style on one view: a new image, or ``rgb`` itself drawn into.

        Convention:
            ``rgb`` ``(H, W, 3)`` uint8 RGB; ``depth`` ``(H, W)`` metric z-depth aligned to it (metres, or
            integer with ``depth_scale``); ``K`` ``(3, 3)`` intrinsics in pixels; ``cam_from_world`` ``(4, 4)``
            rigid, metres; ``position`` ``(3,)`` world metres and ``quat`` ``(4,)`` in the drawer's
            ``quat_order`` (normalised here, the caller's array untouched); ``is_open`` the gripper state. The
            camera images ``W x H``, the size of ``rgb``. Axes and frames as the class docstring says.

        Args:
            inplace: draw into ``rgb`` (a writable uint8 array) instead of a new image.
            depth_scale: metres per unit of integer depth.
            gripper_width_m: finger opening in metres, for a style that senses grasps.

        Returns:
            The image with the cue (``rgb`` itself when ``inplace``); unchanged from ``rgb`` where the
            end-effector is behind the camera, outside the image or hidden in depth.

        Raises:
            InputError: what ``Camera``, ``EndEffector`` and :func:`aimbot.shooting_line` (or
                :func:`aimbot.shooting_line_inplace`) raise for these inputs.
        """
        if (
            self._compiled
            and type(rgb) is np.ndarray
            and (inplace is False or inplace is True)
            and depth_scale is None
            and gripper_width_m is None
        ):
            settings = self._settings.get(rgb.shape) or self._settings_of(rgb)
            if settings is not None:
                target = rgb if inplace else rgb.copy()  # a C-contiguous copy, whatever rgb's layout
                try:
                    problem = _stream_view(
                        self._code, target, depth, K, cam_from_world, position, quat, self._wxyz, settings.record,
                        is_open, settings.max_steps,
                    )  # fmt: skip
                except Refused:  # another type or layout than the compiled one
                    problem = 1
                if not problem:
                    return target
        return self._draw_general(rgb, depth, K, cam_from_world, position, quat, is_open, inplace, depth_scale,
                                  gripper_width_m)  # fmt: skip

    def _settings_of(self, rgb: np.ndarray) -> CoreSettings | None:
        """The style's kernel settings at the size of ``rgb``, kept by its shape; None unless ``rgb`` holds
        non-empty ``(H, W, 3)`` images (the general path then says what is wrong)."""
        if rgb.ndim != 3 or not rgb.shape[0] or not rgb.shape[1]:
            return None
        settings = core_settings(self.style, (rgb.shape[0], rgb.shape[1]))
        self._settings[rgb.shape] = settings
        return settings

    def _draw_general(
        self,
        rgb: ArrayLike,
        depth: ArrayLike,
        K: ArrayLike,  # noqa: N803
        cam_from_world: ArrayLike,
        position: ArrayLike,
        quat: ArrayLike,
        is_open: bool | np.bool_,
        inplace: bool,
        depth_scale: float | None,
        gripper_width_m: float | None,
    ) -> Image:
        """:meth:`draw` through the objects and the single-view functions: any input, any core style."""
        check_instance(inplace, bool | np.bool_, "inplace", "True or False")
        image = check_rgb(rgb)
        height, width = image.shape[:2]
        camera = Camera(K, cam_from_world, width, height)
        ee = EndEffector(position, quat, is_open, self.quat_order, gripper_width_m)
        target = image if inplace else image.copy()
        render_view(self.kind, target, depth, camera, ee, self.style, depth_scale, traced=False)
        return target
