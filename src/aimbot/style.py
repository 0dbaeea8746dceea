"""How the cues look: colours, sizes, reticle shape, and the paper's ablation presets."""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Literal

import numpy as np

from aimbot.describe import PresetTable, settings_repr
from aimbot.errors import check_instance, check_integer, check_real, fail
from aimbot.trace import TraceConfig


@dataclass(frozen=True)
class Color:
    """An 8-bit colour, stored as RGB; convert explicitly for BGR images (OpenCV).

    Attributes:
        r, g, b: channel values in ``[0, 255]``.
    """

    r: int
    g: int
    b: int

    def __post_init__(self) -> None:
        for name in ("r", "g", "b"):
            value = check_integer(getattr(self, name), f"Color.{name}", "pass an integer in [0, 255]", minimum=0)
            if value > 255:
                raise fail(f"Color.{name}", f"is {value!r}", "pass an integer in [0, 255]")
            object.__setattr__(self, name, value)

    @classmethod
    def from_hex(cls, text: str) -> Color:
        """Parse ``"#RRGGBB"`` (or ``"RRGGBB"``)."""
        check_instance(text, str, "text", 'a string "#RRGGBB"')
        digits = text.lstrip("#")
        if len(digits) != 6 or any(c not in "0123456789abcdefABCDEF" for c in digits):
            raise fail("text", f"is {text!r}", 'pass "#RRGGBB"')
        return cls(int(digits[0:2], 16), int(digits[2:4], 16), int(digits[4:6], 16))

    @classmethod
    def from_bgr(cls, b: int, g: int, r: int) -> Color:
        """Build from values in OpenCV's BGR order."""
        return cls(r, g, b)

    def as_rgb(self) -> tuple[int, int, int]:
        """``(r, g, b)``, the channel order of aimbot images."""
        return (self.r, self.g, self.b)

    def as_bgr(self) -> tuple[int, int, int]:
        """``(b, g, r)``, for drawing on OpenCV (BGR) images."""
        return (self.b, self.g, self.r)


LIGHT_GREEN = Color(0, 230, 64)
RED = Color(255, 0, 0)
PURPLE = Color(160, 32, 240)
BLUE = Color(0, 64, 255)
GRAY = Color(128, 128, 128)
YELLOW = Color(255, 214, 0)


@dataclass(frozen=True)
class GraspSense:
    """Recolour the reticle when an object is held between the fingers.

    Detection rule: the gripper is commanded closed (``is_open`` False) and the finger opening
    ``EndEffector.gripper_width_m`` is still wider than ``min_width_m``: closed fingers that stop
    short of touching each other are blocked by an object. This needs ``gripper_width_m``.

    Attributes:
        min_width_m: finger opening (metres) above which a closed gripper holds something.
        color: reticle arm colour while an object is held.
    """

    min_width_m: float = 0.005
    color: Color = YELLOW

    __repr__ = settings_repr

    def __post_init__(self) -> None:
        fix = "pass the finger opening in metres, >= 0"
        object.__setattr__(self, "min_width_m", check_real(self.min_width_m, "GraspSense.min_width_m", fix, minimum=0))
        check_instance(self.color, Color, "GraspSense.color", "an aimbot.Color")


JitterFrame = Literal["ee", "camera"]


