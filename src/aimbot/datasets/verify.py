"""Final verification of a written dataset with readers independent of aimbot's own.

The output is read back with h5py, pyarrow, Pillow and PyAV directly (not with
:mod:`aimbot.datasets.hdf5` / :mod:`aimbot.datasets.lerobot`), following the published layouts:
robomimic/LIBERO HDF5 (``data/demo_N/...``), LeRobot v2.1 (``meta/info.json`` path templates,
``meta/episodes.jsonl``, one parquet and one mp4 per episode) and LeRobot v3.0
(``meta/episodes/*.parquet`` rows with ``data/*`` and ``videos/<key>/*`` file indices and
timestamps, multi-episode files). :func:`verify_dataset` then checks, per episode, that

- the output has exactly the expected episodes;
- every column has the source's frame count;
- every column that the job did not change and that is stored losslessly (HDF5 arrays, parquet
  numbers, PNG images) equals the source exactly (same dtype and values);
- every video decodes, with the expected number of frames and frame size;

and raises :class:`VerificationError` listing every problem (episode and key) otherwise.
"""

from __future__ import annotations

import io
import json
from collections.abc import Callable, Collection, Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from aimbot.datasets.episode import DatasetError


class VerificationError(DatasetError):
    """The written dataset does not match its source; the message lists each episode and key."""


@dataclass(frozen=True)
class StoredColumn:
    """One column of one output episode as read back independently.

    Attributes:
        values: decoded per-frame values ``(T, ...)`` (RGB video: ``(T, H, W, 3)`` uint8; depth
            video: ``(T, H, W)`` 12-bit codes as uint16; PNG: uint8 RGB; TIFF: float32).
        lossless: whether the storage keeps values exactly (False for mp4 videos).
        source: the file it came from (for messages).
    """

    values: np.ndarray
    lossless: bool
    source: str


# --------------------------------------------------------------------------- independent readers


def read_hdf5(
    path: str | Path, episodes: Collection[int] | None = None
) -> Iterator[tuple[int, dict[str, StoredColumn]]]:
    """Yield ``(N, columns)`` for every ``data/demo_N`` of an HDF5 file (only those in ``episodes``
    when given), read with h5py."""
    import h5py

    with h5py.File(path, "r") as f:
        names = sorted((int(n.split("_")[1]), n) for n in f["data"] if n.startswith("demo_"))
        for index, name in names:
            if episodes is not None and index not in episodes:
                continue
            columns: dict[str, StoredColumn] = {}

            def visit(key: str, obj: Any, columns: dict[str, StoredColumn] = columns, name: str = name) -> None:
                if isinstance(obj, h5py.Dataset) and obj.ndim >= 1:
                    columns[key] = StoredColumn(obj[()], True, f"{path}:data/{name}/{key}")

            f["data"][name].visititems(visit)
            yield index, columns


def hdf5_attrs(path: str | Path) -> dict[str, Any]:
    """The ``data`` attributes of an HDF5 file (JSON strings parsed)."""
    import h5py

    out: dict[str, Any] = {}
    with h5py.File(path, "r") as f:
        for key, value in f["data"].attrs.items():
            if isinstance(value, bytes):
                value = value.decode()
            if isinstance(value, str) and value[:1] in "{[":
                try:
                    value = json.loads(value)
                except json.JSONDecodeError:
                    pass
            out[key] = value
    return out


def decode_video(path: str | Path, start_s: float | None = None, end_s: float | None = None) -> np.ndarray:
    """All frames of an mp4 with presentation time in ``[start_s, end_s)``, decoded with PyAV.

    RGB streams come back as ``(T, H, W, 3)`` uint8, gray (depth) streams as ``(T, H, W)`` uint16.

    Raises:
        DatasetError: the file is missing, cannot be opened or decoded, or has no frame in range.
    """
    video = SequentialVideo(path)
    try:
        return video.frames(start_s, end_s)
    finally:
        video.close()


