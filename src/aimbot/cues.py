"""Extra cues drawn beside AimBot's shooting line and reticle: the end-effector's recent trajectory, the
base-frame action axes at the end-effector, and a preview of a predicted action chunk.

Each extra cue is a small frozen dataclass (how it looks); the data (pose history, action chunk, the robot
base pose) comes per call in :class:`CueInputs`. A :class:`CueStack` combines one core :class:`~aimbot.Style`
(or none) with any extra cues; presets combine by name with ``+`` (``"default+trajectory+chunk"``).

Every extra cue is a polyline of world points, projected into each view and tested against the view's depth
with CheckVisibility, the visibility test of the shooting line (:func:`aimbot.trace._is_visible`): a segment
is sampled every ``Occlusion.step_m`` metres and only its visible runs are drawn.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from aimbot.camera import Camera
from aimbot.deprecation import old_positional, warn_deprecated
from aimbot.describe import PresetTable, did_you_mean, settings_repr
from aimbot.draw import blend_segment, check_rgb, new_layers
from aimbot.end_effector import EndEffector
from aimbot.errors import InputError, check_instance, check_integer, check_real, fail
from aimbot.geometry import FloatArray, as_float_array, check_rigid, owned_float_array
from aimbot.kernels import kernel
from aimbot.render import Augmented, Canvas, Image, View, check_view, draw_view_trusted, grasped, jittered
from aimbot.style import BLUE, DEFAULT_STYLE, PRESETS, RED, Color, Style
from aimbot.trace import (
    HolePolicy,
    Trace,
    ViewKind,
    _homogeneous,
    _is_visible,
    _ray_pixel,
    check_camera_and_ee,
    check_single_frame,
    check_view_kind,
)

CYAN = Color(0, 200, 255)
ORANGE = Color(255, 140, 0)
AXIS_GREEN = Color(0, 200, 0)

ChunkActions = Literal["delta", "absolute"]

# One segment is sampled at most this many times: a chunk of metres-long steps at a 1 mm sampling step
# stays bounded (and so does the work of a pathological input).
MAX_SAMPLES_PER_SEGMENT = 4096

TRAJECTORY, AXES, CHUNK = 0, 1, 2  # POLYLINE's kind
_SKIP_FIRST_DOT, _SKIP_LAST_DOT = 0, 1  # POLYLINE's skip_dot: the end-effector point gets no dot

#: One polyline the extras kernel draws, read by name (one record per polyline, a stack's records per image size
#: in one array; a structured dtype like the core cues' settings, see aimbot.settings for why): its look and
#: depth test, then what it draws (``kind``) and how.
POLYLINE = np.dtype(
    [
        ("rgb", np.float64, (3,)),  # colour, 0..255
        ("opacity_first", np.float64),  # opacity at the first point, linear to the last's
        ("opacity_last", np.float64),
        ("half_width_px", np.float64),  # 0: the dots alone
        ("dot_radius_px", np.float64),  # dot at each point (0: none)
        ("skip_dot", np.int64),  # which point gets no dot: _SKIP_FIRST_DOT or _SKIP_LAST_DOT
        ("step_m", np.float64),  # depth-test sampling step along each segment, metres
        ("epsilon_m", np.float64),  # depth margin of a visible point, metres
        ("holes_block", np.bool_),  # a depth hole hides a point (else free space)
        ("occlude", np.bool_),  # depth-tested (else drawn through occluders, in front of the camera)
        ("kind", np.int64),  # TRAJECTORY, AXES or CHUNK
        ("max_points", np.int64),  # TRAJECTORY: the latest history positions drawn, -1: all
        ("axis", np.int64),  # AXES: which base-frame axis, 0..2
        ("length_m", np.float64),  # AXES: axis length, metres
        ("scale_m", np.float64),  # CHUNK: metres per unit of delta action
        ("absolute", np.bool_),  # CHUNK: actions are absolute positions (else deltas)
    ],
    align=True,
)

# The data of a frame without history or chunk, and the identity base pose: read-only like the given arrays
# (numba compiles one version of a kernel per read-only flag).
_NO_POINTS = np.zeros((0, 3))
_NO_POINTS.setflags(write=False)
_IDENTITY = np.eye(4)
_IDENTITY.setflags(write=False)


# --------------------------------------------------------------------------- kernels


@kernel(inline=True)
def _sample_visible(depth, scale, u, v, z, row) -> bool:
    """Whether a sampled point is drawn: CheckVisibility when occlusion-aware, else in front of the camera."""
    if row.occlude:
        return _is_visible(depth, scale, u, v, z, row.epsilon_m, row.holes_block)
    return z > 0.0


@kernel(inline=True)
def _opacity(row, index, count) -> float:
    """Opacity at (fractional) point ``index`` of ``count``: linear from the first point's to the last's."""
    if count < 2:
        return row.opacity_last
    return row.opacity_first + (row.opacity_last - row.opacity_first) * index / (count - 1)


@kernel
def _draw_path(image, depth, scale, projection, points, row):
    """Draw one polyline ``points`` ``(N, 3)`` (world, metres) with the parameters ``row``.

    Each segment is sampled every ``row.step_m`` metres (ends included); each run of visible samples is one
    capsule, drawn at the segment's mid opacity. Then a dot at every visible point (but the skipped one).
    """
    count = points.shape[0]
    color = row.rgb
    step = row.step_m
    for i in range(count - 1 if row.half_width_px > 0.0 else 0):  # width 0: the dots alone
        a, b = points[i], points[i + 1]
        start_h = _homogeneous(projection, a, 1.0)
        end_h = _homogeneous(projection, b, 1.0)
        delta_h = (end_h[0] - start_h[0], end_h[1] - start_h[1], end_h[2] - start_h[2])
        length = np.sqrt((b[0] - a[0]) ** 2 + (b[1] - a[1]) ** 2 + (b[2] - a[2]) ** 2)
        samples = min(MAX_SAMPLES_PER_SEGMENT, max(1, int(np.ceil(length / step))))
        opacity = _opacity(row, i + 0.5, count)
        in_run = False
        first_u, first_v, last_u, last_v = 0.0, 0.0, 0.0, 0.0
        for k in range(samples + 1):
            u, v, z = _ray_pixel(start_h, delta_h, k / samples)  # the projection is linear along the segment
            visible = _sample_visible(depth, scale, u, v, z, row)
            if visible:
                if not in_run:
                    first_u, first_v = u, v
                    in_run = True
                last_u, last_v = u, v
            if in_run and (not visible or k == samples):
                blend_segment(image, first_u, first_v, last_u, last_v, row.half_width_px, color, opacity)
                in_run = False
    if row.dot_radius_px <= 0.0:
        return
    skip = 0 if row.skip_dot == _SKIP_FIRST_DOT else count - 1
    for i in range(count):
        if i == skip:
            continue
        u, v, z = _ray_pixel(_homogeneous(projection, points[i], 1.0), (0.0, 0.0, 0.0), 0.0)
        if _sample_visible(depth, scale, u, v, z, row):
            blend_segment(image, u, v, u, v, row.dot_radius_px, color, _opacity(row, i, count))


@kernel(inline=True)
def _integrate_chunk(chunk, origin, world_from_base, absolute, scale_m, out):
    """Write the world positions ``(T, 3)`` the actions ``chunk`` ``(T, D)`` lead to into ``out`` (see ChunkCue)."""
    for t in range(chunk.shape[0]):
        for i in range(3):
            moved = (
                world_from_base[i, 0] * chunk[t, 0]
                + world_from_base[i, 1] * chunk[t, 1]
                + world_from_base[i, 2] * chunk[t, 2]
            )
            if absolute:
                out[t, i] = moved + world_from_base[i, 3]
            else:
                out[t, i] = (origin[i] if t == 0 else out[t - 1, i]) + scale_m * moved


@kernel
def _integrate_chunk_kernel(chunk, origin, world_from_base, absolute, scale_m, out):
    _integrate_chunk(chunk, origin, world_from_base, absolute, scale_m, out)


@kernel
def _draw_extras(image, depth, scale, projection, origin, history, chunk, world_from_base, params):
    """Draw the polyline of each record of ``params`` (``(P,)`` :data:`POLYLINE`): the trajectory through ``history``
    ``(T, 3)`` to ``origin``, an axis of ``world_from_base`` ``(4, 4)`` from ``origin``, or the chunk preview of
    ``chunk`` ``(T, D)``; world metres."""
    points = np.empty((max(history.shape[0], chunk.shape[0]) + 2, 3))  # an axis takes 2
    for p in range(params.shape[0]):
        row = params[p]
        kind = row.kind
        points[0] = origin
        count = 2
        if kind == TRAJECTORY:
            total = history.shape[0]
            keep = total if row.max_points < 0 else min(total, row.max_points)
            points[keep] = origin
            for i in range(keep):
                points[i] = history[total - keep + i]
            count = keep + 1
        elif kind == AXES:
            axis = row.axis
            for i in range(3):
                points[1, i] = origin[i] + row.length_m * world_from_base[i, axis]
        else:
            _integrate_chunk(chunk, origin, world_from_base, row.absolute, row.scale_m, points[1:])
            count = chunk.shape[0] + 1
        _draw_path(image, depth, scale, projection, points[:count], row)


# --------------------------------------------------------------------------- cue styles


@dataclass(frozen=True)
class Occlusion:
    """How an extra cue is tested against depth: the shooting line's CheckVisibility at sampled points.

    Attributes:
        step_m: sampling step along each segment, metres (the shooting line marches 5 mm).
        depth_epsilon_m: a point is visible when ``z + depth_epsilon_m < depth``.
        holes: a point over a depth hole (non-finite or ``<= 0``) is visible (``"pass"``) or not (``"block"``).
    """

    step_m: float = 0.005
    depth_epsilon_m: float = 0.005
    holes: HolePolicy = "pass"

    __repr__ = settings_repr

    def __post_init__(self) -> None:
        step = check_real(self.step_m, "Occlusion.step_m", "pass a sampling step in metres >= 1e-4", minimum=1e-4)
        epsilon = check_real(self.depth_epsilon_m, "Occlusion.depth_epsilon_m", "pass finite metres")
        if not isinstance(self.holes, str) or self.holes not in ("pass", "block"):
            raise fail("Occlusion.holes", f"is {self.holes!r}", 'use "pass" (holes are free space) or "block"')
        object.__setattr__(self, "step_m", step)
        object.__setattr__(self, "depth_epsilon_m", epsilon)


def _check_path_look(cue: Any, owner: str, sizes: tuple[str, ...], opacities: tuple[str, ...]) -> None:
    """Validate (and normalise in place) the fields every extra cue shares."""
    for name in sizes:
        value = check_real(getattr(cue, name), f"{owner}.{name}", "pass a size in pixels >= 0", minimum=0)
        object.__setattr__(cue, name, value)
    for name in opacities:
        value = check_real(getattr(cue, name), f"{owner}.{name}", "pass an opacity in [0, 1]", minimum=0)
        if value > 1:
            raise fail(f"{owner}.{name}", f"is {value!r}", "pass an opacity in [0, 1]")
        object.__setattr__(cue, name, value)
    occlusion = cue.occlusion
    if occlusion is not None:
        check_instance(occlusion, Occlusion, f"{owner}.occlusion", "an aimbot.Occlusion, or None to draw through")
    reference = check_integer(
        cue.reference_size_px, f"{owner}.reference_size_px", "pass min(H, W) in pixels, > 0", minimum=1
    )
    object.__setattr__(cue, "reference_size_px", reference)


@dataclass(frozen=True)
class TrajectoryCue:
    """The end-effector's recent path (TraceVLA's visual trace, from the pose history instead of a tracker).

    Drawn through the last ``max_points`` positions of :attr:`CueInputs.history` to the current end-effector
    position, fading from ``oldest_opacity`` (oldest point) to 1 (now). Sizes in pixels hold for a
    ``reference_size_px`` image and scale with ``min(H, W)``, as :class:`~aimbot.Style`'s.

    Attributes:
        color: line colour.
        width_px: line width (0: the dots alone).
        dot_radius_px: radius of a dot at each past position (0: none).
        max_points: how many of the latest history positions are drawn (``None``: all).
        oldest_opacity: opacity at the oldest drawn point, in ``[0, 1]``.
        occlusion: depth test of the drawn points, or ``None`` to draw through occluders.
        reference_size_px: ``min(H, W)`` at which the pixel sizes hold.
    """

    color: Color = CYAN
    width_px: float = 2.0
    dot_radius_px: float = 0.0
    max_points: int | None = None
    oldest_opacity: float = 0.15
    occlusion: Occlusion | None = field(default_factory=Occlusion)
    reference_size_px: int = 256

    __repr__ = settings_repr

    def __post_init__(self) -> None:
        check_instance(self.color, Color, "TrajectoryCue.color", "an aimbot.Color")
        _check_path_look(self, "TrajectoryCue", ("width_px", "dot_radius_px"), ("oldest_opacity",))
        if self.max_points is not None:
            count = check_integer(
                self.max_points, "TrajectoryCue.max_points", "pass a number of positions >= 1, or None", minimum=1
            )
            object.__setattr__(self, "max_points", count)


@dataclass(frozen=True)
class AxesCue:
    """The robot base frame's x, y and z axes drawn from the end-effector (AxisGuide's action axes).

    Three lines ``length_m`` long from the end-effector origin along the base frame's +x, +y, +z (the
    directions a delta-position action moves the gripper), coloured red, green and blue by default.

    Attributes:
        length_m: length of each axis in the world, metres (projected, so it shortens with distance).
        colors: colours of the x, y and z axes.
        width_px: line width (0: none).
        tip_radius_px: radius of a dot at each axis tip (0: none).
        occlusion: depth test of the drawn points, or ``None`` to draw through occluders.
        reference_size_px: ``min(H, W)`` at which the pixel sizes hold.
    """

    length_m: float = 0.06
    colors: tuple[Color, Color, Color] = (RED, AXIS_GREEN, BLUE)
    width_px: float = 2.0
    tip_radius_px: float = 0.0
    occlusion: Occlusion | None = field(default_factory=Occlusion)
    reference_size_px: int = 256

    __repr__ = settings_repr

    def __post_init__(self) -> None:
        length = check_real(
            self.length_m, "AxesCue.length_m", "pass an axis length in metres > 0", minimum=0, above=True
        )
        object.__setattr__(self, "length_m", length)
        check_instance(self.colors, tuple, "AxesCue.colors", "a tuple of three aimbot.Color (x, y, z)")
        if len(self.colors) != 3:
            raise fail("AxesCue.colors", f"holds {len(self.colors)} colours", "pass three: x, y and z")
        for index, color in enumerate(self.colors):
            check_instance(color, Color, f"AxesCue.colors[{index}]", "an aimbot.Color")
        _check_path_look(self, "AxesCue", ("width_px", "tip_radius_px"), ())


@dataclass(frozen=True)
class ChunkCue:
    """A preview of a predicted action chunk: the future end-effector positions it leads to.

    ``"delta"`` actions are integrated from the current end-effector position: position ``t`` is
    ``ee + sum_{s <= t} R_world_from_base @ (scale_m * a_s[:3])``. ``"absolute"`` actions are end-effector
    positions in the base frame (metres): ``world_from_base @ a_t[:3]``. Drawn as a polyline from the
    end-effector through those positions with a dot at each, fading from 1 (next step) to ``last_opacity``.

    Attributes:
        actions: ``"delta"`` or ``"absolute"``.
        scale_m: metres per unit of delta action (robosuite's OSC controllers: 0.05 m for an action of 1,
            their ``output_max``); ignored for absolute actions.
        color: line and dot colour.
        width_px: line width (0: the dots alone).
        dot_radius_px: radius of the dot at each future position (0: none).
        last_opacity: opacity at the last position of the chunk, in ``[0, 1]``.
        occlusion: depth test of the drawn points, or ``None`` to draw through occluders.
        reference_size_px: ``min(H, W)`` at which the pixel sizes hold.
    """

    actions: ChunkActions = "delta"
    scale_m: float = 1.0
    color: Color = ORANGE
    width_px: float = 2.0
    dot_radius_px: float = 2.5
    last_opacity: float = 0.3
    occlusion: Occlusion | None = field(default_factory=Occlusion)
    reference_size_px: int = 256

    __repr__ = settings_repr

    def __post_init__(self) -> None:
        if not isinstance(self.actions, str) or self.actions not in ("delta", "absolute"):
            raise fail("ChunkCue.actions", f"is {self.actions!r}", 'use "delta" or "absolute"')
        scale = check_real(self.scale_m, "ChunkCue.scale_m", "pass metres per unit action > 0", minimum=0, above=True)
        object.__setattr__(self, "scale_m", scale)
        check_instance(self.color, Color, "ChunkCue.color", "an aimbot.Color")
        _check_path_look(self, "ChunkCue", ("width_px", "dot_radius_px"), ("last_opacity",))


ExtraCue = TrajectoryCue | AxesCue | ChunkCue
_EXTRA_TYPES = (TrajectoryCue, AxesCue, ChunkCue)


# --------------------------------------------------------------------------- per-call data


def _read_only(array: FloatArray) -> FloatArray:
    array.setflags(write=False)
    return array


@dataclass(frozen=True, eq=False)
class CueInputs:
    """The data the extra cues draw, for one frame (all views share it).

    Convention:
        World coordinates in metres, as :class:`~aimbot.EndEffector`'s position. Arrays are copied and
        read-only after construction.

    Attributes:
        history: ``(T, 3)`` past end-effector positions in the world, oldest first (the current position is
            appended when drawn; ``T = 0`` draws nothing), or ``None``.
        chunk: ``(T, D)`` predicted actions, ``D >= 3``; columns 0-2 are the position part (delta or
            absolute, see :class:`ChunkCue`), further columns (rotation, gripper) are ignored. Or ``None``.
        world_from_base: ``(4, 4)`` rigid pose of the robot base frame in the world (the frame of the
            actions and of the drawn axes); ``None`` is the identity (world = base).
    """

    history: ArrayLike | None = None
    chunk: ArrayLike | None = None
    world_from_base: ArrayLike | None = None

    def __post_init__(self) -> None:
        if self.history is not None:
            history = _owned_rows(self.history, "history", "pass past positions of shape (T, 3)")
            if history.shape[1] != 3:
                raise fail("history", f"has shape {history.shape}", "pass past positions of shape (T, 3)")
            object.__setattr__(self, "history", history)
        if self.chunk is not None:
            chunk = _owned_rows(self.chunk, "chunk", "pass actions of shape (T, D) with D >= 3")
            if chunk.shape[1] < 3:
                raise fail("chunk", f"has shape {chunk.shape}", "pass actions of shape (T, D) with D >= 3")
            object.__setattr__(self, "chunk", chunk)
        if self.world_from_base is not None:
            pose = check_rigid(self.world_from_base, "world_from_base")
            if pose.shape != (4, 4):
                raise fail("world_from_base", f"has shape {pose.shape}", "pass one (4, 4) rigid transform")
            object.__setattr__(self, "world_from_base", _read_only(np.array(pose, dtype=np.float64)))

    @property
    def history_array(self) -> FloatArray:
        """``history``, or ``(0, 3)`` when it is ``None``."""
        return _NO_POINTS if self.history is None else self.history  # type: ignore[return-value]

    @property
    def chunk_array(self) -> FloatArray:
        """``chunk``, or ``(0, 3)`` when it is ``None``."""
        return _NO_POINTS if self.chunk is None else self.chunk  # type: ignore[return-value]

    @property
    def base_pose(self) -> FloatArray:
        """``world_from_base``, or the identity when it is ``None``."""
        return _IDENTITY if self.world_from_base is None else self.world_from_base  # type: ignore[return-value]


def _owned_rows(value: ArrayLike, name: str, fix: str) -> FloatArray:
    """A read-only float64 copy ``(T, D)`` of finite ``value``; raises naming ``name`` otherwise (this runs per
    frame: one copy and one finiteness pass)."""
    array = owned_float_array(value, name)
    if array.ndim != 2:
        raise fail(name, f"has shape {array.shape}", fix)
    if not np.isfinite(array).all():
        raise fail(name, "contains NaN or infinity", "pass finite values")
    return _read_only(array)


NO_INPUTS = CueInputs()

#: How many past end-effector positions of an episode the trajectory cue can reach back, in the closed-loop
#: wrappers and the datasets job alike (so cues drawn for training and at evaluation agree).
EPISODE_HISTORY_LENGTH = 1000


class PoseHistory:
    """The latest end-effector positions of an episode, oldest first: the ``history`` of :class:`CueInputs` in a
    closed loop (robot, simulator evaluation), where frames arrive one by one.

    Draw first, then push, so the history holds the past frames only::

        history = PoseHistory(32)
        for obs in episode:
            inputs = CueInputs(history=history.positions())
            out = draw_cues(rgb, depth, camera, ee, kind="fixed", style="default+trajectory", inputs=inputs)
            history.push(ee)

    Convention:
        World coordinates, metres (``EndEffector.position``).
    """

    def __init__(self, length: int = 32) -> None:
        self.length = check_integer(length, "length", "pass how many positions to keep, >= 1", minimum=1)
        self._ring = np.empty((self.length, 3))
        self._count = 0  # positions pushed since the last clear

    def push(self, ee: EndEffector) -> None:
        """Append the position of a single-frame ``ee``; the oldest is dropped beyond ``length``."""
        check_instance(ee, EndEffector, "ee", "an aimbot.EndEffector")
        if ee.num_frames is not None:
            raise fail("ee", f"holds {ee.num_frames} frames", "push one frame at a time (ee.frame(i))")
        self._ring[self._count % self.length] = ee.position
        self._count += 1

    def positions(self) -> FloatArray:
        """``(T, 3)`` the kept positions, oldest first, ``T = min(pushed, length)`` (a new array)."""
        if self._count <= self.length:
            return self._ring[: self._count].copy()
        start = self._count % self.length
        return np.concatenate([self._ring[start:], self._ring[:start]])

    def clear(self) -> None:
        """Forget every position (a new episode)."""
        self._count = 0

    def __len__(self) -> int:
        return min(self._count, self.length)


def chunk_positions(
    chunk: ArrayLike, ee_position: ArrayLike, cue: ChunkCue, world_from_base: ArrayLike | None = None
) -> FloatArray:
    """World positions ``(T, 3)`` of the end-effector after each action of ``chunk``, as :class:`ChunkCue` draws.

    Convention:
        ``chunk`` ``(T, D)``, ``D >= 3``, in the base frame; ``ee_position`` ``(3,)`` world, metres;
        ``world_from_base`` ``(4, 4)`` (``None``: identity).
    """
    check_instance(cue, ChunkCue, "cue", "an aimbot.ChunkCue")
    inputs = CueInputs(chunk=chunk, world_from_base=world_from_base)
    position = as_float_array(ee_position, "ee_position", (3,))
    if position.shape != (3,):
        raise fail("ee_position", f"has shape {position.shape}", "pass one position (3,)")
    out = np.empty((len(inputs.chunk_array), 3))
    absolute = cue.actions == "absolute"
    _integrate_chunk_kernel(inputs.chunk_array, position, inputs.base_pose, absolute, cue.scale_m, out)
    return out


# --------------------------------------------------------------------------- composition


@dataclass(frozen=True)
class CueStack:
    """What is drawn on a frame: one core style's shooting line / reticle (or none) and extra cues.

    The extra cues are drawn first, in order, and the core cue last, on top: with no extras the result is
    exactly the core style's (:func:`aimbot.shooting_line` / :func:`aimbot.reticle`).

    Attributes:
        name: preset name, recorded in dataset metadata (``"default+trajectory"``).
        style: the core :class:`~aimbot.Style`, or ``None`` for the extra cues alone.
        extras: the extra cues, drawn in order.
    """

    name: str = "default"
    style: Style | None = DEFAULT_STYLE
    extras: tuple[ExtraCue, ...] = ()

    always_shown = ("name",)  # as Style's: the preset a stack is
    __repr__ = settings_repr

    def __post_init__(self) -> None:
        # Kernel parameters per image size, as Style.kernel_cache: derived data, not a field.
        object.__setattr__(self, "_params_cache", {})
        check_instance(self.name, str, "CueStack.name", "a string")
        if self.style is not None:
            check_instance(self.style, Style, "CueStack.style", "an aimbot.Style, or None for extra cues alone")
        check_instance(self.extras, tuple, "CueStack.extras", "a tuple of TrajectoryCue, AxesCue or ChunkCue")
        for index, cue in enumerate(self.extras):
            check_instance(cue, _EXTRA_TYPES, f"CueStack.extras[{index}]", "a TrajectoryCue, AxesCue or ChunkCue")
        object.__setattr__(
            self,
            "_needs",
            (
                any(isinstance(cue, TrajectoryCue) for cue in self.extras),
                any(isinstance(cue, ChunkCue) for cue in self.extras),
            ),
        )

    def __add__(self, other: CueStack) -> CueStack:
        """Both stacks' cues on one frame; at most one of them may have a core style."""
        check_instance(other, CueStack, "other", "an aimbot.CueStack")
        if self.style is not None and other.style is not None:
            raise fail(
                "other",
                f"has the core style {other.style.name!r} besides {self.style.name!r}",
                "combine one core style with extra cues",
            )
        return CueStack(f"{self.name}+{other.name}", self.style or other.style, self.extras + other.extras)

    def params(self, shape: tuple[int, int]) -> np.ndarray:
        """``(P,)`` :data:`POLYLINE` records of the extras' polylines for ``(H, W)`` images (cached, read-only)."""
        cache: dict[tuple[int, int], np.ndarray] = self.__dict__["_params_cache"]
        cached = cache.get(shape)
        if cached is None:
            polylines = [fields for cue in self.extras for fields in _polylines(cue, shape)]
            cached = np.zeros(len(polylines), POLYLINE)
            for record, fields in zip(cached, polylines, strict=True):
                for name, value in fields.items():
                    record[name] = value
            cached.setflags(write=False)
            cache[shape] = cached
        return cached

    @staticmethod
    def resolve(style: CueStack | Style | str | None) -> CueStack:
        """``style`` itself, a stack of a core style alone, a preset (or ``+``-combination) by name, or the
        default."""
        if type(style) is CueStack:
            return style
        if isinstance(style, str):
            return cue_preset(style)
        if style is None:
            return CUE_PRESETS["default"]
        if isinstance(style, Style):
            return _core_stack(style)
        check_instance(
            style, CueStack, "style", f"an aimbot.CueStack, a Style, a preset name ({', '.join(CUE_PRESETS)}) or None"
        )
        return style  # a subclass


