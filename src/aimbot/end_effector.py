"""End-effector pose and gripper state."""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
from numpy.typing import ArrayLike

from aimbot.errors import check_choice, fail
from aimbot.geometry import (
    QUAT_ORDERS,
    FloatArray,
    as_float_array,
    axis_angle_to_matrix,
    check_rigid,
    check_rotation,
    euler_to_matrix,
    matrix_to_quat,
    owned_float_array,
    rigid_transform,
)
from aimbot.kernels import all_finite, kernel, per_item


def _gripper_states(is_open: object, batch: tuple[int, ...]) -> bool | np.ndarray:
    """``is_open`` as a bool (one frame) or a new ``(F,)`` bool array; raises naming ``is_open``."""
    try:
        states = np.asarray(is_open)
    except ValueError:  # ragged
        states = np.asarray(None)
    if states.dtype.kind not in "bui" or states.shape != batch:
        raise fail("is_open", f"is {is_open!r}", f"pass a bool (open=True) per frame, shape {batch or 'scalar'}")
    return bool(states) if not batch else states.astype(bool)


@kernel
def _unit_quat(position: np.ndarray, q: np.ndarray) -> int:
    """Check ``position`` ``(3,)`` and quaternion ``q`` ``(4,)``; normalise ``q`` in place.

    Returns a problem code: 0 none, 1 position not finite, 2 quaternion not finite, 3 zero quaternion.
    Normalisation divides by the largest component first (see :func:`aimbot.geometry.unit_vectors`), so
    huge or tiny finite components normalise too.
    """
    if not (np.isfinite(position[0]) and np.isfinite(position[1]) and np.isfinite(position[2])):
        return 1
    if not all_finite(q):
        return 2
    largest = max(abs(q[0]), abs(q[1]), abs(q[2]), abs(q[3]))
    if largest == 0.0:
        return 3
    norm = np.sqrt((q[0] / largest) ** 2 + (q[1] / largest) ** 2 + (q[2] / largest) ** 2 + (q[3] / largest) ** 2)
    for i in range(4):
        q[i] = (q[i] / largest) / norm
    return 0


@kernel
def _unit_quats(positions: np.ndarray, quats: np.ndarray) -> int:
    """:func:`_unit_quat` over ``F`` frames: ``positions`` ``(F, 3)``, ``quats`` ``(F, 4)``."""
    for n in range(quats.shape[0]):
        problem = _unit_quat(positions[n], quats[n])
        if problem:
            return problem
    return 0


@kernel(inline=True)
def rotation_into(q: np.ndarray, wxyz: bool, out: np.ndarray) -> None:
    """Write the rotation ``(3, 3)`` of the unit quaternion ``q`` ``(4,)`` (``wxyz`` or xyzw order) into ``out``.

    The one formula of :attr:`EndEffector.rotation`; the cue kernels apply it to each pose themselves.
    """
    if wxyz:
        w, x, y, z = q[0], q[1], q[2], q[3]
    else:
        x, y, z, w = q[0], q[1], q[2], q[3]
    r = out
    r[0, 0], r[0, 1], r[0, 2] = 1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)
    r[1, 0], r[1, 1], r[1, 2] = 2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)
    r[2, 0], r[2, 1], r[2, 2] = 2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)


@kernel
def _rotations(wxyz: bool, quats: np.ndarray, out: np.ndarray) -> None:
    """:func:`rotation_into` for ``quats`` ``(N, 4)`` into ``out`` ``(N, 3, 3)``."""
    for n in range(quats.shape[0]):
        rotation_into(quats[n], wxyz, out[n])


@dataclass(frozen=True, eq=False, init=False)  # its own __init__: the generated one costs a microsecond more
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
        quat_order: ``"xyzw"`` or ``"wxyz"``, required: no order is assumed, since reading MuJoCo's
            ``wxyz`` as ``xyzw`` gives a plausible but wrong pose without any error.
        gripper_width_m: finger opening in metres (scalar or ``(F,)``), needed by the grasp-sense style.
        rotation: ``(3, 3)`` or ``(F, 3, 3)`` rotation of ``world_from_ee`` (derived on first access).
        num_frames: ``F`` for a batch, ``None`` for a single pose (derived).
    """

    position: FloatArray
    quat: FloatArray
    is_open: bool | np.ndarray
    quat_order: str
    gripper_width_m: float | np.ndarray | None = None
    num_frames: int | None = field(init=False, repr=False)

    def __init__(
        self,
        position: ArrayLike,
        quat: ArrayLike,
        is_open: bool | ArrayLike,
        quat_order: str,
        gripper_width_m: float | ArrayLike | None = None,
    ) -> None:
        # Runs once per frame in a robot loop or a dataset job: the checks are one compiled call
        # instead of some twenty small NumPy operations.
        position = owned_float_array(position, "position")
        shape = position.shape
        if shape != (3,) and (len(shape) != 2 or shape[1] != 3):
            raise fail("position", f"has shape {position.shape}", "pass an array of shape (3,) or (F, 3)")
        check_choice(quat_order, QUAT_ORDERS, "quat_order", 'use "xyzw" (robosuite, SciPy) or "wxyz" (MuJoCo)')
        quat = owned_float_array(quat, "quat")
        batch = shape[:-1]
        if quat.shape != batch + (4,):
            raise fail(
                "quat",
                f"has shape {quat.shape} for position {position.shape}",
                "pass (3,) and (4,) for one frame, or (F, 3) and (F, 4) for F frames",
            )
        problem = _unit_quat(position, quat) if not batch else _unit_quats(position, quat)
        if problem:
            raise (
                fail("position", "contains NaN or infinity", "pass finite values")
                if problem == 1
                else fail("quat", "contains NaN or infinity", "pass finite values")
                if problem == 2
                else fail("quat", "has zero norm", "pass a valid rotation quaternion")
            )
        if not (type(is_open) is bool and not batch):
            is_open = _gripper_states(is_open, batch)
        width = gripper_width_m
        if width is not None:
            width_array = as_float_array(width, "gripper_width_m", ())
            if width_array.shape != batch or np.any(width_array < 0):
                raise fail("gripper_width_m", f"is {width!r}", f"pass metres >= 0, shape {batch or 'scalar'}")
            width = float(width_array) if not batch else width_array
        position.setflags(write=False)
        quat.setflags(write=False)
        # Straight into the instance dict, as Camera does (this runs per frame).
        attributes = self.__dict__
        attributes["position"] = position
        attributes["quat"] = quat
        attributes["is_open"] = is_open
        attributes["quat_order"] = quat_order
        attributes["gripper_width_m"] = width
        attributes["num_frames"] = batch[0] if batch else None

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
        return cls(np.asarray(position), matrix_to_quat(r), is_open, "xyzw", gripper_width_m)

    @classmethod
    def from_matrix(
        cls,
        world_from_ee: ArrayLike,
        is_open: bool | ArrayLike,
        gripper_width_m: float | ArrayLike | None = None,
    ) -> EndEffector:
        """Build from a rigid ``(*, 4, 4)`` ``world_from_ee`` transform (metres)."""
        t = check_rigid(world_from_ee, "world_from_ee")
        return cls(t[..., :3, 3], matrix_to_quat(t[..., :3, :3]), is_open, "xyzw", gripper_width_m)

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

    @cached_property  # derived on first access, not per construction: the cue kernels take the quaternion
    def rotation(self) -> FloatArray:
        """``(3, 3)`` or ``(F, 3, 3)`` rotation of ``world_from_ee``, read-only."""
        return per_item(_rotations, self.quat, 1, (3, 3), self.quat_order == "wxyz")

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