@dataclass(frozen=True)
class Jitter:
    """Misalign the cues from the true pose: the paper's "random" control, or training-time calibration noise.

    ``frame="ee"`` (the "random" control): the end-effector pose is perturbed before tracing by Gaussian
    noise on position and a rotation about a random axis through the end-effector origin. The noise is
    seeded by ``seed`` and the pose itself, rounded to about a micrometre (:mod:`aimbot.noise`), so a given
    frame is always perturbed the same way, on every machine and by either engine (reproducible datasets),
    and every camera of a frame sees the same pose.

    ``frame="camera"`` (calibration noise, e.g. ``Jitter(0.01, 1.0, frame="camera")``): each camera's
    extrinsics are perturbed instead, independently per camera: Gaussian noise on the camera centre and
    a rotation about it (both in the camera's frame), seeded by ``seed``, the end-effector pose and the
    camera pose. The cue is drawn as a camera with pose ``D @ cam_from_world`` would draw it, over the
    true image and depth, which is what a miscalibrated camera does (see docs/calibration.md).

    Attributes:
        position_std_m: per-axis standard deviation of the position noise, metres.
        rotation_std_deg: standard deviation of the rotation angle, degrees.
        seed: base seed.
        frame: ``"ee"`` or ``"camera"``, what the noise moves.
    """

    position_std_m: float = 0.03
    rotation_std_deg: float = 15.0
    seed: int = 0
    frame: JitterFrame = "ee"

    __repr__ = settings_repr

    def __post_init__(self) -> None:
        if not isinstance(self.frame, str) or self.frame not in ("ee", "camera"):
            raise fail("Jitter.frame", f"is {self.frame!r}", 'use "ee" (the random control) or "camera"')
        for name, unit in (("position_std_m", "metres"), ("rotation_std_deg", "degrees")):
            value = check_real(
                getattr(self, name), f"Jitter.{name}", f"pass a standard deviation in {unit}, >= 0", minimum=0
            )
            object.__setattr__(self, name, value)
        seed = check_integer(
            self.seed, "Jitter.seed", "pass a seed >= 0 (NumPy's generators take no negative seeds)", minimum=0
        )
        object.__setattr__(self, "seed", seed)


@dataclass(frozen=True)
class CenterDotSizes:
    """A reticle centre dot whose radius steps with the arm length (the official LIBERO rule: 1 px below
    30 px arms, 3 px above 50 px, else 2 px). Pixel values hold at ``Style.reference_size_px`` and scale
    with the image like every size of :class:`Style`.

    Attributes:
        short_below_px: arms shorter than this get ``short_radius_px``.
        long_above_px: arms longer than this get ``long_radius_px``.
        short_radius_px / middle_radius_px / long_radius_px: centre-dot radius of short, other and long arms.
    """

    short_below_px: float = 30.0
    long_above_px: float = 50.0
    short_radius_px: float = 1.0
    middle_radius_px: float = 2.0
    long_radius_px: float = 3.0

    __repr__ = settings_repr

    def __post_init__(self) -> None:
        for name in ("short_below_px", "long_above_px", "short_radius_px", "middle_radius_px", "long_radius_px"):
            value = check_real(getattr(self, name), f"CenterDotSizes.{name}", "pass pixels > 0", minimum=0, above=True)
            object.__setattr__(self, name, value)
        if self.long_above_px < self.short_below_px:
            raise fail("CenterDotSizes.long_above_px", "is below short_below_px", "swap them")

    def scaled(self, factor: float) -> CenterDotSizes:
        """Every pixel value multiplied by ``factor``."""
        return CenterDotSizes(
            self.short_below_px * factor,
            self.long_above_px * factor,
            self.short_radius_px * factor,
            self.middle_radius_px * factor,
            self.long_radius_px * factor,
        )


ReticleShape = Literal["crosshair", "bullseye"]
ReticleDistance = Literal["ray", "camera_z", "depth_map"]
RollAngle = Literal["projected", "camera_frame"]