def _polylines(cue: ExtraCue, shape: tuple[int, int]) -> list[dict[str, object]]:
    """The :data:`POLYLINE` fields of ``cue`` for ``(H, W)`` images: one polyline (three for the axes)."""
    scale = min(shape) / cue.reference_size_px
    occlusion = cue.occlusion
    depth_test: dict[str, object] = (
        {"step_m": 0.005}
        if occlusion is None
        else {
            "step_m": occlusion.step_m,
            "epsilon_m": occlusion.depth_epsilon_m,
            "holes_block": occlusion.holes == "block",
            "occlude": True,
        }
    )

    def polyline(
        color: Color, opacities: tuple[float, float], dot: float, skip: int, **what: object
    ) -> dict[str, object]:
        return {
            "rgb": color.as_rgb(),
            "opacity_first": opacities[0],
            "opacity_last": opacities[1],
            "half_width_px": cue.width_px / 2 * scale,
            "dot_radius_px": dot * scale,
            "skip_dot": skip,
            **depth_test,
            **what,
        }

    if isinstance(cue, TrajectoryCue):
        keep = -1 if cue.max_points is None else cue.max_points
        opacities = (cue.oldest_opacity, 1.0)
        return [polyline(cue.color, opacities, cue.dot_radius_px, _SKIP_LAST_DOT, kind=TRAJECTORY, max_points=keep)]
    if isinstance(cue, AxesCue):
        return [
            polyline(color, (1.0, 1.0), cue.tip_radius_px, _SKIP_FIRST_DOT, kind=AXES, axis=axis, length_m=cue.length_m)
            for axis, color in enumerate(cue.colors)
        ]
    what = {"kind": CHUNK, "scale_m": cue.scale_m, "absolute": cue.actions == "absolute"}
    return [polyline(cue.color, (1.0, cue.last_opacity), cue.dot_radius_px, _SKIP_FIRST_DOT, **what)]


