"""LeRobot datasets (v2.1, what openpi reads, and v3.0), read and written at file level.

Written with pyarrow, PyAV and Pillow only (LeRobot itself is not a dependency).

v2.1 layout::

    meta/info.json            codebase_version "v2.1", fps, features, data_path, video_path, totals
    meta/episodes.jsonl       {"episode_index", "tasks": [str], "length"} per line
    meta/tasks.jsonl          {"task_index", "task"} per line
    meta/episodes_stats.jsonl {"episode_index", "stats": {feature: {min, max, mean, std, count}}}
    data/chunk-000/episode_000000.parquet       one episode per file
    videos/chunk-000/<key>/episode_000000.mp4   one video per episode and video key

v3.0 layout::

    meta/info.json            codebase_version "v3.0", data_path "data/chunk-{chunk_index:03d}/
                              file-{file_index:03d}.parquet", video_path "videos/{video_key}/chunk-..."
    meta/stats.json           aggregated statistics
    meta/tasks.parquet        columns task_index, task
    meta/episodes/chunk-000/file-000.parquet   one row per episode: episode_index, tasks, length,
                              data/chunk_index, data/file_index, dataset_from_index, dataset_to_index,
                              videos/<key>/{chunk_index, file_index, from_timestamp, to_timestamp},
                              meta/episodes/{chunk_index, file_index}, stats/<feature>/<stat>
    data/chunk-000/file-000.parquet             many episodes per file
    videos/<key>/chunk-000/file-000.mp4         many episodes per file, cut by timestamps

Frame columns of every parquet file: the features plus ``timestamp`` (float32 s), ``frame_index``,
``episode_index``, ``index`` (global frame index) and ``task_index`` (int64). Images are features of
dtype ``"image"`` (inline ``{bytes, path}`` structs holding PNG, or TIFF for depth) or ``"video"``
(mp4). Depth features carry ``info.is_depth_map = true``; depth videos are 12-bit log-quantised
HEVC ``gray12le`` with ``video.depth_min/depth_max/shift/use_log`` in the feature's ``info`` (see
:mod:`aimbot.datasets.video`); depth images are TIFF, float32 metres or uint16 millimetres.

Statistics are LeRobot's per-feature ``min``/``max``/``mean``/``std``/``count``; image statistics
are per channel, shape ``(3, 1, 1)``, on pixel values divided by 255 (depth: metres, not divided),
computed over all frames of the episode. LeRobot's optional quantiles (``q01`` ...) are not written.

Episode columns hold features by name; features of shape ``(1,)`` come back as ``(T,)``.
"""

from __future__ import annotations

import io
import json
import shutil
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np

from aimbot.datasets.episode import (
    DatasetError,
    Episode,
    FeatureInfo,
    dataset_error,
    replaced_atomically,
)
from aimbot.datasets.video import (
    DepthQuantization,
    VideoCodec,
    concat_videos,
    decode_depth,
    decode_rgb,
    encode_depth,
    encode_rgb,
)

FRAME_COLUMNS = ("timestamp", "frame_index", "episode_index", "index", "task_index")
#: What to do about an episode without a language instruction, which LeRobot 0.4 and 0.7 cannot load.
NO_TASK_FIX = "pass the instruction its episodes are for (aimbot augment --instruction TEXT; task= in Python)"
V21_DATA_PATH = "data/chunk-{episode_chunk:03d}/episode_{episode_index:06d}.parquet"
V21_VIDEO_PATH = "videos/chunk-{episode_chunk:03d}/{video_key}/episode_{episode_index:06d}.mp4"
V30_DATA_PATH = "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
V30_VIDEO_PATH = "videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4"
V30_EPISODES_PATH = "meta/episodes/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"


# ----------------------------------------------------------------------------------------------
# helpers shared by reader and writer


def _read_json(path: Path) -> Any:
    try:
        return json.loads(path.read_text())
    except FileNotFoundError as e:
        raise DatasetError(f"{path}: missing; not a LeRobot dataset (expected meta/info.json)") from e
    except json.JSONDecodeError as e:
        raise DatasetError(f"{path}: invalid JSON ({e})") from e


def _read_jsonl(path: Path) -> list[dict[str, Any]]:
    if not path.is_file():
        return []
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]


def _write_text(path: Path, text: str) -> None:
    with replaced_atomically(path) as tmp:
        tmp.write_text(text)


#: Where a v3.0 output keeps its dataset-level metadata (the ``aimbot`` record): in the ``info`` of its first
#: feature, under this key. LeRobot 0.6+ reads ``info.json`` into a fixed set of fields, warning about any other
#: top-level key and dropping it when it rewrites the file (``modify_tasks``, ``delete_episodes``), but keeps
#: every feature's ``info`` whole.
FEATURE_METADATA_KEY = "dataset_metadata"


def with_feature_metadata(info: Mapping[str, Any]) -> dict[str, Any]:
    """``info.json`` plus the dataset-level entries kept under :data:`FEATURE_METADATA_KEY` in its features' ``info``
    (a top-level entry of the same name wins)."""
    out = dict(info)
    for feature in (info.get("features") or {}).values():
        kept = (feature.get("info") or {}).get(FEATURE_METADATA_KEY) if isinstance(feature, Mapping) else None
        if isinstance(kept, Mapping):
            out = {**kept, **out}
    return out


def is_depth_feature(feature: Mapping[str, Any]) -> bool:
    """LeRobot's depth marker: ``info.is_depth_map`` or the legacy ``video.is_depth_map``."""
    info = feature.get("info") or {}
    video_info = feature.get("video_info") or {}
    return bool(info.get("is_depth_map") or info.get("video.is_depth_map") or video_info.get("video.is_depth_map"))


def feature_info(feature: Mapping[str, Any]) -> FeatureInfo:
    """A LeRobot ``info.json`` feature dict -> :class:`FeatureInfo`."""
    dtype = str(feature["dtype"])
    shape = tuple(int(n) for n in feature.get("shape") or ())
    info = dict(feature.get("info") or {})
    info["lerobot_dtype"] = dtype
    if dtype in ("video", "image"):
        kind = "depth" if is_depth_feature(feature) else dtype
        stored = "float32" if kind == "depth" else "uint8"
        return FeatureInfo(dtype=stored, shape=shape, kind=kind, info=info)  # type: ignore[arg-type]
    if dtype == "string":
        return FeatureInfo(dtype="str", shape=shape, kind="string", info=info)
    return FeatureInfo(dtype=dtype, shape=shape, kind="numeric", info=info)


def _decode_still(blob: bytes, depth: bool) -> np.ndarray:
    from PIL import Image

    with Image.open(io.BytesIO(blob)) as im:
        if depth:
            arr = np.asarray(im)
            return arr.astype(np.float32) * (0.001 if arr.dtype.kind in "ui" else 1.0)
        return np.asarray(im.convert("RGB"))


def _encode_still(image: np.ndarray, depth: bool) -> bytes:
    from PIL import Image

    buf = io.BytesIO()
    if depth:
        Image.fromarray(np.ascontiguousarray(image, dtype=np.float32)).save(buf, format="TIFF", compression="raw")
    else:
        Image.fromarray(np.ascontiguousarray(image)).save(buf, format="PNG", compress_level=1)
    return buf.getvalue()


