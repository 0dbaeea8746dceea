"""Camera extrinsics: injecting a known error, measuring one, and correcting one from the robot's own body.

A fixed camera's ``cam_from_world`` from a hand-eye calibration is off by millimetres to centimetres and a
degree or so, and drifts when the camera is bumped. The robot is in view in most frames and its surface
is known from kinematics (link meshes at the joint angles), so the depth image itself says where the
camera is: :func:`refine_extrinsics` aligns the robot's surface points with the depth image's point cloud
(trimmed point-to-plane ICP) and returns the corrected camera.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from aimbot.camera import Camera
from aimbot.depth import metric_depth
from aimbot.depth_free import pixel_rays
from aimbot.errors import check_instance, check_integer, check_real, fail
from aimbot.geometry import FloatArray, as_float_array, axis_angle_to_matrix, rigid_transform


def extrinsic_error(translation_m: ArrayLike, rotation_rad: ArrayLike) -> FloatArray:
    """A camera-frame pose error ``D`` ``(4, 4)``: a miscalibrated camera has ``D @ cam_from_world``.

    Convention:
        ``translation_m`` ``(3,)`` metres and ``rotation_rad`` ``(3,)`` axis-angle (radians), both in the
        camera's own frame (OpenCV axes): the rotation turns the camera about its optical centre, so a
        1 degree error moves the image content by about ``fx * pi / 180`` pixels.
    """
    rotation = axis_angle_to_matrix(as_float_array(rotation_rad, "rotation_rad", (3,)))
    return rigid_transform(rotation, as_float_array(translation_m, "translation_m", (3,)))


def random_extrinsic_error(translation_m: float, rotation_deg: float, rng: np.random.Generator) -> FloatArray:
    """:func:`extrinsic_error` of exactly ``translation_m`` metres and ``rotation_deg`` degrees in uniformly
    random directions (translation direction and rotation axis drawn independently from ``rng``)."""
    directions = rng.normal(size=(2, 3))
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    return extrinsic_error(translation_m * directions[0], np.deg2rad(rotation_deg) * directions[1])


def miscalibrated(camera: Camera, error: ArrayLike) -> Camera:
    """``camera`` with pose ``error @ cam_from_world`` (``error`` ``(4, 4)`` from :func:`extrinsic_error`)."""
    check_instance(camera, Camera, "camera", "an aimbot.Camera")
    return Camera(camera.K, np.asarray(error, dtype=np.float64) @ camera.cam_from_world, camera.width, camera.height)


def extrinsic_difference(camera: Camera, reference: Camera) -> tuple[float, float]:
    """How far ``camera``'s pose is from ``reference``'s: ``(centre distance in metres, rotation in degrees)``.

    Convention:
        Single-pose cameras; the rotation is the angle of ``R_camera R_reference^T``.
    """
    for name, value in (("camera", camera), ("reference", reference)):
        check_instance(value, Camera, name, "an aimbot.Camera")
        if value.num_frames is not None:
            raise fail(name, f"has {value.num_frames} poses", "pass single-pose cameras")
    distance = float(np.linalg.norm(camera.world_from_cam[:3, 3] - reference.world_from_cam[:3, 3]))
    relative = camera.cam_from_world[:3, :3] @ reference.cam_from_world[:3, :3].T
    angle = np.degrees(np.arccos(np.clip((np.trace(relative) - 1.0) / 2.0, -1.0, 1.0)))
    return distance, float(angle)


@dataclass(frozen=True, eq=False)
class ExtrinsicRefinement:
    """Result of :func:`refine_extrinsics`.

    Attributes:
        camera: the corrected camera (``correction @ cam_from_world`` of the camera given).
        correction: ``(4, 4)`` camera-frame correction ``D``, metres.
        rms_m: root-mean-square point-to-plane residual of the inlier pairs at the end, metres.
        inliers: number of robot points matched at the end (all frames together).
        iterations: ICP iterations run.
    """

    camera: Camera
    correction: FloatArray
    rms_m: float
    inliers: int
    iterations: int


def _depth_cloud(depth: np.ndarray, rays: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Camera-frame points ``(M, 3)`` of the valid pixels of ``depth`` and unit normals ``(M, 3)`` from
    the image's neighbours (central differences; pixels without four valid neighbours are dropped)."""
    points = depth[..., None].astype(np.float64) * rays
    du = points[1:-1, 2:] - points[1:-1, :-2]
    dv = points[2:, 1:-1] - points[:-2, 1:-1]
    normals = np.cross(du, dv)
    length = np.linalg.norm(normals, axis=-1)
    centre = points[1:-1, 1:-1]
    valid = np.isfinite(length) & (length > 0) & np.isfinite(centre).all(axis=-1)
    return centre[valid], normals[valid] / length[valid][:, None]