#: The extra cues by name, with one line on what each draws (``aimbot styles`` prints them).
EXTRA_CUES: dict[str, tuple[ExtraCue, str]] = {
    "trajectory": (TrajectoryCue(), "the end-effector's recent path from the pose history, fading with age"),
    "trajectory_dots": (
        TrajectoryCue(dot_radius_px=2.0, max_points=16),
        "the last 16 history positions as dots joined by a fading line",
    ),
    "axes": (AxesCue(), "the robot base frame's x/y/z action axes (red/green/blue, 6 cm) at the end-effector"),
    "chunk": (ChunkCue(), "a predicted chunk of delta-position actions (metres) integrated from the end-effector"),
    "chunk_osc": (
        ChunkCue(scale_m=0.05),
        "a chunk of robosuite/LIBERO OSC delta actions (0.05 m per unit) integrated from the end-effector",
    ),
    "chunk_absolute": (
        ChunkCue(actions="absolute"),
        "a predicted chunk of absolute end-effector positions in the base frame",
    ),
}


def _core_stack(style: Style) -> CueStack:
    """The stack of ``style`` alone (its kernel settings stay cached on the style itself)."""
    return CueStack(style.name, style, ())


def _combine(name: str) -> CueStack:
    """The stack named by ``+``-joined core style presets (at most one) and extra cue names."""
    parts = name.split("+")
    styles = [part for part in parts if part in PRESETS]
    unknown = [part for part in parts if part not in PRESETS and part not in EXTRA_CUES]
    if unknown or len(styles) > 1 or len(parts) != len(set(parts)):
        problem = (
            f"names {unknown[0]!r}, neither a style preset nor an extra cue"
            f"{did_you_mean(unknown[0], [*PRESETS, *EXTRA_CUES])}"
            if unknown
            else "names more than one core style"
            if len(styles) > 1
            else "names a cue twice"
        )
        raise fail(
            "style",
            f"is {name!r}: it {problem}",
            f"join with '+' at most one of {', '.join(PRESETS)} and any of {', '.join(EXTRA_CUES)}"
            f" (named stacks: {', '.join(COMBINED_PRESETS)})",
        )
    style = PRESETS[styles[0]] if styles else None
    return CueStack(name, style, tuple(EXTRA_CUES[part][0] for part in parts if part in EXTRA_CUES))


