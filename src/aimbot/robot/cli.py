"""``aimbot check-calibration``: draw the end-effector and a table grid onto a frame to check a calibration.

Imports only the standard library at import time; the handler imports the rest.
"""

from __future__ import annotations

import argparse
import sys
from typing import Any

HANDS = ("robosuite", "franka", "flange")


def add_commands(subparsers: argparse._SubParsersAction) -> None:
    """Register the robot commands (``check-calibration``) on the ``aimbot`` CLI."""
    parser = subparsers.add_parser(
        "check-calibration",
        help="overlay the projected end-effector axes and a table grid on a camera frame",
        description=(
            "Draw the end-effector (x/y/z axes in red/green/blue, pointing ray in yellow down to the table) "
            "and a world-frame grid on the table plane onto IMAGE, seen through camera NAME of the "
            "calibration file. If the calibration is right the axes sit on the gripper and the grid lies "
            "flat on the table. The end-effector pose is given by --ee-pose (16 numbers: a row-major 4x4; "
            "7: x y z + quaternion in --quat-order; 6: x y z + Euler angles in --euler-axes) or by "
            "--joints (7 Franka Panda joint angles in radians). Write negative numbers in plain decimal "
            "notation (-0.00001, not -1e-05): argparse takes '-1e-05' for an option."
        ),
    )
    parser.add_argument("image", help="the camera frame (PNG/JPEG), at the calibrated resolution")
    parser.add_argument("--calibration", required=True, help="calibration file (.json or .yaml), see docs/robot.md")
    parser.add_argument("--camera", required=True, help="camera name in the calibration file")
    pose = parser.add_mutually_exclusive_group(required=True)
    pose.add_argument("--ee-pose", nargs="+", type=float, metavar="X", help="end-effector pose: 16, 7 or 6 numbers")
    pose.add_argument("--joints", nargs=7, type=float, metavar="Q", help="7 Panda joint angles (radians)")
    parser.add_argument(
        "--quat-order", choices=("xyzw", "wxyz"), default=None,
        help="order of the quaternion of a 7-number pose: xyzw (ROS, SciPy) or wxyz (MuJoCo) (default: none, "
        "required with a 7-number pose)",
    )  # fmt: skip
    parser.add_argument("--euler-axes", default="xyz", help="Euler axes of a 6-number pose (lower-case extrinsic)")
    parser.add_argument("--degrees", action="store_true", help="Euler angles of --ee-pose are in degrees")
    parser.add_argument(
        "--ee-frame", choices=("base", "world"), default="base",
        help="frame of the pose: the robot base (as robots log it; world_from_base applied) or the world",
    )  # fmt: skip
    parser.add_argument(
        "--hand", choices=HANDS, default="robosuite",
        help="end-effector frame for --joints: robosuite's grip site, Franka's default TCP, or the flange",
    )  # fmt: skip
    parser.add_argument("--table-z", type=float, default=0.0, help="table height in the world frame, metres")
    parser.add_argument("--grid-spacing", type=float, default=0.1, help="grid spacing, metres")
    parser.add_argument("--grid-extent", type=float, default=0.5, help="grid half extent, metres")
    parser.add_argument("--axis-length", type=float, default=0.1, help="length of the drawn EE axes, metres")
    parser.add_argument("--out", required=True, help="output PNG")
    parser.set_defaults(func=check_calibration_command)


def _pose_from_numbers(values: list[float], quat_order: str | None, axes: str, degrees: bool) -> Any:
    import numpy as np

    from aimbot.errors import fail
    from aimbot.geometry import check_rigid, euler_to_matrix, quat_to_matrix, rigid_transform

    numbers = np.asarray(values, dtype=np.float64)
    if numbers.size == 16:
        return check_rigid(numbers.reshape(4, 4), "--ee-pose")
    if numbers.size == 7:
        if quat_order is None:
            raise fail("--quat-order", "is missing for a 7-number --ee-pose (x y z + quaternion)",
                       "say --quat-order xyzw (ROS, SciPy, robosuite) or --quat-order wxyz (MuJoCo)")  # fmt: skip
        return rigid_transform(quat_to_matrix(numbers[3:], quat_order), numbers[:3])
    if numbers.size == 6:
        return rigid_transform(euler_to_matrix(numbers[3:], axes, degrees), numbers[:3])
    raise fail("--ee-pose", f"has {numbers.size} numbers",
               "give 16 (row-major 4x4), 7 (x y z + quaternion) or 6 (x y z + Euler angles)")  # fmt: skip


def check_calibration_command(args: argparse.Namespace) -> int:
    """Handler of ``aimbot check-calibration``; returns the exit code.

    Raises:
        InputError: a bad calibration file, camera name, pose, image or output path (``aimbot``'s main
        prints it and exits with 2; nothing is written). An end-effector outside the image is a warning.
    """
    import numpy as np

    from aimbot.io import load_rgb, output_file, save_png
    from aimbot.robot.calibration import load_calibration
    from aimbot.robot.kinematics import FLANGE, FRANKA_HAND_TCP, ROBOSUITE_GRIP_SITE, panda_forward_kinematics
    from aimbot.robot.overlay import OverlayConfig, calibration_overlay

    output_file(args.out)  # checked before any work; written only once the overlay is drawn
    rgb = load_rgb(args.image, "image")
    calibration = load_calibration(args.calibration)
    if args.joints is not None:
        hand = {"robosuite": ROBOSUITE_GRIP_SITE, "franka": FRANKA_HAND_TCP, "flange": FLANGE}[args.hand]
        frame_from_ee = panda_forward_kinematics(np.asarray(args.joints), hand=hand)
    else:
        frame_from_ee = _pose_from_numbers(args.ee_pose, args.quat_order, args.euler_axes, args.degrees)
    world_from_ee = calibration.world_from_base @ frame_from_ee if args.ee_frame == "base" else frame_from_ee
    camera = calibration.camera(args.camera, world_from_ee)
    config = OverlayConfig(
        table_z=args.table_z,
        grid_spacing_m=args.grid_spacing,
        grid_half_extent_m=args.grid_extent,
        axis_length_m=args.axis_length,
    )
    overlay = calibration_overlay(rgb, camera, world_from_ee, config)
    save_png(args.out, overlay)
    uv, z = camera.project(world_from_ee[None, :3, 3])
    seen = bool(np.all(np.isfinite(uv)))
    where = f"at pixel ({uv[0, 0]:.1f}, {uv[0, 1]:.1f})" if seen else "behind the camera"
    print(f"wrote {args.out}: end-effector {where}, {float(z[0]):.3f} m in front of camera {args.camera!r}")
    inside = seen and -0.5 <= uv[0, 0] <= camera.width - 0.5 and -0.5 <= uv[0, 1] <= camera.height - 0.5
    if not inside:
        print(f"aimbot check-calibration: warning: the end-effector is {where}, outside the {camera.width}x"
              f"{camera.height} image of {args.camera!r}, so the overlay cannot show it; check the pose "
              "(--ee-frame, units, quaternion order) or pick the camera that sees the gripper",
              file=sys.stderr)  # fmt: skip
    return 0