class SequentialVideo:
    """One mp4 decoded front to back once, its frames handed out by time range (LeRobot v3.0 files
    hold many episodes one after the other): each :meth:`frames` call continues where the previous
    one stopped, so reading all episodes of a file costs one decode of it, not one per episode. The
    first range (and a range before the last one) starts at the keyframe at or before its start, so
    a reader of the file's later episodes (one verification task of several) does not decode the
    earlier ones; when the container's seek lands past the start, the file is decoded from its
    beginning instead (correct, just slower). FFmpeg decodes with its own threads. Frames come as
    :func:`decode_video` returns them.
    """

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self._container: Any = None
        self._frames: Iterator[Any] | None = None
        self._pending: Any = None  # a decoded frame past the previous range's end
        self._last_start = -np.inf
        self._half = 0.0
        self._gray = False

    def _open(self, seek_s: float = -np.inf) -> None:
        import av

        self.close()
        if not self.path.is_file():
            raise DatasetError(f"{self.path}: video file missing")
        try:
            self._container = av.open(str(self.path))
            stream = self._container.streams.video[0]
            stream.thread_type = "AUTO"
        except (av.error.FFmpegError, OSError, IndexError) as error:
            raise DatasetError(f"{self.path}: video cannot be decoded ({error})") from error
        self._gray = str(stream.codec_context.pix_fmt or "").startswith("gray")
        self._half = 0.5 / float(stream.average_rate or 30)
        if seek_s > 0 and stream.time_base:
            try:
                self._container.seek(int(seek_s / stream.time_base), stream=stream, backward=True, any_frame=False)
                self._frames = iter(self._container.decode(stream))
                first = next(self._frames, None)
            except (av.error.FFmpegError, OSError):
                first = None
            if first is not None and float(first.time or 0.0) <= seek_s + self._half:
                self._pending = first
                return
            self._open()  # the seek overshot (or failed): from the beginning
            return
        self._frames = iter(self._container.decode(stream))

    def frames(self, start_s: float | None = None, end_s: float | None = None) -> np.ndarray:
        """The frames with presentation time in ``[start_s, end_s)`` (as :func:`decode_video`).

        Raises:
            DatasetError: the file is missing, cannot be decoded, or has no frame in range.
        """
        import av

        start = -np.inf if start_s is None else float(start_s)
        if self._frames is None or start < self._last_start:
            self._open(seek_s=start)
        self._last_start = start
        out = []
        try:
            while True:
                frame = self._pending if self._pending is not None else next(self._frames, None)  # type: ignore[arg-type]
                self._pending = None
                if frame is None:
                    break
                t = float(frame.time or 0.0)
                if t < start - self._half:
                    continue
                if end_s is not None and t >= end_s - self._half:
                    self._pending = frame
                    break
                out.append(frame.to_ndarray(format="gray12le" if self._gray else "rgb24"))
        except (av.error.FFmpegError, OSError) as error:
            raise DatasetError(f"{self.path}: video cannot be decoded ({error})") from error
        if not out:
            raise DatasetError(f"{self.path}: video has no frames in [{start_s}, {end_s})")
        return np.stack(out)

    def close(self) -> None:
        """Close the file (a later :meth:`frames` call opens it again)."""
        if self._container is not None:
            self._container.close()
        self._container = self._frames = self._pending = None


def _arrow_to_numpy(column: Any, shape: list[int]) -> np.ndarray:
    import pyarrow as pa
    import pyarrow.compute as pc

    array = column.combine_chunks() if isinstance(column, pa.ChunkedArray) else column
    n = len(array)
    while pa.types.is_list(array.type) or pa.types.is_large_list(array.type) or pa.types.is_fixed_size_list(array.type):
        array = pc.list_flatten(array)
    values = array.to_numpy(zero_copy_only=False)
    per_frame = tuple(shape) if list(shape) not in ([], [1]) else ()
    return values.reshape((n, *per_frame))


