"""Regenerate robomimic / LIBERO demonstrations in the simulator with RGB, metric depth and cameras.

Released robomimic and LIBERO HDF5 demos store simulator states and actions but no depth. This
module replays each ``data/demo_N`` in robosuite (or LIBERO, when installed) and renders the chosen
cameras at the chosen size, writing a robomimic-layout HDF5 (through
:class:`aimbot.datasets.hdf5.Hdf5Writer`) whose demos hold, per camera ``<cam>``:

- ``obs/<cam>_image`` ``(T, H, W, 3)`` uint8 RGB and ``obs/<cam>_depth`` ``(T, H, W)`` float32
  metric z-depth (metres), both laid out as MuJoCo renders them (bottom-up rows, robosuite's
  ``"opengl"`` image convention, like the released LIBERO/robomimic images; ``data`` attribute
  ``macros_image_convention = "opengl"``);
- ``obs/<cam>_K`` ``(T, 3, 3)`` and ``obs/<cam>_cam_from_world`` ``(T, 4, 4)`` from
  :func:`aimbot.sim.camera_from_sim`: OpenCV camera axes, pixel centres at integers, describing the
  **top-down** image (flip the rows of the stored arrays first, as the spec's ``orientation`` says);
- every non-image observation of the environment (``robot0_eef_pos``, ``robot0_eef_quat`` xyzw,
  ``robot0_gripper_qpos``, ``robot0_joint_pos``, object states, ...), plus ``states``, ``actions``,
  ``rewards``, ``dones`` and the demo's ``model_file``.

Two modes:

- ``"states"``: set every stored state (``sim.set_state_from_flattened`` + ``forward``) and render.
  Exact (the frames are the recorded ones), fast, keeps every frame and demo.
- ``"actions"``: replay the actions the way OpenVLA regenerated LIBERO
  (``experiments/robot/libero/regenerate_libero_dataset.py``): set the first state, take 10 steps
  with the dummy action (zero motion, gripper open = -1), drop no-op actions (:func:`is_noop`), step
  the rest recording the observation before each action, and keep the demo only when the task is
  successful at the end. Differences from OpenVLA's script: the recorded ``states`` are the
  simulator's states at each recorded frame (OpenVLA copies the source's first state for frame 0).

Demos are independent tasks run by :func:`aimbot.datasets.engines.run_tasks` (local processes or
Ray); a re-run skips demos already written (resumable).
"""

from __future__ import annotations

import json
import logging
import os
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np

from aimbot.datasets.episode import DatasetError, Episode, dataset_error
from aimbot.datasets.spec import spec_path_for  # where the spec beside an output goes; re-exported here
from aimbot.errors import note_task_traceback, task_failure_detail

RegenerateMode = Literal["states", "actions"]
MODES: tuple[str, ...] = ("states", "actions")

#: Number of settle steps with the dummy action before replaying actions (OpenVLA's LIBERO script).
WAIT_STEPS = 10

#: Keyword arguments of the source environment that regeneration sets itself.
_RENDER_KWARGS = (
    "has_renderer",
    "has_offscreen_renderer",
    "use_camera_obs",
    "use_object_obs",
    "camera_names",
    "camera_heights",
    "camera_widths",
    "camera_depths",
    "camera_segmentations",
    "render_camera",
    "ignore_done",
    "hard_reset",
    "renderer",
    "renderer_config",
)


@dataclass(frozen=True)
class RegenerateConfig:
    """What to render.

    Attributes:
        cameras: MuJoCo camera names, e.g. ``("agentview", "robot0_eye_in_hand")``.
        width, height: render size in pixels (OpenVLA's LIBERO: 256 x 256).
            Both even: ``aimbot augment`` stores images as 4:2:0 video (LeRobot's default), which
            halves the chroma resolution, so an odd size would only fail there.
        mode: ``"states"`` (replay stored states) or ``"actions"`` (OpenVLA-style action replay).
        noop_threshold: :func:`is_noop` threshold on the norm of the non-gripper action dimensions.
        quiet: silence the simulator's console log (robosuite's warnings) in the workers.
        open_rule: the gripper rule of the written spec (:func:`regenerated_spec`): ``"action"`` (the
            commanded gripper action) or ``"finger_qpos"`` (the official AimBot LIBERO rule, both finger
            joints ``|qpos| > 0.035`` m: for the ``official_libero`` style, docs/official-libero.md).
    """

    cameras: tuple[str, ...] = ("agentview", "robot0_eye_in_hand")
    width: int = 256
    height: int = 256
    mode: str = "states"
    noop_threshold: float = 1e-4
    quiet: bool = False
    open_rule: str = "action"

    def __post_init__(self) -> None:
        from aimbot.errors import fail
        from aimbot.sim.obs import ACTION_OPEN_RULE, FINGER_QPOS_OPEN_RULE

        if self.mode not in MODES:
            raise fail("mode", f"is {self.mode!r}", "use 'states' or 'actions'")
        if self.open_rule not in (ACTION_OPEN_RULE, FINGER_QPOS_OPEN_RULE):
            raise fail(
                "open_rule",
                f"is {self.open_rule!r}",
                f"use {ACTION_OPEN_RULE!r} (commanded action) or {FINGER_QPOS_OPEN_RULE!r} (official LIBERO)",
            )
        if not self.cameras:
            raise fail("cameras", "is empty", "name at least one camera, e.g. agentview")
        if self.width < 2 or self.height < 2 or self.width % 2 or self.height % 2:
            even = f"{max(2, self.width + self.width % 2)}x{max(2, self.height + self.height % 2)}"
            raise fail("size", f"is {self.width}x{self.height}", f"use an even width and height (4:2:0 video "
                       f"halves them for colour; aimbot augment would fail), e.g. {even}")  # fmt: skip