#: Named stacks: each core style alone, each extra cue alone, and the default style with each extra cue.
#: Any other ``+``-combination resolves too (:func:`cue_preset`). A missing name raises
#: :class:`aimbot.describe.UnknownNameError` (a ``KeyError``) naming the nearest names and listing them all.
CUE_PRESETS: PresetTable[CueStack] = PresetTable(
    "aimbot.CUE_PRESETS",
    "a cue stack (drawn by aimbot.draw_cues / aimbot.annotate)",
    {name: _core_stack(style) for name, style in PRESETS.items()},
)
#: The combined presets beyond the core styles (``aimbot styles`` lists them).
COMBINED_PRESETS: tuple[str, ...] = (
    *(f"default+{cue}" for cue in ("trajectory", "axes", "chunk")),
    "default+trajectory+axes+chunk",
)
for _name in [*EXTRA_CUES, *COMBINED_PRESETS]:
    CUE_PRESETS[_name] = _combine(_name)
# A style name that is a stack's is met where only core styles are drawn: their errors list the stacks too.
PRESETS.related.append(CUE_PRESETS)
#: Stacks of other ``+``-combinations, built once per name by :func:`cue_preset`.
_COMBINED_CACHE: dict[str, CueStack] = {}


def cue_preset(name: str) -> CueStack:
    """The stack of a preset name or ``+``-combination (``"bullseye+trajectory+axes"``), cached per name."""
    check_instance(name, str, "style", "a preset name")
    stack = CUE_PRESETS.get(name) or _COMBINED_CACHE.get(name)
    if stack is None:
        stack = _combine(name)
        _COMBINED_CACHE[name] = stack
    return stack


