"""Open any supported dataset and describe it: ``aimbot inspect DATASET [--spec FILE]``."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from aimbot.datasets.episode import DatasetError, DatasetReader


def open_dataset(path: str | Path, argument: str = "dataset") -> Any:
    """Reader for ``path``: a LeRobot directory (``meta/info.json``) or a robomimic/LIBERO HDF5 file.

    Returns a :class:`~aimbot.datasets.hdf5.Hdf5Reader` or
    :class:`~aimbot.datasets.lerobot.LeRobotReader` (both :class:`DatasetReader`).

    Raises:
        DatasetError: naming ``argument`` when the path does not exist or is neither format.
        InputError: naming ``argument`` when a LeRobot ``meta/info.json`` is not a readable JSON object.
    """
    from aimbot.io import hdf5_file, read_json_object

    expected = "a robomimic/LIBERO .hdf5 file or a LeRobot dataset directory"
    path = Path(path)
    if path.is_dir():
        info = path / "meta" / "info.json"
        if not info.exists():
            raise DatasetError(f"{argument}: {path} is a directory without meta/info.json, not a LeRobot dataset; "
                               f"pass {expected}")  # fmt: skip
        features = read_json_object(info, argument, "LeRobot's meta/info.json (a JSON object)").get("features")
        if not isinstance(features, dict):
            raise DatasetError(f'{argument}: {info} has no "features" object; pass a LeRobot v2.1/v3.0 dataset')
        from aimbot.datasets.lerobot import LeRobotReader

        return LeRobotReader(path)
    if path.is_file():
        if path.suffix.lower() not in (".hdf5", ".h5", ".he5"):
            raise DatasetError(f"{argument}: {path} has an unknown dataset file type {path.suffix or '(none)'!r}; "
                               f"pass {expected}")  # fmt: skip
        from aimbot.datasets.hdf5 import Hdf5Reader

        return Hdf5Reader(hdf5_file(path, argument, expected))
    raise DatasetError(f"{argument}: {path}: no such file or directory; pass {expected}")


def describe(reader: DatasetReader) -> str:
    """A table of the reader's features (name, kind, dtype, per-frame shape) and its episode/frame
    counts."""
    indices = reader.episode_indices()
    length = getattr(reader, "episode_length", None)
    frames = sum(length(i) for i in indices) if length is not None else None
    meta = reader.metadata
    lines = [
        f"format:   {meta.get('format', '?')}",
        f"episodes: {len(indices)}",
        f"frames:   {frames if frames is not None else '?'}",
        f"fps:      {meta.get('fps', '?')}",
    ]
    tasks = meta.get("tasks") or []
    if tasks:
        lines.append(f"tasks:    {len(tasks)} (first: {tasks[0]!r})")
    features = reader.features()
    width = max([len(k) for k in features] + [7])
    lines.append("")
    lines.append(f"{'feature':<{width}}  {'kind':<8} {'dtype':<8} shape")
    for key, feat in features.items():
        extra = ""
        if feat.info.get("video.codec"):
            extra = f"  [{feat.info['video.codec']}/{feat.info.get('video.pix_fmt', '?')}]"
        lines.append(f"{key:<{width}}  {feat.kind:<8} {feat.dtype:<8} {feat.shape}{extra}")
    return "\n".join(lines)


def inspect_dataset(path: str | Path, spec_path: str | Path | None = None) -> tuple[str, list[str]]:
    """Describe the dataset at ``path`` and check the spec (if given) against it.

    Returns the report text and the spec problems (empty when the spec fits or none was given).
    """
    from aimbot.datasets.spec import check_spec, load_spec

    reader = open_dataset(path)
    text = describe(reader)
    problems: list[str] = []
    if spec_path is not None:
        spec = load_spec(spec_path)
        problems = check_spec(spec, reader.features(), reader.metadata)
        text += f"\n\nspec {spec_path}: " + ("OK" if not problems else f"{len(problems)} problem(s)")
        text += "".join(f"\n  {p}" for p in problems)
    return text, problems