def _decode_stills(column: Any, path: str) -> np.ndarray:
    from PIL import Image

    frames = []
    for item in column.to_pylist():
        with Image.open(io.BytesIO(item["bytes"])) as image:
            frames.append(np.asarray(image) if image.mode in ("F", "I;16", "I") else np.asarray(image.convert("RGB")))
    return np.stack(frames)


def _parquet_columns(table: Any, features: Mapping[str, Any], path: str) -> dict[str, StoredColumn]:
    out: dict[str, StoredColumn] = {}
    for key, feature in features.items():
        if feature["dtype"] == "video" or key not in table.column_names:
            continue
        if feature["dtype"] == "image":
            out[key] = StoredColumn(_decode_stills(table[key], path), True, path)
        elif feature["dtype"] == "string":
            out[key] = StoredColumn(np.asarray(table[key].to_pylist(), dtype=object), True, path)
        else:
            out[key] = StoredColumn(_arrow_to_numpy(table[key], feature.get("shape") or []), True, path)
    return out


def read_lerobot(
    root: str | Path, episodes: Collection[int] | None = None
) -> Iterator[tuple[int, dict[str, StoredColumn]]]:
    """Yield ``(episode_index, columns)`` of a LeRobot v2.1 or v3.0 dataset (only those in ``episodes``
    when given), read with pyarrow/PyAV.

    Raises:
        DatasetError: ``meta/info.json`` is missing or names an unknown ``codebase_version``.
    """
    root = Path(root)
    info = lerobot_info(root)
    version = str(info.get("codebase_version"))
    if version == "v2.1":
        yield from _read_v21(root, info, episodes)
    elif version == "v3.0":
        yield from _read_v30(root, info, episodes)
    else:
        raise DatasetError(f"{root}/meta/info.json: codebase_version {version!r} is not v2.1 or v3.0")


def lerobot_info(root: str | Path) -> dict[str, Any]:
    """``meta/info.json`` of a LeRobot dataset."""
    path = Path(root) / "meta" / "info.json"
    if not path.is_file():
        raise DatasetError(f"{path}: missing; not a finalized LeRobot dataset")
    return dict(json.loads(path.read_text()))


def _v21_episodes(root: Path) -> list[int]:
    path = root / "meta" / "episodes.jsonl"
    if not path.is_file():
        raise DatasetError(f"{path}: missing; not a finalized LeRobot v2.1 dataset")
    return [int(json.loads(line)["episode_index"]) for line in path.read_text().splitlines() if line]


def _read_v21(
    root: Path, info: dict[str, Any], episodes: Collection[int] | None
) -> Iterator[tuple[int, dict[str, StoredColumn]]]:
    import pyarrow.parquet as pq

    features = info["features"]
    chunks = int(info.get("chunks_size", 1000))
    for index in _v21_episodes(root):
        if episodes is not None and index not in episodes:
            continue
        chunk = index // chunks
        path = root / info["data_path"].format(episode_chunk=chunk, episode_index=index)
        columns = _parquet_columns(pq.read_table(path), features, str(path))
        for key, feature in features.items():
            if feature["dtype"] == "video":
                video = root / info["video_path"].format(episode_chunk=chunk, video_key=key, episode_index=index)
                columns[key] = StoredColumn(decode_video(video), False, str(video))
        yield index, columns


def _v30_rows(root: Path) -> list[dict[str, Any]]:
    """The ``meta/episodes`` rows of a v3.0 dataset by episode index."""
    import pyarrow.parquet as pq

    rows = []
    for path in sorted((root / "meta" / "episodes").glob("chunk-*/file-*.parquet")):
        rows.extend(pq.read_table(path).to_pylist())
    return sorted(rows, key=lambda r: r["episode_index"])


