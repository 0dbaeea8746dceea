"""Open any supported dataset and describe it: ``aimbot inspect DATASET [--spec FILE]``."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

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


def check_image_layouts(reader: DatasetReader, spec: Any) -> tuple[list[str], list[str]]:
    """Self-check of each spec camera's image layout on the first episode, from depth + camera + EE.

    On frame 0 of the first episode (the robot at its start pose, gripper clear of the scene, as the
    evaluation's check), each camera's stored depth, its camera and the end-effector go through
    :func:`aimbot.sim.orientation.check_layout` (numpy only): the layout in which the projected gripper
    lands on the gripper must be the one the spec's ``orientation`` declares. Later frames are not used:
    with the gripper down at the table its sample points can fall beside the fingers, and a wrong layout
    can land on a surface at the same depth.

    Returns:
        ``(report lines, problems)``; each problem names the camera, the layout found and the
        ``orientation`` to declare.
    """
    from aimbot.datasets.spec import frame_inputs, layout_orientation, orientation_layout, reorient
    from aimbot.errors import InputError
    from aimbot.sim.orientation import check_layout

    indices = reader.episode_indices()
    if not indices or not spec.cameras:
        return ["image layout: not checked (no episode or no camera)"], []
    episode = reader.read_episode(indices[0])
    views, ee = frame_inputs(spec, episode, 0, reader.metadata)
    lines, problems = [], []
    for name, view in views.items():
        orientation = spec.cameras[name].orientation
        declared = orientation_layout(orientation)
        depth = reorient(np.asarray(view.depth, dtype=np.float64), orientation, channels=False)  # as stored
        if view.depth_scale is not None:
            depth = depth * view.depth_scale
        head = f"  {name}: declared {declared!r} ({orientation})"
        try:
            found = check_layout(depth, view.camera, ee, declared, where=f"cameras.{name}.orientation",
                                 how_to_declare=lambda f: f'set orientation = "{layout_orientation(f)}" '
                                 f"(images in layout {f!r})")  # fmt: skip
        except InputError as error:
            problems.append(f"{error} (episode {indices[0]}, frame 0)")
            lines.append(f"{head}, DISAGREES (see below)")
            continue
        lines.append(f"{head}, gripper lands in {' / '.join(repr(f) for f in found) or '-'}: "
                     + ("OK" if found else "undecided (gripper not in view)"))  # fmt: skip
    title = f"image layout (episode {indices[0]}, frame 0: end-effector projected onto the gripper in depth):"
    return [title, *lines], problems


def inspect_dataset(path: str | Path, spec_path: str | Path | None = None) -> tuple[str, list[str]]:
    """Describe the dataset at ``path`` and check the spec (if given) against it.

    Without ``spec_path``, an ``aimbot augment`` output's own spec (``aimbot["drawable"]["spec"]``) is
    used when it has one. With a spec that fits, also self-checks each camera's image layout
    (:func:`check_image_layouts`).
    Returns the report text and the problems (empty when the spec fits or none was given); a layout
    problem starts with ``cameras.<name>.orientation:`` and names the layout found.
    """
    from aimbot.datasets.spec import check_spec, load_spec, own_spec

    reader = open_dataset(path)
    text = describe(reader)
    problems: list[str] = []
    own = own_spec(reader.metadata) if spec_path is None else None
    if spec_path is not None or own is not None:
        # without --spec, an `aimbot augment` output is checked against the spec of its own columns
        spec = load_spec(spec_path) if spec_path is not None else own[0]  # type: ignore[index]
        name = spec.source
        problems = check_spec(spec, reader.features(), reader.metadata)
        text += f"\n\nspec {name}: " + ("OK" if not problems else f"{len(problems)} problem(s)")
        text += "".join(f"\n  {p}" for p in problems)
        if not problems:
            lines, problems = check_image_layouts(reader, spec)
            text += "\n\n" + "\n".join(lines) + "".join(f"\n  {p}" for p in problems)
    return text, problems


def write_spec_template(dataset: str | Path, out: str | Path) -> str:
    """Write the spec template of ``dataset`` (:func:`aimbot.datasets.template.spec_template`) to ``out``
    (a new ``.toml`` file, written atomically) and return the line that says so.

    Raises:
        InputError: naming ``--write-spec``: ``out`` exists, is not ``.toml`` or cannot be written.
    """
    from aimbot.datasets.template import spec_template
    from aimbot.errors import fail
    from aimbot.io import writable_location, write_output

    reader = open_dataset(dataset)
    path = Path(out)
    if path.suffix.lower() != ".toml":
        raise fail("--write-spec", f"{path} has the extension {path.suffix or '(none)'!r}", "name a .toml file")
    if path.exists():
        raise fail("--write-spec", f"{path} already exists", "name a new file (a template never overwrites a spec)")
    writable_location(path, "--write-spec")
    text, todos = spec_template(reader.features(), reader.metadata)

    def write(temporary: Path) -> None:
        temporary.write_text(text, encoding="utf-8")

    write_output(path, write, "--write-spec")
    todo_line = f"{todos} value(s) to fill in (TODO)" if todos else "nothing left to fill in"
    return f"wrote {path}: a spec template of {dataset}, {todo_line}; check the values marked guessed, then run " \
           f"aimbot inspect {dataset} --spec {path}"  # fmt: skip
