"""AimBot: shooting lines and scope reticles drawn onto robot camera images.

See ``docs/conventions.md`` for axes, pixel, quaternion and depth conventions.
"""

from aimbot.camera import Camera, intrinsics_from_fov
from aimbot.cues import (
    CUE_PRESETS,
    AxesCue,
    ChunkCue,
    CueInputs,
    CueStack,
    Occlusion,
    PoseHistory,
    TrajectoryCue,
    annotate,
    augment,
    chunk_positions,
    cue_layer,
    draw_cues,
    draw_cues_inplace,
)
from aimbot.depth import metric_depth
from aimbot.depth_free import Plane, depth_from, estimator_depth, plane_depth
from aimbot.draw import composite, draw_circle, draw_disc, draw_line
from aimbot.end_effector import EndEffector
from aimbot.errors import InputError, InputTypeError
from aimbot.geometry import (
    axis_angle_to_matrix,
    euler_to_matrix,
    invert_rigid,
    matrix_to_quat,
    quat_to_matrix,
    rigid_transform,
)
from aimbot.render import (
    Augmented,
    View,
    cue_layer_batch,
    render_batch,
    reticle,
    reticle_inplace,
    shooting_line,
    shooting_line_inplace,
)
from aimbot.stream import ViewDrawer
from aimbot.style import DEFAULT_STYLE, PRESETS, CenterDotSizes, Color, GraspSense, Jitter, Style
from aimbot.trace import Trace, TraceBatch, TraceConfig, trace, trace_batch
from aimbot.warm import warmup

__version__ = "0.1.0"

__all__ = [
    "CUE_PRESETS",
    "DEFAULT_STYLE",
    "PRESETS",
    "Augmented",
    "AxesCue",
    "Camera",
    "CenterDotSizes",
    "ChunkCue",
    "Color",
    "CueInputs",
    "CueStack",
    "EndEffector",
    "GraspSense",
    "InputError",
    "InputTypeError",
    "Jitter",
    "Occlusion",
    "Plane",
    "PoseHistory",
    "Style",
    "Trace",
    "TraceBatch",
    "TraceConfig",
    "TrajectoryCue",
    "View",
    "ViewDrawer",
    "annotate",
    "augment",
    "axis_angle_to_matrix",
    "chunk_positions",
    "composite",
    "cue_layer",
    "cue_layer_batch",
    "depth_from",
    "draw_circle",
    "draw_cues",
    "draw_cues_inplace",
    "draw_disc",
    "draw_line",
    "estimator_depth",
    "euler_to_matrix",
    "intrinsics_from_fov",
    "invert_rigid",
    "matrix_to_quat",
    "metric_depth",
    "plane_depth",
    "quat_to_matrix",
    "render_batch",
    "reticle",
    "reticle_inplace",
    "rigid_transform",
    "shooting_line",
    "shooting_line_inplace",
    "trace",
    "trace_batch",
    "warmup",
]