def _read_v30(
    root: Path, info: dict[str, Any], episodes: Collection[int] | None
) -> Iterator[tuple[int, dict[str, StoredColumn]]]:
    """Episodes in index order, each data and video file read once: LeRobot v3.0 files hold
    consecutive episodes, so one open data table and one :class:`SequentialVideo` per video key
    suffice. With ``episodes``, only their rows of a data file are read (the writer stores one row
    group per episode) and each video is decoded from the keyframe before the first one's start."""
    import pyarrow.parquet as pq

    features = info["features"]
    rows = [r for r in _v30_rows(root) if episodes is None or int(r["episode_index"]) in episodes]
    wanted = [int(r["episode_index"]) for r in rows]
    table: tuple[tuple[int, int], Any] | None = None
    videos: dict[str, tuple[tuple[int, int], SequentialVideo]] = {}  # per key: the file being read
    try:
        for row in rows:
            index = int(row["episode_index"])
            where = (int(row["data/chunk_index"]), int(row["data/file_index"]))
            data_file = root / info["data_path"].format(chunk_index=where[0], file_index=where[1])
            if table is None or table[0] != where:
                subset = None if episodes is None else [("episode_index", "in", wanted)]
                table = (where, pq.read_table(data_file, filters=subset))
            mask = np.asarray(table[1]["episode_index"].to_numpy()) == index
            columns = _parquet_columns(table[1].filter(mask), features, str(data_file))
            for key, feature in features.items():
                if feature["dtype"] != "video":
                    continue
                file = (int(row[f"videos/{key}/chunk_index"]), int(row[f"videos/{key}/file_index"]))
                if key not in videos or videos[key][0] != file:
                    if key in videos:
                        videos[key][1].close()
                    path = root / info["video_path"].format(video_key=key, chunk_index=file[0], file_index=file[1])
                    videos[key] = (file, SequentialVideo(path))
                video = videos[key][1]
                start, end = float(row[f"videos/{key}/from_timestamp"]), float(row[f"videos/{key}/to_timestamp"])
                columns[key] = StoredColumn(video.frames(start, end), False, str(video.path))
            yield index, columns
    finally:
        for _, video in videos.values():
            video.close()


def read_output(
    path: str | Path, episodes: Collection[int] | None = None
) -> Iterator[tuple[int, dict[str, StoredColumn]]]:
    """Independent reader for any output: an ``.hdf5``/``.h5`` file, a LeRobot directory, or a LIBERO-HDF5
    folder of ``<task>_demo.hdf5`` files (episodes of all files by ascending index); only the episodes in
    ``episodes`` when given (one verification task's share)."""
    import heapq

    p = Path(path)
    wanted = None if episodes is None else frozenset(episodes)
    if p.is_file() and p.suffix in (".hdf5", ".h5"):
        return read_hdf5(p, wanted)
    if (p / "meta" / "info.json").is_file():
        return read_lerobot(p, wanted)
    task_files = sorted(p.glob("*_demo.hdf5")) if p.is_dir() else []
    if task_files:
        return heapq.merge(*(read_hdf5(f, wanted) for f in task_files), key=lambda item: item[0])
    raise _not_an_output(p)


def _not_an_output(p: Path) -> DatasetError:
    return DatasetError(f"{p}: neither an HDF5 file, a finalized LeRobot dataset (meta/info.json) nor a folder of "
                        "<task>_demo.hdf5 files")  # fmt: skip


def output_episodes(path: str | Path) -> list[int]:
    """The episode indices an output holds, ascending, from its index alone (HDF5 group names, LeRobot
    ``meta/episodes``): no frame is read.

    Raises:
        DatasetError: the output is none of the formats of :func:`read_output`, or its index is missing.
    """
    import h5py

    p = Path(path)
    files = [p] if p.is_file() and p.suffix in (".hdf5", ".h5") else sorted(p.glob("*_demo.hdf5")) if p.is_dir() else []
    if (p / "meta" / "info.json").is_file():
        version = str(lerobot_info(p).get("codebase_version"))
        if version == "v2.1":
            return sorted(_v21_episodes(p))
        if version == "v3.0":
            return [int(r["episode_index"]) for r in _v30_rows(p)]
        raise DatasetError(f"{p}/meta/info.json: codebase_version {version!r} is not v2.1 or v3.0")
    if not files:
        raise _not_an_output(p)
    indices: list[int] = []
    for file in files:
        with h5py.File(file, "r") as f:
            indices.extend(int(n.split("_")[1]) for n in f["data"] if n.startswith("demo_"))
    return sorted(indices)