def _column_to_numpy(column: Any, shape: tuple[int, ...]) -> np.ndarray:
    """A pyarrow (chunked) column of scalars or nested lists -> ``(T, *shape)`` numpy array."""
    import pyarrow as pa
    import pyarrow.compute as pc

    arr = column.combine_chunks() if isinstance(column, pa.ChunkedArray) else column
    n = len(arr)
    while pa.types.is_list(arr.type) or pa.types.is_fixed_size_list(arr.type) or pa.types.is_large_list(arr.type):
        arr = pc.list_flatten(arr)
    values = arr.to_numpy(zero_copy_only=False)
    per_frame = tuple(s for s in shape) if shape not in ((), (1,)) else ()
    return values.reshape((n, *per_frame)) if n else values.reshape((0, *per_frame))


def _arrow_type(dtype: np.dtype, ndim: int) -> Any:
    import pyarrow as pa

    t = pa.from_numpy_dtype(dtype)
    for _ in range(ndim):
        t = pa.list_(t)
    return t


def _hf_feature(feature: Mapping[str, Any]) -> dict[str, Any]:
    """The HF ``datasets`` feature JSON for a LeRobot feature (parquet schema metadata)."""
    dtype, shape = feature["dtype"], list(feature["shape"])
    if dtype == "image":
        return {"_type": "Image"}
    if shape == [1]:
        return {"dtype": dtype, "_type": "Value"}
    if len(shape) == 1:
        return {"feature": {"dtype": dtype, "_type": "Value"}, "length": shape[0], "_type": "Sequence"}
    return {"shape": shape, "dtype": dtype, "_type": f"Array{len(shape)}D"}


# ----------------------------------------------------------------------------------------------
# statistics


def _pixel_stats(values: np.ndarray, channels: int, scale: float) -> dict[str, np.ndarray]:
    """Per-channel min/max/mean/std of ``(T, H, W[, C])`` pixels times ``scale``, accumulated over
    chunks of frames in float64 (no full-size float copy of the episode)."""
    n = values.shape[0]
    lo = np.full(channels, np.inf)
    hi = np.full(channels, -np.inf)
    total = np.zeros(channels)
    squares = np.zeros(channels)
    for start in range(0, n, 16):
        x = values[start : start + 16].reshape(-1, channels).astype(np.float64)
        if scale != 1.0:
            x *= scale
        x[~np.isfinite(x)] = 0.0
        lo = np.minimum(lo, x.min(axis=0))
        hi = np.maximum(hi, x.max(axis=0))
        total += x.sum(axis=0)
        squares += np.einsum("ij,ij->j", x, x)
    count = values.size // channels
    mean = total / count
    std = np.sqrt(np.maximum(squares / count - mean * mean, 0.0))
    shape = (channels, 1, 1)
    return {"min": lo.reshape(shape), "max": hi.reshape(shape), "mean": mean.reshape(shape),
            "std": std.reshape(shape), "count": np.array([n])}  # fmt: skip


def _uint8_stats(values: np.ndarray) -> dict[str, np.ndarray]:
    """Exact per-channel statistics of uint8 images ``(T, H, W, C)`` on values / 255, from a
    256-bin histogram per channel (fast, no float copy)."""
    channels = values.shape[-1]
    levels = np.arange(256, dtype=np.float64) / 255.0
    stats: dict[str, list[float]] = {"min": [], "max": [], "mean": [], "std": []}
    for c in range(channels):
        hist = np.bincount(values[..., c].ravel(), minlength=256).astype(np.float64)
        present = np.nonzero(hist)[0]
        mean = float(hist @ levels / hist.sum())
        var = float(hist @ (levels - mean) ** 2 / hist.sum())
        stats["min"].append(levels[present[0]])
        stats["max"].append(levels[present[-1]])
        stats["mean"].append(mean)
        stats["std"].append(np.sqrt(var))
    out = {k: np.asarray(v).reshape(channels, 1, 1) for k, v in stats.items()}
    out["count"] = np.array([values.shape[0]])
    return out


def frame_stats(values: np.ndarray, kind: str) -> dict[str, np.ndarray]:
    """LeRobot statistics of one episode's column ``(T, ...)``.

    Images (``kind`` "image"/"video", ``(T, H, W, 3)`` uint8): per channel over frames and pixels,
    on values / 255, each stat shaped ``(3, 1, 1)``. Depth ``(T, H, W)``: one channel, metres,
    ``(1, 1, 1)``, non-finite values counted as 0. Numeric: over frames, per element. ``count`` is
    the number of frames, as in LeRobot.
    """
    if kind in ("image", "video") and values.dtype == np.uint8:
        return _uint8_stats(values)
    if kind in ("image", "video"):
        return _pixel_stats(values, values.shape[-1], 1.0 / 255.0)
    if kind == "depth":
        return _pixel_stats(values, 1, 1.0)
    x = values.astype(np.float64).reshape(values.shape[0], -1)
    shape = values.shape[1:] or (1,)
    return {
        "min": x.min(axis=0).reshape(shape),
        "max": x.max(axis=0).reshape(shape),
        "mean": x.mean(axis=0).reshape(shape),
        "std": x.std(axis=0).reshape(shape),
        "count": np.array([values.shape[0]]),
    }


def aggregate_stats(stats: Sequence[Mapping[str, Mapping[str, Any]]]) -> dict[str, dict[str, np.ndarray]]:
    """Combine per-episode statistics: count-weighted means, pooled variance, min of mins, ..."""
    out: dict[str, dict[str, np.ndarray]] = {}
    keys = {k for s in stats for k in s}
    for key in sorted(keys):
        items = [{n: np.asarray(v, dtype=np.float64) for n, v in s[key].items()} for s in stats if key in s]
        counts = np.stack([it["count"] for it in items]).astype(np.float64)
        means = np.stack([it["mean"] for it in items])
        w = counts.reshape((-1,) + (1,) * (means.ndim - 1))
        total = counts.sum()
        mean = (means * w).sum(axis=0) / total
        var = ((np.stack([it["std"] for it in items]) ** 2 + (means - mean) ** 2) * w).sum(axis=0) / total
        out[key] = {
            "min": np.min(np.stack([it["min"] for it in items]), axis=0),
            "max": np.max(np.stack([it["max"] for it in items]), axis=0),
            "mean": mean,
            "std": np.sqrt(var),
            "count": np.array([int(total)]),
        }
    return out