def _nearest(queries: FloatArray, points: FloatArray, chunk: int = 2048) -> tuple[np.ndarray, FloatArray]:
    """Index into ``points`` ``(M, 3)`` of each query's ``(N, 3)`` nearest point and the distances (brute
    force in chunks: the clouds here hold thousands of points, and this keeps the core free of SciPy).
    The search runs in float32 about the cloud's centre (a few metres across at most, so the rounding is
    micrometres); the distances returned are float64."""
    centre = points.mean(axis=0)
    cloud = (points - centre).astype(np.float32)
    squared = np.einsum("ij,ij->i", cloud, cloud)
    index = np.empty(len(queries), dtype=np.int64)
    for start in range(0, len(queries), chunk):
        q = (queries[start : start + chunk] - centre).astype(np.float32)
        index[start : start + chunk] = np.argmin(squared[None, :] - 2.0 * (q @ cloud.T), axis=1)
    return index, np.linalg.norm(points[index] - queries, axis=1)


def refine_extrinsics(
    camera: Camera,
    depths: Sequence[ArrayLike] | np.ndarray,
    body_points_world: Sequence[ArrayLike],
    *,
    depth_scale: float | None = None,
    search_margin_m: float = 0.1,
    start_gate_m: float = 0.08,
    end_gate_m: float = 0.01,
    keep_fraction: float = 0.8,
    max_iterations: int = 40,
    max_cloud_points: int = 4000,
    seed: int = 0,
) -> ExtrinsicRefinement:
    """Correct a fixed camera's extrinsics by aligning the robot's known surface with its depth images.

    Per frame, the robot's surface points (from kinematics: link meshes posed by the joint angles) are
    matched to the depth image's back-projected point cloud; a rigid camera-frame correction ``D`` is
    solved by trimmed point-to-plane ICP over all frames at once. Points the camera cannot see (the far
    side of a link: more than the gate behind the observed surface at their pixel) are left out at each
    iteration, pairs farther apart than a gate (shrinking from ``start_gate_m`` to ``end_gate_m``) or
    beyond the best ``keep_fraction`` are dropped, so the table, held objects and hidden points do not
    pull. Several frames with the arm in different places make the problem well posed: one frame of a
    small gripper cannot tell a rotation of the camera from a translation.

    Convention:
        ``camera`` is the single-pose camera to correct (OpenCV axes, metres); the corrected camera is
        ``D @ cam_from_world``. Depth is metric z-depth ``(H, W)`` per frame as :func:`aimbot.metric_depth`
        reads it (``depth_scale`` metres per unit for integer depth; holes ignored). Body points are world
        coordinates (metres) of the same frames, ``(N_f, 3)`` each: points on the surface that the depth
        sensor sees (visual meshes, not collision proxies).

    Args:
        camera: the camera with its current (erroneous) pose.
        depths: ``F`` depth images, ``(F, H, W)`` or a sequence of ``(H, W)``.
        body_points_world: ``F`` arrays of surface points, one per frame.
        search_margin_m: how far (metres) around the robot, as the current pose places it, depth points are
            considered; at least the expected error at the robot's distance.
        start_gate_m, end_gate_m: pair-distance gate (metres) at the first and the last iterations.
        keep_fraction: fraction of the gated pairs kept, the closest (trimmed ICP).
        max_iterations: upper bound on ICP iterations (it stops once the update is below 1e-5 m / rad).
        max_cloud_points: depth points kept per frame (a seeded random subset), bounding the cost.
        seed: seed of that subset.

    Returns:
        An :class:`ExtrinsicRefinement` with the corrected camera.

    Raises:
        InputError: shapes disagree, or fewer than 30 robot points match the depth.
    """
    check_instance(camera, Camera, "camera", "an aimbot.Camera")
    if camera.num_frames is not None:
        raise fail("camera", f"has {camera.num_frames} poses", "pass a fixed camera (one pose)")
    images = [metric_depth(d, depth_scale=depth_scale) for d in depths]
    if len(images) != len(body_points_world) or not images:
        raise fail(
            "body_points_world",
            f"holds {len(body_points_world)} frames for {len(images)} depth images",
            "pass one array of surface points per depth image",
        )
    margin = check_real(search_margin_m, "search_margin_m", "pass metres > 0", minimum=0, above=True)
    start_gate = check_real(start_gate_m, "start_gate_m", "pass metres > 0", minimum=0, above=True)
    end_gate = check_real(end_gate_m, "end_gate_m", "pass metres in (0, start_gate_m]", minimum=0, above=True)
    keep = check_real(keep_fraction, "keep_fraction", "pass a fraction in (0, 1]", minimum=0, above=True)
    if keep > 1 or end_gate > start_gate:
        raise fail("keep_fraction / end_gate_m", f"are {keep}, {end_gate}", "keep <= 1 and end_gate <= start_gate")
    iterations = check_integer(max_iterations, "max_iterations", "pass a count >= 1", minimum=1)
    rng = np.random.default_rng(seed)
    rays = pixel_rays(camera)
    frames = []
    for f, (depth, points) in enumerate(zip(images, body_points_world, strict=True)):
        if depth.shape != camera.shape:
            raise fail(f"depths[{f}]", f"has shape {depth.shape}", f"pass {camera.shape} (H, W) images")
        body = as_float_array(points, f"body_points_world[{f}]", (3,)).reshape(-1, 3)
        cloud, normals = _depth_cloud(depth, rays)
        # Depth points near the robot as the current pose places it (box dilated by the margin).
        body_cam = body @ camera.cam_from_world[:3, :3].T + camera.cam_from_world[:3, 3]
        lo, hi = body_cam.min(axis=0) - margin, body_cam.max(axis=0) + margin
        near = np.all((cloud >= lo) & (cloud <= hi), axis=1)
        cloud, normals = cloud[near], normals[near]
        if len(cloud) > max_cloud_points:
            pick = rng.choice(len(cloud), max_cloud_points, replace=False)
            cloud, normals = cloud[pick], normals[pick]
        frames.append((depth, body, cloud, normals))
    correction = np.eye(4)
    rms, inliers, done = np.inf, 0, 0
    for done in range(1, iterations + 1):
        progress = (done - 1) / max(iterations - 1, 1)
        gate = start_gate * (end_gate / start_gate) ** min(1.0, 2.0 * progress)
        pose = correction @ camera.cam_from_world
        sources, targets, target_normals = [], [], []
        for depth, body, cloud, normals in frames:
            if len(cloud) == 0:
                continue
            body_cam = body @ pose[:3, :3].T + pose[:3, 3]
            uv = body_cam[:, :2] / body_cam[:, 2:3] @ camera.K[:2, :2].T + camera.K[:2, 2]
            column, row = np.rint(uv[:, 0]), np.rint(uv[:, 1])
            inside = (body_cam[:, 2] > 0) & (column >= 0) & (column < camera.width) & (row >= 0) & (row < camera.height)
            observed = depth[row[inside].astype(int), column[inside].astype(int)]
            # Visible: in the image and not more than the gate behind the observed surface (or over a hole).
            candidates = body_cam[inside][~(body_cam[inside, 2] > observed + gate)]
            if len(candidates) == 0:
                continue
            index, distance = _nearest(candidates, cloud)
            close = distance < gate
            sources.append(candidates[close])
            targets.append(cloud[index[close]])
            target_normals.append(normals[index[close]])
        source = np.concatenate(sources) if sources else np.empty((0, 3))
        target = np.concatenate(targets) if targets else np.empty((0, 3))
        normal = np.concatenate(target_normals) if target_normals else np.empty((0, 3))
        residual = np.einsum("ij,ij->i", source - target, normal)
        if len(residual) >= 30 and keep < 1:
            order = np.argsort(np.abs(residual))[: max(30, int(keep * len(residual)))]
            source, target, normal, residual = source[order], target[order], normal[order], residual[order]
        if len(residual) < 30:
            raise fail(
                "depths",
                f"match only {len(residual)} robot points at iteration {done}",
                "pass frames where the robot is in view, or raise search_margin_m / start_gate_m",
            )
        # Linearised point-to-plane: (p x n) . w + n . t = -(p - q) . n, solved in least squares.
        system = np.concatenate([np.cross(source, normal), normal], axis=1)
        update, *_ = np.linalg.lstsq(system, -residual, rcond=None)
        correction = rigid_transform(axis_angle_to_matrix(update[:3]), update[3:]) @ correction
        rms, inliers = float(np.sqrt(np.mean(residual**2))), len(residual)
        if np.linalg.norm(update) < 1e-5 and progress >= 0.5:
            break
    corrected = Camera(camera.K, correction @ camera.cam_from_world, camera.width, camera.height)
    return ExtrinsicRefinement(corrected, correction, rms, inliers, done)