def output_metadata(path: str | Path) -> dict[str, Any]:
    """The output's dataset-level metadata: HDF5 ``data`` attributes or LeRobot ``info.json`` (with what v3.0 keeps
    in its features' ``info``: :func:`aimbot.datasets.lerobot.with_feature_metadata`)."""
    from aimbot.datasets.lerobot import with_feature_metadata

    p = Path(path)
    if p.is_dir() and (task_files := sorted(p.glob("*_demo.hdf5"))):
        return hdf5_attrs(task_files[0])  # LIBERO-HDF5 folder: every file has the same data attributes
    return hdf5_attrs(p) if p.is_file() else with_feature_metadata(lerobot_info(p))


# --------------------------------------------------------------------------- the check


@dataclass(frozen=True)
class VerifyReport:
    """What :func:`verify_dataset` checked.

    Attributes:
        episodes: episodes checked.
        frames: frames over all episodes.
        exact_columns: (episode, key) pairs compared value by value.
        decoded_videos: number of video streams decoded.
        problems: what did not match (empty when the output is right).
        cpu_s: CPU seconds of the checking processes, summed over the verification's tasks (0 when
            not measured, as in :func:`verify_dataset`); not compared: equal reports say the same checks.
    """

    episodes: int
    frames: int
    exact_columns: int
    decoded_videos: int
    problems: tuple[str, ...] = field(default=())
    cpu_s: float = field(default=0.0, compare=False)


def _same(a: np.ndarray, b: np.ndarray) -> bool:
    a, b = np.asarray(a), np.asarray(b)
    if a.dtype == object or b.dtype == object:
        return bool(a.shape[0] == b.shape[0] and all(str(x) == str(y) for x, y in zip(a, b, strict=True)))
    if a.dtype != b.dtype or a.size != b.size:
        return False
    flat_a, flat_b = a.reshape(len(a), -1), b.reshape(len(b), -1)
    return bool(np.array_equal(flat_a, flat_b, equal_nan=a.dtype.kind == "f"))


def _frame_shape(values: np.ndarray) -> tuple[int, ...]:
    shape = tuple(values.shape[1:])
    return shape[:-1] if len(shape) == 3 and shape[-1] == 1 else shape


def check_episodes(
    output: str | Path,
    expected: Iterable[tuple[int, Mapping[str, np.ndarray]]],
    changed: Mapping[int, Iterable[str]],
    *,
    episodes: Collection[int] | None = None,
    on_episode: Callable[[int], None] | None = None,
) -> VerifyReport:
    """Check the stored episodes against the expected ones; return what was found (does not raise).

    The unit of work of :func:`verify_dataset` and of one parallel verification task: reads
    ``output`` (only ``episodes`` when given, the indices ``expected`` yields) and compares each
    expected episode. Episodes the output holds beyond the expected ones are :func:`finish_verification`'s
    to report. A file that cannot be read ends the check with its message as the last problem.

    Args:
        output, expected, changed, on_episode: as :func:`verify_dataset`.
        episodes: the output episodes to read (None: all).

    Returns:
        A :class:`VerifyReport` whose ``problems`` list every mismatch (episode and key).
    """
    problems: list[str] = []
    exact = videos = frames = checked = 0
    stored_by_index: dict[int, dict[str, StoredColumn]] = {}
    try:
        stored_iter = read_output(output, episodes)
        for index, want in expected:
            while index not in stored_by_index:
                try:
                    got_index, got_columns = next(stored_iter)
                except StopIteration:
                    break
                stored_by_index[got_index] = got_columns
            got = stored_by_index.pop(index, None)
            if got is None:
                problems.append(f"episode {index}: missing in the output")
                continue
            checked += 1
            changed_keys = set(changed.get(index, ()))
            for key, values in want.items():
                values = np.asarray(values)
                where = f"episode {index}, key {key!r}"
                if key not in got:
                    problems.append(f"{where}: missing in the output")
                    continue
                column = got[key]
                n_want, n_got = len(values), len(column.values)
                if n_got != n_want:
                    problems.append(f"{where}: {n_got} frames in {column.source}, the source has {n_want}")
                    continue
                if not column.lossless:
                    videos += 1
                if column.values.ndim >= 3 and _frame_shape(column.values) != _frame_shape(values):
                    problems.append(f"{where}: frames of shape {column.values.shape[1:]}, expected {values.shape[1:]}")
                    continue
                if column.lossless and key not in changed_keys:
                    exact += 1
                    if not _same(column.values, values):
                        problems.append(
                            f"{where}: differs from the source ({column.source}); it must be copied unchanged"
                        )
            frames += len(next(iter(want.values()))) if want else 0
            if on_episode is not None:
                on_episode(index)
    except DatasetError as error:
        problems.append(str(error))
    return VerifyReport(checked, frames, exact, videos, tuple(problems))


