"""A scripted, privileged expert for LIBERO pick-and-place tasks: object poses read from the simulator.

It handles tasks whose BDDL goal is one ``(On <object> <target>)`` or ``(In <object> <target>_contain_region)``
and whose object fits between the Panda's pads from above (libero_object's "pick up the alphabet soup / tomato
sauce ... and place it in the basket": 20/20 benchmark initial states each, benchmarks/bench_libero_expert.py):
move above the object, descend, close, lift, carry above the target, lower, open. Heights come from
``mujoco.mj_ray`` on the collision geoms (group 0), so it needs no per-object tables.

Not solved: libero_spatial's black bowls (the bowl is wider than the open gripper, and a grasp on its rim,
1.4 mm collision boxes, slipped in every try) and objects wider than the gripper (libero_object's cream cheese
box lying flat).

Actions are LIBERO's OSC_POSE deltas (7: position, axis-angle, gripper with -1 open / +1 close), clipped to
[-1, 1]; one unit moves the end-effector by ``0.05`` m (the controller's ``output_max``).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from aimbot.errors import fail

# Controller scale: a unit position action is 0.05 m per step (LIBERO's OSC_POSE output_max).
POSITION_SCALE_M = 0.05
ORIENTATION_SCALE_RAD = 0.5
# Gripper pointing straight down, fingers closing along world y (robosuite's Panda at rest in LIBERO).
DOWN_ROTATION = np.array([[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]])
OPEN, CLOSE = -1.0, 1.0


@dataclass(frozen=True)
class ExpertConfig:
    """Tuning of :class:`PickPlaceExpert` (metres, steps).

    Attributes:
        hover: height above an object's top at which the gripper approaches and leaves.
        grasp_depth: how far below an object's top the fingertips close (capped by the object's height).
        carry_clearance: height above the highest point between pick and place while carrying.
        release_above: gap between the carried object's bottom and the target's top at release.
        close_steps: steps with the gripper closing before lifting.
        open_steps: steps with the gripper opening after release.
        tolerance: position error at which a waypoint counts as reached.
        gain: proportional gain (action units per metre of error).
        carry_speed: largest position action while the gripper is closed (a held object slips when jerked).
        max_waypoint_steps: steps after which a waypoint is abandoned for the next one.
    """

    hover: float = 0.10
    grasp_depth: float = 0.03
    carry_clearance: float = 0.12
    release_above: float = 0.03
    close_steps: int = 12
    open_steps: int = 12
    tolerance: float = 0.006
    gain: float = 25.0
    carry_speed: float = 1.0
    max_waypoint_steps: int = 60


def goal_objects(env: Any) -> tuple[str, str]:
    """``(object, target)`` of a LIBERO env's single ``On``/``In`` goal; ``target`` is a body name.

    Raises:
        aimbot.errors.InputError: the goal is not one ``On``/``In`` predicate.
    """
    inner = getattr(env, "env", env)
    goal = inner.parsed_problem["goal_state"]
    if len(goal) != 1 or len(goal[0]) != 3 or goal[0][0].lower() not in ("on", "in"):
        raise fail("task goal", f"is {goal}", "the scripted expert solves one (On obj target) / (In obj region) goal")
    _, obj, target = goal[0]
    for suffix in ("_contain_region", "_top_region"):
        target = target.removesuffix(suffix)
    return str(obj), str(target)


class PickPlaceExpert:
    """Scripted pick-and-place for a LIBERO env (``OffScreenRenderEnv``); call :meth:`act` once per step.

    Args:
        env: the LIBERO env, after ``reset`` / ``set_init_state``.
        config: :class:`ExpertConfig`.
    """

    def __init__(self, env: Any, config: ExpertConfig | None = None) -> None:
        self.env = env
        self.inner = getattr(env, "env", env)
        self.config = config or ExpertConfig()
        self.object, self.target = goal_objects(env)
        self._plan: list[tuple[str, Any]] | None = None
        self._index = 0
        self._steps_in_waypoint = 0

    # ------------------------------------------------------------------------------------------ sensing

    def _body_pos(self, name: str) -> np.ndarray:
        return np.array(self.inner.sim.data.body_xpos[self.inner.obj_body_id[name]], dtype=np.float64)

    def _eef_pos(self) -> np.ndarray:
        site = self.inner.robots[0].eef_site_id
        return np.array(self.inner.sim.data.site_xpos[site], dtype=np.float64)

    def _eef_rotation(self) -> np.ndarray:
        site = self.inner.robots[0].eef_site_id
        return np.array(self.inner.sim.data.site_xmat[site], dtype=np.float64).reshape(3, 3)

    def surface_z(
        self, xy: Sequence[float] | np.ndarray, exclude_body: int = -1, from_z: float = 2.0, collision_only: bool = True
    ) -> float:
        """Height (m) of the first geom below ``(x, y, from_z)``: collision geoms (group 0) only, or every geom
        (LIBERO's floor is a visual-group plane)."""
        import mujoco

        model, data = self.inner.sim.model._model, self.inner.sim.data._data
        geom = np.array([-1], dtype=np.int32)
        groups = np.array([1, 0, 0, 0, 0, 0], dtype=np.uint8) if collision_only else None
        start = np.array([xy[0], xy[1], from_z], dtype=np.float64)
        # mj_ray skips fully transparent geoms, and many LIBERO objects' collision geoms are (alpha 0).
        alpha = model.geom_rgba[:, 3].copy()
        model.geom_rgba[:, 3] = 1.0
        try:
            dist = mujoco.mj_ray(model, data, start, np.array([0.0, 0.0, -1.0]), groups, 1, exclude_body, geom)
        finally:
            model.geom_rgba[:, 3] = alpha
        if dist < 0:
            raise fail("scene", f"has no collision geom below {tuple(xy)}", "check the task's objects")
        return float(from_z - dist)

    # ----------------------------------------------------------------------------------------- planning

    def plan(self) -> list[tuple[str, Any]]:
        """The waypoints from the current scene: ``("move", (xyz, gripper))`` or ``("grip", (value, steps))``."""
        c = self.config
        obj = self._body_pos(self.object)
        target = self._body_pos(self.target)
        below_start = self._eef_pos()[2] - 0.05
        top_centre = self.surface_z(obj[:2], from_z=below_start)
        # The object's bottom: the first geom under it once the object itself is excluded.
        obj_body = self.inner.obj_body_id[self.object]
        support = self.surface_z(obj[:2], exclude_body=obj_body, from_z=top_centre - 1e-3, collision_only=False)
        height = top_centre - support
        grasp = np.array([obj[0], obj[1], top_centre - min(c.grasp_depth, 0.5 * height)])
        hold_above_bottom = grasp[2] - support
        target_top = self.surface_z(target[:2], from_z=below_start)
        release_z = target_top + c.release_above + hold_above_bottom
        carry_z = max(grasp[2], release_z) + c.carry_clearance
        place = np.array([target[0] + grasp[0] - obj[0], target[1] + grasp[1] - obj[1], release_z])
        return [
            ("move", (np.array([grasp[0], grasp[1], grasp[2] + c.hover]), OPEN)),
            ("move", (grasp, OPEN)),
            ("grip", (CLOSE, c.close_steps)),
            ("move", (np.array([grasp[0], grasp[1], carry_z]), CLOSE)),
            ("move", (np.array([place[0], place[1], carry_z]), CLOSE)),
            ("move", (place, CLOSE)),
            ("grip", (OPEN, c.open_steps)),
            ("move", (np.array([place[0], place[1], carry_z]), OPEN)),
        ]

    # ----------------------------------------------------------------------------------------- acting

    def act(self) -> np.ndarray:
        """The next action ``(7,)``: OSC_POSE delta toward the current waypoint; the plan is made on first call."""
        c = self.config
        if self._plan is None:
            self._plan = self.plan()
        eef = self._eef_pos()
        rotation = self._orientation_action()
        while self._index < len(self._plan):
            kind, spec = self._plan[self._index]
            if kind == "grip":
                value, steps = spec
                if self._steps_in_waypoint < steps:
                    self._steps_in_waypoint += 1
                    return np.concatenate([np.zeros(3), rotation, [value]])
            else:
                goal, gripper = spec
                error = goal - eef
                if np.linalg.norm(error) > c.tolerance and self._steps_in_waypoint < c.max_waypoint_steps:
                    self._steps_in_waypoint += 1
                    speed = c.carry_speed if gripper == CLOSE else 1.0
                    move = np.clip(error * c.gain, -speed, speed)
                    return np.concatenate([move, rotation, [gripper]])
            self._index += 1
            self._steps_in_waypoint = 0
        return np.concatenate([np.zeros(3), rotation, [OPEN]])

    @property
    def finished(self) -> bool:
        """Whether every waypoint has been run."""
        return self._plan is not None and self._index >= len(self._plan)

    def _orientation_action(self) -> np.ndarray:
        """Axis-angle correction (action units) that turns the gripper back to pointing down."""
        error = DOWN_ROTATION @ self._eef_rotation().T
        angle = math.acos(float(np.clip((np.trace(error) - 1.0) / 2.0, -1.0, 1.0)))
        if angle < 1e-6:
            return np.zeros(3)
        axis = np.array([error[2, 1] - error[1, 2], error[0, 2] - error[2, 0], error[1, 0] - error[0, 1]])
        axis /= 2.0 * math.sin(angle)
        return np.clip(axis * angle / ORIENTATION_SCALE_RAD, -1.0, 1.0)


@dataclass(frozen=True)
class ExpertEpisode:
    """One expert episode: ``actions`` ``(T, 7)`` from the initial state (the settle steps included),
    ``success`` (LIBERO's ``done``), ``settle_steps`` (how many leading actions are the dummy action)."""

    actions: np.ndarray
    success: bool
    settle_steps: int


def run_expert(
    env: Any,
    initial_state: np.ndarray,
    max_steps: int = 300,
    settle_steps: int = 10,
    config: ExpertConfig | None = None,
) -> ExpertEpisode:
    """Solve one episode with :class:`PickPlaceExpert`, following LIBERO's evaluation protocol.

    ``env.reset()``, ``env.set_init_state(initial_state)``, ``settle_steps`` dummy actions (objects settle, as
    in openpi's / OpenVLA's LIBERO evaluation), then expert actions until LIBERO reports success (``done``) or
    ``max_steps`` expert steps ran. The env may run without cameras (``has_offscreen_renderer=False``): the
    expert reads the simulator, so physics alone is enough.
    """
    from aimbot.sim.libero import LIBERO_DUMMY_ACTION

    env.reset()
    env.set_init_state(np.asarray(initial_state))
    actions = [np.asarray(LIBERO_DUMMY_ACTION, dtype=np.float64)] * settle_steps
    for action in actions:
        env.step(action.tolist())
    expert = PickPlaceExpert(env, config)
    success = False
    for _ in range(max_steps):
        action = expert.act()
        actions.append(action)
        _, _, done, _ = env.step(action.tolist())
        if done:
            success = True
            break
    return ExpertEpisode(np.stack(actions), success, settle_steps)


def make_physics_env(bddl_file: str, **kwargs: Any) -> Any:
    """LIBERO's ``OffScreenRenderEnv`` for ``bddl_file`` without cameras (fast: physics only)."""
    from libero.libero.envs import OffScreenRenderEnv

    return OffScreenRenderEnv(
        bddl_file_name=str(bddl_file), has_offscreen_renderer=False, use_camera_obs=False, **kwargs
    )


# ------------------------------------------------------------------------------------ recorded demos


def record_expert_demos(
    suite: str,
    task_id: int,
    states: Sequence[int],
    out_dir: str,
    resolution: int = 128,
    max_steps: int = 300,
    settle_steps: int = 10,
    progress: bool = True,
) -> tuple[Any, list[int]]:
    """Record expert demonstrations of a LIBERO task in LIBERO's released layout; keeps successes only.

    The expert runs without cameras (fast); its actions are then replayed in an env rendering ``agentview``
    and ``robot0_eye_in_hand`` at ``resolution`` (the released size is 128) by
    :func:`aimbot.sim.libero_data.record_demo`, which also re-checks LIBERO's success.

    Returns:
        ``(path, kept)``: the file ``<out_dir>/<suite>/<task>_demo.hdf5`` (None if nothing succeeded) and
        the indices of the initial states whose demos it holds, in order.
    """
    from pathlib import Path

    from libero.libero import benchmark
    from libero.libero.envs import OffScreenRenderEnv
    from tqdm import tqdm

    from aimbot.sim.gl import fix_robosuite_render_contexts
    from aimbot.sim.libero_data import DEMO_SUFFIX, bddl_path, record_demo, write_released_layout

    task_suite = benchmark.get_benchmark_dict()[suite]()
    initial_states = task_suite.get_task_init_states(task_id)
    bddl = bddl_path(suite, task_id)
    physics = make_physics_env(str(bddl))
    episodes = []
    try:
        for index in tqdm(states, desc=f"expert {suite}:{task_id}", disable=not progress):
            episode = run_expert(physics, initial_states[index], max_steps=max_steps, settle_steps=settle_steps)
            if episode.success:
                episodes.append((index, episode))
    finally:
        physics.close()
    if not episodes:
        return None, []
    fix_robosuite_render_contexts()
    kwargs = {"camera_heights": resolution, "camera_widths": resolution}
    camera_env = OffScreenRenderEnv(bddl_file_name=str(bddl), **kwargs)
    demos, kept = [], []
    try:
        for index, episode in tqdm(episodes, desc="recording", disable=not progress):
            demo = record_demo(camera_env, initial_states[index], episode.actions)
            if demo.success:
                demos.append(demo)
                kept.append(index)
    finally:
        camera_env.close()
    if not demos:
        return None, []
    path = Path(out_dir) / suite / f"{Path(str(bddl)).stem}{DEMO_SUFFIX}"
    return write_released_layout(path, demos, bddl, env_kwargs=kwargs), kept


def read_demo_actions(path: str) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """``(actions, init_states)`` of every ``data/demo_i`` of a LIBERO HDF5 file, in demo order."""
    import h5py

    with h5py.File(path, "r") as f:
        names = sorted(f["data"], key=lambda n: int(n.split("_")[-1]))
        actions = [np.asarray(f["data"][n]["actions"], dtype=np.float64) for n in names]
        init_states = [np.asarray(f["data"][n].attrs["init_state"], dtype=np.float64) for n in names]
    return actions, init_states


class ReplayPolicy:
    """A policy that plays recorded action sequences back, episode after episode, in chunks.

    Each call returns the next ``chunk`` actions of the current episode; once an episode's actions are all
    served, the next call starts the next episode. Run it with ``EvalConfig(replan_steps=chunk)`` on the
    episodes' own initial states: a deterministic simulator then reproduces each recorded outcome, and an
    episode that ends early (LIBERO's ``done``) does so exactly after its last action.

    Args:
        episodes: per episode, actions ``(T, 7)``.
        chunk: actions per answer.
        skip: leading actions of each episode not served (the settle steps the evaluation loop runs itself);
            they must be LIBERO's dummy action.
    """

    def __init__(self, episodes: Sequence[np.ndarray], chunk: int = 5, skip: int = 0) -> None:
        from aimbot.sim.libero import LIBERO_DUMMY_ACTION

        if chunk < 1:
            raise fail("chunk", f"is {chunk}", "pass a positive number of actions per answer")
        self.episodes = []
        for i, actions in enumerate(episodes):
            actions = np.asarray(actions, dtype=np.float64)
            if skip and not np.allclose(actions[:skip], LIBERO_DUMMY_ACTION):
                raise fail(f"episode {i}", f"does not start with {skip} dummy actions", "pass skip=0")
            self.episodes.append(actions[skip:])
        self.chunk = chunk
        self.episode = 0
        self.cursor = 0

    def __call__(self, element: Any) -> dict[str, np.ndarray]:
        """``{"actions": (<= chunk, 7)}``: the next recorded actions (``element`` is not looked at)."""
        if self.episode < len(self.episodes) and self.cursor >= len(self.episodes[self.episode]):
            self.episode, self.cursor = self.episode + 1, 0
        if self.episode >= len(self.episodes):
            raise fail("replay", f"was asked for more than its {len(self.episodes)} episodes", "evaluate fewer")
        actions = self.episodes[self.episode][self.cursor : self.cursor + self.chunk]
        self.cursor += self.chunk
        return {"actions": actions}