@dataclass(frozen=True)
class RegenerateReport:
    """What :func:`regenerate_dataset` did.

    Attributes:
        written: demo indices written in this run.
        skipped: demo indices already present in the output (resumed run).
        failed_replays: demos dropped because their action replay did not succeed (``"actions"``).
        noops_dropped: number of no-op actions dropped over all demos (``"actions"``).
        frames: frames written in this run.
    """

    written: tuple[int, ...] = ()
    skipped: tuple[int, ...] = ()
    failed_replays: tuple[int, ...] = ()
    noops_dropped: int = 0
    frames: int = 0


def is_noop(action: np.ndarray, previous: np.ndarray | None, threshold: float = 1e-4) -> bool:
    """Whether ``action`` changes nothing (OpenVLA's LIBERO no-op rule).

    A no-op has all dimensions but the last (the gripper command) near zero (Euclidean norm below
    ``threshold``) and, unless it is the first kept action (``previous is None``), the same gripper
    command as the previous kept action (so "stand still while closing the gripper" is kept).

    Args:
        action: ``(A,)`` action, gripper command last.
        previous: the previous *kept* action ``(A,)`` or None.
        threshold: norm threshold, in the action's units.
    """
    action = np.asarray(action, dtype=np.float64)
    still = bool(np.linalg.norm(action[:-1]) < threshold)
    if previous is None:
        return still
    return still and bool(action[-1] == np.asarray(previous)[-1])


# --------------------------------------------------------------------------- environment


@dataclass(frozen=True)
class EnvSpec:
    """How to build the simulator of a source file: robosuite ``make`` kwargs or a LIBERO BDDL file.

    Attributes:
        env_name: robosuite environment name (``"Lift"``) or LIBERO's problem name.
        kwargs: robosuite ``make`` keyword arguments from the file (render arguments removed).
        bddl_file: LIBERO task file (None for plain robosuite).
        env_args: the ``env_args`` dict to record in the output (robomimic format).
    """

    env_name: str
    kwargs: dict[str, Any]
    bddl_file: str | None
    env_args: dict[str, Any] = field(default_factory=dict)


def env_spec_from_metadata(metadata: dict[str, Any], where: str) -> EnvSpec:
    """The :class:`EnvSpec` stored in a robomimic/LIBERO/robosuite HDF5 file's ``data`` attributes.

    Accepts robomimic's and LIBERO's ``env_args`` (JSON ``{"env_name", "type", "env_kwargs"}``;
    LIBERO adds ``bddl_file`` or ``env_kwargs["bddl_file_name"]``) and the ``env_info`` (JSON make
    kwargs) + ``env`` attributes written by robosuite's ``collect_human_demonstrations.py``.

    Raises:
        DatasetError: naming the file when neither is present.
    """
    env_args = metadata.get("env_args")
    if isinstance(env_args, dict) and "env_name" in env_args:
        kwargs = dict(env_args.get("env_kwargs", {}))
        bddl = env_args.get("bddl_file") or kwargs.get("bddl_file_name") or metadata.get("bddl_file_name")
        name = str(env_args["env_name"])
    elif isinstance(metadata.get("env_info"), dict):
        kwargs = dict(metadata["env_info"])
        name = str(kwargs.pop("env_name", metadata.get("env", "")))
        bddl = None
        env_args = {"env_name": name, "type": 1, "env_kwargs": kwargs}
    else:
        raise dataset_error(
            where,
            None,
            "data.attrs['env_args']",
            "missing: no robomimic/LIBERO env_args and no robosuite env_info; the file does not say "
            "which simulator made it (record demos with robosuite's DataCollectionWrapper or robomimic)",
        )
    for key in _RENDER_KWARGS:
        kwargs.pop(key, None)
    kwargs.pop("env_name", None)
    return EnvSpec(name, kwargs, str(bddl) if bddl else None, dict(env_args))