def finish_verification(output: str | Path, reports: Sequence[VerifyReport], expected: Iterable[int]) -> VerifyReport:
    """Merge the reports of :func:`check_episodes` (in episode order; a problem several report is
    listed once), add the output's episodes that were not expected, and raise
    :class:`VerificationError` listing every problem.

    Args:
        output: the written dataset.
        reports: the checks of all expected episodes, in episode order.
        expected: every expected episode index.

    Returns:
        The merged :class:`VerifyReport` (no problems).
    """
    # Tasks sharing a v3.0 file that cannot be read each report it: the message counts once.
    problems = list(dict.fromkeys(problem for report in reports for problem in report.problems))
    try:
        extra = sorted(set(output_episodes(output)) - set(expected))
    except DatasetError as error:
        extra = []
        if str(error) not in problems:
            problems.append(str(error))
    if extra:
        problems.append(f"episodes {extra}: in the output but not expected (stale output from another source?)")
    report = VerifyReport(
        sum(r.episodes for r in reports),
        sum(r.frames for r in reports),
        sum(r.exact_columns for r in reports),
        sum(r.decoded_videos for r in reports),
        tuple(problems),
        sum(r.cpu_s for r in reports),
    )
    if problems:
        listed = "\n  ".join(problems[:50]) + ("\n  ..." if len(problems) > 50 else "")
        raise VerificationError(f"{output}: verification failed ({len(problems)} problems):\n  {listed}")
    return report


def verify_dataset(
    output: str | Path,
    expected: Iterable[tuple[int, Mapping[str, np.ndarray]]],
    changed: Mapping[int, Iterable[str]],
    *,
    on_episode: Callable[[int], None] | None = None,
) -> VerifyReport:
    """Check ``output`` against the expected episodes in this process; raise :class:`VerificationError`
    on any problem (the job splits the same check into parallel tasks: :func:`check_episodes`).

    Args:
        output: the written dataset (HDF5 file or LeRobot directory).
        expected: ``(episode_index, columns)`` with the columns the output must hold, as they would
            be written *without* augmentation (the source mapped to the output's names); generated
            lazily, one episode at a time.
        changed: per episode, the output keys the job changed (augmented images): they are
            checked for frame count, frame size and decodability, not values.
        on_episode: called with each verified episode index (progress).

    Returns:
        A :class:`VerifyReport`.
    """
    indices: list[int] = []

    def noted() -> Iterator[tuple[int, Mapping[str, np.ndarray]]]:
        for index, columns in expected:
            indices.append(index)
            yield index, columns

    remaining = noted()
    report = check_episodes(output, remaining, changed, on_episode=on_episode)
    for _ in remaining:  # after a file that cannot be read: the rest are expected, not extra
        pass
    return finish_verification(output, [report], indices)
