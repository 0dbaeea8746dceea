"""Extrinsic errors and their correction from a known body in view, on the analytic table-top scene."""

import numpy as np
import pytest

import aimbot
from aimbot.calibration_refine import (
    extrinsic_difference,
    extrinsic_error,
    miscalibrated,
    random_extrinsic_error,
    refine_extrinsics,
)
from aimbot.synthetic import Scene, fixed_camera


def box_surface(scene: Scene, spacing_m: float = 0.004) -> np.ndarray:
    """Points on the five faces of the scene's box that are not on the table, metres (the known "body")."""
    lo, hi = np.array(scene.box_min), np.array(scene.box_max)
    points = []
    for axis in range(3):
        for value, face in ((lo[axis], "lo"), (hi[axis], "hi")):
            if axis == 2 and face == "lo":
                continue  # the face standing on the table
            others = [a for a in range(3) if a != axis]
            grids = np.meshgrid(*(np.arange(lo[a], hi[a] + 1e-9, spacing_m) for a in others), indexing="ij")
            face_points = np.empty(grids[0].shape + (3,))
            face_points[..., axis] = value
            for a, grid in zip(others, grids, strict=True):
                face_points[..., a] = grid
            points.append(face_points.reshape(-1, 3))
    return np.concatenate(points)


def test_extrinsic_error_is_measured_as_injected():
    camera = fixed_camera(64, 48)
    error = random_extrinsic_error(0.02, 2.0, np.random.default_rng(3))
    distance, angle = extrinsic_difference(miscalibrated(camera, error), camera)
    # The camera centre moves by the translation plus nothing from the rotation (it turns about the centre).
    assert distance == pytest.approx(0.02, abs=1e-12) and angle == pytest.approx(2.0, abs=1e-9)
    shifted = miscalibrated(camera, extrinsic_error((0, 0, 0), (0, np.deg2rad(1.0), 0)))
    # A 1 degree pan moves a far point's pixel by about fx * 1 degree.
    far = camera.world_from_cam[:3, :3] @ np.array([0, 0, 10.0]) + camera.world_from_cam[:3, 3]
    moved = np.linalg.norm(shifted.project(far)[0] - camera.project(far)[0])
    assert moved == pytest.approx(camera.K[0, 0] * np.deg2rad(1.0), rel=0.02)


def test_refine_recovers_an_injected_error_from_a_known_box():
    camera = fixed_camera(160, 120)
    scenes = [Scene(), Scene(box_min=(-0.12, -0.1, 0.0), box_max=(-0.04, -0.04, 0.12))]
    depths = [scene.render(camera)[1] for scene in scenes]
    bodies = [box_surface(scene) for scene in scenes]
    wrong = miscalibrated(camera, random_extrinsic_error(0.02, 2.0, np.random.default_rng(0)))
    result = refine_extrinsics(wrong, depths, bodies)
    distance, angle = extrinsic_difference(result.camera, camera)
    assert distance < 0.004 and angle < 0.4, (distance, angle)
    assert result.rms_m < 0.002 and result.inliers > 200
    corner = np.array(scenes[0].box_max)
    assert np.linalg.norm(result.camera.project(corner)[0] - camera.project(corner)[0]) < 0.5


def test_refine_names_what_is_wrong():
    camera = fixed_camera(32, 24)
    depth = Scene().render(camera)[1]
    with pytest.raises(aimbot.InputError, match="one array of surface points per depth image"):
        refine_extrinsics(camera, [depth, depth], [box_surface(Scene())])
    with pytest.raises(aimbot.InputError, match="match only"):
        refine_extrinsics(camera, [depth], [np.array([[5.0, 5.0, 5.0]])])
    with pytest.raises(aimbot.InputError, match="pass a fixed camera"):
        moving = aimbot.Camera(camera.K, np.stack([camera.cam_from_world] * 2), 32, 24)
        refine_extrinsics(moving, [depth], [box_surface(Scene())])