def source_env_spec(metadata: dict[str, Any], source: str) -> EnvSpec:
    """:func:`env_spec_from_metadata` with a LIBERO file's task found on this machine
    (:func:`aimbot.sim.libero_data.resolve_bddl`: released files record their authors' BDDL path)."""
    spec = env_spec_from_metadata(metadata, source)
    if spec.bddl_file is None and "bddl_file_content" not in metadata:
        return spec
    from aimbot.sim.libero_data import resolve_bddl

    bddl = str(resolve_bddl(metadata, source))
    env_args = {**spec.env_args, "bddl_file": bddl}
    kwargs = {k: v for k, v in spec.kwargs.items() if k != "bddl_file_name"}
    return EnvSpec(spec.env_name, kwargs, bddl, env_args)


def _make_env(spec: EnvSpec, config: RegenerateConfig) -> Any:
    """A robosuite (or LIBERO) env that renders offscreen, without camera observations."""
    from aimbot.sim.gl import configure_headless_gl

    configure_headless_gl()
    if config.quiet:
        _silence_simulator_log()
    common = dict(
        has_renderer=False,
        has_offscreen_renderer=True,
        use_camera_obs=False,
        ignore_done=True,
        hard_reset=False,
    )
    if spec.bddl_file is not None:
        from aimbot.sim.libero_data import installed_bddl_root

        installed_bddl_root()  # raises InputError with the install command when LIBERO is missing
        from libero.libero.envs import OffScreenRenderEnv

        from aimbot.sim.gl import fix_robosuite_render_contexts

        fix_robosuite_render_contexts()
        # The recorder renders the cameras itself (with depth); LIBERO's camera observations would render
        # them a second time every step.
        env = OffScreenRenderEnv(
            bddl_file_name=spec.bddl_file,
            camera_heights=config.height,
            camera_widths=config.width,
            camera_names=list(config.cameras),
            use_camera_obs=False,
            ignore_done=True,
            hard_reset=False,  # set_init_state replaces the whole state; a hard reset rebuilds the model (seconds)
        )
        env.seed(0)  # OpenVLA: the seed affects object placement even with a fixed initial state
        return env
    import robosuite

    from aimbot.sim.compat import osc_pose_controller_config

    kwargs = {**spec.kwargs, **common}
    if "controller_configs" not in kwargs:
        kwargs["controller_configs"] = osc_pose_controller_config()
    return robosuite.make(spec.env_name, **kwargs)


def _below_error(record: logging.LogRecord) -> bool:
    return record.levelno >= logging.ERROR


def _silence_simulator_log() -> None:
    """Drop robosuite's log records below ERROR and the simulator stack's Python warnings in this process.

    robosuite logs through the ``robosuite_logs`` logger, whose level it sets when imported (missing
    private macros, controller parts a Panda lacks, ...); a filter on that logger outlasts that setup.
    """
    import warnings

    logger = logging.getLogger("robosuite_logs")
    if _below_error not in logger.filters:
        logger.addFilter(_below_error)
    for module in ("robosuite", "libero", "mujoco", "gym", "gymnasium"):
        warnings.filterwarnings("ignore", module=rf"{module}(\.|$)")


def _load_demo(env: Any, episode: Episode, libero: bool) -> dict[str, Any]:
    """Load the demo's first state and return its observations: robosuite's playback (the demo's
    ``model_file`` XML, then the state) or, for LIBERO, OpenVLA's ``env.reset()`` +
    ``env.set_init_state(states[0])``."""
    from aimbot.sim.compat import robosuite_env

    first = np.asarray(episode.columns["states"][0])
    if libero:
        env.reset()
        return dict(env.set_init_state(first))
    robo = robosuite_env(env)
    robo.reset()
    model_file = episode.attrs.get("model_file")
    if isinstance(model_file, str) and model_file:
        robo.reset_from_xml_string(robo.edit_model_xml(model_file))
        robo.sim.reset()
    return _set_state(env, first, libero=False)


