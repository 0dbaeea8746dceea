"""A drop-in AimBot wrapper for openpi policies (pi0, pi0-FAST, ...) served over a websocket.

``AimbotPolicy(policy, calibration)`` has the same ``infer(obs) -> dict`` as the policy it wraps
(``openpi_client.websocket_client_policy.WebsocketClientPolicy`` or :class:`WebsocketPolicyClient`).
Before each ``infer`` it draws the cues on the configured image keys of the observation at their full
sensor resolution, then resizes them with padding to the policy's input size (224 x 224, as openpi's
examples do with ``openpi_client.image_tools.resize_with_pad``), and strips the depth images it used.

With a cue stack (``style="default+trajectory"``) the trajectory runs through the end-effector positions of
the previous ``infer`` calls of the episode (``reset`` starts a new one). A chunk cue draws what
:meth:`AimbotPolicy.set_chunk` was given: the returned ``actions`` are not previewed automatically, because
only the robot loop knows how many of them it executed before the next observation, and the action space
of openpi's DROID models is joint velocities, which a chunk cue (end-effector positions) cannot integrate.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from aimbot.cues import EPISODE_HISTORY_LENGTH, CueInputs, CueStack, PoseHistory
from aimbot.end_effector import EndEffector
from aimbot.errors import fail
from aimbot.geometry import euler_to_matrix, matrix_to_quat, rigid_transform
from aimbot.render import Augmented
from aimbot.robot.calibration import Calibration
from aimbot.robot.depth_images import DepthImageConfig, add_depth_views
from aimbot.robot.kinematics import ROBOSUITE_GRIP_SITE, HandOffset, panda_forward_kinematics
from aimbot.robot.step import DepthScales, augment_robot_frame, camera_depth_scale
from aimbot.style import DEFAULT_STYLE, Style

FRANKA_MAX_GRIPPER_WIDTH_M = 0.08


def resize_with_pad(images: ArrayLike, height: int, width: int) -> NDArray[np.uint8]:
    """Resize images to ``height x width`` keeping the aspect ratio, padding with black (zeros).

    The same result as ``openpi_client.image_tools.resize_with_pad`` (itself replicating
    ``tf.image.resize_with_pad``): scale by ``1 / max(W / width, H / height)``, sizes truncated to int,
    PIL bilinear resampling, the image pasted at ``(int((width - w) / 2), int((height - h) / 2))``.

    Args:
        images: ``(..., H, W, C)`` uint8 images (any leading batch axes).
        height, width: output size in pixels.

    Returns:
        ``(..., height, width, C)`` uint8 (the input itself when the size already matches).
    """
    from PIL import Image

    array = np.asarray(images)
    if array.ndim < 3:
        raise fail("images", f"has shape {array.shape}", "pass (..., H, W, C) images")
    if array.shape[-3:-1] == (height, width):
        return array
    cur_h, cur_w = array.shape[-3:-1]
    ratio = max(cur_w / width, cur_h / height)
    new_h, new_w = int(cur_h / ratio), int(cur_w / ratio)
    top, left = max(0, int((height - new_h) / 2)), max(0, int((width - new_w) / 2))
    flat = array.reshape(-1, *array.shape[-3:])
    out = np.zeros((flat.shape[0], height, width, flat.shape[-1]), dtype=array.dtype)
    for i, image in enumerate(flat):
        pil = Image.fromarray(image[..., 0] if image.shape[-1] == 1 else image)
        resized = np.asarray(pil.resize((new_w, new_h), resample=Image.Resampling.BILINEAR))
        out[i, top : top + new_h, left : left + new_w] = resized.reshape(new_h, new_w, -1)
    return out.reshape(*array.shape[:-3], height, width, array.shape[-1])


@dataclass(frozen=True)
class ImageSlot:
    """One camera image of the observation dict and where its depth and calibration are.

    Attributes:
        key: observation key of the RGB image, ``(H, W, 3)`` uint8 at sensor resolution.
        camera: the camera's name in the :class:`~aimbot.robot.Calibration`.
        depth_key: observation key of its depth image, aligned to the RGB image (uint16 counts or float
            metres); removed from the observation before ``infer``. Default: ``key + "_depth"``.
    """

    key: str
    camera: str
    depth_key: str = ""

    def __post_init__(self) -> None:
        if not self.depth_key:
            object.__setattr__(self, "depth_key", self.key + "_depth")


# openpi's DROID example keys (examples/droid/main.py, openpi.policies.droid_policy) for the paper's
# cell: left and right shoulder cameras and the wrist camera.
DROID_SLOTS: tuple[ImageSlot, ...] = (
    ImageSlot("observation/exterior_image_1_left", "left_shoulder"),
    ImageSlot("observation/exterior_image_2_left", "right_shoulder"),
    ImageSlot("observation/wrist_image_left", "wrist"),
)


def _end_effector(world_from_ee: np.ndarray, gripper: Any, closed_above: float, max_width_m: float) -> EndEffector:
    """An :class:`aimbot.EndEffector` from a rigid pose (built here, so not re-validated) and a DROID
    gripper reading ``g`` in ``[0, 1]`` (1 = closed): open below ``closed_above``, width
    ``(1 - g) * max_width_m``."""
    grip = float(np.asarray(gripper, dtype=np.float64).reshape(-1)[0])
    width = float(np.clip(1.0 - grip, 0.0, 1.0) * max_width_m)
    quat = matrix_to_quat(world_from_ee[:3, :3])
    return EndEffector(world_from_ee[:3, 3], quat, grip < closed_above, "xyzw", gripper_width_m=width)


@dataclass(frozen=True)
class JointStateEE:
    """End-effector from the observation's joint angles (Franka Panda forward kinematics).

    The pose is ``calibration.world_from_base @ base_from_ee``. The gripper is open when the gripper
    reading is below ``closed_above``; its width is ``(1 - reading) * max_width_m``.

    Convention:
        DROID's keys and units: ``observation/joint_position`` 7 radians, ``observation/gripper_position``
        in ``[0, 1]`` with 1 fully closed. The EE frame is ``hand`` relative to the flange (it must be
        the frame the wrist camera's ``ee_from_cam`` was calibrated against).
    """

    joint_key: str = "observation/joint_position"
    gripper_key: str = "observation/gripper_position"
    hand: HandOffset = ROBOSUITE_GRIP_SITE
    closed_above: float = 0.5
    max_width_m: float = FRANKA_MAX_GRIPPER_WIDTH_M

    def __call__(self, obs: Mapping[str, Any], calibration: Calibration) -> EndEffector:
        """The :class:`aimbot.EndEffector` of this observation, in the calibration's world frame."""
        for key in (self.joint_key, self.gripper_key):
            if key not in obs:
                raise fail("obs", f"has no {key!r}", "add it, or pass another ee_source to AimbotPolicy")
        world_from_ee = panda_forward_kinematics(
            obs[self.joint_key], hand=self.hand, world_from_base=calibration.world_from_base
        )
        return _end_effector(world_from_ee, obs[self.gripper_key], self.closed_above, self.max_width_m)


@dataclass(frozen=True)
class CartesianEE:
    """End-effector from a logged 6-vector pose ``[x, y, z, a, b, c]`` in the robot base frame.

    Convention:
        DROID's ``observation/cartesian_position``: metres and extrinsic ``"xyz"`` Euler angles in
        radians of ``base_from_ee``; the world pose is ``calibration.world_from_base @ base_from_ee``.
        Gripper as :class:`JointStateEE`.
    """

    pose_key: str = "observation/cartesian_position"
    gripper_key: str = "observation/gripper_position"
    axes: str = "xyz"
    closed_above: float = 0.5
    max_width_m: float = FRANKA_MAX_GRIPPER_WIDTH_M

    def __call__(self, obs: Mapping[str, Any], calibration: Calibration) -> EndEffector:
        """The :class:`aimbot.EndEffector` of this observation, in the calibration's world frame."""
        for key in (self.pose_key, self.gripper_key):
            if key not in obs:
                raise fail("obs", f"has no {key!r}", "add it, or pass another ee_source to AimbotPolicy")
        pose = np.asarray(obs[self.pose_key], dtype=np.float64).reshape(-1)
        if pose.shape != (6,):
            raise fail(self.pose_key, f"has {pose.size} values", "pass [x, y, z, a, b, c] (metres, radians)")
        base_from_ee = rigid_transform(euler_to_matrix(pose[3:], self.axes), pose[:3])
        world_from_ee = calibration.world_from_base @ base_from_ee
        return _end_effector(world_from_ee, obs[self.gripper_key], self.closed_above, self.max_width_m)


EESource = Callable[[Mapping[str, Any], Calibration], EndEffector]


@dataclass
class AimbotPolicy:
    """Wrap any policy with ``infer(obs) -> dict`` so that it sees AimBot-augmented images.

    Per ``infer(obs)``: the end-effector pose comes from ``ee_source(obs, calibration)``; each slot's
    image is augmented (shooting line on fixed cameras, reticle on wrist cameras) at full resolution
    using the slot's depth; optionally the depth-images baseline views are added; every slot image (and
    depth view) is resized with padding to ``resize_to``; the depth keys are removed; the result goes to
    ``policy.infer``. Other keys pass through untouched. The input ``obs`` is never modified.

    Attributes:
        policy: the wrapped policy (e.g. ``openpi_client``'s ``WebsocketClientPolicy``).
        calibration: the cell's cameras.
        slots: which observation images to augment (default: openpi's DROID keys, left/right shoulder
            and wrist).
        ee_source: end-effector from the observation (default: Panda joint angles, :class:`JointStateEE`).
        style: the cue style, or a cue stack or its name (``"default+trajectory+chunk"``, :mod:`aimbot.cues`).
        depth_scale: metres per count of integer depth, one for every camera or per calibration camera
            name (a number, or the camera's started :class:`~aimbot.robot.RealSenseCapture`, which reports
            its own); required for integer depth (a D435 counts 0.001 m, a D405 0.0001 m), unused for
            float metres (:func:`aimbot.robot.step.camera_depth_scale`).
        resize_to: ``(height, width)`` of the images sent, ``None`` to send them at sensor resolution.
        cues: draw the AimBot cues (False: only the depth-images baseline, if configured).
        depth_images: when set, add each slot's depth as a grayscale view ``key + suffix`` (the paper's
            depth-images baseline).
        strict: raise on a bad view; when False the view is sent unaugmented and the reason is kept in
            :attr:`last.errors`.
        history_length: how many past ``infer`` end-effector positions a trajectory cue can draw.
        world_from_base: ``(4, 4)`` robot base pose in the calibration's world (frame of a chunk's actions
            and of the axes cue); None: the identity.
        last: the :class:`aimbot.Augmented` of the latest call (full resolution), for logging.
    """

    policy: Any
    calibration: Calibration
    slots: Sequence[ImageSlot] = DROID_SLOTS
    ee_source: EESource = field(default_factory=JointStateEE)
    style: Style | CueStack | str = DEFAULT_STYLE
    depth_scale: DepthScales = None
    resize_to: tuple[int, int] | None = (224, 224)
    cues: bool = True
    depth_images: DepthImageConfig | None = None
    strict: bool = True
    history_length: int = EPISODE_HISTORY_LENGTH
    world_from_base: Any = None
    last: Augmented | None = field(default=None, init=False)

    def __post_init__(self) -> None:
        for slot in self.slots:
            self.calibration.kind(slot.camera)  # raises naming the camera when it is not calibrated
        self._stack = CueStack.resolve(self.style)
        self._history = PoseHistory(self.history_length)
        self.set_chunk(None)

    def set_chunk(self, chunk: ArrayLike | None) -> None:
        """Preview ``chunk`` (actions ``(T, D)``, :class:`aimbot.ChunkCue`) on the following observations, until
        the next ``set_chunk`` or ``reset``; None stops it. Pass the actions not yet executed, e.g.
        ``result["actions"][executed:]``, when they are end-effector positions (delta or absolute)."""
        self._inputs = CueInputs(
            chunk=np.zeros((0, 3)) if chunk is None else chunk, world_from_base=self.world_from_base
        )

    def transform(self, obs: Mapping[str, Any]) -> dict[str, Any]:
        """The observation as it is sent to the policy (see the class docstring)."""
        for slot in self.slots:
            for key in (slot.key, slot.depth_key):
                if key not in obs:
                    raise fail("obs", f"has no {key!r} (camera {slot.camera!r})",
                               "add the image and its aligned depth, or change slots")  # fmt: skip
        out = dict(obs)
        if self.cues:
            ee = self.ee_source(obs, self.calibration)
            extras = bool(self._stack.extras)
            inputs = (
                CueInputs(self._history.positions(), self._inputs.chunk, self._inputs.world_from_base)
                if extras
                else None
            )
            augmented = augment_robot_frame(
                self.calibration,
                {slot.camera: obs[slot.key] for slot in self.slots},
                {slot.camera: obs[slot.depth_key] for slot in self.slots},
                ee,
                style=self._stack if extras else self._stack.style or DEFAULT_STYLE,
                depth_scale=self.depth_scale,
                strict=self.strict,
                inputs=inputs,
            )
            if extras:
                self._history.push(ee)  # drawn first, pushed after: the trajectory holds past calls only
            self.last = augmented
            for slot in self.slots:
                out[slot.key] = augmented.images[slot.camera]
        image_keys = [slot.key for slot in self.slots]
        if self.depth_images is not None:
            for slot in self.slots:
                scale = camera_depth_scale(self.depth_scale, slot.camera, np.asarray(obs[slot.depth_key]))
                config = self.depth_images if scale is None else replace(self.depth_images, depth_scale=scale)
                out = add_depth_views(out, {slot.key: slot.depth_key}, config)
                image_keys.append(slot.key + config.suffix)
        for slot in self.slots:
            out.pop(slot.depth_key, None)
        if self.resize_to is not None:
            height, width = self.resize_to
            for key in image_keys:
                out[key] = resize_with_pad(out[key], height, width)
        return out

    def infer(self, obs: dict) -> dict:
        """Augment ``obs`` and return ``policy.infer`` of it."""
        return self.policy.infer(self.transform(obs))

    def reset(self) -> None:
        """A new episode: forget the trajectory and the chunk, and reset the wrapped policy (when it has ``reset``)."""
        self._history.clear()
        self.set_chunk(None)
        reset = getattr(self.policy, "reset", None)
        if reset is not None:
            reset()

    def get_server_metadata(self) -> dict:
        """The wrapped client's server metadata (``{}`` when it has none)."""
        getter = getattr(self.policy, "get_server_metadata", None)
        return getter() if getter is not None else {}
