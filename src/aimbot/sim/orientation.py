"""Image orientation of simulator observations: bottom-up OpenGL images, 180-degree rotations.

MuJoCo reads pixels bottom-up (row 0 is the bottom of the picture). robosuite returns them that way
when ``robosuite.macros.IMAGE_CONVENTION == "opengl"`` (its default) and flips them to top-down when it
is ``"opencv"``. LIBERO / OpenVLA / openpi pipelines then rotate the image by 180 degrees
(``img[::-1, ::-1]``). aimbot's core works on top-down images (row 0 at the top, see
docs/conventions.md), so this module converts an observation image to top-down and back.

All conversions are flips of the array axes, so they are exact and their own inverses:
``stored = rotate(convention(top_down))`` where ``convention`` flips rows for ``"opengl"`` and
``rotate`` flips rows and columns when ``rotate_180``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from aimbot.errors import fail

IMAGE_CONVENTIONS = ("opengl", "opencv")


@dataclass(frozen=True)
class Orientation:
    """How an observation image is laid out relative to the top-down image aimbot draws on.

    Convention:
        ``image_convention="opengl"``: row 0 is the bottom of the picture (MuJoCo's ``glReadPixels``,
        robosuite's default ``macros.IMAGE_CONVENTION``); ``"opencv"``: row 0 is the top.
        ``rotate_180``: after that, the image was rotated by 180 degrees (rows and columns reversed),
        as LIBERO/OpenVLA/openpi pipelines do with ``img[::-1, ::-1]``.

    Attributes:
        image_convention: ``"opengl"`` or ``"opencv"``.
        rotate_180: whether a 180-degree rotation follows.
    """

    image_convention: str = "opengl"
    rotate_180: bool = False

    def __post_init__(self) -> None:
        if self.image_convention not in IMAGE_CONVENTIONS:
            raise fail(
                "image_convention",
                f"is {self.image_convention!r}",
                'pass "opengl" (bottom-up, robosuite default) or "opencv" (top-down)',
            )
        if not isinstance(self.rotate_180, bool | np.bool_):
            raise fail("rotate_180", f"is {self.rotate_180!r}", "pass True or False")

    @property
    def flip_rows(self) -> bool:
        """Whether the stored image has its rows reversed relative to top-down."""
        return (self.image_convention == "opengl") != bool(self.rotate_180)

    @property
    def flip_cols(self) -> bool:
        """Whether the stored image has its columns reversed relative to top-down."""
        return bool(self.rotate_180)

    @property
    def is_top_down(self) -> bool:
        """Whether images in this orientation already are top-down (no flip needed)."""
        return not (self.flip_rows or self.flip_cols)

    def to_top_down(self, image: np.ndarray) -> np.ndarray:
        """Return ``image`` ``(H, W, ...)`` as a top-down array (a flipped view, not a copy).

        Convention:
            Output row 0 is the top of the picture, column 0 its left edge (aimbot's convention).
        """
        return _flip(image, self.flip_rows, self.flip_cols)

    def from_top_down(self, image: np.ndarray) -> np.ndarray:
        """Return a top-down ``image`` ``(H, W, ...)`` laid out in this orientation (a flipped view).

        Convention:
            Inverse of :meth:`to_top_down` (flips are their own inverses).
        """
        return _flip(image, self.flip_rows, self.flip_cols)

    def pixel_to_top_down(self, uv: np.ndarray, width: int, height: int) -> np.ndarray:
        """Map pixel coordinates ``(..., 2)`` of the stored image to the top-down image (and back).

        Convention:
            ``(u, v) = (column, row)``, pixel centres at integers, so a reversed axis maps
            ``u -> W - 1 - u`` (likewise ``v -> H - 1 - v``).
        """
        out = np.array(uv, dtype=np.float64, copy=True)
        if self.flip_cols:
            out[..., 0] = width - 1 - out[..., 0]
        if self.flip_rows:
            out[..., 1] = height - 1 - out[..., 1]
        return out


def _flip(image: np.ndarray, rows: bool, cols: bool) -> np.ndarray:
    array = np.asarray(image)
    if array.ndim < 2:
        raise fail("image", f"has shape {array.shape}", "pass an (H, W) or (H, W, C) array")
    return array[:: -1 if rows else 1, :: -1 if cols else 1]


def robosuite_orientation(rotate_180: bool = False) -> Orientation:
    """The orientation of images produced by the running robosuite (``robosuite.macros.IMAGE_CONVENTION``).

    Convention:
        See :class:`Orientation`; ``rotate_180`` says whether the caller rotates the images afterwards.
    """
    from robosuite import macros

    return Orientation(str(macros.IMAGE_CONVENTION), rotate_180)


def to_top_down(image: np.ndarray, image_convention: str = "opengl", rotate_180: bool = False) -> np.ndarray:
    """Return an observation image ``(H, W, ...)`` as top-down (row 0 at the top), a flipped view.

    Convention:
        ``image_convention`` and ``rotate_180`` as in :class:`Orientation`.
    """
    return Orientation(image_convention, rotate_180).to_top_down(image)


def from_top_down(image: np.ndarray, image_convention: str = "opengl", rotate_180: bool = False) -> np.ndarray:
    """Return a top-down image ``(H, W, ...)`` in the given observation orientation, a flipped view.

    Convention:
        ``image_convention`` and ``rotate_180`` as in :class:`Orientation`; inverse of :func:`to_top_down`.
    """
    return Orientation(image_convention, rotate_180).from_top_down(image)


#: Named image layouts of LIBERO pipelines, relative to MuJoCo's render (see :class:`Orientation`):
#: ``"opengl"`` as rendered, bottom-up (robosuite/LIBERO observations, LIBERO's released HDF5);
#: ``"flipud"`` ``np.flipud`` of it, i.e. top-down (the official AimBot LIBERO pipeline draws on and feeds
#: the policy these); ``"rot180"`` ``img[::-1, ::-1]`` of it, i.e. top-down mirrored left-right (openpi's
#: LIBERO example, LeRobot's LIBERO data, OpenVLA's RLDS builders). Checkpoints trained on one layout do not
#: fit another.
IMAGE_LAYOUTS: dict[str, Orientation] = {
    "opengl": Orientation("opengl", False),
    "flipud": Orientation("opencv", False),
    "rot180": Orientation("opengl", True),
    "flipud_rot180": Orientation("opencv", True),
}


def image_layout(name: str) -> Orientation:
    """The :class:`Orientation` of a named layout (:data:`IMAGE_LAYOUTS`)."""
    if name not in IMAGE_LAYOUTS:
        raise fail("image layout", f"is {name!r}", f"use one of {', '.join(IMAGE_LAYOUTS)}")
    return IMAGE_LAYOUTS[name]


def layout_name(orientation: Orientation) -> str:
    """The name in :data:`IMAGE_LAYOUTS` of ``orientation`` (layouts are equal when their flips are)."""
    return layout_from_flips(orientation.flip_rows, orientation.flip_cols)


def layout_from_flips(flip_rows: bool, flip_cols: bool) -> str:
    """The name in :data:`IMAGE_LAYOUTS` of images whose rows / columns are reversed relative to top-down.

    Convention:
        ``(False, False)`` is ``"flipud"`` (top-down), ``(True, False)`` ``"opengl"``, ``(False, True)``
        ``"rot180"``, ``(True, True)`` ``"flipud_rot180"``.
    """
    flips = (bool(flip_rows), bool(flip_cols))
    return next(n for n, o in IMAGE_LAYOUTS.items() if (o.flip_rows, o.flip_cols) == flips)


def rotated_180(name: str) -> str:
    """The layout of images in layout ``name`` after ``img[::-1, ::-1]`` (e.g. ``"opengl"`` -> ``"rot180"``)."""
    orientation = image_layout(name)
    return layout_from_flips(not orientation.flip_rows, not orientation.flip_cols)


#: Depth agreement (metres) at the projected gripper points that counts as "on the gripper".
LAYOUT_TOLERANCE_M = 0.02


def gripper_points(ee: object, finger_half_gap_m: float = 0.04, hand_offset_m: float = 0.1) -> np.ndarray:
    """``(3, 3)`` world points on a parallel gripper's solid parts: both fingertips and the hand.

    Convention:
        ``ee`` is an :class:`aimbot.EndEffector` (grip site, metres, rotation world_from_ee): fingertips at
        ``+-finger_half_gap_m`` along the end-effector's y axis (robosuite/LIBERO Panda: the fingers open
        along y; half the ``gripper_width_m`` when known), the hand ``hand_offset_m`` behind the grip site
        along the pointing axis (-z).
    """
    position = np.asarray(ee.position, dtype=np.float64).reshape(3)  # type: ignore[attr-defined]
    rotation = np.asarray(ee.rotation, dtype=np.float64).reshape(3, 3)  # type: ignore[attr-defined]
    width = getattr(ee, "gripper_width_m", None)
    half = float(width) / 2 if width is not None and np.isfinite(width) and width > 0 else finger_half_gap_m
    return np.stack([position + half * rotation[:, 1], position - half * rotation[:, 1],
                     position - hand_offset_m * rotation[:, 2]])  # fmt: skip


def layouts_matching_gripper(depth: np.ndarray, camera: object, points: np.ndarray) -> dict[str, float]:
    """Per named layout, how far (metres) the depth at the projected gripper points is from those points.

    For each layout of :data:`IMAGE_LAYOUTS`, ``depth`` is read as stored in that layout (turned top-down)
    and, per point, the smallest ``|depth - z|`` in its 3x3 pixel neighbourhood is taken; the layout's error
    is the largest over the points. In the true layout every point is on the gripper (millimetres); in a
    wrong one the points fall elsewhere in the scene.

    Args:
        depth: ``(H, W)`` metric depth of a fixed camera, metres, in the layout to be determined.
        camera: the :class:`aimbot.Camera` of the top-down image.
        points: ``(N, 3)`` world points on the gripper's surface or inside it (:func:`gripper_points`).

    Returns:
        ``{layout: error_m}`` over the points in view; empty when fewer than two are.
    """
    array = np.asarray(depth, dtype=np.float64)
    if array.ndim == 3 and array.shape[-1] == 1:
        array = array[..., 0]
    height, width = array.shape
    uv, z = camera.project(np.asarray(points, dtype=np.float64).reshape(-1, 3))  # type: ignore[attr-defined]
    uv = np.where(np.isfinite(uv), uv, -1.0)  # points behind the camera project to nan: out of view
    pixels = np.round(uv).astype(int)
    inside = (z > 0) & (pixels[:, 0] >= 0) & (pixels[:, 0] < width) & (pixels[:, 1] >= 0) & (pixels[:, 1] < height)
    if inside.sum() < 2:
        return {}
    errors = {}
    for name, orientation in IMAGE_LAYOUTS.items():
        top = orientation.to_top_down(array)
        worst = 0.0
        for (u, v), zz in zip(pixels[inside], z[inside], strict=True):
            patch = top[max(0, v - 1) : v + 2, max(0, u - 1) : u + 2]
            finite = patch[np.isfinite(patch)]
            worst = max(worst, float(np.min(np.abs(finite - zz))) if finite.size else float("inf"))
        errors[name] = worst
    return errors


def check_layout(
    depth: np.ndarray,
    camera: object,
    ee: object,
    declared: str | Orientation,
    *,
    where: str = "images",
    tolerance_m: float = LAYOUT_TOLERANCE_M,
    how_to_declare: Callable[[str], str] | None = None,
) -> list[str]:
    """Check that ``declared`` is a layout in which the projected gripper lands on the gripper in ``depth``.

    ``ee`` is an :class:`aimbot.EndEffector` (its :func:`gripper_points` are projected). Returns the layouts
    consistent with the depth (empty when the gripper is out of view or no layout fits within
    ``tolerance_m``: nothing can be said). ``how_to_declare(found)`` words the fix in the error
    (default ``declare 'found'``; ``aimbot inspect`` names the spec's ``orientation`` instead).

    Raises:
        aimbot.InputError: ``declared`` is not among the consistent layouts; the message names those found.
    """
    from aimbot.errors import InputError

    name = declared if isinstance(declared, str) else layout_name(declared)
    image_layout(name)
    errors = layouts_matching_gripper(depth, camera, gripper_points(ee))
    found = [n for n, e in sorted(errors.items(), key=lambda item: item[1]) if e <= tolerance_m]
    if found and name not in found:
        raise InputError(
            f"{where}: declared image layout {name!r}, but the end-effector lands on the gripper only in layout "
            f"{' / '.join(repr(f) for f in found)} (depth at its pixels {errors[name]:.3f} m off in {name!r}, "
            f"{errors[found[0]]:.3f} m in {found[0]!r}); "
            + (how_to_declare(found[0]) if how_to_declare is not None else f"declare {found[0]!r}")
        )
    return found