@dataclass(frozen=True)
class Style:
    """Colours, sizes and shapes of the cues, and how the ray is traced.

    Sizes are in pixels for a ``reference_size_px`` image and scale with ``min(H, W)``, so
    128x128, 224x224, 256x256 and 480x640 images get cues of the same relative size.

    Attributes:
        name: preset name, recorded in dataset metadata.
        line_open / line_closed: shooting-line colour by gripper state (green / purple).
        dot_open / dot_closed: colour of the end-effector dot and reticle centre (red / blue).
        reticle_color: reticle arm colour (green).
        line_width_px: shooting-line width.
        dot_radius_px: end-effector dot radius on fixed views.
        reticle_width_px: reticle stroke width.
        reticle_center_radius_px: reticle centre-dot radius.
        reticle_min_length_px / reticle_max_length_px: arm length (centre to tip) at and beyond
            ``max_surface_distance_m`` / at 0 m from the surface.
        max_surface_distance_m: end-effector-to-surface distance at and beyond which arms are shortest.
        fixed_length_px: when set, arms have this constant length (the "fixed length" ablation).
        reticle_shape: ``"crosshair"`` or ``"bullseye"`` (concentric circles).
        rotate_with_roll: turn the crosshair with the gripper's roll about its pointing axis.
        roll_angle: how that angle is measured: ``"projected"``, the image direction of the gripper's
            x axis projected at the reticle centre; ``"camera_frame"``, the official LIBERO code's
            ``atan2(R[1, 0], R[0, 0])`` of ``R = R_cam_from_world @ R_world_from_ee`` (OpenCV camera
            axes; no perspective).
        reticle_distance: the distance the arm-length law reads: ``"ray"``, end-effector to stop point
            along the pointing ray (the paper); ``"camera_z"``, the stop point's depth in the wrist
            camera (the end-effector's when no ray point is visible); ``"depth_map"``, the depth image at
            the reticle centre's pixel (the official LIBERO code's ``Z_c = depth[v, u]``; the
            end-effector's camera-frame depth when no ray point is visible), needs
            ``TraceConfig(rules="official_libero")``, whose reticle reads it.
        reticle_gap_divisor: when set, crosshair arms leave a centre gap of ``floor(length / divisor)``
            pixels (the official LIBERO code: 6); None: arms meet at the centre.
        reticle_center_sizes: a centre-dot radius stepping with the arm length (:class:`CenterDotSizes`),
            replacing ``reticle_center_radius_px``; None: constant.
        reference_size_px: ``min(H, W)`` at which the pixel sizes above hold.
        grasp: grasp-sense recolouring, or ``None``.
        jitter: pose misalignment (the "random" control), or ``None``.
        trace: how the pointing ray is marched.
    """

    name: str = "default"
    line_open: Color = LIGHT_GREEN
    line_closed: Color = PURPLE
    dot_open: Color = RED
    dot_closed: Color = BLUE
    reticle_color: Color = LIGHT_GREEN
    line_width_px: float = 2.0
    dot_radius_px: float = 3.5
    reticle_width_px: float = 2.0
    reticle_center_radius_px: float = 3.0
    reticle_min_length_px: float = 8.0
    reticle_max_length_px: float = 30.0
    max_surface_distance_m: float = 0.4
    fixed_length_px: float | None = None
    reticle_shape: ReticleShape = "crosshair"
    rotate_with_roll: bool = False
    reference_size_px: int = 256
    grasp: GraspSense | None = None
    jitter: Jitter | None = None
    trace: TraceConfig = field(default_factory=TraceConfig)
    roll_angle: RollAngle = "projected"
    reticle_distance: ReticleDistance = "ray"
    reticle_gap_divisor: int | None = None
    reticle_center_sizes: CenterDotSizes | None = None

    #: Shown in the text of every style, default or not: it says which preset a style is.
    always_shown = ("name",)
    __repr__ = settings_repr

    def __post_init__(self) -> None:
        # Compiled-kernel settings per image size, filled by aimbot.render: derived data, so an attribute
        # rather than a field (not compared, hashed, serialised or copied by dataclasses.replace).
        object.__setattr__(self, "_kernel_cache", {})
        check_instance(self.name, str, "Style.name", "a string")
        for name in ("line_open", "line_closed", "dot_open", "dot_closed", "reticle_color"):
            check_instance(getattr(self, name), Color, f"Style.{name}", "an aimbot.Color")
        sizes = (
            "line_width_px",
            "dot_radius_px",
            "reticle_width_px",
            "reticle_center_radius_px",
            "reticle_min_length_px",
            "reticle_max_length_px",
            "max_surface_distance_m",
        )
        for name in sizes:
            object.__setattr__(
                self, name, check_real(getattr(self, name), f"Style.{name}", "pass a size > 0", minimum=0, above=True)
            )
        if self.fixed_length_px is not None:
            fixed = check_real(
                self.fixed_length_px,
                "Style.fixed_length_px",
                "pass an arm length in pixels > 0, or None",
                minimum=0,
                above=True,
            )
            object.__setattr__(self, "fixed_length_px", fixed)
        reference = check_integer(
            self.reference_size_px, "Style.reference_size_px", "pass min(H, W) in pixels, > 0", minimum=1
        )
        object.__setattr__(self, "reference_size_px", reference)
        if self.reticle_max_length_px < self.reticle_min_length_px:
            raise fail("Style.reticle_max_length_px", "is below reticle_min_length_px", "swap them")
        if not isinstance(self.reticle_shape, str) or self.reticle_shape not in ("crosshair", "bullseye"):
            raise fail("Style.reticle_shape", f"is {self.reticle_shape!r}", 'use "crosshair" or "bullseye"')
        check_instance(self.rotate_with_roll, bool | np.bool_, "Style.rotate_with_roll", "True or False")
        object.__setattr__(self, "rotate_with_roll", bool(self.rotate_with_roll))
        if self.grasp is not None:
            check_instance(self.grasp, GraspSense, "Style.grasp", "an aimbot.GraspSense or None")
        if self.jitter is not None:
            check_instance(self.jitter, Jitter, "Style.jitter", "an aimbot.Jitter or None")
        check_instance(self.trace, TraceConfig, "Style.trace", "an aimbot.TraceConfig")
        if not isinstance(self.roll_angle, str) or self.roll_angle not in ("projected", "camera_frame"):
            raise fail("Style.roll_angle", f"is {self.roll_angle!r}", 'use "projected" or "camera_frame"')
        if not isinstance(self.reticle_distance, str) or self.reticle_distance not in ("ray", "camera_z", "depth_map"):
            raise fail(
                "Style.reticle_distance", f"is {self.reticle_distance!r}", 'use "ray", "camera_z" or "depth_map"'
            )
        self._check_official_rules()
        if self.reticle_gap_divisor is not None:
            divisor = check_integer(
                self.reticle_gap_divisor,
                "Style.reticle_gap_divisor",
                "pass a whole number >= 1 (gap = floor(length / divisor)), or None",
                minimum=1,
            )
            if self.reticle_shape != "crosshair":
                raise fail(
                    "Style.reticle_gap_divisor", "is set for a bullseye", "pass None (a centre gap is a crosshair's)"
                )
            object.__setattr__(self, "reticle_gap_divisor", divisor)
        if self.reticle_center_sizes is not None:
            check_instance(
                self.reticle_center_sizes,
                CenterDotSizes,
                "Style.reticle_center_sizes",
                "an aimbot.CenterDotSizes or None",
            )

    @property
    def kernel_cache(self) -> dict[tuple[int, int], object]:
        """Compiled-kernel settings of this style per ``(height, width)``, filled by :mod:`aimbot.render`."""
        cache: dict[tuple[int, int], object] = self.__dict__["_kernel_cache"]
        return cache

    def _check_official_rules(self) -> None:
        """The official LIBERO rules (``TraceConfig.rules``) draw one reticle: a crosshair turned by the
        camera-frame roll whose arms read the depth map; refuse a style asking them for another."""
        official = self.trace.rules == "official_libero"
        if official != (self.reticle_distance == "depth_map"):
            raise fail(
                "Style.reticle_distance",
                f"is {self.reticle_distance!r} with TraceConfig.rules={self.trace.rules!r}",
                'pair reticle_distance="depth_map" with rules="official_libero" (docs/official-libero.md)',
            )
        if official and not (
            self.reticle_shape == "crosshair" and self.rotate_with_roll and self.roll_angle == "camera_frame"
        ):
            raise fail(
                "Style.trace.rules",
                "is 'official_libero', which draws a crosshair turned by the camera-frame roll",
                'pass reticle_shape="crosshair", rotate_with_roll=True, roll_angle="camera_frame"',
            )

    def scale_for(self, height: int, width: int) -> float:
        """Factor applied to pixel sizes for a ``height x width`` image."""
        return min(height, width) / self.reference_size_px

    def scaled(self, factor: float, name: str | None = None) -> Style:
        """All pixel sizes multiplied by ``factor`` (the "small scale" ablation uses 0.5)."""
        factor = check_real(factor, "factor", "pass a scale factor > 0", minimum=0, above=True)
        fixed = None if self.fixed_length_px is None else self.fixed_length_px * factor
        return replace(
            self,
            name=name or self.name,
            line_width_px=self.line_width_px * factor,
            dot_radius_px=self.dot_radius_px * factor,
            reticle_width_px=self.reticle_width_px * factor,
            reticle_center_radius_px=self.reticle_center_radius_px * factor,
            reticle_min_length_px=self.reticle_min_length_px * factor,
            reticle_max_length_px=self.reticle_max_length_px * factor,
            fixed_length_px=fixed,
            reticle_center_sizes=None
            if self.reticle_center_sizes is None
            else self.reticle_center_sizes.scaled(factor),
        )

    @staticmethod
    def resolve(style: Style | str | None) -> Style:
        """``style`` itself, the preset of that name, or :data:`DEFAULT_STYLE` for None.

        Returning the shared preset objects (not new ones) keeps their compiled-kernel settings cached.
        """
        if type(style) is Style:  # the common case first: this runs once per rendered view
            return style
        if isinstance(style, str):
            return Style.preset(style)
        if style is None:
            return DEFAULT_STYLE
        check_instance(style, Style, "style", f"an aimbot.Style, a preset name ({', '.join(PRESETS)}) or None")
        return style

    @staticmethod
    def preset(name: str) -> Style:
        """One of :data:`PRESETS` by name; an unknown name raises :class:`aimbot.describe.UnknownNameError`
        naming the nearest names and listing every style and cue-stack name."""
        style = PRESETS.get(name)
        if style is None:
            raise PRESETS.unknown(name, "style")
        return style