def tasks_table(tasks: Sequence[str]) -> Any:
    """v3.0 ``meta/tasks.parquet`` as LeRobot reads it: the task strings are the pandas index.

    LeRobot (0.4.x) loads the file with ``pandas.read_parquet`` and takes a frame's task as
    ``tasks.iloc[task_index].name``, the index label; with plain ``task_index, task`` columns that
    label is the row number, so every frame's task would come back as its index. The ``pandas``
    schema metadata marks column ``task`` as the index (named, so plain pyarrow readers see a
    ``task`` column too); ``task_index`` is the one data column.
    """
    import pyarrow as pa

    pandas_meta = {
        "index_columns": ["task"],
        "column_indexes": [
            {"name": None, "field_name": None, "pandas_type": "unicode", "numpy_type": "object",
             "metadata": {"encoding": "UTF-8"}},
        ],
        "columns": [
            {"name": "task_index", "field_name": "task_index", "pandas_type": "int64", "numpy_type": "int64",
             "metadata": None},
            {"name": "task", "field_name": "task", "pandas_type": "unicode", "numpy_type": "object",
             "metadata": None},
        ],
        "attributes": {},
        "creator": {"library": "pyarrow", "version": pa.__version__},
        "pandas_version": "2.2.3",
    }  # fmt: skip
    table = pa.table({"task_index": pa.array(range(len(tasks)), pa.int64()), "task": pa.array(tasks, pa.string())})
    return table.replace_schema_metadata({"pandas": json.dumps(pandas_meta)})


def _stats_json(stats: Mapping[str, Mapping[str, Any]]) -> dict[str, dict[str, Any]]:
    return {k: {n: np.asarray(v).tolist() for n, v in s.items()} for k, s in stats.items()}


# ----------------------------------------------------------------------------------------------
# reader


