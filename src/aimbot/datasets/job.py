"""The augmentation job: read every episode, draw the AimBot cues, write a new dataset, verify it.

:func:`augment_dataset` runs one task per episode (:func:`augment_episode`) on an engine of
:mod:`aimbot.datasets.engines` (local processes by default, or Ray). Each task

1. reads the episode from the source (``reader.read_episode``),
2. builds the cameras' inputs from the spec (:func:`aimbot.datasets.spec.episode_inputs`: upright
   RGB and depth, the camera with per-frame poses for a moving camera, the batched end-effector),
3. draws the cue on all frames of each camera with :func:`aimbot.render_batch` (shooting line
   for ``kind = "fixed"``, reticle for ``"wrist"``) and puts the images back into their stored
   orientation,
4. replaces the spec's RGB columns with the augmented images (``keep_raw`` keeps the originals
   as ``<key>_raw``), maps the episode to the sink's layout (``layout``, e.g. openpi's LIBERO
   features) and writes it with ``writer.write_episode`` (atomic per episode).

Resuming: episodes in ``writer.finished_episodes()`` are skipped, and temporary files left by a
killed run are removed first, so a re-run after a kill completes the job and the result equals an
uninterrupted run. On the first failing episode the job stops (running episodes finish), does not
finalize, and raises :class:`AugmentError` naming the episode and key; episodes already written
stay and are skipped by the next run. Finally ``writer.finalize`` writes the dataset-level files
with the style and its parameters under ``"aimbot"``, and :func:`aimbot.datasets.verify.verify_dataset`
reads the output back independently and fails loudly on any mismatch.

Every argument (engine, workers, limit, style, spec, and in :func:`open_sink` the format, layout and
the output path) is checked before anything is written, so a rejected run leaves nothing behind.

One job per output at a time: the job holds a lock file beside its manifest
(:mod:`aimbot.datasets.lock`, safe on shared file systems) from before it touches the output until
it returns, so a second job on the same output fails at once, naming the first. With
``engine="ray"`` the job connects to Ray before taking the lock (a wrong address fails in seconds,
nothing written). Episodes whose task was lost (a worker or node died, after Ray's retries) are
reported as such, not as input errors; files of unfinished episodes are removed when the episode
phase ends, whatever its outcome.
"""

from __future__ import annotations

import dataclasses
import os
import time
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from aimbot.datasets.episode import DatasetError, DatasetReader, DatasetWriter, Episode, is_temporary
from aimbot.errors import note_task_traceback, task_failure_detail

#: Test hook: seconds each task sleeps after writing its episode (lets tests kill a job mid-way).
DELAY_ENV = "AIMBOT_AUGMENT_EPISODE_DELAY_S"

#: Suffix of the raw copy of an augmented column (``keep_raw``).
RAW_SUFFIX = "_raw"

Layout = Callable[[Episode], Episode]


class AugmentError(DatasetError):
    """An episode could not be augmented; the message names the episode and the key."""


def same_layout(episode: Episode) -> Episode:
    """The identity layout: the output keeps the source's column names."""
    return episode


@dataclass(frozen=True)
class AugmentTask:
    """One episode's work, picklable (sent to worker processes or Ray tasks).

    Attributes:
        reader, writer: the source and sink (each worker uses its own unpickled copy).
        spec: the dataset spec (:class:`aimbot.datasets.spec.Spec`).
        style: the :class:`aimbot.Style`.
        index: the episode index in the source.
        keep_raw: also write the unaugmented images as ``<key>_raw``.
        layout: maps the augmented episode to the sink's columns (module-level function).
        metadata: the reader's dataset-level metadata (``attr:`` references of the spec).
        output_index: the episode index in the output (outputs are numbered 0..N-1, as LeRobot requires).
        default_task: the task (language instruction) written for episodes whose source has none.
    """

    reader: Any
    writer: Any
    spec: Any
    style: Any
    index: int
    keep_raw: bool
    layout: Layout
    metadata: Mapping[str, Any] = field(default_factory=dict)
    output_index: int | None = None
    default_task: str | None = None


@dataclass(frozen=True)
class EpisodeResult:
    """What one task did.

    Attributes:
        index: the episode index.
        frames: frames written.
        render_s: seconds spent in the AimBot core (building inputs and drawing).
        total_s: seconds for the whole task (read, augment, encode, write).
        changed_pixels: per camera, the fraction of pixels the cue changed (over all frames).
        undrawn_frames: per camera, the frames that got no core cue (end-effector behind the camera, outside
            the image or hidden in depth): left as they were.
        startup_s: seconds the task spent loading the core's compiled kernels (numba's on-disk
            cache; compiling them when the cache is cold): the first task of each worker process only.
        cpu_s: CPU seconds (user + system, all threads) of the task's process during the task.
    """

    index: int
    frames: int
    render_s: float
    total_s: float
    changed_pixels: dict[str, float]
    startup_s: float = 0.0
    cpu_s: float = 0.0
    undrawn_frames: dict[str, int] = field(default_factory=dict)


@dataclass(frozen=True)
class AugmentReport:
    """What :func:`augment_dataset` did.

    Attributes:
        written: episodes written in this run; skipped: episodes finished by earlier runs.
        frames: frames written in this run; seconds: wall time of the episode phase.
        render_s, task_s: summed per-task seconds in the AimBot core and in whole tasks.
        startup_s: summed per-task seconds loading the core's kernels (once per worker process).
        verify_s: wall seconds of the final verification (0 when not verified).
        cpu_s: summed per-task CPU seconds of the episode tasks (in whichever process ran them).
        verify_cpu_s: summed CPU seconds of the verification's tasks (0 when not verified).
        changed_pixels: per camera, mean fraction of pixels changed over this run's episodes.
        undrawn_frames: per camera, this run's frames that got no core cue (end-effector behind the camera,
            outside the image or hidden in depth): written as they were.
        verified: the :class:`~aimbot.datasets.verify.VerifyReport`, or None when not verified.
    """

    written: tuple[int, ...]
    skipped: tuple[int, ...]
    frames: int
    seconds: float
    render_s: float
    task_s: float
    changed_pixels: dict[str, float]
    verified: Any = None
    startup_s: float = 0.0
    verify_s: float = 0.0
    cpu_s: float = 0.0
    verify_cpu_s: float = 0.0
    undrawn_frames: dict[str, int] = field(default_factory=dict)

    @property
    def frames_per_s(self) -> float:
        """Frames written per wall-clock second (0 when nothing was written)."""
        return self.frames / self.seconds if self.seconds > 0 and self.frames else 0.0

    @property
    def aimbot_share(self) -> float:
        """Fraction of the task time spent in the AimBot core (the rest is I/O and codecs)."""
        return self.render_s / self.task_s if self.task_s > 0 else 0.0


# --------------------------------------------------------------------------- per episode


