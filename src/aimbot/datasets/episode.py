"""The in-memory episode and the reader/writer interfaces every dataset format implements.

An :class:`Episode` is one demonstration held as per-frame numpy arrays (leading axis = frame).
Readers (:class:`DatasetReader`) yield episodes from a source dataset; writers
(:class:`DatasetWriter`) store them in a sink. Conventions for the arrays in ``Episode.columns``:

- RGB images: ``(T, H, W, 3)`` ``uint8``, RGB order, row 0 at the top (readers flip nothing; an
  image stored upside down, as robosuite/LIBERO HDF5 store them, is described by the spec's
  ``orientation`` and fixed there).
- Depth: ``(T, H, W)`` ``float32`` metres (z-depth), or the stored integer type with the unit given
  in the spec.
- Everything else (state, actions, poses, ...): ``(T, ...)`` numeric arrays, copied unchanged.

Writers are used by several worker processes at once, each with its own writer object built with the
same arguments: ``write_episode`` writes one episode to its own file(s) through a temporary name
and ``os.replace`` (so a killed worker never leaves a half-written episode), and ``finalize`` (called
once, in the parent, after all workers finished) merges the per-episode metadata into the
dataset-level files.
"""

from __future__ import annotations

import contextlib
import os
import uuid
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal, Protocol, runtime_checkable

import numpy as np

FeatureKind = Literal["image", "video", "depth", "numeric", "string"]

#: Suffix of the column that keeps the un-augmented images beside the augmented ones (keep-raw).
RAW_SUFFIX = "_raw"


def raw_key(key: str) -> str:
    """Column name for the raw (un-augmented) copy of image column ``key``: ``key + "_raw"``."""
    return key + RAW_SUFFIX


class DatasetError(ValueError):
    """A dataset is malformed. The message names the file, the episode and the key, and the fix."""


def dataset_error(where: str, episode: int | None, key: str | None, problem: str) -> DatasetError:
    """Build a :class:`DatasetError` whose message reads ``<where>: episode N, key 'k': problem``."""
    parts = [where]
    if episode is not None:
        parts.append(f"episode {episode}")
    if key is not None:
        parts.append(f"key {key!r}")
    return DatasetError(": ".join([", ".join(parts), problem]))


@dataclass(frozen=True)
class FeatureInfo:
    """Description of one per-frame feature of a dataset.

    Attributes:
        dtype: numpy dtype name of one frame's value (``"uint8"`` for images, ``"float32"`` ...).
        shape: per-frame shape (without the frame axis), e.g. ``(256, 256, 3)`` or ``(7,)``.
        kind: ``"image"`` (RGB stored as arrays or encoded still images), ``"video"`` (RGB stored
            as video), ``"depth"`` (depth map, any storage), ``"numeric"`` or ``"string"``.
        info: format-specific extras (codec, pixel format, depth quantisation, stored key, ...).
    """

    dtype: str
    shape: tuple[int, ...]
    kind: FeatureKind
    info: dict[str, Any] = field(default_factory=dict)


@dataclass
class Episode:
    """One demonstration.

    Attributes:
        index: episode index in the source dataset (``demo_N`` -> N, LeRobot ``episode_index``).
        columns: per-frame arrays keyed by feature name; all share the leading frame axis ``T``.
        task: language instruction, or None.
        attrs: per-episode metadata (robomimic ``model_file``/``init_state`` ...), JSON-able values
            or numpy arrays.
    """

    index: int
    columns: dict[str, np.ndarray]
    task: str | None = None
    attrs: dict[str, Any] = field(default_factory=dict)

    @property
    def length(self) -> int:
        """Number of frames ``T`` (0 for an episode without columns)."""
        for value in self.columns.values():
            return int(value.shape[0])
        return 0

    def check_lengths(self, where: str = "episode") -> None:
        """Raise :class:`DatasetError` naming the key whose frame count differs from the others."""
        lengths = {key: int(np.shape(value)[0]) if np.ndim(value) else -1 for key, value in self.columns.items()}
        if not lengths:
            return
        counts: dict[int, int] = {}
        for n in lengths.values():
            counts[n] = counts.get(n, 0) + 1
        majority = max(counts, key=lambda n: counts[n])
        for key, n in lengths.items():
            if n != majority:
                raise dataset_error(
                    where,
                    self.index,
                    key,
                    f"has {n} frames but the other columns have {majority}; "
                    "the episode is truncated or its columns are mismatched",
                )


@runtime_checkable
class DatasetReader(Protocol):
    """A source dataset, read one episode at a time."""

    def episode_indices(self) -> list[int]:
        """Indices of the episodes in the dataset, ascending."""
        ...

    def read_episode(self, index: int) -> Episode:
        """Load episode ``index`` fully into memory (images decoded to ``uint8`` RGB arrays).

        Raises:
            DatasetError: naming the episode and the key when data are missing, truncated,
                of mismatched length, or undecodable.
        """
        ...

    def features(self) -> dict[str, FeatureInfo]:
        """Per-frame features by name (the keys of ``Episode.columns``)."""
        ...

    @property
    def metadata(self) -> dict[str, Any]:
        """Dataset-level metadata: ``fps``, ``env_args``, ``tasks``, ``format`` and format extras."""
        ...


@runtime_checkable
class DatasetWriter(Protocol):
    """A sink dataset. Safe for concurrent ``write_episode`` calls from several processes on
    *different* episodes (each with its own writer object built with the same arguments)."""

    def finished_episodes(self) -> set[int]:
        """Indices of episodes fully written by earlier runs (skip them when resuming)."""
        ...

    def write_episode(self, episode: Episode) -> None:
        """Write one episode atomically (temporary file, then ``os.replace``)."""
        ...

    def finalize(self, extra_metadata: dict[str, Any]) -> None:
        """Write the dataset-level files (info, tasks, statistics) from all finished episodes.

        ``extra_metadata`` is stored verbatim (JSON) in the output's metadata, e.g.
        ``{"aimbot": {"style": ..., "version": ...}}``.
        """
        ...


@contextlib.contextmanager
def replaced_atomically(path: str | os.PathLike[str]) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; on success move it onto ``path`` with ``os.replace``.

    The temporary name keeps the suffix (``episode_000001.parquet`` ->
    ``.episode_000001.<random>.tmp.parquet``) so libraries that pick a format from the suffix (PyAV,
    pyarrow) still do. On an exception the temporary file is removed and ``path`` is untouched, so a
    killed or failing writer never leaves a half-written file under the final name.
    """
    final = Path(path)
    final.parent.mkdir(parents=True, exist_ok=True)
    tmp = final.with_name(f".{final.stem}.{uuid.uuid4().hex[:8]}.tmp{final.suffix}")
    try:
        yield tmp
        os.replace(tmp, final)
    finally:
        if tmp.exists():
            tmp.unlink()


def is_temporary(path: Path) -> bool:
    """True for the temporary files :func:`replaced_atomically` leaves behind after a kill."""
    return path.name.startswith(".") and ".tmp" in path.name