DEFAULT_STYLE = Style()

#: Per-axis standard deviation (metres) and rotation-angle standard deviation (degrees) of the
#: ``calibration_noise`` preset's per-camera extrinsic error: 1 cm / 1 degree, the size of a good hand-eye
#: calibration's residual. docs/calibration.md measures it moving the agentview cue by 4-5 px at 256x256 (about
#: the end-effector dot's width) and the wrist reticle by 3 px (rotation) to 13-16 px (translation), and three
#: standard deviations reach the 3 cm / 3 degrees at the top of that benchmark's range.
CALIBRATION_NOISE_POSITION_STD_M = 0.01
CALIBRATION_NOISE_ROTATION_STD_DEG = 1.0

PRESETS: PresetTable[Style] = PresetTable(
    "aimbot.PRESETS",
    "a core style preset",
    {
        "default": DEFAULT_STYLE,
        "plain_color": replace(
            DEFAULT_STYLE,
            name="plain_color",
            line_open=GRAY,
            line_closed=GRAY,
            dot_open=GRAY,
            dot_closed=GRAY,
            reticle_color=GRAY,
        ),
        "grasp_sense": replace(DEFAULT_STYLE, name="grasp_sense", grasp=GraspSense()),
        "fixed_length": replace(
            DEFAULT_STYLE,
            name="fixed_length",
            fixed_length_px=(DEFAULT_STYLE.reticle_min_length_px + DEFAULT_STYLE.reticle_max_length_px) / 2,
        ),
        "small_scale": DEFAULT_STYLE.scaled(0.5, name="small_scale"),
        "bullseye": replace(DEFAULT_STYLE, name="bullseye", reticle_shape="bullseye"),
        "random": replace(DEFAULT_STYLE, name="random", jitter=Jitter()),
        "calibration_noise": replace(
            DEFAULT_STYLE,
            name="calibration_noise",
            jitter=Jitter(
                position_std_m=CALIBRATION_NOISE_POSITION_STD_M,
                rotation_std_deg=CALIBRATION_NOISE_ROTATION_STD_DEG,
                frame="camera",
            ),
        ),
    },
)
"""The paper's default style and its Appendix A.2 ablations, the "random" misaligned control, and
``calibration_noise``: the default cues drawn through per-camera extrinsic noise (training-time robustness
to calibration error, docs/calibration.md). A missing name raises :class:`aimbot.describe.UnknownNameError`
(a ``KeyError``) naming the nearest names and listing every style and cue-stack name."""