def output_columns(episode: Episode, spec: Any, augmented: Mapping[str, np.ndarray] | None, keep_raw: bool) -> Episode:
    """The episode with the spec's RGB columns replaced by ``augmented`` (by column key).

    ``augmented=None`` keeps the raw images (what the output would hold without AimBot, used to
    verify the untouched columns). With ``keep_raw`` each RGB column is also kept as
    ``<key>_raw``.
    """
    columns = dict(episode.columns)
    for camera in spec.cameras.values():
        raw = episode.columns[camera.rgb]
        if augmented is not None:
            columns[camera.rgb] = augmented[camera.rgb]
        if keep_raw:
            columns[camera.rgb + RAW_SUFFIX] = raw
    return Episode(index=episode.index, columns=columns, task=episode.task, attrs=dict(episode.attrs))


def augment_columns(
    episode: Episode,
    spec: Any,
    style: Any,
    metadata: Mapping[str, Any] | None = None,
    undrawn: dict[str, int] | None = None,
) -> dict[str, np.ndarray]:
    """Augmented RGB frames ``(T, H, W, 3)`` uint8 per spec RGB key, in the stored orientation; ``undrawn`` as
    :func:`draw_upright`'s (per camera name).

    Convention:
        As :func:`aimbot.datasets.spec.episode_inputs`: the spec's ``K`` and poses describe the
        upright image; the cue is drawn on the upright image, which is then put back into the
        stored orientation, so the output is laid out like the source.

    Raises:
        DatasetError: naming the episode and the key of a missing or malformed input.
    """
    from aimbot.datasets.spec import episode_inputs, reorient

    cameras, ee = episode_inputs(spec, episode, metadata)
    drawn = draw_upright(cameras, ee, style, spec, episode, metadata, inplace=True, undrawn=undrawn)
    return {
        spec.cameras[name].rgb: np.ascontiguousarray(reorient(drawn[name], inputs.orientation))
        for name, inputs in cameras.items()
    }


def draw_upright(
    cameras: Mapping[str, Any],
    ee: Any,
    style: Any,
    spec: Any,
    episode: Episode,
    metadata: Mapping[str, Any] | None,
    inplace: bool,
    undrawn: dict[str, int] | None = None,
) -> dict[str, np.ndarray]:
    """Upright augmented frames ``(T, H, W, 3)`` uint8 per camera name, from the ``cameras`` and ``ee`` of
    :func:`aimbot.datasets.spec.episode_inputs`: a core style by :func:`aimbot.render_batch` (into the
    inputs' own RGB when ``inplace``), a cue stack with extra cues frame by frame from the episode's poses
    and actions (a stack without extras is its core style). ``undrawn``, when given, receives per camera the
    number of frames whose core cue was not drawn (end-effector behind the camera, outside the image or hidden)."""
    import aimbot
    from aimbot.datasets.stacks import draw_stack_columns
    from aimbot.render import render_batch_drawn

    counts: dict[str, int] = {name: 0 for name in cameras}
    if type(style) is aimbot.CueStack:
        if style.extras:
            out = draw_stack_columns(cameras, ee, style, spec, episode, metadata, counts)
            if undrawn is not None:
                undrawn.update(counts)
            return out
        style = style.style
    drawn: dict[str, np.ndarray] = {}
    for name, inputs in cameras.items():
        drawn[name], flags = render_batch_drawn(inputs.rgb, inputs.depth, inputs.camera, ee, kind=inputs.kind,
                                                style=style, depth_scale=inputs.depth_scale,
                                                inplace=inplace)  # fmt: skip
        counts[name] = int(np.count_nonzero(~flags))
    if undrawn is not None:
        undrawn.update(counts)
    return drawn


_WARM_STYLES: set[int] = set()


def _warm_up(style: Any) -> None:
    """Compile (or load from numba's cache) the core's kernels in this process, once per style object,
    so that ``EpisodeResult.render_s`` measures drawing, not start-up."""
    import aimbot

    if id(style) in _WARM_STYLES:
        return
    camera = aimbot.Camera(np.array([[8.0, 0, 3.5], [0, 8.0, 3.5], [0, 0, 1]]), np.eye(4), 8, 8)
    ee = aimbot.EndEffector(np.array([[0.0, 0.0, 0.5]]), np.array([[0.0, 0.0, 0.0, 1.0]]), np.array([True]), "xyzw",
                            gripper_width_m=np.array([0.08]))  # fmt: skip
    stack = style if type(style) is aimbot.CueStack else None
    for kind in ("fixed", "wrist"):
        rgb, depth = np.zeros((1, 8, 8, 3), np.uint8), np.ones((1, 8, 8), np.float32)
        if stack is None:
            aimbot.render_batch(rgb, depth, camera, ee, kind=kind, style=style)
        else:  # the extras' kernel and the core's, on one frame
            empty = aimbot.CueInputs(history=np.zeros((0, 3)), chunk=np.zeros((0, 3)))
            aimbot.draw_cues(rgb[0], depth[0], camera, ee.frame(0), kind=kind, style=stack, inputs=empty)
    _WARM_STYLES.add(id(style))


def numbered(episode: Episode, task: AugmentTask) -> Episode:
    """``episode`` under its output index, with the default task when the source gave none."""
    index = task.index if task.output_index is None else task.output_index
    return dataclasses.replace(
        episode, index=index, task=episode.task if episode.task is not None else task.default_task
    )


def output_numbering(indices: list[int]) -> dict[int, int]:
    """Source episode index -> output index: the position among the source's episodes (0..N-1).

    LeRobot needs episodes numbered from 0 without gaps; robomimic files number demos from 1. The
    numbering depends only on the source's episode list, so a resumed run maps every episode the same way.
    """
    return {source: position for position, source in enumerate(indices)}


def writer_numbers_from_zero(writer: Any) -> bool:
    """Whether ``writer``'s format needs episodes numbered 0..N-1 (``numbers_episodes_from_zero``)."""
    return bool(getattr(writer, "numbers_episodes_from_zero", False))


def check_task_for(writer: Any, task: str | None, metadata: Mapping[str, Any]) -> None:
    """Refuse, before anything is written, a job whose sink needs a task per episode (``writer.needs_task``:
    LeRobot) when neither ``task``, the source's tasks nor its environment name can give one.

    Raises:
        aimbot.InputError: naming ``task``.
    """
    from aimbot.datasets.lerobot import NO_TASK_FIX
    from aimbot.errors import fail

    if (
        getattr(writer, "needs_task", False)
        and task is None
        and not metadata.get("tasks")
        and not default_task(metadata)
    ):
        raise fail("task", "is not given and the source has no language instruction (no tasks, no env name): "
                   "LeRobot would not load the output", NO_TASK_FIX)  # fmt: skip


def default_task(metadata: Mapping[str, Any]) -> str | None:
    """The task to write for episodes without one: the source's environment name (robomimic ``env_args``)."""
    env_args = metadata.get("env_args")
    name = env_args.get("env_name") if isinstance(env_args, Mapping) else None
    return str(name) if name else None


