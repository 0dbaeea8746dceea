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
