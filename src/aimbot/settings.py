"""What the cue kernels read from a style, by name: one typed record per style and image size.

The shooting-line and reticle kernels (:mod:`aimbot.render`) read their style from one record of
:data:`CORE_SETTINGS`, a NumPy structured dtype, passed as a one-element array (``settings[0]`` in a kernel is
the record, ``p.step_m`` a field). Why a structured array, measured (numba 0.68, a fresh process per variant, a
kernel reading 40 fields; 2 cores under a load of about 10, so the compile seconds are inflated alike):

=====================================  ==================  ==========================
what the kernel takes                  compile, first call  Python -> kernel call
=====================================  ==================  ==========================
flat float64 vector (the old layout)   2.7-3.0 s           0.9-1.1 us
structured array of one record         2.7 s               1.5-1.6 us
the record itself (``array[0]``)        1.9 s               13 us
``typing.NamedTuple``                  2.5 s               13.7 us
numba ``structref``                    0.7 s + 2.8 s for    4.1 us
                                       its compiled
                                       constructor
=====================================  ==================  ==========================

Compile costs are alike (numba's first compile in a process dominates them); the call is not: a record or a
named tuple is typed field by field on every call, a structref needs a compiled constructor (a compile before
the first cue) and compiled accessors to be read from Python, which the uncompiled twins of the kernels
(:mod:`aimbot.kernels`) cannot use. The structured array keeps numba's fast array typing, costs about 0.5 us a
call over the flat vector, is read by name in Python too, and states every field's type (integers and flags are
no longer floats).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from aimbot.style import Style

#: The record the core kernels read: per style, per image size (pixel sizes already scaled to it).
CORE_SETTINGS = np.dtype(
    [
        # The march (TraceConfig), per view kind where they differ.
        ("step_m", np.float64),  # march step on fixed views, metres
        ("wrist_step_m", np.float64),  # march step on wrist views, metres
        ("tolerance", np.int64),  # invisible points that end the march on fixed views
        ("wrist_tolerance", np.int64),  # the same on wrist views
        ("epsilon_m", np.float64),  # depth margin of a visible point, metres
        ("slack_m", np.float64),  # how far behind the surface the origin still counts as visible, fixed views
        ("wrist_slack_m", np.float64),  # the same on wrist views
        ("holes_block", np.bool_),  # a depth hole hides a ray point (else it is free space)
        ("patch_px", np.int64),  # occlusion patch side, pixels
        ("official_rules", np.bool_),  # TraceConfig.rules == "official_libero": the source's march and cues
        ("pointing_axis", np.float64, (3,)),  # the pointing direction in the end-effector frame (unit)
        # Sizes, pixels at this image size.
        ("line_half_width_px", np.float64),
        ("dot_radius_px", np.float64),
        ("reticle_half_width_px", np.float64),
        ("center_radius_px", np.float64),  # constant reticle centre dot (the middle one with center_steps)
        ("min_length_px", np.float64),  # arm length at and beyond max_distance_m
        ("max_length_px", np.float64),  # arm length at 0 m
        ("max_distance_m", np.float64),
        ("fixed_length_px", np.float64),  # > 0: arms of this constant length
        # The reticle's shape and the laws of its arms.
        ("bullseye", np.bool_),  # two concentric circles instead of a crosshair
        ("roll", np.bool_),  # the crosshair turns with the gripper's roll
        ("roll_camera_frame", np.bool_),  # that angle as atan2(R[1, 0], R[0, 0]) in the camera frame
        ("camera_z_distance", np.bool_),  # the arm law reads the stop point's camera z, not the ray distance
        ("gap_divisor", np.int64),  # > 0: arms leave floor(length / gap_divisor) free around the centre
        ("center_steps", np.bool_),  # the centre dot steps with the arm length (CenterDotSizes)
        ("short_below_px", np.float64),
        ("long_above_px", np.float64),
        ("short_radius_px", np.float64),
        ("long_radius_px", np.float64),
        # Colours, RGB 0..255 in the image's channel order, one row per state.
        ("line_rgb", np.float64, (2, 3)),  # gripper closed, open
        ("dot_rgb", np.float64, (2, 3)),  # gripper closed, open
        ("arms_rgb", np.float64, (2, 3)),  # not holding, holding (grasp sense)
    ],
    align=True,
)


@dataclass(frozen=True, eq=False)
class CoreSettings:
    """What the core kernels need from a style at one image size.

    Attributes:
        record: ``(1,)`` array of :data:`CORE_SETTINGS`, read-only; the kernels read ``record[0]``.
        max_steps: the longer march of the two view kinds (one visibility buffer serves both).
        step_m / wrist_step_m: the march steps, metres (the Python side builds Traces with them).
    """

    record: np.ndarray
    max_steps: int
    step_m: float
    wrist_step_m: float


def core_settings(style: Style, shape: tuple[int, int]) -> CoreSettings:
    """The kernel settings of ``style`` for images of ``shape`` ``(H, W)``, cached on the style (it is per call)."""
    cached = style.kernel_cache.get(shape)
    if cached is not None:
        return cached  # type: ignore[return-value]
    scale = style.scale_for(*shape)
    t = style.trace
    record = np.zeros(1, CORE_SETTINGS)
    p = record[0]
    p["step_m"], p["wrist_step_m"] = t.step_for("fixed"), t.step_for("wrist")
    p["tolerance"], p["wrist_tolerance"] = t.tolerance_for("fixed"), t.tolerance_for("wrist")
    p["epsilon_m"], p["slack_m"], p["wrist_slack_m"] = t.depth_epsilon_m, t.slack_m("fixed"), t.slack_m("wrist")
    p["holes_block"], p["patch_px"], p["pointing_axis"] = t.holes == "block", t.occlusion_patch_px, t.pointing_axis
    p["official_rules"] = t.rules == "official_libero"
    p["line_half_width_px"] = style.line_width_px / 2 * scale
    p["dot_radius_px"] = style.dot_radius_px * scale
    p["reticle_half_width_px"] = style.reticle_width_px / 2 * scale
    p["min_length_px"], p["max_length_px"] = style.reticle_min_length_px * scale, style.reticle_max_length_px * scale
    p["max_distance_m"] = style.max_surface_distance_m
    p["fixed_length_px"] = -1.0 if style.fixed_length_px is None else style.fixed_length_px * scale
    p["bullseye"], p["roll"] = style.reticle_shape == "bullseye", style.rotate_with_roll
    p["roll_camera_frame"] = style.roll_angle == "camera_frame"
    p["camera_z_distance"] = style.reticle_distance == "camera_z"
    p["gap_divisor"] = style.reticle_gap_divisor or 0
    sizes = style.reticle_center_sizes
    if sizes is None:
        p["center_radius_px"] = style.reticle_center_radius_px * scale
    else:
        p["center_steps"] = True
        p["short_below_px"], p["long_above_px"] = sizes.short_below_px * scale, sizes.long_above_px * scale
        p["short_radius_px"], p["long_radius_px"] = sizes.short_radius_px * scale, sizes.long_radius_px * scale
        p["center_radius_px"] = sizes.middle_radius_px * scale
    holding = style.reticle_color if style.grasp is None else style.grasp.color
    p["line_rgb"] = style.line_closed.as_rgb(), style.line_open.as_rgb()
    p["dot_rgb"] = style.dot_closed.as_rgb(), style.dot_open.as_rgb()
    p["arms_rgb"] = style.reticle_color.as_rgb(), holding.as_rgb()
    record.setflags(write=False)
    max_steps = max(t.max_steps_for("fixed"), t.max_steps_for("wrist"))
    settings = CoreSettings(record, max_steps, t.step_for("fixed"), t.step_for("wrist"))
    style.kernel_cache[shape] = settings
    return settings