def load_cue_array(path: str, argument: str) -> FloatArray:
    """The numbers in a ``.npy`` file or a JSON file holding one (nested) list, as float64 (``aimbot render``'s
    ``--history``, ``--chunk``, ``--world-from-base``); raises :class:`~aimbot.InputError` naming ``argument``."""
    from aimbot.io import NPY_MAGIC, input_file, read_text

    expected = "a .npy array or a JSON list of numbers"
    p = input_file(path, argument, expected)
    with p.open("rb") as file:
        is_npy = file.read(len(NPY_MAGIC)) == NPY_MAGIC
    try:
        value = np.load(p, allow_pickle=False) if is_npy else json.loads(read_text(p, argument, expected))
        array = np.asarray(value)
    except (ValueError, OSError, EOFError) as error:
        raise fail(argument, f"{p} cannot be read as numbers ({error})", f"pass {expected}") from None
    if array.dtype.kind not in "iuf":
        raise fail(argument, f"{p} holds {array.dtype} values, not numbers", f"pass {expected}")
    return array.astype(np.float64)


# --------------------------------------------------------------------------- drawing


def _check_data(stack: CueStack, inputs: CueInputs) -> None:
    """Raise unless ``inputs`` holds the data the extras of ``stack`` draw."""
    needs_history, needs_chunk = stack.__dict__["_needs"]
    if needs_history and inputs.history is None:
        raise fail(
            "inputs.history",
            "is None but the cues draw a trajectory",
            "pass CueInputs(history=past end-effector positions (T, 3)), or drop the trajectory cue",
        )
    if needs_chunk and inputs.chunk is None:
        raise fail(
            "inputs.chunk",
            "is None but the cues preview an action chunk",
            "pass CueInputs(chunk=actions (T, D)), or drop the chunk cue",
        )