def _set_state(env: Any, state: np.ndarray, libero: bool) -> dict[str, Any]:
    """Set a flattened MuJoCo state (``mj_forward``) and return the observations of that state.

    LIBERO: its public ``set_init_state`` (which also runs LIBERO's post-processing); robosuite: the
    state, ``forward`` and the env's refreshed observables.
    """
    from aimbot.sim.compat import current_observations, robosuite_env

    if libero:
        return dict(env.set_init_state(np.asarray(state)))
    sim = robosuite_env(env).sim
    sim.set_state_from_flattened(np.asarray(state))
    sim.forward()
    return current_observations(env)


class _FrameRecorder:
    """Collects per-frame renders (RGB, metric depth, camera) and non-image observations."""

    def __init__(self, env: Any, config: RegenerateConfig) -> None:
        from aimbot.sim.compat import robosuite_env

        self.sim = robosuite_env(env).sim
        self.config = config
        self.columns: dict[str, list[np.ndarray]] = {}

    def _add(self, key: str, value: Any) -> None:
        self.columns.setdefault(key, []).append(np.asarray(value))

    def record(self, obs: dict[str, Any]) -> None:
        """Render every camera in the simulator's current state; store them, ``obs`` and the state."""
        from aimbot.sim.camera import camera_from_sim, metric_depth

        sim = self.sim
        w, h = self.config.width, self.config.height
        for name in self.config.cameras:
            rgb, buffer = sim.render(width=w, height=h, camera_name=name, depth=True)
            camera = camera_from_sim(sim, name, w, h)
            self._add(f"obs/{name}_image", rgb)  # bottom-up, as MuJoCo renders it ("opengl")
            self._add(f"obs/{name}_depth", metric_depth(buffer, sim=sim))
            self._add(f"obs/{name}_K", camera.K)
            self._add(f"obs/{name}_cam_from_world", camera.cam_from_world)
        for key, value in obs.items():
            if key.endswith(("_image", "_depth", "_segmentation")):
                continue
            self._add(f"obs/{key}", value)
        self._add("states", sim.get_state().flatten())

    def stacked(self) -> dict[str, np.ndarray]:
        return {key: np.stack(values) for key, values in self.columns.items()}


def _check_camera_names(env: Any, config: RegenerateConfig, where: str) -> None:
    from aimbot.sim.camera import camera_id, model_and_data
    from aimbot.sim.compat import robosuite_env

    model, _ = model_and_data(robosuite_env(env).sim)
    for name in config.cameras:
        camera_id(model, name)  # raises InputError listing the cameras of the model


def _regenerate_states(env: Any, episode: Episode, config: RegenerateConfig, libero: bool) -> dict[str, np.ndarray]:
    recorder = _FrameRecorder(env, config)
    for state in episode.columns["states"]:
        recorder.record(_set_state(env, state, libero))
    columns = recorder.stacked()
    columns["states"] = np.asarray(episode.columns["states"])  # exactly the source's states
    for key in ("actions", "rewards", "dones", "robot_states"):
        if key in episode.columns:
            columns[key] = np.asarray(episode.columns[key])
    return columns


def _regenerate_actions(
    env: Any, episode: Episode, config: RegenerateConfig, obs: dict[str, Any]
) -> tuple[dict[str, np.ndarray] | None, int]:
    from aimbot.sim.compat import check_success

    actions = np.asarray(episode.columns["actions"])
    dummy = np.zeros(actions.shape[1], dtype=np.float64)
    dummy[-1] = -1.0  # gripper open
    for _ in range(WAIT_STEPS):
        obs, _, _, _ = env.step(dummy.tolist())
    recorder = _FrameRecorder(env, config)
    kept: list[np.ndarray] = []
    noops = 0
    for action in actions:
        if is_noop(action, kept[-1] if kept else None, config.noop_threshold):
            noops += 1
            continue
        recorder.record(obs)
        kept.append(action)
        obs, _, _, _ = env.step(action.tolist())
    if not kept or not check_success(env):
        return None, noops
    columns = recorder.stacked()
    columns["actions"] = np.stack(kept)
    n = len(kept)
    columns["rewards"] = np.zeros(n, dtype=np.uint8)
    columns["dones"] = np.zeros(n, dtype=np.uint8)
    columns["rewards"][-1] = 1
    columns["dones"][-1] = 1
    return columns, noops


# --------------------------------------------------------------------------- per-demo task


@dataclass(frozen=True)
class RegenerateTask:
    """One demo to regenerate (picklable: workers rebuild readers, writers and envs from it)."""

    source: str
    destination: str
    index: int
    config: RegenerateConfig
    data_attrs: dict[str, Any]