#: The official AimBot LIBERO rendering, as far as :class:`Style` expresses it (docs/sim.md lists the facts
#: and the differences): 1 px lines, green (0, 255, 0) open / magenta (255, 0, 255) closed, EE dot radius 3
#: red / blue, reticle arms 20 px at >= 0.4 m to 40 px at 0 m (``max((0.4 - z) 50, 0) + 20``) turning with
#: the gripper's roll, march step 1 cm with 18 invisible samples (the official fixed-view values) and no
#: depth margin. Sizes hold at 256x256 (OpenVLA's / the paper's LIBERO size).
AIMBOT_LIBERO_STYLE = replace(
    DEFAULT_STYLE,
    name="aimbot_libero",
    line_open=Color(0, 255, 0),
    line_closed=Color(255, 0, 255),
    dot_open=Color(255, 0, 0),
    dot_closed=Color(0, 0, 255),
    reticle_color=Color(0, 255, 0),
    line_width_px=1.0,
    dot_radius_px=3.0,
    reticle_width_px=1.0,
    reticle_center_radius_px=2.0,
    reticle_min_length_px=20.0,
    reticle_max_length_px=40.0,
    max_surface_distance_m=0.4,
    rotate_with_roll=True,
    reference_size_px=256,
    trace=replace(DEFAULT_STYLE.trace, step_m=0.01, tolerance=18, depth_epsilon_m=0.0),
)
PRESETS["aimbot_libero"] = AIMBOT_LIBERO_STYLE

