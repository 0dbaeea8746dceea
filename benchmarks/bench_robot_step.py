"""Per-observation cost of AimBot in a live robot loop, on one CPU core.

The step, as ``AimbotPolicy`` runs it before each ``infer``: the end-effector pose from 7 Panda joint
angles, the wrist camera placed from it, and cues drawn on two shoulder views (shooting lines) and one
wrist view (reticle) at 640x480 with RealSense uint16 depth (read with depth_scale where the ray is
checked, no full-image conversion). Printed beside the 66.7 ms period of a 15 Hz loop (the paper's
rate) and the paper's < 1 ms target, with the parts measured side by side in the same run: the image
copies alone, a full-image uint16 -> metres conversion (what a caller converting up front would add),
and the openpi resize-with-pad to 224 that follows the step anyway.

Run: ``python benchmarks/bench_robot_step.py [--repeats 300]``. On a shared machine the median moves
with the load of other processes; the minimum is the cost of the code itself.
"""

from __future__ import annotations

import argparse
import os
import time

os.environ.setdefault("NUMBA_NUM_THREADS", "1")

import numpy as np  # noqa: E402

from aimbot import EndEffector, metric_depth  # noqa: E402
from aimbot.robot import (  # noqa: E402
    JointStateEE,
    calibration_from_dict,
    panda_forward_kinematics,
    resize_with_pad,
)
from aimbot.robot.step import augment_robot_frame  # noqa: E402

WIDTH, HEIGHT = 640, 480
K = [[615.0, 0.0, 319.5], [0.0, 615.0, 239.5], [0.0, 0.0, 1.0]]
JOINTS = np.array([0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.785])
BUDGET_MS = 1000.0 / 15
TARGET_MS = 1.0


def _look_at(eye: np.ndarray, target: np.ndarray) -> list:
    """world_from_cam (OpenCV axes) of a camera at eye looking at target, image-down = world -z."""
    z = (target - eye) / np.linalg.norm(target - eye)
    x = np.cross([0.0, 0.0, -1.0], z)
    x /= np.linalg.norm(x)
    pose = np.eye(4)
    pose[:3, :3] = np.stack([x, np.cross(z, x), z], axis=1)
    pose[:3, 3] = eye
    return pose.tolist()


def _plane_depth_u16(camera) -> np.ndarray:
    """RealSense-style uint16 millimetre depth of the table plane z = 0 (0 = no reading)."""
    v, u = np.mgrid[0:HEIGHT, 0:WIDTH].astype(np.float64)
    k = camera.K
    rays = np.stack([(u - k[0, 2]) / k[0, 0], (v - k[1, 2]) / k[1, 1], np.ones_like(u)], axis=-1)
    rays_world = rays @ camera.world_from_cam[:3, :3].T
    with np.errstate(divide="ignore", invalid="ignore"):
        s = -camera.world_from_cam[2, 3] / rays_world[..., 2]
    return np.where((s > 0) & (s < 10), np.round(s * 1000), 0).astype(np.uint16)


def _timed(fn, repeats: int) -> np.ndarray:
    fn()  # warm-up (numba compilation, caches)
    times = np.empty(repeats)
    for i in range(repeats):
        start = time.perf_counter()
        fn()
        times[i] = time.perf_counter() - start
    return times * 1000.0


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=300)
    args = parser.parse_args()
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})

    ee_pose = panda_forward_kinematics(JOINTS)
    ee_xyz = ee_pose[:3, 3]
    target = np.array([ee_xyz[0], ee_xyz[1], 0.5 * ee_xyz[2]])
    wrist_offset = np.eye(4)
    wrist_offset[:3, 3] = [0.0, 0.04, -0.12]
    intrinsics = {"K": K, "width": WIDTH, "height": HEIGHT}
    left = _look_at(ee_xyz + [0.1, 0.7, 0.3], target)
    right = _look_at(ee_xyz + [0.15, -0.7, 0.35], target)
    cameras = {
        "left_shoulder": {"intrinsics": intrinsics, "world_from_cam": left},
        "right_shoulder": {"intrinsics": intrinsics, "world_from_cam": right},
        "wrist": {"intrinsics": intrinsics, "ee_from_cam": wrist_offset.tolist()},
    }
    calibration = calibration_from_dict({"cameras": cameras})
    names = calibration.names
    rng = np.random.default_rng(0)
    rgb = {name: rng.integers(0, 256, (HEIGHT, WIDTH, 3), dtype=np.uint8) for name in names}
    depth = {name: _plane_depth_u16(calibration.camera(name, ee_pose)) for name in names}
    obs = {"observation/joint_position": JOINTS, "observation/gripper_position": np.array([0.2])}
    ee_source = JointStateEE()

    def step() -> None:
        ee = ee_source(obs, calibration)
        augment_robot_frame(calibration, rgb, depth, ee, depth_scale=0.001)

    def step_given_ee() -> None:
        augment_robot_frame(calibration, rgb, depth, fixed_ee, depth_scale=0.001)

    fixed_ee = EndEffector.from_matrix(ee_pose, True)
    check = augment_robot_frame(calibration, rgb, depth, fixed_ee, depth_scale=0.001)
    drawn = {name: int((check.images[name] != rgb[name]).any(axis=-1).sum()) for name in names}
    assert all(count > 0 for count in drawn.values()), f"a cue is missing: {drawn}"

    repeats = args.repeats
    rows = [
        ("whole step: Panda FK + 2 shooting lines + 1 reticle", _timed(step, repeats)),
        ("  cues only (EE pose given)", _timed(step_given_ee, repeats)),
        ("  of which: copying the 3 RGB images", _timed(lambda: [rgb[n].copy() for n in names], repeats)),
        ("  of which: Panda FK + EndEffector", _timed(lambda: ee_source(obs, calibration), repeats)),
        ("not in the step: uint16 -> metres, 3 full images",
         _timed(lambda: [metric_depth(depth[n], depth_scale=0.001) for n in names], repeats)),
        ("after the step: resize_with_pad to 224, 3 images",
         _timed(lambda: [resize_with_pad(rgb[n], 224, 224) for n in names], repeats)),
    ]  # fmt: skip
    print(f"AimBot robot step, {WIDTH}x{HEIGHT}, 3 views, 1 core, {args.repeats} repeats (ms)")
    print(f"{'':52s} {'min':>8s} {'median':>8s} {'p90':>8s}")
    for label, times in rows:
        print(f"{label:52s} {times.min():8.3f} {np.median(times):8.3f} {np.percentile(times, 90):8.3f}")
    whole = float(np.median(rows[0][1]))
    share = 100 * whole / BUDGET_MS
    verdict = "met" if whole < TARGET_MS else "NOT met"
    print(f"15 Hz loop budget {BUDGET_MS:.1f} ms: the step (median) uses {whole:.3f} ms = {share:.2f}% of it")
    print(f"paper target < {TARGET_MS:.0f} ms: {verdict} ({whole / TARGET_MS:.2f}x the target)")


if __name__ == "__main__":
    main()