@dataclass(frozen=True)
class RegenerateResult:
    """Outcome of one demo: frames written (0 when dropped) and no-ops dropped."""

    index: int
    frames: int
    noops: int
    dropped: bool


# One simulator per worker process, rebuilt only when the environment changes.
_ENV_CACHE: dict[str, Any] = {}


def _cached_env(spec: EnvSpec, config: RegenerateConfig) -> Any:
    key = json.dumps([spec.env_name, spec.kwargs, spec.bddl_file, config.width, config.height,
                      list(config.cameras)], sort_keys=True, default=str)  # fmt: skip
    if key not in _ENV_CACHE:
        for old in _ENV_CACHE.values():
            old.close()
        _ENV_CACHE.clear()
        _ENV_CACHE[key] = _make_env(spec, config)
    return _ENV_CACHE[key]


def regenerate_episode(task: RegenerateTask) -> RegenerateResult:
    """Regenerate demo ``task.index`` of ``task.source`` and write it to ``task.destination``.

    Raises:
        DatasetError: naming the demo and key when ``states``/``actions`` are missing or mismatched.
    """
    from aimbot.datasets.hdf5 import Hdf5Reader, Hdf5Writer

    reader = Hdf5Reader(task.source)
    spec = source_env_spec(reader.metadata, task.source)
    episode = reader.read_episode(task.index)
    for key in ("states",) + (("actions",) if task.config.mode == "actions" else ()):
        if key not in episode.columns or len(episode.columns[key]) == 0:
            raise dataset_error(task.source, task.index, key, "missing or empty; cannot replay the demo")
    env = _cached_env(spec, task.config)
    _check_camera_names(env, task.config, task.source)
    libero = spec.bddl_file is not None
    obs = _load_demo(env, episode, libero)
    noops = 0
    if task.config.mode == "states":
        columns: dict[str, np.ndarray] | None = _regenerate_states(env, episode, task.config, libero)
    else:
        columns, noops = _regenerate_actions(env, episode, task.config, obs)
    if columns is None:
        return RegenerateResult(task.index, 0, noops, dropped=True)
    attrs = {k: v for k, v in episode.attrs.items() if k != "num_samples"}
    out = Episode(index=task.index, columns=columns, task=episode.task, attrs=attrs)
    Hdf5Writer(task.destination, data_attrs=task.data_attrs).write_episode(out)
    return RegenerateResult(task.index, out.length, noops, dropped=False)