class LeRobotReader:
    """Read a LeRobot dataset directory in the v2.0/v2.1 or v3.0 layout.

    Args:
        root: the dataset directory (holding ``meta/info.json``).
        decode_videos: False leaves video features out of the episodes (fast inspection).
    """

    def __init__(self, root: str | Path, *, decode_videos: bool = True) -> None:
        self.root = Path(root).absolute()  # workers may run in another working directory
        self.info: dict[str, Any] = _read_json(self.root / "meta/info.json")
        self.version = str(self.info.get("codebase_version", "v2.1"))
        if not (self.version.startswith("v2") or self.version.startswith("v3")):
            raise DatasetError(f"{self.root}: codebase_version {self.version!r} is not v2.x or v3.0")
        self.decode_videos = decode_videos
        self._features = {k: feature_info(v) for k, v in self.info.get("features", {}).items()}
        self._episodes: dict[int, dict[str, Any]] = {}
        self._tasks: dict[int, str] = {}
        if self.version.startswith("v2"):
            for row in _read_jsonl(self.root / "meta/episodes.jsonl"):
                self._episodes[int(row["episode_index"])] = row
            for row in _read_jsonl(self.root / "meta/tasks.jsonl"):
                self._tasks[int(row["task_index"])] = str(row["task"])
        else:
            import pyarrow.parquet as pq

            for path in sorted((self.root / "meta/episodes").glob("chunk-*/file-*.parquet")):
                for row in pq.read_table(path).to_pylist():
                    self._episodes[int(row["episode_index"])] = row
            tasks_path = self.root / "meta/tasks.parquet"
            if tasks_path.is_file():
                for row in pq.read_table(tasks_path).to_pylist():
                    task = row.get("task", row.get("__index_level_0__"))
                    self._tasks[int(row["task_index"])] = str(task)
        if not self._episodes:
            raise DatasetError(f"{self.root}: no episodes listed in meta/ (episodes.jsonl or meta/episodes/)")

    def episode_indices(self) -> list[int]:
        """Episode indices listed in ``meta``, ascending."""
        return sorted(self._episodes)

    def features(self) -> dict[str, FeatureInfo]:
        """The features of ``info.json`` (including timestamp, frame_index, ...)."""
        return dict(self._features)

    def episode_length(self, index: int) -> int:
        """Frame count of episode ``index`` from the metadata (no data read)."""
        return int(self._episodes[index]["length"])

    @property
    def metadata(self) -> dict[str, Any]:
        """``info.json`` plus ``format``, ``tasks`` (by task index) and ``stats`` (if stored)."""
        meta = with_feature_metadata(self.info)
        meta["format"] = f"lerobot-{self.version}"
        meta["tasks"] = [self._tasks[i] for i in sorted(self._tasks)]
        stats_path = self.root / "meta/stats.json"
        if stats_path.is_file():
            meta["stats"] = _read_json(stats_path)
        return meta

    def _video_keys(self) -> list[str]:
        return [k for k, f in self._features.items() if f.info.get("lerobot_dtype") == "video"]

    def read_episode(self, index: int) -> Episode:
        """Read episode ``index`` (parquet rows plus decoded videos and stills).

        Raises:
            DatasetError: naming the episode and key for a missing file or column, mismatched
                lengths (parquet rows vs. ``length`` vs. video frames), or an undecodable video
                or image.
        """
        import pyarrow.parquet as pq

        where = str(self.root)
        if index not in self._episodes:
            raise dataset_error(where, index, None, "not listed in the dataset's meta/ episodes")
        row = self._episodes[index]
        chunks = int(self.info.get("chunks_size", 1000))
        if self.version.startswith("v2"):
            rel = str(self.info.get("data_path", V21_DATA_PATH)).format(
                episode_chunk=index // chunks, episode_index=index
            )
        else:
            rel = str(self.info.get("data_path", V30_DATA_PATH)).format(
                chunk_index=int(row["data/chunk_index"]), file_index=int(row["data/file_index"])
            )
        path = self.root / rel
        if not path.is_file():
            raise dataset_error(where, index, None, f"data file {rel} is missing")
        try:
            # v3.0 files hold many episodes: let pyarrow skip row groups of other episodes.
            filters = [("episode_index", "=", index)] if self.version.startswith("v3") else None
            table = pq.read_table(path, filters=filters)
        except Exception as e:  # pyarrow raises ArrowInvalid/OSError for damaged files
            raise dataset_error(where, index, None, f"data file {rel} cannot be read ({e})") from e
        columns: dict[str, np.ndarray] = {}
        for key, feat in self._features.items():
            lr_dtype = feat.info["lerobot_dtype"]
            if lr_dtype == "video":
                continue
            if key not in table.column_names:
                raise dataset_error(where, index, key, f"column missing in {rel}")
            col = table[key]
            if lr_dtype == "image":
                depth = feat.kind == "depth"
                frames = []
                for t, cell in enumerate(col.to_pylist()):
                    blob = cell.get("bytes") if isinstance(cell, dict) else None
                    if blob is None and isinstance(cell, dict) and cell.get("path"):
                        blob = (self.root / cell["path"]).read_bytes()
                    try:
                        frames.append(_decode_still(blob, depth))  # type: ignore[arg-type]
                    except Exception as e:
                        raise dataset_error(where, index, key, f"frame {t}: image cannot be decoded ({e})") from e
                columns[key] = np.stack(frames) if frames else np.zeros((0, *feat.shape), np.uint8)
            elif lr_dtype == "string":
                columns[key] = np.asarray(col.to_pylist(), dtype=object)
            else:
                try:
                    columns[key] = _column_to_numpy(col, feat.shape)
                except ValueError as e:
                    raise dataset_error(where, index, key, f"values do not have shape {feat.shape} ({e})") from e
        expected = int(row.get("length", table.num_rows))
        if table.num_rows != expected:
            raise dataset_error(
                where,
                index,
                next(iter(columns), None),
                f"has {table.num_rows} rows in {rel} but the metadata says length {expected}; truncated",
            )
        if self.decode_videos:
            fps = float(self.info["fps"])
            for key in self._video_keys():
                columns[key] = self._read_video(index, row, key, expected, fps, chunks)
        task = None
        if "task_index" in columns and len(columns["task_index"]):
            task = self._tasks.get(int(columns["task_index"][0]))
        if task is None and row.get("tasks"):
            task = str(row["tasks"][0])
        extra = {k: v for k, v in row.items() if not k.startswith("stats/")}
        episode = Episode(index=index, columns=columns, task=task, attrs={"lerobot_episode": extra})
        episode.check_lengths(where)
        return episode

    def _read_video(
        self, index: int, row: Mapping[str, Any], key: str, length: int, fps: float, chunks: int
    ) -> np.ndarray:
        feat = self._features[key]
        template = str(
            self.info.get("video_path") or (V21_VIDEO_PATH if self.version.startswith("v2") else V30_VIDEO_PATH)
        )
        start = end = None
        if self.version.startswith("v2"):
            rel = template.format(episode_chunk=index // chunks, video_key=key, episode_index=index)
        else:
            prefix = f"videos/{key}/"
            try:
                rel = template.format(
                    video_key=key,
                    chunk_index=int(row[prefix + "chunk_index"]),
                    file_index=int(row[prefix + "file_index"]),
                )
                start = float(row[prefix + "from_timestamp"])
                end = float(row[prefix + "to_timestamp"])
            except KeyError as e:
                raise dataset_error(str(self.root), index, key, f"meta/episodes lacks {e}") from e
        path = self.root / rel
        if feat.kind == "depth":
            frames = decode_depth(
                path,
                DepthQuantization.from_info(feat.info),
                start_s=start,
                end_s=end,
                where=str(self.root),
                episode=index,
                key=key,
            )
        else:
            frames = decode_rgb(path, start_s=start, end_s=end, where=str(self.root), episode=index, key=key)
        if frames.shape[0] != length:
            raise dataset_error(
                str(self.root),
                index,
                key,
                f"video {rel} has {frames.shape[0]} frames for this episode, expected {length}",
            )
        return frames


# ----------------------------------------------------------------------------------------------
# writer


@dataclass(frozen=True)
class LeRobotFormat:
    """How a :class:`LeRobotWriter` stores things.

    Attributes:
        version: ``"v2.1"`` or ``"v3.0"``.
        fps: frames per second: the rate the data were recorded at (LIBERO: 20, its control rate).
        images: ``"video"`` (mp4, libx264/yuv420p) or ``"image"`` (inline PNG in the parquet, what
            openpi's ``convert_libero_data_to_lerobot.py`` produces).
        depth: ``"video"`` (12-bit HEVC gray12le) or ``"image"`` (inline float32 TIFF, metres).
        codec: RGB video settings.
        depth_quant: depth video quantisation.
        robot_type: ``info.json`` ``robot_type`` (openpi's LIBERO: ``"panda"``).
        names: per-feature ``names`` for ``info.json`` (e.g. ``{"state": ["state"]}``).
        chunks_size: files per chunk folder (LeRobot: 1000).
        data_file_mb, video_file_mb: v3.0 size limits of one data/video file.
    """

    version: Literal["v2.1", "v3.0"] = "v2.1"
    fps: float = 10.0
    images: Literal["video", "image"] = "video"
    depth: Literal["video", "image"] = "video"
    codec: VideoCodec = VideoCodec()
    depth_quant: DepthQuantization = DepthQuantization()
    robot_type: str | None = None
    names: Mapping[str, Any] = field(default_factory=dict)
    chunks_size: int = 1000
    data_file_mb: float = 100.0
    video_file_mb: float = 200.0


#: openpi's LIBERO features (examples/libero/convert_libero_data_to_lerobot.py), at LIBERO's true rate.
#: openpi's conversion labels its LIBERO data ``fps`` 10 although LIBERO records at its 20 Hz control rate;
#: openpi asks LeRobot for action chunks as ``t / fps`` offsets with timestamps ``frame / fps``, so the
#: samples are the same consecutive frames at either label, and 20 keeps time-based uses (playback,
#: replay at the control rate, mixing datasets by time) right. ``aimbot augment`` writes the source's rate.
OPENPI_LIBERO_FORMAT = LeRobotFormat(
    version="v2.1",
    fps=20.0,
    images="image",
    robot_type="panda",
    names={
        "image": ["height", "width", "channel"],
        "wrist_image": ["height", "width", "channel"],
        "state": ["state"],
        "actions": ["actions"],
    },
)


#: openpi's LIBERO image features and the LIBERO HDF5 columns they come from (turned 180 degrees).
OPENPI_LIBERO_IMAGES = (("image", "obs/agentview_rgb"), ("wrist_image", "obs/eye_in_hand_rgb"))


def to_openpi_libero(episode: Episode, *, rotate_180: bool = True) -> Episode:
    """Map a robomimic/LIBERO HDF5 episode to openpi's LIBERO features.

    ``image`` <- ``obs/agentview_rgb``, ``wrist_image`` <- ``obs/eye_in_hand_rgb`` (robomimic names
    are converted by :func:`aimbot.datasets.hdf5.to_libero_layout`), ``state`` (8,) float32 =
    ``ee_states`` (pos + axis-angle) + ``gripper_states`` (2), ``actions`` (7,) float32, each with a
    ``_raw`` twin when present. ``rotate_180`` turns the images right side up (LIBERO renders them
    upside down; OpenVLA's RLDS builder, which openpi's LIBERO data come from, rotates them by
    180 degrees). Other columns are dropped.
    """
    from aimbot.datasets.hdf5 import to_libero_layout

    lib = to_libero_layout(episode).columns
    where = "to_openpi_libero"
    cols: dict[str, np.ndarray] = {}
    for dst, src in OPENPI_LIBERO_IMAGES:
        for suffix in ("", "_raw"):
            if src + suffix in lib:
                img = lib[src + suffix]
                cols[dst + suffix] = np.ascontiguousarray(img[:, ::-1, ::-1]) if rotate_180 else img
        if dst not in cols:
            raise dataset_error(where, episode.index, src, "missing; needed for openpi's LIBERO features")
    for key in ("obs/ee_states", "obs/gripper_states", "actions"):
        if key not in lib:
            raise dataset_error(where, episode.index, key, "missing; needed for openpi's LIBERO features")
    cols["state"] = np.concatenate([lib["obs/ee_states"], lib["obs/gripper_states"]], axis=1).astype(np.float32)
    cols["actions"] = lib["actions"].astype(np.float32)
    return Episode(index=episode.index, columns=cols, task=episode.task, attrs=dict(episode.attrs))


#: LeRobot's own feature names (``lerobot.utils.constants``): what its policies classify as camera, state, action.
LEROBOT_IMAGES = "observation.images."
LEROBOT_STATE = "observation.state"
LEROBOT_ACTION = "action"


def _renamed(key: str, names: Mapping[str, str]) -> str | None:
    """:meth:`LeRobotNames.rename` with the spec's own ``names``."""
    if key in names:
        return names[key]
    if key.startswith("next_obs/"):
        return None
    if key in ("state", LEROBOT_STATE):
        return LEROBOT_STATE
    if key in ("actions", LEROBOT_ACTION):
        return LEROBOT_ACTION
    if key.startswith("obs/"):
        key = "observation." + key[len("obs/") :]
    return key.replace("/", ".")


@dataclass(frozen=True, eq=False)
class LeRobotNames:
    """Layout ``lerobot``: an episode's columns named the way LeRobot names features, whatever the source layout.

    - a spec camera ``<cam>``: RGB -> ``observation.images.<cam>``, depth -> ``observation.images.<cam>_depth``
      (LeRobot's depth naming; a depth feature is flagged ``is_depth_map``), a whole-column ``K`` / pose ->
      ``camera.<cam>.K`` / ``camera.<cam>.<pose>`` (outside ``observation.``: no policy takes them as state);
    - ``state`` -> ``observation.state``; without one, ``observation.state`` is the float32 concatenation of
      the columns the spec's end effector and gripper read (each also kept under its own name), the action
      column excepted (a gripper rule on the commanded action must not put the action into the state);
      ``actions`` -> ``action``;
    - every other column: ``obs/<x>`` -> ``observation.<x>``, other ``/`` -> ``.`` (LeRobot refuses ``/`` in a
      feature name); robomimic's ``next_obs/*`` (the next frame's observation, a copy) is dropped;
    - per-frame arrays of 2 or more axes (``K`` 3x3, poses 4x4) are stored flat (``(9,)``, ``(16,)``, row-major:
      LeRobot's statistics take one axis per frame); the spec reads either shape.

    Attributes:
        names: source column -> output feature, for the spec's columns (:meth:`for_spec`).
        state: source columns concatenated into ``observation.state`` when the source has no state column.
    """

    names: Mapping[str, str]
    state: tuple[str, ...] = ()
    __name__ = "to_lerobot_names"  # what a job's manifest records of its layout

    @classmethod
    def for_spec(cls, spec: Any) -> LeRobotNames:
        """The layout of a source described by ``spec`` (:class:`aimbot.datasets.spec.Spec`)."""
        from aimbot.datasets.spec import column_of

        names: dict[str, str] = {}
        for name, camera in spec.cameras.items():
            names[camera.rgb] = LEROBOT_IMAGES + name
            if not camera.depth.startswith("plane:"):
                names[camera.depth] = f"{LEROBOT_IMAGES}{name}_depth"
            for field_name in ("K", "cam_from_world", "world_from_cam", "ee_from_cam"):
                key = column_of(getattr(camera, field_name), whole=True)
                if key is not None:
                    names[key] = f"camera.{name}.{field_name}"
        ee, gripper = spec.end_effector, spec.gripper
        refs = [
            ee.position,
            ee.rotation,
            ee.pose,
            None if ee.joints is None else ee.joints.key,
            gripper.key,
            gripper.width,
        ]
        # A gripper rule on the commanded action (regenerated files: "actions[-1]") reads the action: a state
        # holding it would hand the policy its own target.
        actions = {column_of(spec.actions.key)} if spec.actions is not None else set()
        read = [k for k in (column_of(r) for r in refs) if k is not None]
        state = tuple(dict.fromkeys(k for k in read if k not in actions and _renamed(k, names) != LEROBOT_ACTION))
        return cls(names=names, state=state)

    def rename(self, key: str) -> str | None:
        """The output name of source column ``key``; None for a column the layout drops."""
        return _renamed(key, self.names)

    def __call__(self, episode: Episode) -> Episode:
        from aimbot.datasets.hdf5 import classify

        columns: dict[str, np.ndarray] = {}
        sources: dict[str, str] = {}
        for key, value in episode.columns.items():
            name = self.rename(key)
            if name is None:
                continue
            if name in columns:
                problem = f"and {sources[name]!r} would both be named {name!r}; rename one in the source"
                raise dataset_error("layout lerobot", episode.index, key, problem)
            value = np.asarray(value)
            flat = value.ndim > 2 and classify(name, value.dtype, tuple(value.shape[1:])) == "numeric"
            columns[name] = value.reshape(len(value), -1) if flat else value
            sources[name] = key
        if LEROBOT_STATE not in columns and self.state:
            parts = [np.asarray(episode.columns[k], dtype=np.float32).reshape(episode.length, -1) for k in self.state]
            columns[LEROBOT_STATE] = np.concatenate(parts, axis=1)
        return Episode(index=episode.index, columns=columns, task=episode.task, attrs=dict(episode.attrs))


class LeRobotWriter:
    """Write a LeRobot v2.1 or v3.0 dataset; one writer per worker process, same arguments.

    Each :meth:`write_episode` stores an episode in its own files (v2.1: the final parquet and mp4
    files; v3.0: a staging folder ``.staging/episode_NNNNNN/``), each via a temporary name and
    ``os.replace``, then a per-episode record ``meta/.episodes/episode_NNNNNN.json`` (length, task,
    features, statistics) that marks the episode finished. :meth:`finalize` (in one process) writes
    ``meta/``: task indices in order of first appearance, global frame ``index`` offsets (rewriting
    an episode's ``index``/``task_index`` columns where a worker could not know them), aggregated
    statistics, ``extra_metadata`` (:meth:`finalize`); v3.0 additionally packs
    the staged episodes into multi-episode parquet and mp4 files (videos concatenated without
    re-encoding).

    Args:
        root: output directory.
        fmt: :class:`LeRobotFormat` (storage choices, fps, names).
        tasks: known task strings in their index order (from the source), so workers write final
            ``task_index`` values directly.
        depth_keys: columns to store as depth features (default: float columns ``(T, H, W)`` whose
            name contains ``depth``).
        frame_offsets: global frame index of each episode's first frame, when known up front
            (e.g. the source's lengths, in episode order), so v2.1 workers write final ``index``
            values and ``finalize`` rewrites nothing; wrong or missing entries are fixed there.

    Episode columns: uint8 ``(T, H, W, 3)`` become image/video features; depth columns depth
    features; other arrays numeric features (names are kept, so non-image data are copied
    unchanged). ``timestamp``/``frame_index``/``episode_index``/``index``/``task_index`` are
    (re)generated.
    """

    #: LeRobot (and openpi's loader) expect ``episode_index`` 0..N-1 without gaps.
    numbers_episodes_from_zero = True
    #: LeRobot 0.4 and 0.7 load no dataset with an episode without a task: every episode needs an instruction.
    needs_task = True

    def __init__(
        self,
        root: str | Path,
        fmt: LeRobotFormat = LeRobotFormat(),
        *,
        tasks: Sequence[str] = (),
        depth_keys: Sequence[str] | None = None,
        frame_offsets: Mapping[int, int] | None = None,
    ) -> None:
        if fmt.version not in ("v2.1", "v3.0"):
            raise ValueError(f"fmt.version: {fmt.version!r} is not 'v2.1' or 'v3.0'")
        self.root = Path(root).absolute()  # workers may run in another working directory
        self.fmt = fmt
        self.tasks = list(tasks)
        self.frame_offsets = dict(frame_offsets or {})
        self.depth_keys = None if depth_keys is None else set(depth_keys)
        self.records = self.root / "meta/.episodes"

    # -- per-episode ----------------------------------------------------------------------------

    def _record(self, index: int) -> Path:
        return self.records / f"episode_{index:06d}.json"

    def _staging(self, index: int) -> Path:
        return self.root / ".staging" / f"episode_{index:06d}"

    def _kind(self, key: str, value: np.ndarray) -> str:
        from aimbot.datasets.hdf5 import classify

        if self.depth_keys is not None and key in self.depth_keys:
            return "depth"
        kind = classify(key, value.dtype, tuple(value.shape[1:]))
        if kind == "depth" and self.depth_keys is not None:
            return "numeric"
        return kind

    def finished_episodes(self) -> set[int]:
        """Episodes with a per-episode record (written by any earlier run)."""
        return {int(p.stem.split("_")[1]) for p in self.records.glob("episode_*.json")}

    def discard_unfinished(self) -> list[Path]:
        """Delete the files of episodes without a record (a task killed mid-episode); return them.

        Call only while no task writes to this output (v2.1: per-episode parquet and mp4 files;
        v3.0: the episode's staging folder).
        """
        finished = self.finished_episodes()
        removed: list[Path] = []
        if self.fmt.version == "v3.0":
            for folder in sorted((self.root / ".staging").glob("episode_*")):
                if folder.is_dir() and int(folder.name.split("_")[1]) not in finished:
                    removed.extend(p for p in folder.rglob("*") if p.is_file())
                    shutil.rmtree(folder, ignore_errors=True)
            return removed
        # Video keys may hold "/" (``obs/agentview_image``), so the videos are found at any depth.
        for path in [*self.root.glob("data/chunk-*/episode_*.parquet"), *(self.root / "videos").rglob("episode_*.mp4")]:
            number = path.stem.split("_")[-1]
            if number.isdigit() and int(number) not in finished:
                path.unlink(missing_ok=True)
                removed.append(path)
        return removed

    def _feature(self, key: str, value: np.ndarray, kind: str) -> dict[str, Any]:
        shape = list(value.shape[1:]) or [1]
        names = self.fmt.names.get(key)
        if kind == "image":
            storage = self.fmt.images
            info: dict[str, Any] = {}
            if storage == "video":
                # LeRobot 0.6+ writes the canonical is_depth_map (and migrates the legacy video.is_depth_map with a
                # warning); 0.3.x, which reads v2.1, wrote the legacy one.
                marker = "video.is_depth_map" if self.fmt.version == "v2.1" else "is_depth_map"
                info = {
                    "video.height": shape[0],
                    "video.width": shape[1],
                    **self.fmt.codec.info(),
                    marker: False,
                    "video.fps": self.fmt.fps,
                    "video.channels": 3,
                    "has_audio": False,
                }
            out = {"dtype": storage, "shape": shape, "names": names or ["height", "width", "channel"]}
            return {**out, "info": info} if info else out
        if kind == "depth":
            shape = [*shape[:2], 1]
            # Stored in metres (float32 TIFF, or quantised from metres): LeRobot 0.6+ converts to the unit a reader
            # asks for (millimetres by default) only where the unit is recorded.
            info = {"is_depth_map": True, "depth_unit": "m"}
            if self.fmt.depth == "video":
                info = {
                    "video.height": shape[0],
                    "video.width": shape[1],
                    "video.codec": "hevc",
                    "video.pix_fmt": "gray12le",
                    "video.fps": self.fmt.fps,
                    "video.channels": 1,
                    "has_audio": False,
                    **self.fmt.depth_quant.info(),
                    "depth_unit": "m",
                }
            return {
                "dtype": self.fmt.depth,
                "shape": shape,
                "names": names or ["height", "width", "channel"],
                "info": info,
            }
        return {"dtype": str(value.dtype), "shape": shape, "names": names}

    def write_episode(self, episode: Episode) -> None:
        """Write one episode's files atomically, then its record (see the class docstring)."""
        import pyarrow as pa
        import pyarrow.parquet as pq

        where = f"{self.root} (writing)"
        episode.check_lengths(where)
        n = episode.length
        if n == 0:
            raise dataset_error(where, episode.index, None, "has no frames")
        if episode.task is None:
            raise dataset_error(where, episode.index, None, f"has no language instruction; {NO_TASK_FIX}")
        index = episode.index
        fps = self.fmt.fps
        chunk = index // self.fmt.chunks_size
        features: dict[str, dict[str, Any]] = {}
        stats: dict[str, dict[str, Any]] = {}
        arrays: dict[str, Any] = {}
        for key, value in episode.columns.items():
            if key in FRAME_COLUMNS:
                continue
            value = np.asarray(value)
            kind = self._kind(key, value)
            feat = features[key] = self._feature(key, value, kind)
            if value.dtype != object:
                stats[key] = frame_stats(value, kind)
                if kind == "depth" and self.fmt.version == "v2.1" and "image" in key:
                    # LeRobot 0.3.x asserts (3, 1, 1) statistics on every feature whose name holds "image"
                    # (observation.images.<cam>_depth); it returns depth videos as 3 equal channels too.
                    stats[key] = {n: v if n == "count" else np.repeat(v, 3, axis=0) for n, v in stats[key].items()}
            if feat["dtype"] == "video":
                if self.fmt.version == "v2.1":
                    path = self.root / V21_VIDEO_PATH.format(episode_chunk=chunk, video_key=key, episode_index=index)
                else:
                    path = self._staging(index) / f"{key}.mp4"
                with replaced_atomically(path) as tmp:
                    if kind == "depth":
                        encode_depth(tmp, value, fps, self.fmt.depth_quant, gop=self.fmt.codec.gop,
                                     threads=self.fmt.codec.threads)  # fmt: skip
                    else:
                        encode_rgb(tmp, value, fps, self.fmt.codec)
            elif feat["dtype"] == "image":
                depth = kind == "depth"
                frames = value[..., 0] if depth and value.ndim == 4 else value
                arrays[key] = pa.array(
                    [
                        {
                            "bytes": _encode_still(f, depth),
                            "path": f"frame_{t:06d}.{'tiff' if depth else 'png'}",
                        }
                        for t, f in enumerate(frames)
                    ],
                    type=pa.struct([("bytes", pa.binary()), ("path", pa.string())]),
                )
            elif value.dtype == object:
                arrays[key] = pa.array([str(v) for v in value], type=pa.string())
                feat["dtype"] = "string"
            else:
                flat = value.reshape(n, -1) if value.ndim > 1 else value
                arr = pa.array(flat.ravel()) if value.ndim > 1 else pa.array(value)
                for size in reversed(value.shape[1:]):
                    arr = pa.ListArray.from_arrays(np.arange(0, len(arr) + 1, size, dtype=np.int32), arr)
                arrays[key] = arr
        task_index = self.tasks.index(episode.task) if episode.task in self.tasks else -1
        offset = int(self.frame_offsets.get(index, 0))
        std = {
            "timestamp": np.arange(n, dtype=np.float32) / np.float32(fps),
            "frame_index": np.arange(n, dtype=np.int64),
            "episode_index": np.full(n, index, dtype=np.int64),
            "index": np.arange(offset, offset + n, dtype=np.int64),  # checked by finalize
            "task_index": np.full(n, task_index, dtype=np.int64),
        }
        for key, value in std.items():
            arrays[key] = pa.array(value)
            features[key] = {"dtype": str(value.dtype), "shape": [1], "names": None}
            stats[key] = frame_stats(value, "numeric")
        table = pa.table(arrays)
        table = table.replace_schema_metadata(
            {"huggingface": json.dumps({"info": {"features": {k: _hf_feature(features[k]) for k in arrays}}})}
        )
        if self.fmt.version == "v2.1":
            data_path = self.root / V21_DATA_PATH.format(episode_chunk=chunk, episode_index=index)
        else:
            data_path = self._staging(index) / "data.parquet"
        with replaced_atomically(data_path) as tmp:
            pq.write_table(table, tmp)
        record = {
            "episode_index": index,
            "length": n,
            "task": episode.task,
            "features": features,
            "stats": _stats_json(stats),
            "index_offset": offset,
            "task_index": task_index,
        }
        _write_text(self._record(index), json.dumps(record))

    # -- dataset level --------------------------------------------------------------------------

    def _load_records(self) -> list[dict[str, Any]]:
        recs = [json.loads(p.read_text()) for p in sorted(self.records.glob("episode_*.json"))]
        if not recs:
            raise DatasetError(f"{self.root}: no finished episodes to finalize")
        return sorted(recs, key=lambda r: r["episode_index"])

    def _merged_features(self, recs: list[dict[str, Any]]) -> dict[str, dict[str, Any]]:
        features = recs[0]["features"]
        for r in recs[1:]:
            for key, feat in r["features"].items():
                ref = features.get(key)
                if ref is None or ref["shape"] != feat["shape"] or ref["dtype"] != feat["dtype"]:
                    raise dataset_error(
                        str(self.root),
                        r["episode_index"],
                        key,
                        f"feature {feat} differs from episode {recs[0]['episode_index']}'s {ref}",
                    )
            missing = set(features) - set(r["features"])
            if missing:
                raise dataset_error(str(self.root), r["episode_index"], sorted(missing)[0], "missing in this episode")
        return features

    def _task_indices(self, recs: list[dict[str, Any]]) -> list[str]:
        tasks = list(self.tasks)
        for r in recs:
            if r["task"] is not None and r["task"] not in tasks:
                tasks.append(r["task"])
        return tasks

    @staticmethod
    def _set_frame_indices(record: dict[str, Any], offset: int, task_index: int) -> None:
        """Record the final ``index`` offset and ``task_index`` and their statistics."""
        n = record["length"]
        record["index_offset"], record["task_index"] = offset, task_index
        record["stats"]["index"] = _stats_json({"i": frame_stats(np.arange(offset, offset + n), "numeric")})["i"]
        record["stats"]["task_index"] = _stats_json({"t": frame_stats(np.full(n, task_index), "numeric")})["t"]

    @staticmethod
    def _fix_columns(table: Any, offset: int, task_index: int) -> Any:
        """Set ``index`` to ``offset + frame_index`` and ``task_index``; None if already right."""
        import pyarrow as pa

        n = table.num_rows
        want_index = np.arange(offset, offset + n, dtype=np.int64)
        cur_index = table["index"].to_numpy()
        cur_task = table["task_index"].to_numpy()
        if np.array_equal(cur_index, want_index) and np.all(cur_task == task_index):
            return None
        table = table.set_column(table.column_names.index("index"), "index", pa.array(want_index))
        return table.set_column(
            table.column_names.index("task_index"),
            "task_index",
            pa.array(np.full(n, task_index, dtype=np.int64)),
        )

    def _info(
        self, features: dict[str, Any], recs: list[dict[str, Any]], n_tasks: int, extra: dict[str, Any]
    ) -> dict[str, Any]:
        n_episodes = len(recs)
        n_frames = sum(r["length"] for r in recs)
        last_chunk = max(r["episode_index"] for r in recs) // self.fmt.chunks_size
        n_videos = sum(1 for f in features.values() if f["dtype"] == "video")
        info: dict[str, Any] = {
            "codebase_version": self.fmt.version,
            "robot_type": self.fmt.robot_type,
            "total_episodes": n_episodes,
            "total_frames": n_frames,
            "total_tasks": n_tasks,
        }
        if self.fmt.version == "v2.1":
            info |= {
                "total_videos": n_videos * n_episodes,
                "total_chunks": last_chunk + 1,
                "chunks_size": self.fmt.chunks_size,
                "fps": self.fmt.fps,
                "splits": {"train": f"0:{n_episodes}"},
                "data_path": V21_DATA_PATH,
                "video_path": V21_VIDEO_PATH if n_videos else None,
            }
        else:
            info |= {
                "chunks_size": self.fmt.chunks_size,
                "data_files_size_in_mb": self.fmt.data_file_mb,
                "video_files_size_in_mb": self.fmt.video_file_mb,
                "fps": self.fmt.fps,
                "splits": {"train": f"0:{n_episodes}"},
                "data_path": V30_DATA_PATH,
                "video_path": V30_VIDEO_PATH if n_videos else None,
            }
        reserved = sorted(set(extra) & (set(info) | {"features"}))
        if reserved:
            raise DatasetError(f"extra_metadata: keys {reserved} are LeRobot's own info.json keys; rename them")
        if self.fmt.version == "v2.1" or not extra:
            return info | {"features": features} | extra
        anchor = next((k for k in features if k not in FRAME_COLUMNS), next(iter(features)))
        features = dict(features)
        feature = dict(features[anchor])
        feature["info"] = {**(feature.get("info") or {}), FEATURE_METADATA_KEY: extra}
        features[anchor] = feature
        return info | {"features": features}

    def finalize(self, extra_metadata: dict[str, Any]) -> None:
        """Write ``meta/`` for all finished episodes (and, v3.0, pack the staged episodes).

        ``extra_metadata`` (JSON-able) entries are stored verbatim, as :class:`Hdf5Writer` stores them as ``data``
        attributes (the job writes ``{"aimbot": {style, ...}}``): v2.1 as top-level ``info.json`` keys (LeRobot
        0.3.x keeps them); v3.0 in the ``info`` of the first feature under :data:`FEATURE_METADATA_KEY`, where
        LeRobot 0.6+ keeps them (:func:`with_feature_metadata` reads both).
        Idempotent: running it again after a kill completes the job.
        """
        recs = self._load_records()
        features = self._merged_features(recs)
        tasks = self._task_indices(recs)
        if self.fmt.version == "v2.1":
            self._finalize_v21(recs, features, tasks, extra_metadata)
        else:
            self._finalize_v30(recs, features, tasks, extra_metadata)

    def _finalize_v21(
        self, recs: list[dict[str, Any]], features: dict[str, Any], tasks: list[str], extra: dict[str, Any]
    ) -> None:
        import pyarrow.parquet as pq

        offset = 0
        for r in recs:
            i = r["episode_index"]
            task_index = tasks.index(r["task"]) if r["task"] is not None else 0
            if r["index_offset"] != offset or r["task_index"] != task_index:
                path = self.root / V21_DATA_PATH.format(episode_chunk=i // self.fmt.chunks_size, episode_index=i)
                table = pq.read_table(path)
                fixed = self._fix_columns(table, offset, task_index)
                if fixed is not None:
                    with replaced_atomically(path) as tmp:
                        pq.write_table(fixed, tmp)
                self._set_frame_indices(r, offset, task_index)
                _write_text(self._record(i), json.dumps(r))
            offset += r["length"]
        lines = [
            json.dumps(
                {
                    "episode_index": r["episode_index"],
                    "tasks": [r["task"]] if r["task"] is not None else [],
                    "length": r["length"],
                }
            )
            for r in recs
        ]
        _write_text(self.root / "meta/episodes.jsonl", "\n".join(lines) + "\n")
        _write_text(
            self.root / "meta/tasks.jsonl",
            "".join(json.dumps({"task_index": i, "task": t}) + "\n" for i, t in enumerate(tasks)),
        )
        _write_text(
            self.root / "meta/episodes_stats.jsonl",
            "".join(json.dumps({"episode_index": r["episode_index"], "stats": r["stats"]}) + "\n" for r in recs),
        )
        info = self._info(features, recs, len(tasks), extra)
        _write_text(self.root / "meta/info.json", json.dumps(info, indent=4))

    def _finalize_v30(
        self, recs: list[dict[str, Any]], features: dict[str, Any], tasks: list[str], extra: dict[str, Any]
    ) -> None:
        import pyarrow as pa
        import pyarrow.parquet as pq

        episodes_path = self.root / V30_EPISODES_PATH.format(chunk_index=0, file_index=0)
        old_rows: list[dict[str, Any]] = pq.read_table(episodes_path).to_pylist() if episodes_path.is_file() else []
        staged = [r for r in recs if (self._staging(r["episode_index"]) / "data.parquet").is_file()]
        staged_ids = {r["episode_index"] for r in staged}
        rows = [row for row in old_rows if row["episode_index"] not in staged_ids]
        video_keys = [k for k, f in features.items() if f["dtype"] == "video"]
        # Next free file indices (new episodes go to new files, as LeRobot does when resuming).
        next_data = 1 + max(
            (r["data/file_index"] + r["data/chunk_index"] * self.fmt.chunks_size for r in rows), default=-1
        )
        next_video = {
            k: 1
            + max(
                (
                    r[f"videos/{k}/file_index"] + r[f"videos/{k}/chunk_index"] * self.fmt.chunks_size
                    for r in rows
                    if f"videos/{k}/file_index" in r
                ),
                default=-1,
            )
            for k in video_keys
        }
        offset = max((r["dataset_to_index"] for r in rows), default=0)

        def chunk_file(n: int) -> tuple[int, int]:
            return n // self.fmt.chunks_size, n % self.fmt.chunks_size

        def groups(sizes: list[int], limit_mb: float) -> list[list[int]]:
            out: list[list[int]] = [[]]
            total = 0
            for j, size in enumerate(sizes):
                if out[-1] and total + size > limit_mb * 1e6:
                    out.append([])
                    total = 0
                out[-1].append(j)
                total += size
            return [g for g in out if g]

        new_rows: dict[int, dict[str, Any]] = {}
        data_sizes = [(self._staging(r["episode_index"]) / "data.parquet").stat().st_size for r in staged]
        for group in groups(data_sizes, self.fmt.data_file_mb):
            chunk_index, file_index = chunk_file(next_data)
            next_data += 1
            tables = []
            for j in group:
                r = staged[j]
                i = r["episode_index"]
                task_index = tasks.index(r["task"]) if r["task"] is not None else 0
                table = pq.read_table(self._staging(i) / "data.parquet")
                tables.append(self._fix_columns(table, offset, task_index) or table)
                self._set_frame_indices(r, offset, task_index)
                _write_text(self._record(i), json.dumps(r))
                new_rows[i] = {
                    "episode_index": i,
                    "tasks": [r["task"]] if r["task"] is not None else [],
                    "length": r["length"],
                    "data/chunk_index": chunk_index,
                    "data/file_index": file_index,
                    "dataset_from_index": offset,
                    "dataset_to_index": offset + r["length"],
                }
                offset += r["length"]
            # One row group per episode, so readers can skip the other episodes of the file.
            with (
                replaced_atomically(
                    self.root / V30_DATA_PATH.format(chunk_index=chunk_index, file_index=file_index)
                ) as tmp,
                pq.ParquetWriter(tmp, tables[0].schema) as out,
            ):
                for table in tables:
                    out.write_table(table.cast(tables[0].schema))
        for key in video_keys:
            parts = [self._staging(r["episode_index"]) / f"{key}.mp4" for r in staged]
            for group in groups([p.stat().st_size for p in parts], self.fmt.video_file_mb):
                chunk_index, file_index = chunk_file(next_video[key])
                next_video[key] += 1
                out = self.root / V30_VIDEO_PATH.format(video_key=key, chunk_index=chunk_index, file_index=file_index)
                with replaced_atomically(out) as tmp:
                    starts = concat_videos([parts[j] for j in group], tmp)
                for j, start in zip(group, starts, strict=True):
                    row = new_rows[staged[j]["episode_index"]]
                    row |= {
                        f"videos/{key}/chunk_index": chunk_index,
                        f"videos/{key}/file_index": file_index,
                        f"videos/{key}/from_timestamp": start,
                        f"videos/{key}/to_timestamp": start + staged[j]["length"] / self.fmt.fps,
                    }
        rows.extend(new_rows.values())
        by_id = {r["episode_index"]: r for r in recs}
        for row in rows:
            row["meta/episodes/chunk_index"], row["meta/episodes/file_index"] = 0, 0
            for feat, st in by_id[row["episode_index"]]["stats"].items():
                for name, value in st.items():
                    row[f"stats/{feat}/{name}"] = np.asarray(value, dtype=np.float64).tolist()
        rows.sort(key=lambda r: r["episode_index"])
        with replaced_atomically(episodes_path) as tmp:
            pq.write_table(pa.Table.from_pylist(rows), tmp)
        with replaced_atomically(self.root / "meta/tasks.parquet") as tmp:
            pq.write_table(tasks_table(tasks), tmp)
        stats = aggregate_stats([r["stats"] for r in recs])
        _write_text(self.root / "meta/stats.json", json.dumps(_stats_json(stats), indent=4))
        _write_text(
            self.root / "meta/info.json",
            json.dumps(self._info(features, recs, len(tasks), extra), indent=4),
        )
        for i in staged_ids:
            shutil.rmtree(self._staging(i), ignore_errors=True)
        try:
            (self.root / ".staging").rmdir()  # the packed dataset keeps no trace of its staging
        except OSError:
            pass  # absent, or still holding an episode another (running) job staged
