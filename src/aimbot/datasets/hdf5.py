"""robomimic / LIBERO HDF5 datasets: reader and writer.

Layout (robomimic, also used by LIBERO and by OpenVLA's regenerated LIBERO data)::

    data                      attrs: env_args (JSON), total; LIBERO: problem_info (JSON),
    |                                bddl_file_name, env_name, macros_image_convention, ...
    +- demo_0                 attrs: num_samples, model_file (MJCF XML); LIBERO: init_state
    |  +- states   (T, S)     flattened MuJoCo states
    |  +- actions  (T, A)
    |  +- rewards  (T,)   dones (T,)   robot_states (T, R) (LIBERO)
    |  +- obs/<key> (T, ...)  robomimic: agentview_image, robot0_eye_in_hand_image, robot0_eef_pos,
    |                         robot0_eef_quat (xyzw), robot0_gripper_qpos, ...
    |                         LIBERO/OpenVLA: agentview_rgb, eye_in_hand_rgb, ee_states, ee_pos,
    |                         ee_ori, gripper_states, joint_states
    +- demo_1 ...

Column names of an :class:`~aimbot.datasets.episode.Episode` are dataset paths relative to the demo
group (``"actions"``, ``"obs/agentview_image"``). ``next_obs`` (robomimic's shifted copy of
``obs``) is read like any other group. Depth and camera parameters, when present (source 2), are
ordinary columns such as ``obs/agentview_depth`` (T, H, W) and ``obs/agentview_cam_from_world``
(T, 4, 4); static parameters live in attributes (``data`` or ``demo_N`` attrs, e.g.
``agentview_K``) and are reached from a spec as ``attr:<name>``.

Images are stored as the simulator rendered them: robosuite/LIBERO images are upside down
(OpenGL's bottom-up row order); the spec's ``orientation`` describes that, the reader flips nothing.

The writer is safe for several processes: each episode goes to its own part file
``<output>.parts/demo_<N>.hdf5`` (atomic rename), and :meth:`Hdf5Writer.finalize` merges the parts
(and the demos of an earlier finalized output) into the single output file, again atomically.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path, PurePosixPath
from typing import Any, Literal

import numpy as np

from aimbot.datasets.episode import (
    DatasetError,
    Episode,
    FeatureInfo,
    dataset_error,
    replaced_atomically,
)

_DEPTH_HINTS = ("depth",)


def _demo_index(name: str) -> int | None:
    if not name.startswith("demo_"):
        return None
    try:
        return int(name[len("demo_") :])
    except ValueError:
        return None


def _decode_attr(value: Any) -> Any:
    """h5py attribute -> Python value; JSON strings are parsed (env_args, problem_info)."""
    if isinstance(value, bytes):
        value = value.decode("utf-8")
    if isinstance(value, str):
        text = value.strip()
        if text[:1] in "{[":
            try:
                return json.loads(text)
            except json.JSONDecodeError:
                return value
        return value
    if isinstance(value, np.generic):
        return value.item()
    return value


def _encode_attr(value: Any) -> Any:
    """Python value -> something h5py stores: dicts/lists as JSON strings, arrays unchanged."""
    if isinstance(value, dict | list | tuple) and not isinstance(value, np.ndarray):
        return json.dumps(value)
    if value is None:
        return "null"
    return value


def classify(name: str, dtype: np.dtype, frame_shape: tuple[int, ...]) -> str:
    """Feature kind from a column's name, dtype and per-frame shape.

    ``"image"`` for uint8 ``(H, W, 3)``; ``"depth"`` for ``(H, W)`` / ``(H, W, 1)`` arrays whose
    name contains ``depth``; ``"numeric"`` otherwise.
    """
    leaf = name.rsplit("/", 1)[-1].lower()
    if dtype == np.uint8 and len(frame_shape) == 3 and frame_shape[2] == 3:
        return "image"
    if any(h in leaf for h in _DEPTH_HINTS) and (
        len(frame_shape) == 2 or (len(frame_shape) == 3 and frame_shape[2] == 1)
    ):
        return "depth"
    return "numeric"


class Hdf5Reader:
    """Read a robomimic/LIBERO HDF5 file (see the module docstring for the layout).

    Args:
        path: the ``.hdf5`` file.
        group: top-level group holding the demos (``"data"``).

    The file is opened per call (readers are handed to worker processes).
    """

    def __init__(self, path: str | Path, group: str = "data") -> None:
        import h5py

        self.path = Path(path).absolute()  # workers may run in another working directory
        self.group = group
        if not self.path.is_file():
            raise DatasetError(f"{self.path}: no such HDF5 file")
        try:
            with h5py.File(self.path, "r") as f:
                if group not in f:
                    raise DatasetError(f"{self.path}: no {group!r} group; expected robomimic's data/demo_N")
                g = f[group]
                self._demos = sorted((i, name) for name in g.keys() if (i := _demo_index(name)) is not None)
                self._metadata = {k: _decode_attr(v) for k, v in g.attrs.items()}
                self._features = self._scan(g[self._demos[0][1]]) if self._demos else {}
        except OSError as e:
            raise DatasetError(f"{self.path}: not a readable HDF5 file ({e})") from e
        self._names = dict(self._demos)

    @staticmethod
    def _scan(demo: Any) -> dict[str, FeatureInfo]:
        import h5py

        out: dict[str, FeatureInfo] = {}

        def visit(name: str, obj: Any) -> None:
            if isinstance(obj, h5py.Dataset) and obj.ndim >= 1:
                shape = tuple(int(n) for n in obj.shape[1:])
                out[name] = FeatureInfo(
                    dtype=str(obj.dtype),
                    shape=shape,
                    kind=classify(name, obj.dtype, shape),  # type: ignore[arg-type]
                )

        demo.visititems(visit)
        return out

    def episode_indices(self) -> list[int]:
        """Demo indices ``N`` of ``data/demo_N``, ascending."""
        return [i for i, _ in self._demos]

    def episode_length(self, index: int) -> int:
        """Frame count of demo ``index`` (``num_samples`` attribute, else the first dataset's length)."""
        import h5py

        with h5py.File(self.path, "r") as f:
            demo = f[self.group][self._names[index]]
            if "num_samples" in demo.attrs:
                return int(demo.attrs["num_samples"])
            key = next(iter(self._features), None)
            return int(demo[key].shape[0]) if key is not None and key in demo else 0

    def features(self) -> dict[str, FeatureInfo]:
        """Features of the first demo (paths relative to the demo group)."""
        return dict(self._features)

    @property
    def metadata(self) -> dict[str, Any]:
        """``data`` attributes (JSON decoded) plus ``format``, ``fps`` and ``tasks``.

        ``fps`` is robosuite's ``control_freq`` from ``env_args["env_kwargs"]`` (20 if absent);
        ``tasks`` is LIBERO's ``problem_info["language_instruction"]`` when present.
        """
        meta = dict(self._metadata)
        env_args = meta.get("env_args")
        kwargs = env_args.get("env_kwargs", {}) if isinstance(env_args, dict) else {}
        meta.setdefault("fps", float(kwargs.get("control_freq", 20)))
        task = self._task()
        meta.setdefault("tasks", [task] if task else [])
        meta["format"] = "hdf5"
        return meta

    def _task(self) -> str | None:
        info = self._metadata.get("problem_info")
        if isinstance(info, dict) and isinstance(info.get("language_instruction"), str):
            return str(info["language_instruction"])
        return None

    def read_episode(self, index: int) -> Episode:
        """Read ``data/demo_<index>`` completely.

        Raises:
            DatasetError: the demo is missing, a feature of the first demo is missing here, a
                dataset cannot be read (truncated file), or column lengths disagree with each other
                or with the ``num_samples`` attribute.
        """
        import h5py

        where = str(self.path)
        if index not in self._names:
            raise dataset_error(where, index, None, f"no group {self.group}/demo_{index} in the file")
        name = self._names[index]
        columns: dict[str, np.ndarray] = {}
        try:
            with h5py.File(self.path, "r") as f:
                demo = f[self.group][name]
                attrs = {k: _decode_attr(v) for k, v in demo.attrs.items()}
                present = self._scan(demo)
                for key in self._features:
                    if key not in present:
                        raise dataset_error(where, index, key, "missing in this demo (present in the first demo)")
                for key in present:
                    try:
                        columns[key] = demo[key][()]
                    except (OSError, RuntimeError, ValueError) as e:
                        raise dataset_error(where, index, key, f"cannot be read ({e}); the file is truncated") from e
        except OSError as e:
            raise dataset_error(where, index, None, f"cannot be read ({e})") from e
        episode = Episode(index=index, columns=columns, task=attrs.pop("task", None) or self._task(), attrs=attrs)
        episode.check_lengths(where)
        n = attrs.get("num_samples")
        if isinstance(n, int) and columns and episode.length != n:
            key = next(iter(columns))
            raise dataset_error(where, index, key, f"has {episode.length} frames but num_samples says {n}; truncated")
        return episode


def _quat_xyzw_to_axis_angle(quat: np.ndarray) -> np.ndarray:
    """``(T, 4)`` xyzw quaternions -> ``(T, 3)`` axis-angle, as robosuite's ``quat2axisangle``
    computes it (angle ``2 acos(w)``, which OpenVLA's LIBERO ``ee_states`` use)."""
    q = np.asarray(quat, dtype=np.float64)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    w = np.clip(q[:, 3], -1.0, 1.0)
    den = np.sqrt(1.0 - w * w)
    angle = 2.0 * np.arccos(w)
    safe = den > 1e-12
    out = np.zeros((q.shape[0], 3))
    out[safe] = q[safe, :3] * (angle[safe] / den[safe])[:, None]
    return out


#: robomimic observation names -> LIBERO/OpenVLA names (what OpenVLA's RLDS builder reads).
LIBERO_OBS_NAMES = {
    "obs/agentview_image": "obs/agentview_rgb",
    "obs/robot0_eye_in_hand_image": "obs/eye_in_hand_rgb",
    "obs/robot0_joint_pos": "obs/joint_states",
    "obs/robot0_gripper_qpos": "obs/gripper_states",
}


def to_libero_layout(episode: Episode) -> Episode:
    """Rename robomimic columns to the LIBERO-format HDF5 keys OpenVLA's RLDS builders read.

    ``obs/agentview_rgb``, ``obs/eye_in_hand_rgb``, ``obs/joint_states``, ``obs/gripper_states``
    come from the robomimic names in :data:`LIBERO_OBS_NAMES` (plus ``_raw`` copies, see
    ``keep_raw``); ``obs/ee_pos`` (T, 3), ``obs/ee_ori`` (T, 3, axis-angle) and
    ``obs/ee_states`` (T, 6) are derived from ``obs/robot0_eef_pos`` and ``obs/robot0_eef_quat``
    (xyzw) when missing, as OpenVLA's ``regenerate_libero_dataset.py`` does; so is ``robot_states``
    (T, 9) = gripper qpos (2), eef position (3), eef quaternion xyzw (4), LIBERO's definition.
    ``rewards`` and ``dones`` become LIBERO's: uint8, 0 except 1 at the last step (a demonstration
    ends in success). Columns already in LIBERO naming and all other columns are kept.
    ``next_obs/*`` is dropped (LIBERO has none).
    """
    cols: dict[str, np.ndarray] = {}
    for key, value in episode.columns.items():
        if key.startswith("next_obs/"):
            continue
        base, raw = (key[: -len("_raw")], "_raw") if key.endswith("_raw") else (key, "")
        cols[LIBERO_OBS_NAMES.get(base, base) + raw] = value
    pos, quat = cols.get("obs/robot0_eef_pos"), cols.get("obs/robot0_eef_quat")
    if "obs/ee_states" not in cols and pos is not None and quat is not None:
        ori = _quat_xyzw_to_axis_angle(quat).astype(pos.dtype)
        cols["obs/ee_pos"], cols["obs/ee_ori"] = pos, ori
        cols["obs/ee_states"] = np.concatenate([pos, ori], axis=1)
    qpos = cols.get("obs/gripper_states")
    if "robot_states" not in cols and qpos is not None and pos is not None and quat is not None:
        cols["robot_states"] = np.concatenate([qpos, pos, quat], axis=1)
    if cols:
        last_step = np.zeros(episode.length, dtype=np.uint8)
        last_step[-1:] = 1
        cols["rewards"], cols["dones"] = last_step, last_step.copy()
    return Episode(index=episode.index, columns=cols, task=episode.task, attrs=dict(episode.attrs))


#: Image size OpenVLA-OFT's LIBERO RLDS builders declare (``tfds.features.Image(shape=(256, 256, 3))``).
OPENVLA_IMAGE_SIZE = (256, 256)
#: The images those builders read.
LIBERO_IMAGE_KEYS = ("obs/agentview_rgb", "obs/eye_in_hand_rgb")


def libero_file_name(task: str) -> str:
    """``<task>_demo.hdf5`` for a language instruction, as OpenVLA's regeneration names LIBERO files.

    Convention:
        Words joined by ``_`` (``"put the bowl on the plate"`` -> ``put_the_bowl_on_the_plate_demo.hdf5``);
        the RLDS builders split the name on ``_`` to get the instruction back, so an instruction with
        ``_`` or a word containing ``SCENE`` does not survive; ``/`` becomes ``-``.
    """
    words = str(task).replace("/", "-").split()
    if not words:
        raise DatasetError("libero-hdf5: an episode has an empty task; LIBERO files are named after the task")
    return "_".join(words) + "_demo.hdf5"


class LiberoHdf5Writer:
    """OpenVLA-OFT's LIBERO HDF5: a folder with one ``<task>_demo.hdf5`` per task (LIBERO keys, 256x256).

    OpenVLA's ``regenerate_libero_dataset.py`` writes ``<task>_demo.hdf5`` files; the RLDS builders
    (``moojink/rlds_dataset_builder``) take the language instruction from that name alone, read
    ``data/demo_i/{actions, obs/ee_states, obs/gripper_states, obs/joint_states, obs/agentview_rgb,
    obs/eye_in_hand_rgb}``, rotate the images by 180 degrees and declare them 256x256. Each task's file is
    an :class:`Hdf5Writer` with ``layout="libero"`` (:func:`to_libero_layout`: released dtypes,
    ``robot_states``); demo indices are the episodes' own.

    Args:
        directory: output folder (created).
        data_attrs: ``data`` attributes of every file (dicts as JSON).
        compression: as :class:`Hdf5Writer`.
        image_size: required ``(height, width)`` of the images in :data:`LIBERO_IMAGE_KEYS`; None accepts any.

    Raises:
        DatasetError: the folder is an ``.hdf5`` path, an episode has no task, or its images are not
            ``image_size``.
    """

    def __init__(
        self,
        directory: str | Path,
        *,
        data_attrs: dict[str, Any] | None = None,
        compression: str | None = None,
        image_size: tuple[int, int] | None = OPENVLA_IMAGE_SIZE,
    ) -> None:
        self.directory = Path(directory)
        if self.directory.suffix.lower() in (".hdf5", ".h5"):
            raise DatasetError(
                f"{self.directory}: libero-hdf5 writes a folder of <task>_demo.hdf5 files (OpenVLA's RLDS "
                "builders read the instruction from the file name); pass a folder, e.g. out/libero_spatial"
            )
        self.data_attrs = dict(data_attrs or {})
        self.compression = compression
        self.image_size = image_size

    @property
    def path(self) -> Path:
        """The output folder (what ``aimbot.datasets.verify.read_output`` reads; the job's manifest goes beside it)."""
        return self.directory

    def _writer(self, path: Path) -> Hdf5Writer:
        return Hdf5Writer(path, layout="libero", data_attrs=self.data_attrs, compression=self.compression)

    def _task_files(self) -> list[Path]:
        names = {p.name.removesuffix(".parts") for p in self.directory.glob("*_demo.hdf5*")}
        return sorted(self.directory / n for n in names if n.endswith("_demo.hdf5"))

    def finished_episodes(self) -> set[int]:
        """Episodes written to any task's file or part folder."""
        done: set[int] = set()
        for path in self._task_files():
            done |= self._writer(path).finished_episodes()
        return done

    def write_episode(self, episode: Episode) -> None:
        """Write ``episode`` into its task's file (a part file until :meth:`finalize`)."""
        if episode.task is None:
            raise dataset_error(str(self.directory), episode.index, None,
                                "has no task; LIBERO files are named after the task (pass --task)")  # fmt: skip
        libero = to_libero_layout(episode)
        for key in LIBERO_IMAGE_KEYS:
            value = libero.columns.get(key)
            if self.image_size is not None and value is not None and tuple(value.shape[1:3]) != self.image_size:
                height, width = self.image_size
                raise dataset_error(
                    str(self.directory), episode.index, key,
                    f"is {value.shape[2]}x{value.shape[1]}; OpenVLA's LIBERO RLDS builders declare {width}x{height} "
                    f"images: regenerate at --size {width} (OpenVLA's protocol)",
                )  # fmt: skip
        self.directory.mkdir(parents=True, exist_ok=True)
        self._writer(self.directory / self.file_name(episode.task)).write_episode(episode)

    def file_name(self, task: str) -> str:
        """The ``<task>_demo.hdf5`` an episode with language instruction ``task`` goes to.

        Named after the benchmark's task where the source says which it is: the stem of its
        ``bddl_file_name`` (LIBERO's task name, what OpenVLA's regeneration names its files after,
        ``f"{task.name}_demo.hdf5"``), for the episodes with the source's own instruction
        (``problem_info["language_instruction"]``, which LIBERO parses from the BDDL and may word
        differently). Otherwise (no BDDL file recorded, a LeRobot source, another instruction) after
        the instruction itself (:func:`libero_file_name`).
        """
        bddl = self.data_attrs.get("bddl_file_name")
        info = self.data_attrs.get("problem_info")
        own = info.get("language_instruction") if isinstance(info, dict) else None
        if isinstance(bddl, str) and bddl.strip() and task == own:
            return PurePosixPath(bddl.replace("\\", "/")).stem + "_demo.hdf5"
        return libero_file_name(task)

    def finalize(self, extra_metadata: dict[str, Any]) -> None:
        """Merge each task's parts into its ``<task>_demo.hdf5`` (``num_demos`` and ``total`` per file)."""
        for path in self._task_files():
            writer = self._writer(path)
            writer.data_attrs.setdefault("num_demos", 0)  # every LIBERO file has one: the count written
            writer.finalize(extra_metadata)


class Hdf5Writer:
    """Write a robomimic-layout HDF5 file, one part file per episode, merged by :meth:`finalize`.

    Args:
        path: output ``.hdf5`` file.
        layout: ``"robomimic"`` writes columns under their own names; ``"libero"`` first applies
            :func:`to_libero_layout` (OpenVLA's RLDS builders' keys).
        data_attrs: attributes for the ``data`` group (e.g. the source's ``env_args``,
            ``problem_info``, ``bddl_file_name``); dicts are stored as JSON strings.
        compression: h5py compression for image/depth datasets (``"gzip"``, ``"lzf"`` or None).

    Construct one writer per worker process with the same arguments.
    """

    def __init__(
        self,
        path: str | Path,
        *,
        layout: Literal["robomimic", "libero"] = "robomimic",
        data_attrs: dict[str, Any] | None = None,
        compression: str | None = None,
    ) -> None:
        if layout not in ("robomimic", "libero"):
            raise ValueError(f"layout: {layout!r} is not 'robomimic' or 'libero'")
        self.path = Path(path).absolute()  # workers may run in another working directory
        self.layout = layout
        self.data_attrs = dict(data_attrs or {})
        self.compression = compression
        self.parts = self.path.with_name(self.path.name + ".parts")

    def _part(self, index: int) -> Path:
        return self.parts / f"demo_{index}.hdf5"

    def finished_episodes(self) -> set[int]:
        """Episodes in part files plus those in an already finalized output file."""
        done = {i for p in self.parts.glob("demo_*.hdf5") if (i := _demo_index(p.stem)) is not None}
        if self.path.is_file():
            try:
                done |= set(Hdf5Reader(self.path).episode_indices())
            except DatasetError:
                pass  # an unreadable old output is rebuilt from the parts
        return done

    def write_episode(self, episode: Episode) -> None:
        """Write ``episode`` to its part file (temporary name, then ``os.replace``)."""
        import h5py

        episode.check_lengths(f"{self.path} (writing)")
        if self.layout == "libero":
            episode = to_libero_layout(episode)
        with replaced_atomically(self._part(episode.index)) as tmp, h5py.File(tmp, "w") as f:
            for key, value in episode.columns.items():
                value = np.asarray(value)
                big = value.ndim >= 3
                f.create_dataset(key, data=value, compression=self.compression if big else None)
            for key, value in episode.attrs.items():
                f.attrs[key] = _encode_attr(value)
            if episode.task is not None:
                f.attrs["task"] = episode.task
            f.attrs["num_samples"] = episode.length

    def finalize(self, extra_metadata: dict[str, Any]) -> None:
        """Merge all part files (and demos of an earlier output) into ``path`` atomically.

        ``data`` attributes: ``data_attrs``, then each ``extra_metadata`` entry (dicts as JSON),
        and ``total`` (frames over all demos); a ``num_demos`` among them (LIBERO's) becomes the number
        of demos this file holds, not the source's (``--limit 1`` writes one). The part folder is removed
        afterwards.
        """
        import h5py

        parts = sorted((i, p) for p in self.parts.glob("demo_*.hdf5") if (i := _demo_index(p.stem)) is not None)
        from_parts = {i for i, _ in parts}
        with replaced_atomically(self.path) as tmp, h5py.File(tmp, "w") as out:
            data = out.create_group("data")
            if self.path.is_file():
                with h5py.File(self.path, "r") as old:
                    for name in old["data"]:
                        i = _demo_index(name)
                        if i is not None and i not in from_parts:
                            old.copy(old["data"][name], data, name=name)
            for i, part in parts:
                with h5py.File(part, "r") as src:
                    g = data.create_group(f"demo_{i}")
                    for key in src:
                        src.copy(src[key], g, name=key)
                    for key, value in src.attrs.items():
                        g.attrs[key] = value
            total = 0
            for name in data:
                total += int(data[name].attrs.get("num_samples", 0))
            for key, value in {**self.data_attrs, **extra_metadata}.items():
                data.attrs[key] = _encode_attr(value)
            data.attrs["total"] = total
            if "num_demos" in data.attrs:  # a LIBERO source's count; this file holds its own (--limit: fewer)
                data.attrs["num_demos"] = len(data)
        shutil.rmtree(self.parts, ignore_errors=True)