def _draw_stack(
    kind: ViewKind,
    image: Canvas,
    depth: ArrayLike,
    camera: Camera,
    ee: EndEffector,
    stack: CueStack,
    inputs: CueInputs,
    depth_scale: float | None,
) -> Trace | None:
    """Check one view once, then draw ``stack`` on it into ``image`` in place; the core's Trace or None.

    ``camera`` and ``ee`` are a single-frame :class:`~aimbot.Camera` and :class:`~aimbot.EndEffector` (checked
    by the caller; ``ee`` already jittered by the core style), ``kind``, ``stack`` and ``inputs`` resolved.
    Everything is checked before the first pixel changes, so a bad input leaves the image as it was.
    """
    depth_array, scale = check_view(image, depth, camera, ee, depth_scale, SEVERAL_FRAMES)
    core = stack.style
    if stack.extras:
        _check_data(stack, inputs)
    holding = core is not None and core.grasp is not None and bool(grasped(ee, core)[0])
    # The kernels take C-contiguous images: draw the extras and the core cue on one copy, write it back once.
    target = image if image.flags.c_contiguous else np.ascontiguousarray(image)
    if stack.extras:
        _draw_extras(
            target,
            depth_array,
            scale,
            camera.projection,
            ee.position,
            inputs.history_array,
            inputs.chunk_array,
            inputs.base_pose,
            stack.params(camera.shape),
        )
    trace = None if core is None else draw_view_trusted(kind, target, depth_array, scale, camera, ee, core, holding)
    if target is not image:
        image[...] = target
    return trace


