"""AimBot on a real robot: sensor depth, calibration files, Franka kinematics and an openpi client wrapper.

Optional dependencies (imported only where used): ``msgpack``, ``websockets`` and ``pyyaml`` (extra
``robot``), ``pyrealsense2`` (extra ``realsense``), ``openpi-client`` (extra ``openpi``). See
``docs/robot.md``.
"""

from aimbot.robot.calibration import (
    Calibration,
    WristCamera,
    calibration_from_dict,
    load_calibration,
    pose_from_spec,
)
from aimbot.robot.depth_images import DepthImageConfig, add_depth_views, depth_to_gray
from aimbot.robot.kinematics import (
    FLANGE,
    FRANKA_HAND_TCP,
    PANDA_DH,
    PANDA_JOINT_LIMITS,
    ROBOSUITE_GRIP_SITE,
    HandOffset,
    panda_forward_kinematics,
)
from aimbot.robot.openpi import (
    DROID_SLOTS,
    AimbotPolicy,
    CartesianEE,
    ImageSlot,
    JointStateEE,
    resize_with_pad,
)
from aimbot.robot.overlay import OverlayConfig, calibration_overlay
from aimbot.robot.policy_client import WebsocketPolicyClient, connect_policy
from aimbot.robot.policy_server import FakePolicyServer, zero_actions
from aimbot.robot.realsense import RealSenseCapture, RealSenseConfig, RGBDFrame
from aimbot.robot.sensor import (
    REALSENSE_DEPTH_SCALE,
    Intrinsics,
    SensorDepthConfig,
    align_depth_to_color,
    fill_holes,
    resize_depth_nearest,
    sensor_depth,
)
from aimbot.robot.step import augment_robot_frame

__all__ = [
    "DROID_SLOTS",
    "FLANGE",
    "FRANKA_HAND_TCP",
    "PANDA_DH",
    "PANDA_JOINT_LIMITS",
    "REALSENSE_DEPTH_SCALE",
    "ROBOSUITE_GRIP_SITE",
    "AimbotPolicy",
    "Calibration",
    "CartesianEE",
    "DepthImageConfig",
    "FakePolicyServer",
    "HandOffset",
    "ImageSlot",
    "Intrinsics",
    "JointStateEE",
    "OverlayConfig",
    "RGBDFrame",
    "RealSenseCapture",
    "RealSenseConfig",
    "SensorDepthConfig",
    "WebsocketPolicyClient",
    "WristCamera",
    "add_depth_views",
    "align_depth_to_color",
    "augment_robot_frame",
    "calibration_from_dict",
    "calibration_overlay",
    "connect_policy",
    "depth_to_gray",
    "fill_holes",
    "load_calibration",
    "panda_forward_kinematics",
    "pose_from_spec",
    "resize_depth_nearest",
    "resize_with_pad",
    "sensor_depth",
    "zero_actions",
]
