"""Log an :class:`~aimbot.viewer.episode.EpisodeTrack` to a rerun recording (``.rrd`` file).

Entities (timeline ``frame``: the frame index, a sequence)::

    world                                   ViewCoordinates RIGHT_HAND_Z_UP (static; robosuite/LIBERO world)
    world/cameras/<cam>                     Transform3D world_from_cam (static, or per frame for a moving camera)
    world/cameras/<cam>/image               Pinhole K, resolution, camera_xyz RDF (static): the frustum
    world/cameras/<cam>/image/raw           Image, upright RGB without cues
    world/cameras/<cam>/image/augmented     Image, upright RGB with AimBot's cue
    world/cameras/<cam>/image/depth         DepthImage (meter = depth units per metre)
    world/end_effector/path                 LineStrips3D: the whole end-effector path (static)
    world/end_effector/position             Points3D: the end-effector now (green open, red closed)
    world/end_effector/pose                 Transform3D world_from_ee + TransformAxes3D (x red, y green, z blue)
    gripper/open                            Scalars: 1 open, 0 closed
    gripper/width_m                         Scalars: finger opening in metres (when the dataset gives it)
    description                             TextDocument: dataset, episode, task, where each image comes from

Without a camera (a dataset without a spec) the images are logged under ``images/<cam>/raw`` and
``images/<cam>/depth`` instead, as stored.

Convention:
    aimbot's cameras use OpenCV axes (x right, y down, z forward), declared to rerun as
    ``camera_xyz = ViewCoordinates.RDF``. aimbot puts pixel centres at integer coordinates (the image spans
    ``[-0.5, W - 0.5)``), rerun's image space at half-integers (the image spans ``[0, W)``, the top-left
    corner at ``(0, 0)``), so the logged ``image_from_camera`` is ``K`` with ``cx`` and ``cy`` moved by
    +0.5 pixel: the frustum and a point projected in rerun land on the same pixels as aimbot's projection.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from aimbot.errors import fail
from aimbot.viewer.episode import CameraTrack, EpisodeTrack

#: The timeline every per-frame entity is logged on (the frame index).
TIMELINE = "frame"
OPEN_COLOR = (40, 200, 60)
CLOSED_COLOR = (220, 40, 40)
#: Distance of the image plane drawn at a camera's frustum, metres.
IMAGE_PLANE_DISTANCE_M = 0.1
#: Length of the end-effector's drawn axes, metres.
EE_AXIS_LENGTH_M = 0.05


def import_rerun(argument: str = "view") -> Any:
    """The ``rerun`` module.

    Raises:
        InputError: naming ``argument`` with the install command when rerun-sdk is not installed.
    """
    try:
        import rerun
    except ImportError as error:
        raise fail(argument, f"needs rerun-sdk, which is not installed ({error})",
                   "pip install 'aimbot[view]' (or pip install rerun-sdk)") from error  # fmt: skip
    return rerun


def rerun_intrinsics(K: np.ndarray) -> np.ndarray:
    """aimbot's ``K`` (pixel centres at integers) as rerun's ``image_from_camera`` (pixel centres at +0.5).

    Convention: ``(3, 3)`` ``[[fx, s, cx], [0, fy, cy], [0, 0, 1]]`` in pixels -> the same with ``cx + 0.5``,
    ``cy + 0.5``.
    """
    out = np.array(K, dtype=np.float64)
    out[0, 2] += 0.5
    out[1, 2] += 0.5
    return out


def _description(track: EpisodeTrack) -> str:
    lines = [f"# {track.name}", "", f"{track.frames} frames on the timeline `{TIMELINE}`."]
    if track.task:
        lines.append(f"Task: {track.task}")
    if track.augmented_from:
        lines.append(f"Augmented images: {track.augmented_from}.")
    lines += ["", "| camera | kind | images |", "|---|---|---|"]
    lines += [f"| {name} | {cam.kind or '-'} | {cam.stored_as} |" for name, cam in track.cameras.items()]
    return "\n".join(lines)


def _log_camera(rec: Any, rr: Any, camera_name: str, cam: CameraTrack, frames: int) -> None:
    name = rr.escape_entity_path_part(camera_name)  # a spec's camera name may hold spaces, dots or slashes
    calibrated = cam.camera is not None
    base = f"world/cameras/{name}/image" if calibrated else f"images/{name}"
    if calibrated:
        camera = cam.camera
        world_from_cam = np.asarray(camera.world_from_cam, dtype=np.float64)
        if world_from_cam.ndim == 2:
            rec.log(f"world/cameras/{name}", rr.Transform3D(translation=world_from_cam[:3, 3],
                                                            mat3x3=world_from_cam[:3, :3]), static=True)  # fmt: skip
        rec.log(base, rr.Pinhole(image_from_camera=rerun_intrinsics(camera.K), resolution=[camera.width, camera.height],
                                 camera_xyz=rr.ViewCoordinates.RDF, image_plane_distance=IMAGE_PLANE_DISTANCE_M),
                static=True)  # fmt: skip
    meter = 1.0 if cam.depth_scale is None else 1.0 / cam.depth_scale
    for t in range(frames):
        rec.set_time(TIMELINE, sequence=t)
        if calibrated and cam.camera.num_frames is not None:
            pose = cam.camera.world_from_cam[t]
            rec.log(f"world/cameras/{name}", rr.Transform3D(translation=pose[:3, 3], mat3x3=pose[:3, :3]))
        if cam.raw is not None:
            rec.log(f"{base}/raw", rr.Image(cam.raw[t]))
        if cam.augmented is not None:
            rec.log(f"{base}/augmented", rr.Image(cam.augmented[t]))
        if cam.depth is not None:
            depth = cam.depth[t] if cam.depth_scale is not None else np.asarray(cam.depth[t], dtype=np.float32)
            rec.log(f"{base}/depth", rr.DepthImage(depth, meter=meter))


def _log_end_effector(rec: Any, rr: Any, ee: Any, frames: int) -> None:
    positions = np.asarray(ee.position, dtype=np.float64).reshape(frames, 3)
    rotations = np.asarray(ee.rotation, dtype=np.float64).reshape(frames, 3, 3)
    is_open = np.asarray(ee.is_open, dtype=bool).reshape(frames)
    widths = None if ee.gripper_width_m is None else np.asarray(ee.gripper_width_m, dtype=np.float64).reshape(frames)
    rec.log("world/end_effector/path", rr.LineStrips3D([positions]), static=True)
    rec.log("world/end_effector/pose", rr.TransformAxes3D(axis_length=EE_AXIS_LENGTH_M), static=True)
    for t in range(frames):
        rec.set_time(TIMELINE, sequence=t)
        color = OPEN_COLOR if is_open[t] else CLOSED_COLOR
        rec.log("world/end_effector/position", rr.Points3D([positions[t]], colors=[color], radii=0.01))
        rec.log("world/end_effector/pose", rr.Transform3D(translation=positions[t], mat3x3=rotations[t]))
        rec.log("gripper/open", rr.Scalars(float(is_open[t])))
        if widths is not None:
            rec.log("gripper/width_m", rr.Scalars(float(widths[t])))


def write_recording(track: EpisodeTrack, path: str | Path, argument: str = "--out") -> Path:
    """Log ``track`` to a new rerun recording and save it as the ``.rrd`` file ``path`` (written atomically).

    Open it with ``rerun path`` (the viewer of the same rerun-sdk version). Entities: see the module docstring.

    Returns:
        The absolute path written.

    Raises:
        InputError: naming ``argument`` when the path is not a writable ``.rrd`` file name, or ``view`` when
            rerun-sdk is missing.
    """
    from aimbot.io import output_file, write_output

    out = output_file(path, argument, (".rrd",))
    rr = import_rerun()

    def write(temporary: Path) -> None:
        rec = rr.RecordingStream("aimbot", make_default=False, make_thread_default=False)
        rec.save(str(temporary))
        rec.send_recording_name(track.name)
        rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        rec.log("description", rr.TextDocument(_description(track), media_type=rr.MediaType.MARKDOWN), static=True)
        for name, cam in track.cameras.items():
            _log_camera(rec, rr, name, cam, track.frames)
        if track.ee is not None:
            _log_end_effector(rec, rr, track.ee, track.frames)
        rec.flush()
        rec.disconnect()

    return write_output(out, write, argument)