#: The batch function a single-view error about a frame axis points to.
SEVERAL_FRAMES = "aimbot.render_batch (core cues only)"


def _check_inputs(inputs: CueInputs | None) -> CueInputs:
    if inputs is None:
        return NO_INPUTS
    check_instance(inputs, CueInputs, "inputs", "an aimbot.CueInputs (history, chunk, world_from_base) or None")
    return inputs


def _render_stack(
    kind: ViewKind,
    image: Canvas,
    depth: ArrayLike,
    camera: Camera,
    ee: EndEffector,
    style: CueStack | Style | str | None,
    inputs: CueInputs | None,
    depth_scale: float | None,
) -> Trace | None:
    """The one-view entry of :func:`draw_cues` / :func:`draw_cues_inplace`: every argument checked once."""
    check_view_kind(kind)
    stack = CueStack.resolve(style)
    checked = _check_inputs(inputs)
    check_camera_and_ee(camera, ee)
    if camera.num_frames is not None or ee.num_frames is not None:  # before the depth, as the batch hint says
        check_single_frame(camera, ee, SEVERAL_FRAMES)
    if stack.style is not None and stack.style.jitter is not None:
        ee = jittered(ee, stack.style, camera)
    return _draw_stack(kind, image, depth, camera, ee, stack, checked, depth_scale)


@old_positional("kind", "style", "inputs", renamed={"cues": "style"})
def draw_cues_inplace(
    rgb: Image,
    depth: ArrayLike,
    camera: Camera,
    ee: EndEffector,
    *,
    kind: ViewKind = "fixed",
    style: CueStack | Style | str | None = "default",
    inputs: CueInputs | None = None,
    depth_scale: float | None = None,
) -> Trace | None:
    """Draw a :class:`CueStack` on one view into ``rgb`` itself; returns the core cue's :class:`~aimbot.Trace`
    (``None`` when the stack has no core style).

    Convention:
        As :func:`aimbot.shooting_line_inplace`: ``rgb`` ``(H, W, 3)`` uint8 RGB, modified in place; depth
        ``(H, W)`` metric z-depth aligned to it; OpenCV camera axes; pixel centres at integers; world metres.
        The extra cues are drawn first, the core cue on top; a bad input raises before any pixel changes.

    Args:
        kind: ``"fixed"`` (shooting line) or ``"wrist"`` (reticle): picks the core cue.
        style: what is drawn: a :class:`CueStack`, a core :class:`~aimbot.Style`, a preset name or
            ``+``-combination (``"default+trajectory"``), or None (the default style).
        inputs: the history / chunk / base pose the extra cues need.
        depth_scale: metres per unit of integer depth.
    """
    image = check_rgb(rgb)
    if not image.flags.writeable:
        raise fail("rgb", "is read-only", "pass a writable array to the in-place variant (or use the copying one)")
    return _render_stack(kind, image, depth, camera, ee, style, inputs, depth_scale)


@old_positional("kind", "style", "inputs", renamed={"cues": "style"})
def draw_cues(
    rgb: ArrayLike,
    depth: ArrayLike,
    camera: Camera,
    ee: EndEffector,
    *,
    kind: ViewKind = "fixed",
    style: CueStack | Style | str | None = "default",
    inputs: CueInputs | None = None,
    depth_scale: float | None = None,
) -> Image:
    """A copy of ``rgb`` with a :class:`CueStack` drawn on one view; ``rgb`` is left untouched.

    The general one-view form: :func:`aimbot.shooting_line` and :func:`aimbot.reticle` draw a core style's
    cue alone, this draws any style or stack, its core cue picked by ``kind``; with a core style alone it is
    :func:`aimbot.shooting_line` (``kind="fixed"``) or :func:`aimbot.reticle` (``kind="wrist"``), pixel for
    pixel.

    Convention:
        As :func:`draw_cues_inplace`.
    """
    out = check_rgb(rgb).copy()
    _render_stack(kind, out, depth, camera, ee, style, inputs, depth_scale)
    return out