def changed_fraction(augmented: np.ndarray, raw: np.ndarray) -> float:
    """Fraction of pixels of ``(T, H, W, C)`` images whose value differs in any channel between
    ``augmented`` and ``raw`` (same shape; 0.0 for no pixels).

    Equals ``np.any(augmented != raw, axis=-1).mean()``. NumPy reduces a 3-long last axis slowly
    (8 ms per 40 frames of 128x128, more than drawing the cue), so the image rows that differ at all
    are found first (a reduction over whole rows, fast) and the channels are OR-ed only on those: a
    cue touches few rows (0.5 ms instead of 1.2 ms with the planes OR-ed everywhere).
    """
    if augmented.size == 0:
        return 0.0
    width, channels = augmented.shape[-2], augmented.shape[-1]
    differs = np.not_equal(augmented.reshape(-1, width * channels), raw.reshape(-1, width * channels))
    rows = differs[differs.any(axis=1)].reshape(-1, width, channels)
    pixels = rows[..., 0].copy()
    for channel in range(1, channels):
        pixels |= rows[..., channel]
    return np.count_nonzero(pixels) / (augmented.size // channels)


def augment_episode(task: AugmentTask) -> EpisodeResult:
    """Read, augment and write one episode (the unit of work of every engine).

    Raises:
        DatasetError: naming the episode and key (corrupt input, spec mismatch).
    """
    start, cpu_start = time.perf_counter(), time.process_time()
    _warm_up(task.style)
    startup_s = time.perf_counter() - start
    episode = task.reader.read_episode(task.index)
    episode.check_lengths(f"{task.spec.source} (episode {task.index})")
    raw = {camera.rgb: episode.columns.get(camera.rgb) for camera in task.spec.cameras.values()}
    render_start = time.perf_counter()
    undrawn: dict[str, int] = {}
    augmented = augment_columns(episode, task.spec, task.style, task.metadata, undrawn)
    render_s = time.perf_counter() - render_start
    changed = {}
    for name, camera in task.spec.cameras.items():
        before = raw[camera.rgb]
        changed[name] = changed_fraction(augmented[camera.rgb], before) if before is not None else 0.0
    out = numbered(task.layout(output_columns(episode, task.spec, augmented, task.keep_raw)), task)
    task.writer.write_episode(out)
    delay = float(os.environ.get(DELAY_ENV, "0") or 0)
    if delay > 0:
        time.sleep(delay)
    total_s, cpu_s = time.perf_counter() - start, time.process_time() - cpu_start
    return EpisodeResult(task.index, episode.length, render_s, total_s, changed, startup_s, cpu_s, undrawn)


# --------------------------------------------------------------------------- the job


def _spec_record(spec: Any) -> dict[str, Any]:
    return {name: {"rgb": cam.rgb, "depth": cam.depth, "kind": cam.kind} for name, cam in spec.cameras.items()}


def drawable_record(
    spec: Any, metadata: Mapping[str, Any], keep_raw: bool, layout: Layout = same_layout
) -> dict[str, Any] | None:
    """What the output needs to be drawn on again later (training-time cues): the spec of its own columns
    (:func:`aimbot.datasets.spec.spec_document`; RGB = the unaugmented ``_raw`` copies with ``keep_raw``)
    and whether those RGB columns already carry cues. For the ``same`` layout, which keeps the keys, and LeRobot's
    naming (:class:`aimbot.datasets.lerobot.LeRobotNames`, references renamed); None for other layouts."""
    raw = {cam.rgb: cam.rgb + RAW_SUFFIX for cam in spec.cameras.values()} if keep_raw else None
    document = output_spec_document(spec, metadata, layout, rgb_keys=raw)
    return None if document is None else {"spec": document, "rgb_has_cues": not keep_raw}


def output_spec_document(
    spec: Any, metadata: Mapping[str, Any], layout: Layout, rgb_keys: Mapping[str, str] | None = None
) -> dict[str, Any] | None:
    """The spec of an output's own columns (:func:`aimbot.datasets.spec.spec_document`, ``rgb_keys`` as there) as
    ``layout`` names them: the source's keys for the ``same`` layout, LeRobot's names for
    :class:`aimbot.datasets.lerobot.LeRobotNames` (references renamed); None for other layouts."""
    from aimbot.datasets.lerobot import LeRobotNames
    from aimbot.datasets.spec import renamed_document, spec_document

    if layout is not same_layout and not isinstance(layout, LeRobotNames):
        return None
    document = spec_document(spec, metadata, rgb_keys=rgb_keys)
    return renamed_document(document, layout.rename) if isinstance(layout, LeRobotNames) else document


def output_cue_columns(spec: Any, layout: Layout) -> list[str]:
    """The output RGB columns that carry the cues (the spec's cameras as ``layout`` names them, without
    ``_raw`` copies), recorded as ``aimbot["cue_columns"]`` so that a later augment refuses to draw on
    them again (:func:`check_source_without_cues`). Empty for a layout function this module does not
    know, as :func:`output_image_layouts`."""
    return sorted(output_image_layouts(spec, layout, keep_raw=False))


def output_image_layouts(spec: Any, layout: Layout, keep_raw: bool) -> dict[str, str]:
    """Per output RGB column, the named image layout (:data:`aimbot.sim.orientation.IMAGE_LAYOUTS`) its
    images are in: the spec's ``orientation`` of the source column (:func:`aimbot.datasets.spec.orientation_layout`),
    renamed as ``layout`` renames the column, turned by 180 degrees where ``layout`` turns the images
    (``openpi-libero``: an ``"opengl"`` source gives ``"rot180"``, openpi's). ``_raw`` copies with ``keep_raw``.
    Empty for a layout function this module does not know (it cannot tell what that one does to images)."""
    from aimbot.datasets.hdf5 import LIBERO_OBS_NAMES
    from aimbot.datasets.spec import orientation_layout
    from aimbot.sim.orientation import rotated_180

    source = {cam.rgb: orientation_layout(cam.orientation) for cam in spec.cameras.values()}
    libero = {LIBERO_OBS_NAMES.get(key, key): value for key, value in source.items()}
    from aimbot.datasets.lerobot import LeRobotNames

    name = getattr(layout, "__name__", "")
    if layout is same_layout:
        out = source
    elif isinstance(layout, LeRobotNames):
        out = {layout.names[key]: value for key, value in source.items()}
    elif name == "to_libero_layout":
        out = libero
    elif name == "to_openpi_libero":
        from aimbot.datasets.lerobot import OPENPI_LIBERO_IMAGES

        out = {dst: rotated_180(libero[src]) for dst, src in OPENPI_LIBERO_IMAGES if src in libero}
    else:
        return {}
    return {**out, **({key + RAW_SUFFIX: value for key, value in out.items()} if keep_raw else {})}


def style_metadata(style: Any) -> dict[str, Any]:
    """JSON-able record of a style: its name and every parameter (nested dataclasses as dicts)."""

    def plain(value: Any) -> Any:
        if dataclasses.is_dataclass(value) and not isinstance(value, type):
            return {f.name: plain(getattr(value, f.name)) for f in dataclasses.fields(value)}
        if isinstance(value, tuple | list):
            return [plain(v) for v in value]
        if isinstance(value, np.generic):
            return value.item()
        return value

    return {"name": getattr(style, "name", None), "parameters": plain(style)}


def job_manifest_path(writer: Any) -> Path | None:
    """Where a job records what it writes (style, spec, layout) so that a resumed run can check it:
    ``<root>/meta/.aimbot_job.json`` (LeRobot) or ``.<name>.aimbot_job.json`` beside ``path`` (HDF5)."""
    root, path = getattr(writer, "root", None), getattr(writer, "path", None)
    if root is not None:
        return Path(root) / "meta" / ".aimbot_job.json"
    if path is not None:
        return Path(path).with_name(f".{Path(path).name}.aimbot_job.json")
    return None


def check_job_manifest(writer: Any, manifest: dict[str, Any]) -> None:
    """Record ``manifest`` for this output, or check it against the one of an earlier (killed) run.

    Raises:
        AugmentError: the output was started with another style, spec, layout or ``keep_raw``;
            resuming would mix two augmentations in one dataset.
    """
    import json

    from aimbot.datasets.episode import replaced_atomically

    path = job_manifest_path(writer)
    if path is None:
        return
    text = json.dumps(manifest, sort_keys=True, default=str)
    if path.is_file():
        old = json.loads(path.read_text())
        new = json.loads(text)
        differ = sorted(k for k in set(old) | set(new) if old.get(k) != new.get(k))
        if differ:
            output = getattr(writer, "root", None) or getattr(writer, "path", None)
            changes = ", ".join(f"{key} {_setting(old.get(key))} then, {_setting(new.get(key))} now" for key in differ)
            raise AugmentError(
                f"destination: {output} was started with other settings ({changes}) and resuming would mix "
                f"them in one dataset; write to a new output, or delete {output} (and {path.name}) to start over"
            )
        return
    with replaced_atomically(path) as tmp:
        tmp.write_text(text)


def job_lock_path(writer: Any) -> Path | None:
    """The lock file of a job on this output, beside :func:`job_manifest_path` (``.aimbot_job.lock``)."""
    manifest = job_manifest_path(writer)
    return None if manifest is None else manifest.with_suffix(".lock")


def check_destination_is_new_or_ours(writer: Any, *, allow_nonempty: bool = False) -> None:
    """Refuse a destination that already holds something no ``aimbot augment`` of this output started.

    The output is this job's own, and may be resumed, when its job manifest or lock file
    (:func:`job_manifest_path`, :func:`job_lock_path`) exists: a run of it started there, was killed
    or finished. Otherwise an existing HDF5 file, or a folder holding anything, is someone else's:
    writing there would count its demos as finished, merge them into the output, or replace and delete
    its files (a LeRobot dataset's episode files) while reporting success.

    Args:
        writer: the sink (its ``root`` or ``path`` is the destination).
        allow_nonempty: write into a non-empty folder anyway (``--allow-nonempty``); files at the output's
            own paths are then replaced. An HDF5 file is never taken over.

    Raises:
        aimbot.InputError: naming ``destination``, before anything is written.
    """
    from aimbot.errors import fail

    manifest, lock = job_manifest_path(writer), job_lock_path(writer)
    if any(path is not None and path.exists() for path in (manifest, lock)):
        return
    out = Path(getattr(writer, "root", None) or writer.path)
    mark = manifest.name if manifest is not None else "job record"
    if out.is_file():
        raise fail("destination", f"{out} already exists and no aimbot augment of this output started it (no {mark})",
                   "name a new file, or delete that one first")  # fmt: skip
    if out.is_dir() and not allow_nonempty and any(out.iterdir()):
        raise fail("destination", f"{out} is a folder that already holds files, and no aimbot augment of this output "
                   f"started it (no {mark})",
                   "name a new or empty folder, or pass --allow-nonempty to write into it anyway")  # fmt: skip


def columns_with_cues(metadata: Mapping[str, Any]) -> list[str]:
    """The RGB columns of a dataset that already carry AimBot cues: those an ``aimbot augment`` output
    records as drawn (``aimbot["cue_columns"]``); empty for a dataset no augment wrote.

    Outputs written before ``cue_columns`` existed give it through ``aimbot["image_layout"]``: its
    columns without their ``_raw`` copies.
    """
    record = metadata.get("aimbot")
    if not isinstance(record, Mapping):
        return []
    if isinstance(record.get("cue_columns"), list):
        return [str(key) for key in record["cue_columns"]]
    layouts = record.get("image_layout")
    keys = list(layouts) if isinstance(layouts, Mapping) else []
    suffix = record.get("raw_suffix") or RAW_SUFFIX
    return [
        key for key in keys if not (record.get("keep_raw") and key.endswith(suffix) and key[: -len(suffix)] in keys)
    ]


def check_source_without_cues(spec: Any, metadata: Mapping[str, Any]) -> None:
    """Refuse a spec whose RGB columns already carry AimBot cues (:func:`columns_with_cues`): drawing on
    them would stack a second set of cues on the first.

    Raises:
        aimbot.InputError: naming ``source``, the camera and the column.
    """
    from aimbot.errors import fail

    drawn = set(columns_with_cues(metadata))
    for name, cam in spec.cameras.items():
        if cam.rgb in drawn:
            raise fail("source", f"camera {name}'s column {cam.rgb!r} already carries AimBot cues (the dataset is an "
                       "aimbot augment output), and drawing again would stack a second set on them",
                       f"augment the original dataset, or its unaugmented copy {cam.rgb + RAW_SUFFIX!r} "
                       "(written with --keep-raw)")  # fmt: skip


def episode_task_name(task: AugmentTask) -> str:
    """The Ray task name of an episode's task (``ray list tasks``, the worker's process title)."""
    return f"augment_episode[{task.index}]"


def _setting(value: Any) -> str:
    """A short description of one job-manifest entry: a style by its name, cameras by theirs."""
    if isinstance(value, dict) and "parameters" in value:  # a style record
        return repr(value.get("name")) if value.get("name") else "a custom style"
    if isinstance(value, dict):
        return "cameras " + ", ".join(f"{k} ({v.get('kind')})" if isinstance(v, dict) else k for k, v in value.items())
    return repr(value)


def forget_empty_run(writer: Any, created: list[Path]) -> None:
    """Remove what a run that wrote no episode left: the job record and the folders it created.

    ``created`` lists the folders that did not exist before the run, deepest first; only empty
    ones are removed. Does nothing when the output holds a finished episode (it is resumable).
    """
    if writer.finished_episodes():
        return
    manifest = job_manifest_path(writer)
    if manifest is not None and manifest.is_file():
        manifest.unlink()
    for folder in created:
        try:
            folder.rmdir()
        except OSError:
            pass  # not empty or already gone


def _new_folders(writer: Any) -> list[Path]:
    """The writer's output folders that do not exist yet, deepest first (see :func:`forget_empty_run`)."""
    candidates: list[Path] = []
    manifest = job_manifest_path(writer)
    for path in (getattr(writer, "records", None), manifest.parent if manifest else None,
                 getattr(writer, "parts", None), getattr(writer, "root", None)):  # fmt: skip
        if path is None:
            continue
        for folder in (Path(path), *Path(path).parents):
            if folder.exists():
                break
            candidates.append(folder)
    return sorted(set(candidates), key=lambda p: len(p.parts), reverse=True)


def default_layout(writer: Any, spec: Any) -> Layout:
    """The layout a sink gets when none is named: LeRobot's feature names
    (:class:`aimbot.datasets.lerobot.LeRobotNames`) for a :class:`aimbot.datasets.lerobot.LeRobotWriter`, so that
    LeRobot's policies, statistics and editing tools take the output whatever the source's names; the source's
    names (:func:`same_layout`) for every other sink (HDF5 keeps robomimic's or LIBERO's own naming).

    Args:
        writer: the sink.
        spec: the source's :class:`aimbot.datasets.spec.Spec` (names the cameras).
    """
    from aimbot.datasets.lerobot import LeRobotNames, LeRobotWriter

    return LeRobotNames.for_spec(spec) if isinstance(writer, LeRobotWriter) else same_layout


def check_keep_raw(keep_raw: bool, layout: Layout) -> None:
    """Refuse ``keep_raw`` with LeRobot's naming (:class:`aimbot.datasets.lerobot.LeRobotNames`).

    LeRobot's policies take every image or video feature as an input camera, whatever its name, so a raw copy
    beside the augmented images would be a second camera of the same view.

    Raises:
        aimbot.InputError: naming ``keep_raw``.
    """
    from aimbot.datasets.lerobot import LeRobotNames
    from aimbot.errors import fail

    if keep_raw and isinstance(layout, LeRobotNames):
        raise fail("keep_raw", "LeRobot takes every image feature as a policy input camera, so the raw copy would be "
                   "a second camera of each view (LeRobot sinks name features as LeRobot does by default)",
                   "drop --keep-raw (for cues drawn at training time write the uncued dataset with aimbot "
                   "regenerate --format lerobot-v30), or pass --layout same to keep the source's names and the raw "
                   "copy")  # fmt: skip


def check_limit(limit: int | None) -> None:
    """Check a ``limit`` argument (None, or a positive number of episodes).

    Raises:
        aimbot.InputError: naming ``limit``.
    """
    import numbers

    from aimbot.errors import fail

    if limit is None:
        return
    if isinstance(limit, bool) or not isinstance(limit, numbers.Integral) or limit < 1:
        raise fail(
            "limit",
            f"must be an integer >= 1, got {limit!r}",
            "pass the number of episodes to process, or none for all",
        )


#: File suffixes of HDF5 outputs (what :func:`aimbot.datasets.inspect.open_dataset` reads back).
HDF5_SUFFIXES: tuple[str, ...] = (".hdf5", ".h5")


def check_output_path(path: str | os.PathLike[str], kind: str, *, source: str | os.PathLike[str] | None = None) -> None:
    """Check that ``path`` can take an output of ``kind`` before anything is written.

    Args:
        path: the output path.
        kind: ``"hdf5"`` (one ``.hdf5``/``.h5`` file) or ``"directory"`` (a LeRobot dataset, a LIBERO-HDF5
            folder).
        source: the input dataset; the output may not be it.

    Raises:
        aimbot.InputError: naming ``destination``: a wrong suffix for the format, a directory
            where a file goes (or the reverse), the source itself, a parent that is a file or not
            writable, or a name longer than the file system allows.
    """
    from aimbot.errors import fail
    from aimbot.io import writable_location

    out = Path(path)
    writable_location(out, "destination")  # no file above it, names within the limits, writable
    if source is not None and Path(source).resolve() == out.resolve():
        raise fail("destination", f"{out} is the source dataset", "write to a new output")
    if kind == "hdf5":
        if out.suffix.lower() not in HDF5_SUFFIXES:
            fix = f"name it {out.with_name(out.name + '.hdf5')}"
            raise fail("destination", f"{out} has no .hdf5 suffix, but the output is one HDF5 file", fix)
        if out.is_dir():
            raise fail("destination", f"{out} is a directory, but the output is one HDF5 file", "name a file")
    elif kind == "directory":
        if out.suffix.lower() in HDF5_SUFFIXES:
            fix = "use --format hdf5 for one HDF5 file, or name a directory"
            raise fail("destination", f"{out} is an HDF5 file name, but this format writes a directory "
                       "(LeRobot; libero-hdf5: one <task>_demo.hdf5 per task)", fix)  # fmt: skip
        if out.exists() and not out.is_dir():
            raise fail("destination", f"{out} is a file, but this format writes a directory", "name a directory")
    else:
        raise ValueError(f"kind: {kind!r} is not 'hdf5' or 'directory'")


def remove_stale_temporaries(writer: Any) -> list[Path]:
    """Delete temporary files a killed run left in the writer's output, and the files of episodes
    that have no finished record (``writer.discard_unfinished()`` where the writer has it); return
    what was removed. Only while no task writes to the output (the job holds its lock).

    Looks under the writer's ``root`` (LeRobot), its ``parts`` folder and beside its ``path``
    (HDF5) for names made by :func:`aimbot.datasets.episode.replaced_atomically`.
    """
    removed: list[Path] = list(getattr(writer, "discard_unfinished", list)())
    folders = [Path(p) for p in (getattr(writer, "root", None), getattr(writer, "parts", None)) if p is not None]
    for folder in folders:
        if folder.is_dir():
            for path in folder.rglob(".*"):
                if path.is_file() and is_temporary(path):
                    path.unlink()
                    removed.append(path)
    output = getattr(writer, "path", None)
    if output is not None and Path(output).parent.is_dir():
        for candidate in Path(output).parent.glob(f".{Path(output).stem}.*"):
            if candidate.is_file() and is_temporary(candidate):
                candidate.unlink()
                removed.append(candidate)
    return removed


def expected_episodes(
    reader: DatasetReader,
    spec: Any,
    indices: list[int],
    keep_raw: bool,
    layout: Layout,
    numbering: Mapping[int, int] | None = None,
) -> Iterator[tuple[int, dict[str, np.ndarray], set[str]]]:
    """Per episode (by output index): the output columns as they would be without augmentation, and
    the output keys the augmentation changes (found by mapping a marked copy of the images through
    ``layout``)."""
    from aimbot.datasets.lerobot import FRAME_COLUMNS

    numbering = numbering or {}
    for index in indices:
        episode = reader.read_episode(index)
        plain = layout(output_columns(episode, spec, None, keep_raw)).columns
        marks = {camera.rgb: np.bitwise_not(episode.columns[camera.rgb]) for camera in spec.cameras.values()}
        marked = layout(output_columns(episode, spec, marks, keep_raw)).columns
        changed = {key for key, value in marked.items() if key not in plain or value is not plain[key]
                   and not np.array_equal(value, plain[key])}  # fmt: skip
        columns = {key: value for key, value in plain.items() if key not in FRAME_COLUMNS}
        yield numbering.get(index, index), columns, changed


def augment_dataset(
    reader: DatasetReader,
    writer: DatasetWriter,
    spec: Any,
    style: Any = None,
    *,
    workers: int | None = 1,
    engine: str = "local",
    ray_address: str | None = None,
    ray: Any = None,
    limit: int | None = None,
    keep_raw: bool = False,
    layout: Layout | None = None,
    progress: bool = True,
    verify: bool = True,
    output: str | os.PathLike[str] | None = None,
    extra_metadata: Mapping[str, Any] | None = None,
    task: str | None = None,
    allow_nonempty: bool = False,
) -> AugmentReport:
    """Augment every episode of ``reader`` into ``writer``; resumable, verified.

    Args:
        reader: the source (:class:`~aimbot.datasets.episode.DatasetReader`, picklable).
        writer: the sink (:class:`~aimbot.datasets.episode.DatasetWriter`, picklable).
        spec: a :class:`~aimbot.datasets.spec.Spec` or the path of a TOML spec file.
        style: an :class:`aimbot.Style`, an :class:`aimbot.CueStack`, a preset name or ``+``-combination
            (``"default+trajectory+chunk"``; a chunk cue needs the spec's ``[actions]``), or None (``"default"``).
        workers: worker processes (local) or CPUs of a local Ray instance; on a joined Ray
            cluster the number of episodes in flight (None: as many as the cluster's CPUs take).
        engine: ``"local"`` or ``"ray"``.
        ray_address: Ray cluster address (``engine="ray"``); None: ``$RAY_ADDRESS`` when set, else
            a local instance. Shorthand for ``ray=RayOptions(address=...)``.
        ray: :class:`aimbot.datasets.engines.RayOptions` (per-task CPUs, memory, resources, tasks
            in flight, retries, runtime_env, connect timeout).
        limit: process only the first ``limit`` episodes (a dry run; verified like a full run).
        keep_raw: also write the unaugmented images as ``<key>_raw``.
        layout: maps each augmented episode to the sink's columns (a picklable module-level
            function or :class:`aimbot.datasets.lerobot.LeRobotNames`, e.g.
            :func:`aimbot.datasets.lerobot.to_openpi_libero`); None: :func:`default_layout` (LeRobot's feature
            names for a LeRobot sink, the source's names otherwise); :func:`same_layout` keeps the source's names.
        progress: show a tqdm bar (episodes, frames/s, ETA).
        verify: read the output back independently after finalizing and check it.
        output: the output path for verification (default: the writer's ``root`` or ``path``).
        extra_metadata: more entries for the ``"aimbot"`` metadata record.
        task: language instruction for episodes whose source has none (default: the source's
            environment name, e.g. ``"Lift"``); episodes with their own instruction keep it.
        allow_nonempty: write into a destination folder that already holds files no augment of this
            output wrote (:func:`check_destination_is_new_or_ours`); a destination this job started is
            resumed either way.

    Returns:
        An :class:`AugmentReport`.

    Raises:
        aimbot.InputError: an argument is invalid (named; ``engine``, ``workers``, ``ray_address``,
            ``limit``, ``style``), the destination holds something no augment of this output started,
            or the spec's RGB columns already carry cues (:func:`check_source_without_cues`); all checked
            before anything is written.
        AugmentError: an episode failed (named with its key); finished episodes are kept, and a run
            that wrote no episode removes its job record, so it leaves nothing behind.
        aimbot.datasets.lock.OutputLockedError: another job is writing this output.
        aimbot.datasets.engines.EngineError: Ray does not answer at the address (before any write).
        aimbot.datasets.spec.SpecError: the spec does not fit the dataset (checked before any work).
        aimbot.datasets.verify.VerificationError: the written output does not match the source.
    """
    from aimbot.datasets.engines import RayOptions, check_engine_arguments, engine_session
    from aimbot.datasets.lock import output_lock
    from aimbot.datasets.spec import Spec, load_spec, validate_spec
    from aimbot.datasets.stacks import dataset_stack

    # Every argument is checked before anything is written, so a rejected run leaves nothing behind.
    ray_options = ray if ray is not None else RayOptions(address=ray_address)
    check_engine_arguments(engine, workers, ray_options.address)
    check_limit(limit)
    if not isinstance(spec, Spec):
        spec = load_spec(spec)
    if layout is None:
        layout = default_layout(writer, spec)
    check_keep_raw(keep_raw, layout)
    stack = dataset_stack(style, spec)  # a chunk cue without the spec's [actions] stops here
    style = stack if stack.extras else stack.style
    metadata = reader.metadata
    validate_spec(spec, reader.features(), metadata)
    check_source_without_cues(spec, metadata)
    check_task_for(writer, task, metadata)
    check_destination_is_new_or_ours(writer, allow_nonempty=allow_nonempty)
    indices = reader.episode_indices()
    # LeRobot numbers episodes 0..N-1; HDF5 sinks keep the source's demo numbers.
    numbering = output_numbering(indices) if writer_numbers_from_zero(writer) else {i: i for i in indices}
    if limit is not None:
        indices = indices[:limit]
    created = _new_folders(writer)  # before the lock file makes any of them
    with engine_session(engine, workers, ray_options):
        locked = False
        try:
            with output_lock(job_lock_path(writer)):
                locked = True
                return _augment_locked(
                    reader, writer, spec, style, metadata, indices, numbering, created, task=task,
                    keep_raw=keep_raw, layout=layout, workers=workers, engine=engine, ray=ray_options,
                    progress=progress, verify=verify, output=output, extra_metadata=extra_metadata,
                )  # fmt: skip
        except BaseException:
            if locked:  # never another job's output: only folders this run made, now free of the lock file
                forget_empty_run(writer, created)
            raise


def _augment_locked(
    reader: DatasetReader,
    writer: DatasetWriter,
    spec: Any,
    style: Any,
    metadata: Mapping[str, Any],
    indices: list[int],
    numbering: Mapping[int, int],
    created: list[Path],
    *,
    task: str | None,
    keep_raw: bool,
    layout: Layout,
    workers: int | None,
    engine: str,
    ray: Any,
    progress: bool,
    verify: bool,
    output: str | os.PathLike[str] | None,
    extra_metadata: Mapping[str, Any] | None,
) -> AugmentReport:
    """:func:`augment_dataset` after validation, connected to its engine and holding the output's lock."""
    import aimbot
    from aimbot.datasets.engines import progress_bar, run_tasks

    task_text = task if task is not None else default_task(metadata)
    remove_stale_temporaries(writer)
    check_job_manifest(writer, {"style": style_metadata(style), "spec_cameras": _spec_record(spec),
                                "keep_raw": keep_raw, "layout": getattr(layout, "__name__", repr(layout))})  # fmt: skip
    finished_outputs = writer.finished_episodes()
    finished = {i for i in indices if numbering[i] in finished_outputs}
    todo = [i for i in indices if i not in finished]
    tasks = [
        AugmentTask(reader, writer, spec, style, i, keep_raw, layout, metadata, numbering[i], task_text) for i in todo
    ]
    results: list[EpisodeResult] = []
    failure = None
    start = time.perf_counter()
    try:
        outcomes = run_tasks(augment_episode, tasks, engine=engine, workers=workers, ray=ray, name=episode_task_name)
        with progress_bar(len(tasks), progress, "augment") as bar:
            frames = 0
            try:
                for outcome in outcomes:
                    if outcome.error is not None:
                        failure = outcome
                        break
                    results.append(outcome.result)
                    frames += outcome.result.frames
                    bar.update(1)
                    elapsed = time.perf_counter() - start
                    bar.set_postfix_str(f"{frames / elapsed:.1f} frames/s" if elapsed > 0 else "")
            finally:
                outcomes.close()  # type: ignore[attr-defined]
                remove_stale_temporaries(writer)  # every task has stopped: what is left unfinished goes
    except BaseException:
        forget_empty_run(writer, created)
        raise
    seconds = time.perf_counter() - start
    if failure is not None:
        forget_empty_run(writer, created)
        error = failure.error
        assert error is not None  # a failure is an outcome with an error
        detail = task_failure_detail(error)
        # What is on disk, not what this loop saw: episodes running beside the failed one finish
        # (and are written) while the pool shuts down, after the loop has stopped listening.
        written_outputs = writer.finished_episodes()
        done = sorted(i for i in indices if numbering[i] in written_outputs)
        kept = (
            f"episodes {done} are written and kept; fix the input and run again to resume"
            if done
            else "no episode was written, nothing is kept; fix the input and run again"
        )
        if failure.lost:
            raise AugmentError(
                f"episode {failure.task.index} was not written: the engine lost its task ({failure.traceback})\n"
                f"(not an input error; episodes {done} are written and kept; check the workers/cluster and run "
                "the same command again to resume)"
            ) from error
        report = AugmentError(f"episode {failure.task.index} failed: {detail}\n({kept})")
        raise note_task_traceback(report, error, failure.traceback) from error
    record = {
        "version": aimbot.__version__,
        "style": style_metadata(style),
        "spec": str(spec.path) if spec.path is not None else spec.source,
        "cameras": _spec_record(spec),
        "keep_raw": keep_raw,
        "raw_suffix": RAW_SUFFIX if keep_raw else None,
        "source_format": metadata.get("format"),
        "drawable": drawable_record(spec, metadata, keep_raw, layout),
        "image_layout": output_image_layouts(spec, layout, keep_raw),
        "cue_columns": output_cue_columns(spec, layout),
        **dict(extra_metadata or {}),
    }
    writer.finalize({"aimbot": record})
    verified = None
    verify_start = time.perf_counter()
    if verify:
        target = output if output is not None else getattr(writer, "root", None) or getattr(writer, "path", None)
        if target is None:
            raise AugmentError("verify: the writer has no root/path; pass output= to verify the written dataset")
        verified = verify_output(
            reader, spec, Path(target), indices, numbering, keep_raw, layout,
            engine=engine, workers=workers, ray=ray, progress=progress,
        )  # fmt: skip
    cams = list(spec.cameras)
    mean_changed = {c: float(np.mean([r.changed_pixels[c] for r in results])) if results else 0.0 for c in cams}
    return AugmentReport(
        written=tuple(sorted(r.index for r in results)),
        skipped=tuple(i for i in indices if i in finished),
        frames=sum(r.frames for r in results),
        seconds=seconds,
        render_s=sum(r.render_s for r in results),
        task_s=sum(r.total_s for r in results),
        changed_pixels=mean_changed,
        verified=verified,
        startup_s=sum(r.startup_s for r in results),
        verify_s=time.perf_counter() - verify_start if verify else 0.0,
        cpu_s=sum(r.cpu_s for r in results),
        verify_cpu_s=verified.cpu_s if verified is not None else 0.0,
        undrawn_frames={c: sum(r.undrawn_frames.get(c, 0) for r in results) for c in cams},
    )


# --------------------------------------------------------------------------- verification


@dataclass(frozen=True)
class VerifyTask:
    """One verification task, picklable: consecutive source episodes whose output is read back
    independently and checked against the source (:func:`aimbot.datasets.verify.check_episodes`).

    Attributes:
        reader, spec, keep_raw, layout: as in :class:`AugmentTask`.
        output: the written dataset.
        indices: the source episode indices, ascending.
        numbering: source index -> output index for these episodes.
    """

    reader: Any
    spec: Any
    output: Path
    indices: tuple[int, ...]
    numbering: Mapping[int, int]
    keep_raw: bool
    layout: Layout


def verify_episodes(task: VerifyTask) -> Any:
    """Check one :class:`VerifyTask`'s episodes (the unit of work of the verification on every engine);
    returns its :class:`~aimbot.datasets.verify.VerifyReport` (problems listed, not raised)."""
    from aimbot.datasets.verify import check_episodes

    cpu_start = time.process_time()
    changed: dict[int, set[str]] = {}

    def expected() -> Iterator[tuple[int, dict[str, np.ndarray]]]:
        for index, columns, keys in expected_episodes(
            task.reader, task.spec, list(task.indices), task.keep_raw, task.layout, task.numbering
        ):
            changed[index] = keys
            yield index, columns

    report = check_episodes(task.output, expected(), changed, episodes=[task.numbering[i] for i in task.indices])
    return dataclasses.replace(report, cpu_s=time.process_time() - cpu_start)


def verify_task_name(task: VerifyTask) -> str:
    """The Ray task name of a verification task (``ray list tasks``)."""
    first, last = task.indices[0], task.indices[-1]
    return f"verify_episodes[{first}]" if first == last else f"verify_episodes[{first}-{last}]"


#: Verification tasks per task the engine runs at once: enough to balance uneven episodes, few
#: enough that each task's fixed cost (opening files, seeking into a v3.0 video) stays small.
VERIFY_TASKS_PER_SLOT = 3


def verify_output(
    reader: DatasetReader,
    spec: Any,
    output: Path,
    indices: list[int],
    numbering: Mapping[int, int],
    keep_raw: bool,
    layout: Layout,
    *,
    engine: str = "local",
    workers: int | None = 1,
    ray: Any = None,
    progress: bool = False,
) -> Any:
    """Read the written ``output`` back independently and check it against the source, in parallel on
    the job's engine: the episodes are split into consecutive runs (:class:`VerifyTask`), each checked
    by :func:`verify_episodes` in a worker (local spawned processes or Ray tasks, as many in flight as
    the episodes' tasks were); one task in this process with one local worker. Linear in the dataset's
    size: each file is read once (a v3.0 video by each task from its first episode's keyframe on).

    Returns:
        The :class:`~aimbot.datasets.verify.VerifyReport`.

    Raises:
        aimbot.datasets.verify.VerificationError: listing every problem, as
            :func:`~aimbot.datasets.verify.verify_dataset` words them.
        AugmentError: a verification task was lost to the engine (the dataset itself is written).
    """
    from aimbot.datasets.engines import parallelism, progress_bar, run_tasks
    from aimbot.datasets.verify import finish_verification

    output = Path(os.path.abspath(output))  # workers run elsewhere (a Ray worker in its raylet's directory)
    slots = parallelism(engine, workers, ray) if engine == "ray" or (workers or 1) > 1 else 1
    count = max(1, min(len(indices), slots * VERIFY_TASKS_PER_SLOT if slots > 1 else 1))
    runs = [run.tolist() for run in np.array_split(np.asarray(indices, dtype=np.int64), count) if len(run)]
    tasks = [
        VerifyTask(reader, spec, output, tuple(run), {i: numbering.get(i, i) for i in run}, keep_raw, layout)
        for run in runs
    ]
    reports: dict[int, Any] = {}
    with progress_bar(len(indices), progress, "verify") as bar:
        outcomes = run_tasks(verify_episodes, tasks, engine=engine, workers=workers, ray=ray, name=verify_task_name)
        try:
            for outcome in outcomes:
                error = outcome.error
                if error is not None and outcome.lost:
                    raise AugmentError(
                        f"verification of episodes {list(outcome.task.indices)} did not run: the engine lost its "
                        f"task ({outcome.traceback})\n(the dataset is written and finalized; run the same command "
                        "again to verify it)"
                    ) from error
                if error is not None:
                    error.add_note(f"in verification task {verify_task_name(outcome.task)}:\n{outcome.traceback}")
                    raise error
                reports[outcome.task.indices[0]] = outcome.result
                bar.update(len(outcome.task.indices))
        finally:
            outcomes.close()  # type: ignore[attr-defined]
    ordered = [reports[task.indices[0]] for task in tasks]
    return finish_verification(output, ordered, [numbering.get(i, i) for i in indices])


# --------------------------------------------------------------------------- sinks by name

#: Sink formats of ``aimbot augment --format``.
SINK_FORMATS: tuple[str, ...] = ("lerobot-v21", "lerobot-v30", "libero-hdf5", "hdf5")
#: Output layouts of ``aimbot augment --layout``.
LAYOUTS: tuple[str, ...] = ("same", "lerobot", "openpi-libero")


def default_layout_name(sink_format: str) -> str:
    """The layout (:data:`LAYOUTS`) a sink format gets when none is named: ``"lerobot"`` for the LeRobot formats
    (LeRobot's own feature names, which its policies, statistics and editing tools expect), ``"same"`` for the
    HDF5 ones (robomimic's or LIBERO's own naming); as :func:`default_layout` for a writer."""
    return "lerobot" if sink_format.startswith("lerobot") else "same"


def open_sink(
    path: str | os.PathLike[str],
    sink_format: str,
    source_metadata: Mapping[str, Any],
    *,
    layout: str | None = None,
    images: str | None = None,
    source: str | os.PathLike[str] | None = None,
    libero_image_size: tuple[int, int] | None = (256, 256),
    spec: Any = None,
) -> tuple[DatasetWriter, Layout]:
    """The writer and layout function for a sink named as on the command line.

    Args:
        path: output directory (LeRobot; libero-hdf5: a folder of ``<task>_demo.hdf5``) or ``.hdf5`` file.
        sink_format: ``"lerobot-v21"``, ``"lerobot-v30"``, ``"libero-hdf5"`` (LIBERO keys, 256x256, one
            file per task, as OpenVLA's RLDS builders read them) or ``"hdf5"`` (robomimic keys, unchanged).
        source_metadata: the reader's metadata (``fps``, ``tasks``, HDF5 attributes to carry over).
        layout: ``"lerobot"`` (LeRobot's feature names ``observation.images.<cam>``,
            ``observation.images.<cam>_depth``, ``observation.state``, ``action``:
            :class:`aimbot.datasets.lerobot.LeRobotNames`; needs ``spec``), ``"same"`` (keep the source's keys,
            ``/`` included) or ``"openpi-libero"`` (openpi's LIBERO features ``image``, ``wrist_image``,
            ``state``, ``actions``); ``"lerobot"`` and ``"openpi-libero"`` for LeRobot sinks only. None:
            :func:`default_layout_name` (``"lerobot"`` for LeRobot sinks, ``"same"`` for HDF5 ones).
        images: LeRobot image storage, ``"video"`` or ``"image"`` (PNG); default ``"video"``, and
            ``"image"`` for ``openpi-libero`` (what openpi's LIBERO conversion writes).
        source: the input dataset's path; the output may not be it.
        spec: the source's :class:`aimbot.datasets.spec.Spec` (or its path), which names the cameras for
            ``layout="lerobot"`` (a LeRobot sink's default).
        libero_image_size: ``(height, width)`` the libero-hdf5 sink requires (OpenVLA's RLDS builders
            declare 256x256); None accepts any size.

    Raises:
        aimbot.InputError: an unknown format or layout, a layout or ``images`` the format cannot
            take, or a ``path`` that cannot take the format (see :func:`check_output_path`); all
            before anything is written.
    """
    from aimbot.errors import fail

    if sink_format not in SINK_FORMATS:
        raise fail("format", f"is {sink_format!r}", f"use one of {', '.join(SINK_FORMATS)}")
    if layout is None:
        layout = default_layout_name(sink_format)
    if layout not in LAYOUTS:
        raise fail("layout", f"is {layout!r}", f"use one of {', '.join(LAYOUTS)}")
    if layout == "lerobot" and spec is None:
        raise fail("spec", "layout 'lerobot' (a LeRobot sink's default) names features after the spec's cameras",
                   "pass the source's spec, or layout='same' to keep the source's names")  # fmt: skip
    if images not in (None, "video", "image"):
        raise fail("images", f"is {images!r}", "use video or image")
    if images is not None and not sink_format.startswith("lerobot"):
        raise fail(
            "images", f"is for LeRobot formats, not {sink_format}", "drop --images (HDF5 stores frames as arrays)"
        )
    # libero-hdf5 writes a folder of <task>_demo.hdf5 files (OpenVLA's RLDS builders read the task from the name)
    folder = sink_format.startswith("lerobot") or sink_format == "libero-hdf5"
    check_output_path(path, "directory" if folder else "hdf5", source=source)
    fps = float(source_metadata.get("fps") or 10.0)
    if sink_format.startswith("lerobot"):
        from aimbot.datasets.lerobot import (
            OPENPI_LIBERO_FORMAT,
            LeRobotFormat,
            LeRobotNames,
            LeRobotWriter,
            to_openpi_libero,
        )
        from aimbot.datasets.spec import Spec, load_spec

        version = "v2.1" if sink_format == "lerobot-v21" else "v3.0"
        if layout == "openpi-libero":
            fmt = dataclasses.replace(OPENPI_LIBERO_FORMAT, version=version, fps=fps, images=images or "image")  # type: ignore[arg-type]
            function: Layout = to_openpi_libero
        else:
            fmt = LeRobotFormat(version=version, fps=fps, images=images or "video")  # type: ignore[arg-type]
            function = same_layout
            if layout == "lerobot":
                function = LeRobotNames.for_spec(spec if isinstance(spec, Spec) else load_spec(spec))
        return LeRobotWriter(Path(path), fmt, tasks=list(source_metadata.get("tasks") or ())), function
    if layout != "same":
        raise fail("layout", f"{layout!r} needs a LeRobot format", "use --format lerobot-v21 or lerobot-v30")
    from aimbot.datasets.hdf5 import Hdf5Writer, LiberoHdf5Writer, to_libero_layout

    carried: dict[str, Any] = {}
    if source_metadata.get("format") == "hdf5":  # env_args, problem_info, ... of robomimic/LIBERO files
        skip = ("format", "fps", "tasks", "total", "aimbot")
        carried = {
            k: v for k, v in source_metadata.items() if k not in skip and isinstance(v, str | int | float | dict | list)
        }
    if sink_format == "libero-hdf5":
        return LiberoHdf5Writer(Path(path), data_attrs=carried, image_size=libero_image_size), to_libero_layout
    return Hdf5Writer(Path(path), layout="robomimic", data_attrs=carried), same_layout
