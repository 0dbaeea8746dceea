"""End-effector pose and gripper state."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike

from aimbot.errors import fail
from aimbot.geometry import (
    FloatArray,
    as_float_array,
    axis_angle_to_matrix,
    check_rigid,
    check_rotation,
    euler_to_matrix,
    matrix_to_quat,
    normalize_quat,
    quat_to_matrix,
    rigid_transform,
)


@dataclass(frozen=True, eq=False)
class EndEffector:
    """Pose of the gripper frame in the world and the gripper state, for one frame or ``F`` frames.

    Convention:
        ``position`` is the gripper-frame origin in world coordinates (metres); ``quat`` is the
        rotation of ``world_from_ee`` in ``quat_order`` (``"xyzw"``: robosuite/SciPy, ``"wxyz"``:
        MuJoCo). The gripper points along ``TraceConfig.pointing_axis`` of this frame (+z by default).

    Attributes:
        position: ``(3,)`` or ``(F, 3)`` metres.
        quat: ``(4,)`` or ``(F, 4)``, normalised on construction, kept in ``quat_order``.
        is_open: gripper open (True) or closed; a bool, or ``(F,)`` bools for a batch.
        quat_order: ``"xyzw"`` or ``"wxyz"``.
        gripper_width_m: finger opening in metres (scalar or ``(F,)``), needed by the grasp-sense style.
        rotation: ``(3, 3)`` or ``(F, 3, 3)`` rotation of ``world_from_ee`` (derived).
        num_frames: ``F`` for a batch, ``None`` for a single pose (derived).
    """

    position: FloatArray
    quat: FloatArray
    is_open: bool | np.ndarray
    quat_order: str = "xyzw"
    gripper_width_m: float | np.ndarray | None = None
    rotation: FloatArray = field(init=False, repr=False)
    num_frames: int | None = field(init=False, repr=False)

    def __post_init__(self) -> None:
        position = as_float_array(self.position, "position", (3,))
        quat_xyzw = normalize_quat(self.quat, self.quat_order, "quat")
        if position.ndim > 2 or quat_xyzw.shape[:-1] != position.shape[:-1]:
            raise fail(
                "quat",
                f"has shape {np.shape(self.quat)} for position {position.shape}",
                "pass (3,) and (4,) for one frame, or (F, 3) and (F, 4) for F frames",
            )
        batch = position.shape[:-1]
        is_open = np.asarray(self.is_open)
        if is_open.dtype.kind not in "bui" or is_open.shape != batch:
            raise fail(
                "is_open", f"is {self.is_open!r}", f"pass a bool (open=True) per frame, shape {batch or 'scalar'}"
            )
        width = self.gripper_width_m
        if width is not None:
            width_array = as_float_array(width, "gripper_width_m", ())
            if width_array.shape != batch or np.any(width_array < 0):
                raise fail("gripper_width_m", f"is {width!r}", f"pass metres >= 0, shape {batch or 'scalar'}")
            width = float(width_array) if not batch else width_array
        quat = quat_xyzw if self.quat_order == "xyzw" else quat_xyzw[..., [3, 0, 1, 2]]
        for name, value in (("position", position), ("quat", quat)):
            value.setflags(write=False)
            object.__setattr__(self, name, value)
        object.__setattr__(self, "is_open", bool(is_open) if not batch else is_open.astype(bool))
        object.__setattr__(self, "gripper_width_m", width)
        rotation = quat_to_matrix(quat_xyzw)
        rotation.setflags(write=False)
        object.__setattr__(self, "rotation", rotation)
        object.__setattr__(self, "num_frames", batch[0] if batch else None)

    @classmethod
    def from_rotation_matrix(
        cls,
        position: ArrayLike,
        rotation: ArrayLike,
        is_open: bool | ArrayLike,
        gripper_width_m: float | ArrayLike | None = None,
    ) -> EndEffector:
        """Build from a position ``(*, 3)`` and the rotation ``(*, 3, 3)`` of ``world_from_ee``."""
        r = check_rotation(rotation, "rotation")
        return cls(np.asarray(position), matrix_to_quat(r), is_open, "xyzw", gripper_width_m)  # type: ignore[arg-type]

    @classmethod
    def from_matrix(
        cls,
        world_from_ee: ArrayLike,
        is_open: bool | ArrayLike,
        gripper_width_m: float | ArrayLike | None = None,
    ) -> EndEffector:
        """Build from a rigid ``(*, 4, 4)`` ``world_from_ee`` transform (metres)."""
        t = check_rigid(world_from_ee, "world_from_ee")
        return cls(t[..., :3, 3], matrix_to_quat(t[..., :3, :3]), is_open, "xyzw", gripper_width_m)  # type: ignore[arg-type]

    @classmethod
    def from_euler(
        cls,
        position: ArrayLike,
        angles: ArrayLike,
        is_open: bool | ArrayLike,
        axes: str = "xyz",
        degrees: bool = False,
        gripper_width_m: float | ArrayLike | None = None,
    ) -> EndEffector:
        """Build from a position ``(*, 3)`` and Euler angles ``(*, 3)`` of ``world_from_ee``.

        Convention:
            SciPy's naming: lower-case ``axes`` extrinsic, upper-case intrinsic; radians unless ``degrees``.
        """
        return cls.from_rotation_matrix(position, euler_to_matrix(angles, axes, degrees), is_open, gripper_width_m)

    @classmethod
    def from_axis_angle(
        cls,
        position: ArrayLike,
        rotvec: ArrayLike,
        is_open: bool | ArrayLike,
        gripper_width_m: float | ArrayLike | None = None,
    ) -> EndEffector:
        """Build from a position ``(*, 3)`` and an axis-angle vector ``(*, 3)`` (radians) of ``world_from_ee``."""
        return cls.from_rotation_matrix(position, axis_angle_to_matrix(rotvec), is_open, gripper_width_m)

    @property
    def world_from_ee(self) -> FloatArray:
        """``(*, 4, 4)`` rigid transform from the gripper frame to the world (metres)."""
        return rigid_transform(self.rotation, self.position)

    def frame(self, index: int) -> EndEffector:
        """The single-frame end-effector of frame ``index`` of a batch (itself when single)."""
        if self.position.ndim == 1:
            return self
        width = None if self.gripper_width_m is None else float(np.asarray(self.gripper_width_m)[index])
        return EndEffector(
            self.position[index], self.quat[index], bool(np.asarray(self.is_open)[index]), self.quat_order, width
        )
