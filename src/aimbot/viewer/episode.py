"""What the viewer shows of one episode: per camera the raw and augmented images, depth and the camera; the
end-effector over time. Built from a dataset (:func:`dataset_track`) or frame by frame (:class:`TrackRecorder`,
used by ``aimbot demo --view``).

Convention:
    Images are upright (top-down, row 0 at the top: the stored orientation of a dataset undone as its spec
    says); ``K`` and ``cam_from_world`` describe those upright images in aimbot's convention (OpenCV camera
    axes x right, y down, z forward; pixel centres at integer coordinates; metres). World and end-effector
    poses are the dataset's, unchanged.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from aimbot.errors import fail


@dataclass(frozen=True, eq=False)
class CameraTrack:
    """One camera over an episode of ``T`` frames.

    Attributes:
        raw: ``(T, H, W, 3)`` uint8 upright images without cues, or None when the dataset has none
            (an ``aimbot augment`` output written without ``--keep-raw``).
        augmented: ``(T, H, W, 3)`` uint8 upright images with AimBot's cue, or None (no spec: nothing to draw).
        depth: ``(T, H, W)`` upright depth as stored (metres, or integer units with ``depth_scale``), or None.
        depth_scale: metres per depth unit (None: metres).
        camera: :class:`aimbot.Camera` of the upright images (``cam_from_world`` ``(4, 4)`` or ``(T, 4, 4)``),
            or None when the dataset gives no calibration.
        kind: ``"fixed"`` (shooting line), ``"wrist"`` (reticle) or None (no spec).
        stored_as: the column(s) the images come from, for the recording's description.
    """

    raw: np.ndarray | None
    augmented: np.ndarray | None
    depth: np.ndarray | None = None
    depth_scale: float | None = None
    camera: Any = None
    kind: str | None = None
    stored_as: str = ""


@dataclass(frozen=True, eq=False)
class EpisodeTrack:
    """One episode as the viewer logs it.

    Attributes:
        name: the recording's name (dataset file and episode), shown by the rerun viewer.
        cameras: :class:`CameraTrack` by camera name (all with ``T`` frames).
        ee: batched :class:`aimbot.EndEffector` of ``T`` frames (pose in the world, gripper state), or None.
        augmented_from: how the augmented images were made, e.g. ``"drawn by aimbot view with style 'default'"``
            or ``"stored in the dataset (aimbot augment, style 'default')"``; "" when there are none.
        task: the language instruction, or None.
        frames: ``T``.
        index: the episode's index in its dataset (None for a run that is not a dataset's episode).
    """

    name: str
    cameras: dict[str, CameraTrack]
    ee: Any = None
    augmented_from: str = ""
    task: str | None = None
    frames: int = 0
    index: int | None = None


def pick_episode(indices: list[int], episode: int | None, dataset: Path) -> int:
    """``episode`` if the dataset has it (default: its first episode).

    Raises:
        InputError: naming ``--episode`` and the episodes there are.
    """
    if not indices:
        raise fail("dataset", f"{dataset} has no episodes", "pass a dataset with at least one episode")
    if episode is None:
        return indices[0]
    if episode not in indices:
        shown = f"{indices[0]}..{indices[-1]}" if indices == list(range(indices[0], indices[-1] + 1)) else indices
        raise fail("--episode", f"{episode} is not an episode of {dataset} (it has {shown})", "pass one of those")
    return episode


def dataset_track(
    dataset: str | Path, episode: int | None = None, spec: str | Path | None = None, style: str | None = None
) -> EpisodeTrack:
    """One episode of a dataset aimbot reads (robomimic/LIBERO HDF5, LeRobot v2.1/v3.0) as an :class:`EpisodeTrack`.

    With a spec (:func:`aimbot.datasets.spec.dataset_spec`) every spec camera gets its upright raw images,
    depth and camera, and the episode its end-effector; the augmented images are

    - the dataset's own augmented frames when it is an ``aimbot augment`` output and ``style`` is None
      (with ``--keep-raw`` the spec's RGB columns are the ``<key>_raw`` copies and ``<key>`` holds the
      augmented frames; without it the RGB columns themselves carry the cues and there is no raw image);
    - otherwise drawn here with ``style`` (default ``"default"``; a core style or a stack such as
      ``"default+trajectory+axes"``) as ``aimbot augment`` draws them on the upright images: a core style
      by :func:`aimbot.render_batch`, a stack frame by frame with the episode's past end-effector positions
      and (a chunk cue, which needs the spec's ``[actions]`` table) its recorded actions
      (:func:`aimbot.datasets.stacks.draw_stack_columns`).

    Without a spec, every RGB image column is logged as a raw image of a camera named after the column, with the
    depth column of the same prefix beside it (as stored: no orientation, no camera, no end-effector).

    Raises:
        InputError, DatasetError: naming the argument (``dataset``, ``--episode``, ``--spec``, ``--style``)
            or the episode and key of a malformed input.
    """
    import aimbot
    from aimbot.datasets.episode import RAW_SUFFIX
    from aimbot.datasets.inspect import open_dataset
    from aimbot.datasets.job import draw_upright
    from aimbot.datasets.spec import dataset_spec, episode_inputs, own_spec, reorient, validate_spec
    from aimbot.datasets.stacks import dataset_stack

    path = Path(dataset)
    reader = open_dataset(path)
    metadata = reader.metadata
    found = dataset_spec(path, spec, metadata)
    draw_style = aimbot.CueStack.resolve(style) if style is not None else None
    index = pick_episode(reader.episode_indices(), episode, path)
    if found is not None and found[1] and draw_style is not None:
        raise fail("--style", f"{path}'s RGB columns already carry cues (augmented without --keep-raw)",
                   "drop --style to view its augmented frames")  # fmt: skip
    data = reader.read_episode(index)
    name = f"{path.name} episode {index}"
    if found is None:
        return _unspecified_track(reader, data, name)
    spec_object, rgb_has_cues = found
    validate_spec(spec_object, reader.features(), metadata)
    inputs, ee = episode_inputs(spec_object, data, metadata)
    record = metadata.get("aimbot")
    style_record = record.get("style") if isinstance(record, Mapping) else None
    recorded_style = style_record.get("name") if isinstance(style_record, Mapping) else None
    stored = own_spec(metadata) is not None and spec is None and draw_style is None
    # As the augment job draws it: a chunk cue takes the spec's [actions] mapping (or stops here without one).
    stack = None if stored else dataset_stack(draw_style or "default", spec_object)
    drawn = None if stack is None else draw_upright(inputs, ee, stack, spec_object, data, metadata, inplace=False)
    cameras: dict[str, CameraTrack] = {}
    for camera_name, camera_inputs in inputs.items():
        rgb_key = spec_object.cameras[camera_name].rgb
        raw: np.ndarray | None = camera_inputs.rgb
        if stored and rgb_has_cues:
            raw, augmented, stored_as = None, camera_inputs.rgb, f"augmented {rgb_key!r}"
        elif stored:
            augmented_key = rgb_key.removesuffix(RAW_SUFFIX)
            augmented = np.ascontiguousarray(reorient(data.columns[augmented_key], camera_inputs.orientation))
            stored_as = f"raw {rgb_key!r}, augmented {augmented_key!r}"
        else:
            assert drawn is not None
            augmented = drawn[camera_name]
            stored_as = f"raw {rgb_key!r}"
        cameras[camera_name] = CameraTrack(
            raw=raw,
            augmented=np.asarray(augmented),
            depth=camera_inputs.depth,
            depth_scale=camera_inputs.depth_scale,
            camera=camera_inputs.camera,
            kind=camera_inputs.kind,
            stored_as=stored_as,
        )
    if stored:
        augmented_from = f"stored in the dataset (aimbot augment, style {recorded_style!r})"
    else:
        augmented_from = f"drawn by aimbot view with style {(style or 'default')!r}"
    return EpisodeTrack(name, cameras, ee, augmented_from, data.task, data.length, index)


def _unspecified_track(reader: Any, data: Any, name: str) -> EpisodeTrack:
    """Every uint8 ``(H, W, 3)`` image column as a camera's raw images, depth columns of the same size beside
    them when their names match (``<prefix>_image`` / ``<prefix>_depth``), as stored."""
    features = reader.features()
    cameras: dict[str, CameraTrack] = {}
    depths = {key: info for key, info in features.items() if info.kind == "depth"}
    for key, info in features.items():
        if info.kind not in ("image", "video") or len(info.shape) != 3 or info.shape[2] != 3:
            continue
        stem = key.rsplit("_", 1)[0] if "_" in key else key
        depth_key = next((d for d in depths if d.rsplit("_", 1)[0] == stem), None)
        depth = data.columns[depth_key] if depth_key is not None else None
        if depth is not None and depth.ndim == 4 and depth.shape[3] == 1:
            depth = depth[..., 0]
        scale = depths[depth_key].info.get("depth_scale") if depth_key is not None else None
        cameras[key.replace("/", "_").replace(".", "_")] = CameraTrack(
            raw=np.asarray(data.columns[key]), augmented=None, depth=depth,
            depth_scale=scale if isinstance(scale, float) else None,
            stored_as=f"raw {key!r}" + (f", depth {depth_key!r}" if depth_key else "") + " (as stored, no spec)",
        )  # fmt: skip
    return EpisodeTrack(name, cameras, None, "", data.task, data.length, data.index)


class TrackRecorder:
    """Collects a run frame by frame (``aimbot demo --view``) into an :class:`EpisodeTrack`.

    Each :meth:`add` takes the frame's :class:`aimbot.View` per camera (upright RGB, metric depth, camera),
    the :class:`aimbot.EndEffector` and the augmented upright images; the arrays are copied.
    """

    def __init__(self, name: str, augmented_from: str, task: str | None = None) -> None:
        self.name, self.augmented_from, self.task = name, augmented_from, task
        self._views: list[Mapping[str, Any]] = []
        self._ees: list[Any] = []
        self._augmented: list[dict[str, np.ndarray]] = []

    def add(self, views: Mapping[str, Any], ee: Any, augmented: Mapping[str, np.ndarray]) -> None:
        """Record one frame: ``views`` by camera name, the single-pose ``ee``, ``augmented`` images by camera."""
        self._views.append(
            {n: (np.array(v.rgb), np.array(v.depth), v.camera, v.kind, v.depth_scale) for n, v in views.items()}
        )
        self._ees.append(ee)
        self._augmented.append({n: np.array(image) for n, image in augmented.items()})

    def track(self) -> EpisodeTrack:
        """The frames recorded so far as one track (a moving camera gets ``(T, 4, 4)`` poses)."""
        import aimbot

        if not self._views:
            raise fail("recorder", "has no frames", "add at least one frame before building the track")
        cameras = {}
        for camera_name, (_, _, first, kind, scale) in self._views[0].items():
            poses = np.stack([frame[camera_name][2].cam_from_world for frame in self._views])
            static = bool(np.allclose(poses, poses[0]))
            camera = aimbot.Camera(first.K, poses[0] if static else poses, first.width, first.height)
            cameras[camera_name] = CameraTrack(
                raw=np.stack([frame[camera_name][0] for frame in self._views]),
                augmented=np.stack([frame[camera_name] for frame in self._augmented]),
                depth=np.stack([frame[camera_name][1] for frame in self._views]),
                depth_scale=scale,
                camera=camera,
                kind=kind,
                stored_as="the simulator's observation",
            )
        ees = self._ees
        widths = [ee.gripper_width_m for ee in ees]
        ee = aimbot.EndEffector(
            np.stack([ee.position for ee in ees]),
            np.stack([ee.quat for ee in ees]),
            np.array([bool(ee.is_open) for ee in ees]),
            quat_order=ees[0].quat_order,
            gripper_width_m=None if any(w is None for w in widths) else np.asarray(widths, dtype=np.float64),
        )
        return EpisodeTrack(self.name, cameras, ee, self.augmented_from, self.task, len(ees))