def regenerate_dataset(
    source: str | os.PathLike[str],
    destination: str | os.PathLike[str],
    config: RegenerateConfig,
    *,
    workers: int = 1,
    engine: str = "local",
    ray_address: str | None = None,
    limit: int | None = None,
    progress: bool = True,
    sink_format: str = "hdf5",
    layout: str | None = None,
) -> RegenerateReport:
    """Regenerate the demos of a robomimic/LIBERO HDF5 file with RGB, depth and cameras.

    Writes ``destination`` (robomimic layout, see the module docstring). Demos already in the
    output are skipped, so an interrupted run resumes where it stopped. In ``"actions"`` mode the
    demos whose replay fails are left out and listed in the report (and in the output's
    ``data.attrs["aimbot_regenerate"]``). The spec for ``aimbot augment`` is written beside the
    output (:func:`spec_path_for`, :func:`regenerated_spec`).

    With a LeRobot ``sink_format`` the destination is a "drawable" LeRobot dataset instead
    (:mod:`aimbot.datasets.drawable`: no cues drawn, the spec of its own features in ``info.json``);
    the HDF5 file is regenerated first beside it (:func:`scratch_path_for`, kept until the dataset is
    written, so an interrupted run resumes) and removed after. Its features are named as LeRobot names them
    (``observation.images.<cam>``, ``observation.images.<cam>_depth``, ``observation.state``, ``action``) unless
    ``layout="same"`` keeps the regenerated file's names.

    Args:
        source: robomimic/LIBERO/robosuite HDF5 file with ``data/demo_N/{states, actions}`` and the
            environment in ``data`` attributes.
        destination: output ``.hdf5`` file (a folder for a LeRobot ``sink_format``).
        config: cameras, size and mode.
        workers, engine, ray_address: as :func:`aimbot.datasets.engines.run_tasks`.
        limit: regenerate only the first ``limit`` demos (a dry run).
        progress: show a tqdm progress bar.
        sink_format: ``"hdf5"``, ``"lerobot-v30"`` or ``"lerobot-v21"``.
        layout: a LeRobot sink's feature names (:data:`aimbot.datasets.drawable.DRAWABLE_LAYOUTS`): ``"lerobot"``
            (the default there) or ``"same"``; the HDF5 sink keeps robomimic's names (None or ``"same"``).

    Raises:
        aimbot.InputError: an argument is invalid (named; checked before any work).
        DatasetError: naming the demo and key of the first demo that could not be regenerated
            (demos written before it are kept and skipped by the next run).
    """
    from aimbot.datasets.engines import check_engine_arguments, progress_bar, run_tasks
    from aimbot.datasets.hdf5 import Hdf5Reader, Hdf5Writer
    from aimbot.datasets.job import check_limit, check_output_path, default_layout_name
    from aimbot.errors import fail
    from aimbot.io import hdf5_file, output_file

    src, dst = os.path.abspath(source), os.path.abspath(destination)  # workers run in other directories
    if sink_format != "hdf5":
        from aimbot.datasets.drawable import DRAWABLE_FORMATS, DRAWABLE_LAYOUTS, write_drawable_lerobot

        if sink_format not in DRAWABLE_FORMATS:
            raise fail("format", f"is {sink_format!r}", f"use hdf5 or one of {', '.join(DRAWABLE_FORMATS)}")
        layout = layout or default_layout_name(sink_format)
        if layout not in DRAWABLE_LAYOUTS:
            raise fail("layout", f"is {layout!r}", f"use one of {', '.join(DRAWABLE_LAYOUTS)}")
        check_output_path(dst, "directory", source=src)
        scratch = scratch_path_for(dst)
        report = regenerate_dataset(
            src, scratch, config, workers=workers, engine=engine, ray_address=ray_address, limit=limit,
            progress=progress,
        )  # fmt: skip
        write_drawable_lerobot(scratch, spec_path_for(scratch), dst, sink_format, layout=layout, progress=progress)
        scratch.unlink()
        spec_path_for(scratch).unlink()
        return report
    # Every argument is checked before anything is written.
    if layout not in (None, "same"):
        raise fail("layout", f"{layout!r} is for LeRobot formats; the hdf5 format keeps robomimic's names",
                   "use --format lerobot-v30 or lerobot-v21, or drop --layout")  # fmt: skip
    check_engine_arguments(engine, workers, ray_address)
    check_limit(limit)
    hdf5_file(src, "source")
    check_output_path(dst, "hdf5", source=src)
    output_file(spec_path_for(dst), "destination", (".toml",))  # the spec written beside it
    reader = Hdf5Reader(src)
    spec = source_env_spec(reader.metadata, src)
    data_attrs = _output_attrs(reader.metadata, spec, config, src)
    writer = Hdf5Writer(dst, data_attrs=data_attrs)
    indices = reader.episode_indices()[: limit if limit is not None else None]
    finished = writer.finished_episodes()
    todo = [i for i in indices if i not in finished]
    tasks = [RegenerateTask(src, dst, i, config, data_attrs) for i in todo]
    written: list[int] = []
    failed: list[int] = []
    noops = frames = 0
    first_error: tuple[RegenerateTask, BaseException, str] | None = None
    outcomes = run_tasks(regenerate_episode, tasks, engine=engine, workers=workers, ray_address=ray_address)
    with progress_bar(len(tasks), progress, "regenerate") as bar:
        for outcome in outcomes:
            if outcome.error is not None:
                first_error = (outcome.task, outcome.error, outcome.traceback)
                break
            result: RegenerateResult = outcome.result
            noops += result.noops
            (failed if result.dropped else written).append(result.index)
            frames += result.frames
            bar.update(1)
            bar.set_postfix(frames=frames, dropped=len(failed))
    outcomes.close()  # type: ignore[attr-defined]
    if first_error is not None:
        task, error, trace = first_error
        failed_report = DatasetError(f"{src}: demo {task.index}: regeneration failed: {task_failure_detail(error)}")
        raise note_task_traceback(failed_report, error, trace) from error
    report = RegenerateReport(
        tuple(sorted(written)), tuple(sorted(i for i in indices if i in finished)), tuple(sorted(failed)),
        noops, frames,
    )  # fmt: skip
    record = {**data_attrs["aimbot_regenerate"], "dropped_failed_replays": list(report.failed_replays),
              "noops_dropped": report.noops_dropped}  # fmt: skip
    writer.finalize({"aimbot_regenerate": record})
    spec_path_for(dst).write_text(regenerated_spec(config))
    return report