def cue_layer(
    depth: ArrayLike,
    camera: Camera,
    ee: EndEffector,
    *,
    kind: ViewKind = "fixed",
    style: CueStack | Style | str | None = "default",
    inputs: CueInputs | None = None,
    depth_scale: float | None = None,
) -> NDArray[np.float32]:
    """One view's cues as a layer of their own, beside the image rather than in it (e.g. AxisGuide's extra
    input channels).

    The shapes :func:`draw_cues` draws, drawn by the same kernels onto a transparent layer: premultiplied
    RGBA, zero wherever nothing is drawn (the whole layer when the end-effector origin is hidden).
    Concatenate it to the image as extra channels, or blend it over later: :func:`aimbot.composite` gives
    :func:`draw_cues`'s pixels within 1 level (``composite``'s docstring says where and why).

    Convention:
        As :func:`draw_cues`: depth ``(H, W)`` metric z-depth (metres, or integer with ``depth_scale``) of
        the camera's image; OpenCV camera axes; pixel centres at integers; world metres.

    Args:
        kind: ``"fixed"`` (shooting line) or ``"wrist"`` (reticle): picks the core cue.
        style: a :class:`CueStack`, a core :class:`~aimbot.Style`, or a preset name (``"default+trajectory"``).
        inputs: the history / chunk / base pose the extra cues need.

    Returns:
        ``(H, W, 4)`` float32 in ``[0, 1]``: premultiplied RGB (colour times coverage), then alpha (the
        coverage; the straight colour is ``rgb / alpha`` where alpha > 0).
    """
    check_instance(camera, Camera, "camera", "an aimbot.Camera")
    layer = new_layers(camera.shape)
    _render_stack(kind, layer, depth, camera, ee, style, inputs, depth_scale)
    return layer


@old_positional("style", "inputs")
def augment(
    views: Mapping[str, View],
    ee: EndEffector,
    *,
    style: CueStack | Style | str | None = "default",
    inputs: CueInputs | None = None,
    strict: bool = True,
) -> Augmented:
    """Augment every view of one frame: shooting lines on fixed views, reticles on wrist views, and the
    extra cues of a :class:`CueStack` on each.

    The frame form of :func:`draw_cues`: one end-effector pose, several cameras, and one result with each
    view's image, :class:`~aimbot.Trace` and (with ``strict=False``) the reason a view was left unchanged.

    Convention:
        As :func:`draw_cues`. The inputs are never modified. With a jittering core style every view sees the
        same misaligned pose (the extra cues start from it too); a camera-frame jitter gives each camera its
        own error.

    Args:
        views: name -> :class:`~aimbot.View`.
        ee: the end-effector at this frame.
        style: what is drawn (see :func:`draw_cues`).
        inputs: the history / chunk / base pose of this frame (for a stack's extra cues).
        strict: raise :class:`aimbot.InputError` on bad input (default); when False, a bad view is
            returned unchanged and its reason is put in ``errors`` so one bad frame does not stop a
            long dataset job.
    """
    check_instance(views, Mapping, "views", "a mapping of view name -> aimbot.View")
    check_instance(ee, EndEffector, "ee", "an aimbot.EndEffector")
    stack = CueStack.resolve(style)
    checked = _check_inputs(inputs)
    check_instance(strict, bool | np.bool_, "strict", "True or False")
    for name, view in views.items():
        check_instance(view, View, f"views[{name!r}]", "an aimbot.View")
    core = stack.style
    per_camera = core is not None and core.jitter is not None and core.jitter.frame == "camera"
    drawn_ee = ee if core is None or per_camera else jittered(ee, core)
    images: dict[str, Image] = {}
    traces: dict[str, Trace | None] = {}
    errors: dict[str, str] = {}
    for name, view in views.items():
        try:
            out = check_rgb(view.rgb, name=f"views[{name!r}].rgb").copy()
            if view.camera.num_frames is not None or drawn_ee.num_frames is not None:
                check_single_frame(view.camera, drawn_ee, SEVERAL_FRAMES)
            # Camera-frame jitter: each camera its own error.
            view_ee = jittered(ee, core, view.camera) if core is not None and per_camera else drawn_ee
            traces[name] = _draw_stack(
                view.kind, out, view.depth, view.camera, view_ee, stack, checked, view.depth_scale
            )
            images[name] = out
        except InputError as error:  # a bad view raises naming it, or is returned unchanged with its reason
            if strict:
                raise type(error)(f"views[{name!r}]: {error}") from None
            images[name] = np.asarray(view.rgb)
            traces[name] = None
            errors[name] = str(error)
    return Augmented(images, traces, errors)


def annotate(
    views: Mapping[str, View],
    ee: EndEffector,
    cues: CueStack | Style | str | None = "default",
    inputs: CueInputs | None = None,
    *,
    strict: bool = True,
) -> Augmented:
    """Deprecated: :func:`augment` draws cue stacks and their inputs itself.

    ``annotate(views, ee, cues, inputs, strict=...)`` is ``augment(views, ee, style=cues, inputs=inputs,
    strict=...)``, pixel for pixel; it warns with a :class:`DeprecationWarning`.
    """
    warn_deprecated("aimbot.annotate()", "call aimbot.augment(views, ee, style=..., inputs=...)")
    return augment(views, ee, style=cues, inputs=inputs, strict=strict)


__all__ = [
    "COMBINED_PRESETS",
    "CUE_PRESETS",
    "EXTRA_CUES",
    "AxesCue",
    "ChunkCue",
    "CueInputs",
    "CueStack",
    "Occlusion",
    "PoseHistory",
    "TrajectoryCue",
    "annotate",
    "augment",
    "chunk_positions",
    "cue_layer",
    "cue_preset",
    "draw_cues",
    "draw_cues_inplace",
]
