"""A "drawable" LeRobot dataset straight from a regenerated HDF5 file: no cues drawn, everything kept to draw them.

``aimbot regenerate SRC OUT --format lerobot-v30`` ends here: the regenerated demos (RGB, metric depth,
per-frame ``K`` / ``cam_from_world``, end-effector and gripper columns, actions) are written as a LeRobot
dataset whose ``aimbot["drawable"]`` record (``meta/info.json``) holds the spec of its own features, so that
:class:`aimbot.torch.DrawCues` (or ``aimbot augment``) draws any style later, e.g. per epoch at training time.
Features are named as LeRobot names them (:class:`aimbot.datasets.lerobot.LeRobotNames`:
``observation.images.<cam>``, ``observation.images.<cam>_depth``, ``observation.state``, ``action``) unless the
``same`` layout keeps the regenerated file's own names (``obs/agentview_image``, ...).

Convention:
    Images and depth are stored upright (the regenerated file's bottom-up rows flipped: the spec's
    ``orientation`` is ``"none"``), as LeRobot users and policies expect them; ``K`` and ``cam_from_world``
    describe those images. Depth is a LeRobot depth feature stored as float32 images (metres, exact):
    LeRobot's own reader returns depth videos converted to 8-bit RGB, too coarse to trace a ray in.
"""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path
from typing import Any, Literal

import numpy as np

from aimbot.datasets.episode import Episode

#: LeRobot sink formats :func:`write_drawable_lerobot` writes.
DRAWABLE_FORMATS: tuple[str, ...] = ("lerobot-v30", "lerobot-v21")
#: Layouts of :func:`write_drawable_lerobot` (``aimbot regenerate --layout``): LeRobot's names, or the source's.
DRAWABLE_LAYOUTS: tuple[str, ...] = ("lerobot", "same")


def upright_episode(episode: Episode, spec: Any, index: int, task: str | None) -> Episode:
    """``episode`` renumbered ``index``, each spec camera's RGB and depth turned upright (orientation undone)."""
    from aimbot.datasets.spec import reorient

    columns = dict(episode.columns)
    for camera in spec.cameras.values():
        columns[camera.rgb] = np.ascontiguousarray(reorient(columns[camera.rgb], camera.orientation))
        depth = columns[camera.depth]
        columns[camera.depth] = np.ascontiguousarray(reorient(depth, camera.orientation, channels=depth.ndim == 4))
    return Episode(index=index, columns=columns, task=episode.task or task, attrs=dict(episode.attrs))


def upright_spec(spec: Any) -> Any:
    """``spec`` with every camera's ``orientation`` ``"none"`` (what :func:`upright_episode` stores)."""
    cameras = {name: dataclasses.replace(camera, orientation="none") for name, camera in spec.cameras.items()}
    return dataclasses.replace(spec, cameras=cameras)


def write_drawable_lerobot(
    source: str | os.PathLike[str],
    spec_path: str | os.PathLike[str],
    destination: str | os.PathLike[str],
    sink_format: str = "lerobot-v30",
    *,
    layout: str = "lerobot",
    progress: bool = True,
) -> int:
    """Write the regenerated HDF5 file ``source`` (spec ``spec_path``) as a drawable LeRobot dataset.

    Episodes are numbered 0..N-1 in the source's order; episodes already written are kept (resumable).

    Args:
        source: a file written by :func:`aimbot.datasets.regenerate.regenerate_dataset`.
        spec_path: its spec (:func:`aimbot.datasets.regenerate.spec_path_for`).
        destination: the LeRobot dataset folder.
        sink_format: ``"lerobot-v30"`` or ``"lerobot-v21"``.
        layout: ``"lerobot"`` (LeRobot's feature names, :class:`aimbot.datasets.lerobot.LeRobotNames`) or
            ``"same"`` (the regenerated file's names, ``/`` included; LeRobot's editing tools refuse those).
        progress: show a tqdm bar.

    Returns:
        The number of frames written by this call.
    """
    import aimbot
    from aimbot.datasets.engines import progress_bar
    from aimbot.datasets.hdf5 import Hdf5Reader
    from aimbot.datasets.job import (
        Layout,
        check_job_manifest,
        default_task,
        output_image_layouts,
        output_spec_document,
        same_layout,
    )
    from aimbot.datasets.lerobot import LeRobotFormat, LeRobotNames, LeRobotWriter
    from aimbot.datasets.spec import load_spec, validate_spec
    from aimbot.errors import fail

    if sink_format not in DRAWABLE_FORMATS:
        raise fail("format", f"is {sink_format!r}", f"use one of {', '.join(DRAWABLE_FORMATS)}")
    if layout not in DRAWABLE_LAYOUTS:
        raise fail("layout", f"is {layout!r}", f"use one of {', '.join(DRAWABLE_LAYOUTS)}")
    reader = Hdf5Reader(Path(source))
    metadata = reader.metadata
    spec = load_spec(Path(spec_path))
    validate_spec(spec, reader.features(), metadata)
    drawn = upright_spec(spec)
    names = LeRobotNames.for_spec(spec) if layout == "lerobot" else None
    renamed: Layout = same_layout if names is None else names
    version: Literal["v2.1", "v3.0"] = "v3.0" if sink_format == "lerobot-v30" else "v2.1"
    fmt = LeRobotFormat(version=version, fps=float(metadata.get("fps") or 20.0), depth="image")
    depth_keys = [camera.depth if names is None else names.names[camera.depth] for camera in spec.cameras.values()]
    writer = LeRobotWriter(Path(destination), fmt, tasks=list(metadata.get("tasks") or ()), depth_keys=depth_keys)
    check_job_manifest(writer, {"drawable_layout": layout, "format": sink_format})  # a resumed run: same names
    task = default_task(metadata)
    indices = reader.episode_indices()
    finished = writer.finished_episodes()
    frames = 0
    with progress_bar(len(indices) - len(finished & set(range(len(indices)))), progress, "lerobot") as bar:
        for position, index in enumerate(indices):
            if position in finished:
                continue
            episode = renamed(upright_episode(reader.read_episode(index), spec, position, task))
            writer.write_episode(episode)
            frames += episode.length
            bar.update(1)
    writer.finalize(
        {
            "aimbot": {
                "version": aimbot.__version__,
                "source_format": metadata.get("format"),
                "regenerate": metadata.get("aimbot_regenerate"),
                "drawable": {"spec": output_spec_document(drawn, metadata, renamed), "rgb_has_cues": False},
                "image_layout": output_image_layouts(drawn, renamed, keep_raw=False),
            }
        }
    )
    return frames