def _output_attrs(metadata: dict[str, Any], spec: EnvSpec, config: RegenerateConfig, source: str) -> dict[str, Any]:
    attrs = {k: v for k, v in metadata.items() if k not in ("format", "fps", "tasks", "total")}
    attrs["env_args"] = spec.env_args
    attrs["macros_image_convention"] = "opengl"
    attrs["aimbot_regenerate"] = {
        "source": os.path.abspath(source),
        "mode": config.mode,
        "cameras": list(config.cameras),
        "width": config.width,
        "height": config.height,
        "depth": "metric z-depth, metres, float32, obs/<camera>_depth",
        "cameras_describe": "top-down images (flip the stored rows): obs/<camera>_K, obs/<camera>_cam_from_world",
        "wait_steps": WAIT_STEPS if config.mode == "actions" else 0,
        "open_rule": config.open_rule,
        # aimbot.sim.orientation.IMAGE_LAYOUTS: bottom-up, as rendered (flipud -> top-down; openpi: rot180)
        "image_layout": "opengl",
    }
    if spec.bddl_file is not None:
        attrs["aimbot_regenerate"]["bddl_file"] = spec.bddl_file
    return attrs


# --------------------------------------------------------------------------- scripted demos


def record_scripted_lift(
    directory: str | os.PathLike[str],
    *,
    episodes: int = 3,
    steps: int = 40,
    seed: int = 0,
) -> Path:
    """Record scripted robosuite ``Lift`` demonstrations to ``<directory>/demo.hdf5``; return its path.

    A small, self-made source dataset for tests, benchmarks and the docs: the Panda moves above the
    cube, descends, closes the gripper and lifts (``OSC_POSE`` delta actions, 20 Hz). Recording uses
    robosuite's own :class:`~robosuite.wrappers.DataCollectionWrapper` and
    ``gather_demonstrations_as_hdf5`` (from ``robosuite/scripts/collect_human_demonstrations.py``,
    which keeps successful demos only), then adds robomimic's ``env_args`` and ``num_samples`` as
    robomimic's ``convert_robosuite.py`` does. No cameras are rendered while recording.

    Args:
        directory: output folder (created).
        episodes: demos to record (>= 1).
        steps: environment steps per demo (>= 35 for the lift to succeed).
        seed: seed of the cube placement.
    """
    import shutil
    import tempfile

    import h5py

    from aimbot.sim.gl import configure_headless_gl

    configure_headless_gl()
    import robosuite
    from robosuite.scripts.collect_human_demonstrations import gather_demonstrations_as_hdf5
    from robosuite.wrappers import DataCollectionWrapper

    from aimbot.sim.compat import make_kwargs

    out = Path(directory)
    out.mkdir(parents=True, exist_ok=True)
    np.random.seed(seed)  # noqa: NPY002 - robosuite 1.4 places the cube with numpy's global generator
    options = make_kwargs(seed)
    config = {"env_name": "Lift", "robots": "Panda", "controller_configs": options.pop("controller_configs")}
    env = robosuite.make(**config, has_renderer=False, has_offscreen_renderer=False, use_camera_obs=False,
                         ignore_done=True, control_freq=20, hard_reset=False, **options)  # fmt: skip
    raw = Path(tempfile.mkdtemp(prefix="aimbot-raw-demos-"))
    try:
        collector = DataCollectionWrapper(env, str(raw))
        for _ in range(episodes):
            obs = collector.reset()
            for t, action in enumerate(_scripted_lift_actions(obs, steps)):
                obs, _, _, _ = collector.step(action(obs, t))
        collector.close()
        gather_demonstrations_as_hdf5(str(raw), str(out), json.dumps(config))
    finally:
        shutil.rmtree(raw, ignore_errors=True)
    path = out / "demo.hdf5"
    with h5py.File(path, "r+") as f:
        data = f["data"]
        env_kwargs = json.loads(data.attrs["env_info"])
        env_name = env_kwargs.pop("env_name")
        env_kwargs["control_freq"] = 20
        data.attrs["env_args"] = json.dumps(
            {
                "env_name": env_name,
                "type": 1,
                "env_version": str(data.attrs["repository_version"]),
                "env_kwargs": env_kwargs,
            }  # fmt: skip
        )
        total = 0
        for name in data:
            n = int(data[name]["actions"].shape[0])
            data[name].attrs["num_samples"] = n
            total += n
        data.attrs["total"] = total
    return path