#: The official AimBot LIBERO rendering, rule by rule as its code (openvla-mini's reticle_builder.py) draws it
#: (docs/official-libero.md lists every rule with the line it follows): ``aimbot_libero``'s colours and sizes,
#: the official march and cues (``TraceConfig.rules="official_libero"``: truncated pixel indices, the 2x2
#: depth patch, invisible samples tolerated within the first 2N only, lines over the runs of >= 3 visible
#: samples, the end-effector's depth test ignored), 1 cm steps on fixed views and 3 mm on the wrist view, a
#: reticle centred on the first visible run's end, arm length ``max((0.4 - Z) 50, 0) + 20`` of the depth map
#: ``Z`` there, a centre gap of ``length // 6``, a centre dot of 1 / 2 / 3 px by arm length, and the roll
#: ``atan2(R[1, 0], R[0, 0])`` in the camera frame. The LIBERO evaluation code's constants: 0.4 m and
#: 18 / 12 invisible samples (fixed / wrist); ``official_libero_regen`` has the regeneration script's. Pair
#: both with :func:`aimbot.sim.obs.aimbot_libero_open_rule` (both finger joints ``|qpos| > 0.035``).
OFFICIAL_LIBERO_STYLE = replace(
    AIMBOT_LIBERO_STYLE,
    name="official_libero",
    roll_angle="camera_frame",
    reticle_distance="depth_map",
    reticle_gap_divisor=6,
    reticle_center_sizes=CenterDotSizes(),
    # the official march has no length limit: 10 m is past every surface of a LIBERO scene
    trace=replace(
        AIMBOT_LIBERO_STYLE.trace,
        wrist_step_m=0.003,
        wrist_tolerance=12,
        occlusion_patch_px=2,
        max_distance_m=10.0,
        rules="official_libero",
    ),
)
PRESETS["official_libero"] = OFFICIAL_LIBERO_STYLE

#: ``official_libero`` with the constants openvla-mini's ``regenerate_libero_dataset_reticle.py`` renders its
#: training data with: tolerance 10 on the fixed view (passed by the script) and 15 on the wrist view
#: (``render_on_wst_camera``'s default), and ``reticle_builder.py``'s arm law ``max((0.7 - Z) 50, 0) + 20``
#: (20 px at >= 0.7 m to 55 px at 0 m, so the 3 px centre dot above 50 px shows).
OFFICIAL_LIBERO_REGEN_STYLE = replace(
    OFFICIAL_LIBERO_STYLE,
    name="official_libero_regen",
    max_surface_distance_m=0.7,
    reticle_max_length_px=55.0,
    trace=replace(OFFICIAL_LIBERO_STYLE.trace, tolerance=10, wrist_tolerance=15),
)
PRESETS["official_libero_regen"] = OFFICIAL_LIBERO_REGEN_STYLE
