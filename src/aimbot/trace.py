"""Marching the gripper's pointing ray through a depth image (the paper's FindStopPoint).

The march is Algorithm FindStopPoint of the paper's Appendix A.1: from the end-effector origin, steps
of ``step_m`` along the pointing axis; each point is projected and checked with CheckVisibility; the
march ends once ``tolerance`` invisible points have been seen (counted in total, not consecutively, as
in the paper) or after ``max_distance_m``.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from functools import cached_property
from typing import Any, Literal, NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from aimbot.camera import Camera
from aimbot.depth import kernel_depth
from aimbot.describe import settings_repr
from aimbot.end_effector import EndEffector
from aimbot.errors import InputTypeError, check_instance, check_integer, check_real, fail, wrong_type
from aimbot.geometry import FloatArray, as_float_array, unit_vectors
from aimbot.kernels import kernel

HolePolicy = Literal["pass", "block"]
ViewKind = Literal["fixed", "wrist"]
MarchRules = Literal["paper", "official_libero"]

# A point on the boundary between two pixels reads the pixel after it, and so does a point up to this
# many pixels before the boundary: then floating-point noise in the projection never decides which
# pixel a ray reads. A wrist camera looking along the gripper's axis puts the ray on its principal
# point, cx = (W - 1) / 2, which is such a boundary for every even width.
PIXEL_SNAP = 1e-9

# Most points one ray may march: each view allocates one entry per point, and a 1 nm step over 2 m
# (2e9 points) would exhaust memory; 10^5 points is a 20 micrometre step over 2 m.
MAX_RAY_POINTS = 100_000

# Largest occlusion patch (TraceConfig.occlusion_patch_px): the official LIBERO code reads 2x2; beyond a
# few pixels a patch hides thin objects the ray passes in front of.
MAX_OCCLUSION_PATCH_PX = 16


def inside_image(uv: FloatArray, width: int, height: int) -> NDArray[np.bool_]:
    """Whether pixels ``uv`` ``(*, 2)`` lie inside a ``width x height`` image by CheckVisibility's rule
    (:func:`_is_visible`, with :data:`PIXEL_SNAP`); NaN pixels (behind the camera) do not."""
    lo = -0.5 - PIXEL_SNAP
    u, v = uv[..., 0], uv[..., 1]
    return (lo <= u) & (u < width + lo) & (lo <= v) & (v < height + lo)


@dataclass(frozen=True)
class TraceConfig:
    """How the pointing ray is marched.

    Attributes:
        step_m: step length along the ray, metres (the paper's delta).
        tolerance: number of invisible points after which the march ends (the paper's N).
        max_distance_m: longest march, metres (2 m in the paper).
        depth_epsilon_m: a point is visible when ``z + depth_epsilon_m < depth`` (the paper's epsilon).
        ee_occlusion_slack_m: on fixed views, the end-effector origin itself counts as visible when it
            lies less than this far behind the observed surface (``z - slack < depth``): the gripper's own
            fingers and a held object, a few centimetres in front of the origin, would otherwise hide it
            and suppress the cue (a held Lift cube's face is 2.5-3 cm in front of robosuite's grip site).
        wrist_ee_occlusion_slack_m: the same on wrist views, where the palm sits in front of the origin
            (robosuite's Panda wrist camera sees the grip site about 4 cm behind the palm's edge).
        holes: how a ray point over a depth hole (non-finite or ``<= 0``) counts: ``"pass"`` treats
            the hole as free space (visible), ``"block"`` as an occluder (invisible).
        pointing_axis: the gripper's pointing direction in the end-effector frame (normalised).
        wrist_step_m: the march step on wrist views, metres; None: ``step_m`` (the official LIBERO
            rendering marches 1 cm on fixed views and 3 mm on the wrist view).
        wrist_tolerance: the invisible-point tolerance on wrist views; None: ``tolerance``.
        occlusion_patch_px: a point is visible only when nearer than the observed depth at each of the
            ``n x n`` pixels whose centres are nearest to it (pixels outside the image ignored): 1 reads
            the pixel containing it (the paper); 2 the four whose centres surround it, the official
            LIBERO code's ``D[v-1:v+1, u-1:u+1].min() < z`` (robosuite's pixel index is aimbot's
            ``u + 0.5`` rounded). Holes in the patch count by ``holes``.
        rules: ``"paper"`` (FindStopPoint and CheckVisibility of the paper, as above) or
            ``"official_libero"``: the rules of the official AimBot LIBERO code (openvla-mini's
            ``reticle_builder.py``, docs/official-libero.md), for the march and for the cues drawn from
            it: pixels indexed by truncation (``int(u + 0.5)``, robosuite's ``int()`` of its coordinate), the
            ``n x n`` patch ending at that pixel (``D[v-1:v+1, u-1:u+1]`` for 2), visible when its smallest
            depth is at least ``z + depth_epsilon_m``, invisible samples tolerated only among the first
            ``2 * tolerance``, the end-effector's own depth test ignored (the slacks are unused).
    """

    step_m: float = 0.005
    tolerance: int = 10
    max_distance_m: float = 2.0
    depth_epsilon_m: float = 0.005
    ee_occlusion_slack_m: float = 0.05
    wrist_ee_occlusion_slack_m: float = 0.06
    holes: HolePolicy = "pass"
    pointing_axis: tuple[float, float, float] = (0.0, 0.0, 1.0)
    wrist_step_m: float | None = None
    wrist_tolerance: int | None = None
    occlusion_patch_px: int = 1
    rules: MarchRules = "paper"

    __repr__ = settings_repr

    def __post_init__(self) -> None:
        step = check_real(self.step_m, "step_m", "pass a step length in metres > 0", minimum=0, above=True)
        tolerance = check_integer(self.tolerance, "tolerance", "pass a whole number of points >= 0", minimum=0)
        longest = check_real(self.max_distance_m, "max_distance_m", "pass metres >= step_m", minimum=step)
        if longest / step > MAX_RAY_POINTS:
            raise fail(
                "step_m",
                f"is {self.step_m}: {longest / step:.3g} points over max_distance_m={self.max_distance_m}",
                f"pass step_m >= max_distance_m / {MAX_RAY_POINTS} (the march allocates one entry per point)",
            )
        values: dict[str, Any] = {"step_m": step, "tolerance": tolerance, "max_distance_m": longest}
        if self.wrist_step_m is not None:
            wrist_step = check_real(
                self.wrist_step_m, "wrist_step_m", "pass a step length in metres > 0, or None", minimum=0, above=True
            )
            if longest / wrist_step > MAX_RAY_POINTS:
                raise fail(
                    "wrist_step_m",
                    f"is {self.wrist_step_m}: {longest / wrist_step:.3g} points over max_distance_m={longest}",
                    f"pass wrist_step_m >= max_distance_m / {MAX_RAY_POINTS} (the march allocates one entry per point)",
                )
            values["wrist_step_m"] = wrist_step
        if self.wrist_tolerance is not None:
            values["wrist_tolerance"] = check_integer(
                self.wrist_tolerance, "wrist_tolerance", "pass a whole number of points >= 0, or None", minimum=0
            )
        patch = check_integer(
            self.occlusion_patch_px, "occlusion_patch_px", "pass a patch size in pixels >= 1", minimum=1
        )
        if patch > MAX_OCCLUSION_PATCH_PX:
            raise fail("occlusion_patch_px", f"is {patch}", f"pass at most {MAX_OCCLUSION_PATCH_PX} pixels")
        values["occlusion_patch_px"] = patch
        for name in ("depth_epsilon_m", "ee_occlusion_slack_m", "wrist_ee_occlusion_slack_m"):
            values[name] = check_real(getattr(self, name), name, "pass finite metres")
        if not isinstance(self.holes, str) or self.holes not in ("pass", "block"):
            raise fail("holes", f"is {self.holes!r}", 'use "pass" (holes are free space) or "block"')
        if not isinstance(self.rules, str) or self.rules not in ("paper", "official_libero"):
            raise fail("rules", f"is {self.rules!r}", 'use "paper" or "official_libero" (docs/official-libero.md)')
        axis = as_float_array(self.pointing_axis, "pointing_axis", (3,))
        if axis.shape != (3,) or not np.any(axis):
            raise fail("pointing_axis", f"is {self.pointing_axis}", "pass a non-zero 3-vector, e.g. (0, 0, 1)")
        for name, value in values.items():
            object.__setattr__(self, name, value)
        object.__setattr__(self, "pointing_axis", tuple(float(a) for a in unit_vectors(axis)))

    def slack_m(self, kind: ViewKind) -> float:
        """The end-effector occlusion slack of a ``"fixed"`` or ``"wrist"`` view, metres."""
        return self.wrist_ee_occlusion_slack_m if check_view_kind(kind) == "wrist" else self.ee_occlusion_slack_m

    def step_for(self, kind: ViewKind) -> float:
        """The march step of a ``"fixed"`` or ``"wrist"`` view, metres."""
        if check_view_kind(kind) == "wrist" and self.wrist_step_m is not None:
            return self.wrist_step_m
        return self.step_m

    def tolerance_for(self, kind: ViewKind) -> int:
        """The invisible-point tolerance of a ``"fixed"`` or ``"wrist"`` view."""
        if check_view_kind(kind) == "wrist" and self.wrist_tolerance is not None:
            return self.wrist_tolerance
        return self.tolerance

    def max_steps_for(self, kind: ViewKind) -> int:
        """Number of ray points a ``"fixed"`` or ``"wrist"`` view marches at most:
        ``floor(max_distance_m / step)``."""
        return int(np.floor(self.max_distance_m / self.step_for(kind) + 1e-9))

    @property
    def max_steps(self) -> int:
        """Number of ray points a fixed view marches at most: ``floor(max_distance_m / step_m)``."""
        return self.max_steps_for("fixed")


@kernel(inline=True)
def _homogeneous(projection: np.ndarray, point: np.ndarray, w: float) -> tuple[float, float, float]:
    """``projection @ (point, w)``: homogeneous pixel of a point (``w = 1``) or of a direction (``w = 0``)."""
    return (
        projection[0, 0] * point[0] + projection[0, 1] * point[1] + projection[0, 2] * point[2] + projection[0, 3] * w,
        projection[1, 0] * point[0] + projection[1, 1] * point[1] + projection[1, 2] * point[2] + projection[1, 3] * w,
        projection[2, 0] * point[0] + projection[2, 1] * point[1] + projection[2, 2] * point[2] + projection[2, 3] * w,
    )


@kernel(inline=True)
def _ray_pixel(origin_h: tuple, direction_h: tuple, distance: float) -> tuple[float, float, float]:
    """``(u, v, z)`` at ``distance`` along a ray given by its homogeneous origin and direction (see
    :func:`_homogeneous`): the projection is linear, so a march adds instead of multiplying matrices."""
    x = origin_h[0] + distance * direction_h[0]
    y = origin_h[1] + distance * direction_h[1]
    z = origin_h[2] + distance * direction_h[2]
    if z <= 0.0:
        return np.nan, np.nan, z
    inverse_z = 1.0 / z
    return x * inverse_z, y * inverse_z, z


@kernel(inline=True)
def _project(
    projection: np.ndarray, origin: np.ndarray, direction: np.ndarray, distance: float
) -> tuple[float, float, float]:
    """``(u, v, z)`` of the world point ``origin + distance * direction`` (NaN pixel behind the camera).

    ``projection`` is :attr:`Camera.projection` ``(3, 4)``; its last row yields the camera-frame z.
    """
    return _ray_pixel(_homogeneous(projection, origin, 1.0), _homogeneous(projection, direction, 0.0), distance)


@kernel(inline=True)
def _is_visible(
    depth: np.ndarray, scale: float, u: float, v: float, z: float, epsilon: float, holes_block: bool, patch: int = 1
) -> bool:
    """CheckVisibility: in front of the camera, inside the image, and nearer than the observed depth (of
    every pixel of the ``patch x patch`` nearest to the point, see ``TraceConfig.occlusion_patch_px``)."""
    if not z > 0.0:
        return False
    height, width = depth.shape
    lo = -0.5 - PIXEL_SNAP
    if not (lo <= u < width + lo and lo <= v < height + lo):
        return False
    if patch > 1:
        return _patch_visible(depth, scale, u, v, z, epsilon, holes_block, patch)
    observed = depth[int(np.floor(v + 0.5 + PIXEL_SNAP)), int(np.floor(u + 0.5 + PIXEL_SNAP))] * scale
    if not (observed > 0.0 and observed < np.inf):
        return not holes_block
    return z + epsilon < observed


@kernel(inline=True)
def _patch_visible(
    depth: np.ndarray, scale: float, u: float, v: float, z: float, epsilon: float, holes_block: bool, patch: int
) -> bool:
    """:func:`_is_visible` of a point inside the image over the ``patch x patch`` pixels whose centres are
    nearest to it: columns from ``floor(u + 1 - patch / 2)`` on (``round(u)`` for 1, the two centres around
    ``u`` for 2), likewise rows; pixels outside the image are left out, holes count by ``holes_block``."""
    height, width = depth.shape
    first_v = int(np.floor(v + 1.0 - 0.5 * patch + PIXEL_SNAP))
    first_u = int(np.floor(u + 1.0 - 0.5 * patch + PIXEL_SNAP))
    for row in range(max(first_v, 0), min(first_v + patch, height)):
        for col in range(max(first_u, 0), min(first_u + patch, width)):
            observed = depth[row, col] * scale
            if not (observed > 0.0 and observed < np.inf):
                if holes_block:
                    return False
            elif not z + epsilon < observed:
                return False
    return True


@kernel(inline=True)
def official_pixel(u: float, v: float) -> tuple[int, int]:
    """The pixel the official LIBERO code reads and draws a point ``(u, v)`` at: robosuite's coordinate is
    aimbot's plus 0.5, and ``_3d_to_2d`` truncates it with ``int()`` (reticle_builder.py, ``_3d_to_2d``).
    ``u``, ``v`` must lie in ``(-1.5, 2**31)``; :data:`PIXEL_SNAP` keeps rounding noise from deciding."""
    return int(u + 0.5 + PIXEL_SNAP), int(v + 0.5 + PIXEL_SNAP)


@kernel(inline=True)
def _official_in_view(depth: np.ndarray, u: float, v: float, z: float, patch: int) -> bool:
    """The official ``_check_visibility`` up to its depth test (codes -1 and -2): in front of the camera,
    the truncated pixel inside the image, and its ``patch x patch`` slice ending at that pixel non-empty
    (``D[v-1:v+1, u-1:u+1]`` is empty in row or column 0)."""
    if not z > 0.0:
        return False
    height, width = depth.shape
    # int() truncates towards zero: a coordinate in (-1, 0) reads index 0
    if not (-1.0 < u + 0.5 + PIXEL_SNAP < width and -1.0 < v + 0.5 + PIXEL_SNAP < height):
        return False
    col, row = official_pixel(u, v)
    return col - patch + 1 >= 0 and row - patch + 1 >= 0


@kernel(inline=True)
def _official_visible(
    depth: np.ndarray, scale: float, u: float, v: float, z: float, epsilon: float, holes_block: bool, patch: int
) -> bool:
    """The official ``_check_visibility``: :func:`_official_in_view`, then visible unless a pixel of the
    patch is nearer than ``z + epsilon`` (``region.min() < Z_c + threshold`` is occluded); holes count by
    ``holes_block``."""
    if not _official_in_view(depth, u, v, z, patch):
        return False
    col, row = official_pixel(u, v)
    for r in range(row - patch + 1, row + 1):
        for c in range(col - patch + 1, col + 1):
            observed = depth[r, c] * scale
            if not (observed > 0.0 and observed < np.inf):
                if holes_block:
                    return False
            elif observed < z + epsilon:
                return False
    return True


@kernel(inline=True)
def _march_official(
    depth: np.ndarray,
    scale: float,
    origin_h: tuple,
    direction_h: tuple,
    step: float,
    tolerance: int,
    epsilon: float,
    holes_block: bool,
    visible_out: np.ndarray,
    patch: int,
) -> tuple[int, int]:
    """The official ``_find_stop_point`` (``rules="official_libero"``): an invisible sample stops the march
    once more than ``2 * tolerance`` samples are recorded, and any sample stops it once more than
    ``tolerance`` of the first ``2 * tolerance`` are invisible; with ``tolerance == 0`` the first invisible
    sample stops it. Returns ``(count, last_visible)`` as :func:`march_ray`."""
    window = 2 * tolerance
    hidden = 0  # invisible samples among the first `window`
    count = 0
    last_visible = -1
    for i in range(visible_out.shape[0]):
        u, v, z = _ray_pixel(origin_h, direction_h, (i + 1) * step)
        visible = _official_visible(depth, scale, u, v, z, epsilon, holes_block, patch)
        if not visible and (tolerance == 0 or i > window):
            break
        if hidden > tolerance:
            break
        visible_out[i] = visible
        count += 1
        if visible:
            last_visible = i
        elif i < window:
            hidden += 1
    return count, last_visible


@kernel(inline=True)  # a call boundary would cost reference counting of six array arguments, ~0.1 us a view
def march_ray(
    depth: np.ndarray,
    scale: float,
    projection: np.ndarray,
    origin: np.ndarray,
    direction: np.ndarray,
    step: float,
    tolerance: int,
    epsilon: float,
    slack: float,
    holes_block: bool,
    visible_out: np.ndarray,
    start_out: np.ndarray,
    stop_if_hidden: bool = False,
    patch: int = 1,
    official: bool = False,
) -> tuple[int, int, bool]:
    """March one ray; fills ``visible_out[:count]`` and ``start_out = (u, v, z)`` of the origin.

    With ``stop_if_hidden`` nothing is marched when the origin is hidden (the renderers draw nothing then).
    ``patch``: the occlusion patch size in pixels (``TraceConfig.occlusion_patch_px``). ``official``: the
    official LIBERO rules (``TraceConfig.rules``): the origin counts as visible when it is in view, whatever
    its depth test, and nothing is marched otherwise (the official code returns early).

    Returns ``(count, last_visible, start_visible)``: number of marched points, index of the last
    visible one (-1 if none; point ``i`` lies ``(i + 1) * step`` from the origin), and whether the
    origin is visible.
    """
    origin_h = _homogeneous(projection, origin, 1.0)
    direction_h = _homogeneous(projection, direction, 0.0)
    su, sv, sz = _ray_pixel(origin_h, direction_h, 0.0)
    start_out[0] = su
    start_out[1] = sv
    start_out[2] = sz
    if official:
        if not _official_in_view(depth, su, sv, sz, patch):
            return 0, -1, False
        count, last_visible = _march_official(
            depth, scale, origin_h, direction_h, step, tolerance, epsilon, holes_block, visible_out, patch
        )
        return count, last_visible, True
    # The origin's own test: the slack replaces the depth epsilon, so it is the whole margin behind the surface.
    start_visible = _is_visible(depth, scale, su, sv, sz, -slack, holes_block, patch)
    if stop_if_hidden and not start_visible:
        return 0, -1, False
    invisible = 0
    count = 0
    last_visible = -1
    for i in range(visible_out.shape[0]):
        u, v, z = _ray_pixel(origin_h, direction_h, (i + 1) * step)
        visible = _is_visible(depth, scale, u, v, z, epsilon, holes_block, patch)
        # Transcribed from FindStopPoint: count invisible points until the tolerance, then stop.
        if invisible < tolerance and not visible:
            invisible += 1
        elif invisible >= tolerance:
            break
        visible_out[i] = visible
        if visible:
            last_visible = i
        count += 1
    return count, last_visible, start_visible


@kernel
def march_rays(
    depth: np.ndarray,
    scale: float,
    projections: np.ndarray,
    origins: np.ndarray,
    directions: np.ndarray,
    step: float,
    tolerance: int,
    epsilon: float,
    slack: float,
    holes_block: bool,
    visible_out: np.ndarray,
    start_out: np.ndarray,
    counts_out: np.ndarray,
    last_out: np.ndarray,
    start_visible_out: np.ndarray,
    patch: int = 1,
    official: bool = False,
) -> None:
    """:func:`march_ray` over ``F`` frames; ``projections`` ``(C, 3, 4)``, C = 1 (static camera) or ``F``."""
    moving = projections.shape[0] > 1
    for f in range(origins.shape[0]):
        count, last, start_visible = march_ray(
            depth[f],
            scale,
            projections[f if moving else 0],
            origins[f],
            directions[f],
            step,
            tolerance,
            epsilon,
            slack,
            holes_block,
            visible_out[f],
            start_out[f],
            False,
            patch,
            official,
        )
        counts_out[f] = count
        last_out[f] = last
        start_visible_out[f] = start_visible


@dataclass(eq=False)
class Trace:
    """The pointing ray of one frame as seen by one camera.

    Convention:
        Pixels ``(u, v)`` with centres at integer coordinates; metres; ray point ``i`` lies
        ``(i + 1) * step_m`` from the end-effector origin along the pointing axis.

    Attributes:
        ray: ``(6,)`` the origin's pixel and camera-frame depth ``(u, v, z)``, then the world pointing
            direction (unit vector), as the compiled march writes them.
        start_visible: the origin is inside the image and not occluded (CheckVisibility); with
            ``TraceConfig.rules="official_libero"``, inside the image whatever its depth (the cue is drawn).
        visible: ``(N,)`` visibility of each marched point.
        last_visible: index of the last visible point, -1 when none.
        camera: the camera the ray was marched in.
        origin: ``(3,)`` the end-effector origin in world coordinates.
        step_m: the march step.

    Derived (read-only properties):
        start_uv: ``(2,)`` pixel of the end-effector origin, ``None`` when it is behind the camera.
        direction: ``(3,)`` world pointing direction.
        distance_m: distance from the origin to the stop point, the last visible point of the ray, the
            origin included: ``0.0`` when the origin is visible but no marched point is (see
            ``surface_at_origin``), ``None`` when nothing is visible at all.
        stop_uv: ``(2,)`` pixel of the stop point (``start_uv`` at distance 0), ``None`` when none.
        undrawn_reason: why no cue was drawn (behind the camera, outside the image, hidden in depth), or None.
        surface_at_origin: the stop point is the origin because a surface hides the first ray point
            (``step_m`` along): the gripper touches a surface (it lies within about ``step_m +
            depth_epsilon_m``) or its origin is inside or behind one, e.g. a held object. False when
            the first point is outside the image or behind the camera instead.
        points_world: ``(N, 3)`` marched points in world coordinates (metres).
        points_uv: ``(N, 2)`` their pixels (NaN behind the camera).
    """

    # Built once per rendered view: plain stored fields, everything else derived on access.
    ray: FloatArray = field(repr=False)
    start_visible: bool
    visible: NDArray[np.bool_]
    last_visible: int
    camera: Camera = field(repr=False)
    origin: FloatArray = field(repr=False)
    step_m: float = field(repr=False)

    def __repr__(self) -> str:
        """Every stored and derived value, the marched visibility summed up and the camera by its size."""

        def text(value: object) -> str:
            if isinstance(value, np.ndarray):
                return "(" + ", ".join(f"{x:.6g}" for x in value.tolist()) + ")"
            return f"{value:.6g}" if isinstance(value, float) else repr(value)

        shown = {
            "start_uv": self.start_uv,
            "start_visible": self.start_visible,
            "stop_uv": self.stop_uv,
            "distance_m": self.distance_m,
            "surface_at_origin": self.surface_at_origin,
            "last_visible": self.last_visible,
            "origin": self.origin,
            "direction": self.direction,
            "step_m": self.step_m,
        }
        visible = f"{int(np.count_nonzero(self.visible))} of {len(self.visible)} marched points"
        camera = f"{self.camera.width}x{self.camera.height} (WxH)"
        body = ", ".join([*(f"{name}={text(value)}" for name, value in shown.items()), f"visible={visible}"])
        return f"Trace({body}, camera={camera}, origin_depth_m={text(float(self.ray[2]))})"

    @property
    def start_uv(self) -> FloatArray | None:
        return None if self.ray[2] <= 0 else self.ray[:2]

    @property
    def direction(self) -> FloatArray:
        return self.ray[3:6]

    @property
    def distance_m(self) -> float | None:
        if self.last_visible >= 0:
            return (self.last_visible + 1) * self.step_m
        return 0.0 if self.start_visible else None

    @property
    def stop_uv(self) -> FloatArray | None:
        if self.last_visible >= 0:
            return self.points_uv[self.last_visible]
        return self.start_uv if self.start_visible else None

    @property
    def surface_at_origin(self) -> bool:
        if not self.start_visible or self.last_visible >= 0 or len(self.visible) == 0:
            return False
        return bool(inside_image(self.points_uv[0], self.camera.width, self.camera.height))

    @property
    def undrawn_reason(self) -> str | None:
        """Why no core cue (shooting line, reticle) was drawn for this ray, one clause naming the pixel; ``None``
        when it was drawn (the cue is drawn exactly when the end-effector origin is visible)."""
        if self.start_visible:
            return None
        uv = self.start_uv
        if uv is None:
            return "the end-effector is behind the camera"
        where = f"pixel ({uv[0]:.1f}, {uv[1]:.1f})"
        width, height = self.camera.width, self.camera.height
        if not inside_image(uv, width, height):
            return f"the end-effector projects to {where}, outside the {width}x{height} image"
        return f"the end-effector at {where} is hidden: the depth image holds a nearer surface or no depth there"

    @cached_property
    def points_world(self) -> FloatArray:
        distances = self.step_m * np.arange(1, len(self.visible) + 1)
        return self.origin + distances[:, None] * self.direction

    @cached_property
    def points_uv(self) -> FloatArray:
        return self.camera.project(self.points_world)[0]


@dataclass(frozen=True, eq=False)
class TraceBatch:
    """Pointing rays of ``F`` frames seen by one camera (arrays; NaN where undefined).

    Attributes:
        start_uv: ``(F, 2)`` pixel of the end-effector origin (NaN behind the camera).
        start_visible: ``(F,)`` bools.
        num_points: ``(F,)`` number of marched points per frame.
        visible: ``(F, max_steps)`` visibility (``TraceConfig.max_steps_for(kind)``); entries past
            ``num_points`` are False.
        stop_uv: ``(F, 2)`` pixel of the stop point (NaN when none), as :attr:`Trace.stop_uv`.
        distance_m: ``(F,)`` origin-to-stop distance along the ray (0 when the stop point is the
            origin, NaN when nothing is visible), metres, as :attr:`Trace.distance_m`.
        surface_at_origin: ``(F,)`` bools, as :attr:`Trace.surface_at_origin`.
    """

    start_uv: FloatArray
    start_visible: NDArray[np.bool_]
    num_points: NDArray[np.int32]
    visible: NDArray[np.bool_]
    stop_uv: FloatArray
    distance_m: FloatArray
    surface_at_origin: NDArray[np.bool_]

    def __len__(self) -> int:
        return len(self.num_points)


def pointing_directions(ee: EndEffector, config: TraceConfig) -> FloatArray:
    """World-frame pointing directions ``(*, 3)``: the rotation of ``world_from_ee`` times the axis."""
    return ee.rotation @ np.asarray(config.pointing_axis)


def check_depth_size(depth: np.ndarray, camera: Camera, name: str = "depth") -> None:
    """Raise unless the depth's trailing ``(H, W)`` equals the camera's image size."""
    if depth.shape[-2:] != camera.shape:
        raise fail(
            name,
            f"is {depth.shape[-1]}x{depth.shape[-2]} (WxH) but the camera images {camera.width}x{camera.height}",
            "pass depth aligned to the image, or use camera.resized(w, h) for a resized image",
        )


DEFAULT_TRACE_CONFIG = TraceConfig()


def _config(config: TraceConfig | None, overrides: dict[str, Any]) -> TraceConfig:
    if config is not None:
        check_instance(config, TraceConfig, "config", "an aimbot.TraceConfig or None")
    base = config if config is not None else DEFAULT_TRACE_CONFIG
    fields = asdict(base)
    for name in overrides:
        if name not in fields:
            raise InputTypeError(f"{name}: is not a TraceConfig field; pass one of {', '.join(fields)}")
    return TraceConfig(**{**asdict(base), **overrides}) if overrides else base


class MarchBuffers(NamedTuple):
    """Outputs of the compiled march over ``F`` frames (see :func:`march_ray`)."""

    visible: NDArray[np.bool_]  # (F, max_steps), False past each frame's count
    start: FloatArray  # (F, 3): (u, v, z) of the end-effector origin
    counts: NDArray[np.int32]  # (F,) marched points
    last: NDArray[np.int32]  # (F,) index of the last visible point, -1 when none
    start_visible: NDArray[np.bool_]  # (F,)


def march_buffers(frames: int, max_steps: int) -> MarchBuffers:
    """Allocate the output arrays of a march over ``frames`` frames of at most ``max_steps`` points."""
    return MarchBuffers(
        np.zeros((frames, max_steps), dtype=np.bool_),
        np.empty((frames, 3)),
        np.empty(frames, dtype=np.int32),
        np.empty(frames, dtype=np.int32),
        np.empty(frames, dtype=np.bool_),
    )


def check_view_kind(kind: object, name: str = "kind") -> ViewKind:
    """``kind`` itself if it is ``"fixed"`` or ``"wrist"``; raises naming ``name`` otherwise."""
    if isinstance(kind, str) and kind in ("fixed", "wrist"):
        return kind  # type: ignore[return-value]
    raise fail(name, f"is {kind!r}", 'use "fixed" (shooting line) or "wrist" (reticle)')


def check_camera_and_ee(camera: object, ee: object) -> None:
    """Raise :class:`aimbot.errors.InputTypeError` unless ``camera`` is a Camera and ``ee`` an EndEffector."""
    if type(camera) is Camera and type(ee) is EndEffector:  # the common case, checked per view
        return
    if isinstance(camera, EndEffector) and isinstance(ee, Camera):
        raise wrong_type("camera", camera, "an aimbot.Camera (camera and ee are swapped)")
    check_instance(camera, Camera, "camera", "an aimbot.Camera")
    check_instance(ee, EndEffector, "ee", "an aimbot.EndEffector")


def check_single_frame(camera: Camera, ee: EndEffector, batch_function: str) -> None:
    """Raise unless ``camera`` has one pose and ``ee`` one frame (the batch form takes several)."""
    if camera.num_frames is not None or ee.num_frames is not None:
        raise fail("camera/ee", "carry a frame axis", f"use {batch_function} for several frames")


def check_frame_counts(frames: int, camera: Camera, ee: EndEffector) -> None:
    """Raise unless ``ee`` holds ``frames`` poses and ``camera`` has one pose or ``frames`` poses."""
    if ee.num_frames != frames:
        raise fail("ee", f"holds {ee.num_frames} frames for {frames} images", "pass one pose per frame")
    if camera.num_frames not in (None, frames):
        raise fail("camera", f"has {camera.num_frames} poses for {frames} frames", "pass one pose or one per frame")


def _march(
    depth: np.ndarray,
    scale: float,
    camera: Camera,
    ee: EndEffector,
    directions: FloatArray,
    cfg: TraceConfig,
    kind: ViewKind,
) -> MarchBuffers:
    """March ``F`` frames: ``depth`` ``(F, H, W)``, ``ee`` with ``F`` poses (or one pose when ``F == 1``)
    and their world pointing ``directions`` ``(F, 3)`` (or ``(3,)``)."""
    out = march_buffers(depth.shape[0], cfg.max_steps_for(kind))
    march_rays(
        depth,
        scale,
        camera.projection.reshape(-1, 3, 4),
        np.ascontiguousarray(ee.position.reshape(-1, 3)),
        np.ascontiguousarray(directions.reshape(-1, 3)),
        cfg.step_for(kind),
        cfg.tolerance_for(kind),
        cfg.depth_epsilon_m,
        cfg.slack_m(kind),
        cfg.holes == "block",
        *out,
        cfg.occlusion_patch_px,
        cfg.rules == "official_libero",
    )
    return out


def trace(
    depth: ArrayLike,
    camera: Camera,
    ee: EndEffector,
    *,
    kind: ViewKind = "fixed",
    depth_scale: float | None = None,
    config: TraceConfig | None = None,
    **overrides: Any,
) -> Trace:
    """March the end-effector's pointing ray through one depth image.

    Convention:
        Depth: metric z-depth ``(H, W)`` aligned to ``camera``, metres (integer depth with
        ``depth_scale``). OpenCV camera axes, pixel centres at integers. The ray starts at the
        end-effector origin and runs along ``config.pointing_axis`` of the end-effector frame.

    Args:
        depth: ``(H, W)`` or ``(H, W, 1)`` depth image.
        camera: a single-pose camera imaging ``W x H``.
        ee: a single-frame end-effector.
        kind: ``"fixed"`` or ``"wrist"`` view: picks the end-effector occlusion slack, the step and the
            tolerance.
        depth_scale: metres per unit of integer depth.
        config: march settings; keyword overrides (``step_m=``, ``tolerance=``, ``max_distance_m=``,
            ``depth_epsilon_m=``, ``ee_occlusion_slack_m=``, ``wrist_ee_occlusion_slack_m=``, ``holes=``,
            ``pointing_axis=``, ``wrist_step_m=``, ``wrist_tolerance=``, ``occlusion_patch_px=``) replace
            its fields.

    Returns:
        The :class:`Trace`.
    """
    cfg = _config(config, overrides)
    check_view_kind(kind)
    check_camera_and_ee(camera, ee)
    check_single_frame(camera, ee, "trace_batch")
    depth_array, scale = kernel_depth(depth, depth_scale)
    check_depth_size(depth_array, camera)
    direction = pointing_directions(ee, cfg)
    out = _march(depth_array[None], scale, camera, ee, direction, cfg, kind)
    ray = np.concatenate([out.start[0], direction])
    visible = out.visible[0, : out.counts[0]]
    return Trace(ray, bool(out.start_visible[0]), visible, int(out.last[0]), camera, ee.position, cfg.step_for(kind))


def trace_batch(
    depth: ArrayLike,
    camera: Camera,
    ee: EndEffector,
    *,
    kind: ViewKind = "fixed",
    depth_scale: float | None = None,
    config: TraceConfig | None = None,
    **overrides: Any,
) -> TraceBatch:
    """March the pointing rays of ``F`` frames seen by one camera, in one compiled loop.

    Convention:
        As :func:`trace`. ``camera.cam_from_world`` is ``(4, 4)`` (fixed camera) or ``(F, 4, 4)``
        (a moving wrist camera); ``ee`` holds ``F`` frames.

    Args:
        depth: ``(F, H, W)`` or ``(F, H, W, 1)`` depth images.

    Returns:
        A :class:`TraceBatch` of arrays with leading axis ``F``.
    """
    cfg = _config(config, overrides)
    check_view_kind(kind)
    check_camera_and_ee(camera, ee)
    depth_array, scale = kernel_depth(depth, depth_scale, batched=True)
    check_depth_size(depth_array, camera)
    frames = depth_array.shape[0]
    check_frame_counts(frames, camera, ee)
    directions = pointing_directions(ee, cfg)
    out = _march(depth_array, scale, camera, ee, directions, cfg, kind)
    step = cfg.step_for(kind)
    has_stop = out.last >= 0
    at_origin = ~has_stop & out.start_visible
    distance = np.where(has_stop, (out.last + 1) * step, np.where(at_origin, 0.0, np.nan))
    stop_points = ee.position + np.where(has_stop, distance, 0.0)[:, None] * directions
    first_points = ee.position + step * directions
    # (F, 2, 3) points: projected by one pose, or each frame's pair by its own pose (a moving camera).
    uv, _ = camera.project(np.stack([stop_points, first_points], axis=1))
    stop_uv = uv[:, 0].copy()
    start_uv = np.where(out.start[:, 2:3] > 0, out.start[:, :2], np.nan)
    stop_uv[~has_stop] = np.nan
    stop_uv[at_origin] = start_uv[at_origin]
    surface = at_origin & (out.counts > 0) & inside_image(uv[:, 1], camera.width, camera.height)
    return TraceBatch(start_uv, out.start_visible, out.counts, out.visible, stop_uv, distance, surface)