def _scripted_lift_actions(first_obs: dict[str, Any], steps: int) -> Iterator[Any]:
    """Per-step action makers ``(obs, t) -> (7,)`` of the scripted lift: above, down, grasp, up."""
    cube = np.asarray(first_obs["cube_pos"], dtype=np.float64).copy()
    phases = (  # (last step of the phase as a fraction of `steps`, target offset from the cube, gripper)
        (0.25, np.array([0.0, 0.0, 0.06]), -1.0),
        (0.45, np.array([0.0, 0.0, -0.005]), -1.0),
        (0.58, np.array([0.0, 0.0, -0.005]), 1.0),
        (1.01, np.array([0.0, 0.0, 0.2]), 1.0),
    )

    def make(offset: np.ndarray, grip: float) -> Any:
        def action(obs: dict[str, Any], t: int) -> np.ndarray:
            delta = np.clip((cube + offset - np.asarray(obs["robot0_eef_pos"])) * 20.0, -1.0, 1.0)
            return np.concatenate([delta, np.zeros(3), [grip]])

        return action

    for t in range(steps):
        fraction = t / steps
        _, offset, grip = next(p for p in phases if fraction < p[0])
        yield make(offset, grip)


def regenerated_spec(config: RegenerateConfig) -> str:
    """The TOML spec (see :mod:`aimbot.datasets.spec`) of a regenerated file, for ``aimbot augment``.

    Cameras whose name contains ``eye_in_hand`` or ``wrist`` get the reticle (``kind = "wrist"``),
    the others the shooting line. Images and depth are stored bottom-up (``flip_vertical``); ``K``
    and ``cam_from_world`` are the per-frame columns. The end-effector is robosuite's
    ``robot0_eef_pos`` / ``robot0_eef_quat`` (xyzw). The gripper is open when the commanded gripper
    action (the last action dimension; robosuite: -1 open, +1 close) is below 0: the finger width
    cannot tell "closed on the cube" from "half open" (Panda: 0.042 m at reset, ~0.04 m on the cube).
    With ``config.open_rule == "finger_qpos"`` it is the official AimBot LIBERO rule instead: open when
    both finger joints ``robot0_gripper_qpos`` have ``|q| > 0.035`` m (``reduce = "min_abs"``).
    The finger opening (``gripper_width_m``, for the ``grasp_sense`` style) is twice the left finger's
    travel ``robot0_gripper_qpos[0]`` (robosuite's two fingers move symmetrically).

    Args:
        config: the regeneration settings (cameras).
    """
    from aimbot.sim.obs import FINGER_QPOS_OPEN_RULE, OFFICIAL_OPEN_QPOS_M, WRIST_CAMERA_MARKERS

    if config.open_rule == FINGER_QPOS_OPEN_RULE:
        gripper_rule = [
            "# the official AimBot LIBERO rule: open when both finger joints have |qpos| above the threshold",
            'key = "obs/robot0_gripper_qpos"',
            'reduce = "min_abs"',
            'open_when = "above"',
            f"threshold = {OFFICIAL_OPEN_QPOS_M!r}",
        ]
    else:
        gripper_rule = ['key = "actions[-1]"', 'open_when = "below"', "threshold = 0.0"]
    lines = ["# AimBot spec of a file written by `aimbot regenerate` (see docs/datasets.md).", ""]
    for name in config.cameras:
        kind = "wrist" if any(marker in name for marker in WRIST_CAMERA_MARKERS) else "fixed"
        lines += [
            f"[cameras.{name}]",
            f'rgb = "obs/{name}_image"',
            f'depth = "obs/{name}_depth"',
            'depth_unit = "m"',
            f'kind = "{kind}"',
            'orientation = "flip_vertical"',
            f'K = "obs/{name}_K"',
            f'cam_from_world = "obs/{name}_cam_from_world"',
            "",
        ]
    lines += [
        "[end_effector]",
        'position = "obs/robot0_eef_pos"',
        'rotation = "obs/robot0_eef_quat"',
        'rotation_convention = "quat_xyzw"',
        "",
        "[gripper]",
        *gripper_rule,
        "# finger opening for the grasp_sense style: twice the left finger's travel (symmetric fingers)",
        'width = "obs/robot0_gripper_qpos[0]"',
        "width_scale = 2.0",
        "",
    ]
    return "\n".join(lines)


def scratch_path_for(destination: str | os.PathLike[str]) -> Path:
    """Where a regeneration into a LeRobot dataset ``destination`` writes its HDF5 file first:
    ``.<name>.regenerated.hdf5`` beside the dataset folder."""
    path = Path(destination)
    return path.with_name(f".{path.name}.regenerated.hdf5")


def parse_cameras(text: str | Sequence[str]) -> tuple[str, ...]:
    """``"agentview,robot0_eye_in_hand"`` -> ``("agentview", "robot0_eye_in_hand")``."""
    items = text.split(",") if isinstance(text, str) else list(text)
    return tuple(item.strip() for item in items if item.strip())
