"""A synthetic robot cell: a table plane z = 0, two shoulder cameras, a wrist camera, a Panda EE above it."""

from __future__ import annotations

import numpy as np
import pytest

from aimbot.camera import Camera
from aimbot.robot.kinematics import panda_forward_kinematics

WIDTH, HEIGHT = 160, 120  # small and non-square keeps the tests fast
K = np.array([[150.0, 0.0, 79.5], [0.0, 150.0, 59.5], [0.0, 0.0, 1.0]])
HOME_JOINTS = np.array([0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.785])


def look_at(eye: np.ndarray, target: np.ndarray) -> np.ndarray:
    """``world_from_cam`` (OpenCV axes) of a camera at ``eye`` looking at ``target``; image down is -z."""
    z = (target - eye) / np.linalg.norm(target - eye)
    x = np.cross([0.0, 0.0, -1.0], z)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    pose = np.eye(4)
    pose[:3, :3] = np.stack([x, y, z], axis=1)
    pose[:3, 3] = eye
    return pose


def plane_depth(camera: Camera, table_z: float = 0.0) -> np.ndarray:
    """Analytic z-depth image of the plane ``z = table_z`` (metres, NaN where the ray misses it)."""
    v, u = np.mgrid[0 : camera.height, 0 : camera.width].astype(np.float64)
    k = camera.K
    rays_cam = np.stack([(u - k[0, 2]) / k[0, 0], (v - k[1, 2]) / k[1, 1], np.ones_like(u)], axis=-1)
    world_from_cam = camera.world_from_cam
    rays_world = rays_cam @ world_from_cam[:3, :3].T
    eye = world_from_cam[:3, 3]
    with np.errstate(divide="ignore", invalid="ignore"):
        s = (table_z - eye[2]) / rays_world[..., 2]
    return np.where(s > 0, s, np.nan)  # rays have z = 1 in the camera frame: s is the z-depth


class Cell:
    """The cell's ground truth: EE pose, camera poses, calibration dict in several pose forms."""

    def __init__(self) -> None:
        self.joints = HOME_JOINTS
        self.world_from_ee = panda_forward_kinematics(HOME_JOINTS)
        ee = self.world_from_ee[:3, 3]
        target = np.array([ee[0], ee[1], 0.5 * ee[2]])
        self.world_from_left = look_at(ee + np.array([0.1, 0.7, 0.3]), target)
        self.world_from_right = look_at(ee + np.array([0.15, -0.7, 0.35]), target)
        # Wrist camera 4 cm off the EE origin (EE -y), 12 cm back, looking along the EE's +z (pointing) axis:
        # it sees the EE origin near the top of its image, as a hand-mounted camera sees the fingertips.
        self.ee_from_wrist = np.eye(4)
        self.ee_from_wrist[:3, 3] = [0.0, 0.04, -0.12]

    def calibration_dict(self) -> dict:
        from scipy.spatial.transform import Rotation

        left_quat = Rotation.from_matrix(self.world_from_left[:3, :3]).as_quat()  # xyzw
        right_euler = Rotation.from_matrix(self.world_from_right[:3, :3]).as_euler("xyz")
        intr = {"fx": K[0, 0], "fy": K[1, 1], "cx": K[0, 2], "cy": K[1, 2], "width": WIDTH, "height": HEIGHT}
        return {
            "cameras": {
                "left_shoulder": {
                    "intrinsics": intr,
                    "world_from_cam": {
                        "xyz": self.world_from_left[:3, 3].tolist(),
                        "quat": [left_quat[3], *left_quat[:3]],
                        "quat_order": "wxyz",
                    },
                },
                "right_shoulder": {
                    "intrinsics": {"K": K.tolist(), "width": WIDTH, "height": HEIGHT},
                    "base_from_cam": [*self.world_from_right[:3, 3].tolist(), *right_euler.tolist()],
                },
                "wrist": {
                    "intrinsics": {"fx": K[0, 0], "fy": K[1, 1], "ppx": K[0, 2], "ppy": K[1, 2],
                                   "width": WIDTH, "height": HEIGHT},
                    "ee_from_cam": self.ee_from_wrist.tolist(),
                },
            }
        }  # fmt: skip


@pytest.fixture
def cell() -> Cell:
    pytest.importorskip("scipy", reason="scipy (extra 'dev') writes the calibration poses independently")
    return Cell()
