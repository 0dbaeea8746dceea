"""Cue stacks (:mod:`aimbot.cues`) in the datasets job: the trajectory from the episode's own end-effector
positions before each frame, the chunk preview from its recorded actions after it.

Frame ``t`` of an episode gets ``CueInputs(history=positions[t - L : t], chunk=actions[t : t + horizon])``,
``L`` = :data:`aimbot.cues.EPISODE_HISTORY_LENGTH` (as the closed-loop wrappers keep), ``horizon`` and the
meaning of the actions from the spec's ``[actions]`` table (:class:`aimbot.datasets.spec.ActionsSpec`).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import Any

import numpy as np

from aimbot.cues import EPISODE_HISTORY_LENGTH, ChunkCue, CueInputs, CueStack, TrajectoryCue, augment
from aimbot.datasets.episode import Episode
from aimbot.datasets.spec import CameraInputs, Spec, SpecError, episode_actions
from aimbot.render import View


def dataset_stack(style: Any, spec: Spec) -> CueStack:
    """The :class:`aimbot.CueStack` a job draws for ``style`` (a Style, stack, preset name or ``+``-combination):
    its chunk cues take the action mapping (``kind``, ``scale_m``) of the spec's ``[actions]`` table, which
    knows what the dataset's actions mean.

    Raises:
        SpecError: the stack previews a chunk and the spec has no ``[actions]`` table.
    """
    stack = CueStack.resolve(style)
    if not any(isinstance(cue, ChunkCue) for cue in stack.extras):
        return stack
    a = spec.actions
    if a is None:
        raise SpecError(
            f"style: {stack.name!r} previews an action chunk but spec {spec.source} does not say what the actions "
            'are; add [actions] with key = the action column, kind = "delta" (with scale_m, metres per unit) or '
            '"absolute" (base-frame positions), or drop the chunk cue'
        )
    extras = tuple(
        dataclasses.replace(cue, actions=a.kind, scale_m=a.scale_m) if isinstance(cue, ChunkCue) else cue
        for cue in stack.extras
    )
    return CueStack(stack.name, stack.style, extras)


def draw_stack_columns(
    cameras: Mapping[str, CameraInputs],
    ee: Any,
    stack: CueStack,
    spec: Spec,
    episode: Episode,
    metadata: Mapping[str, Any] | None = None,
    undrawn: dict[str, int] | None = None,
) -> dict[str, np.ndarray]:
    """Per camera the upright frames ``(T, H, W, 3)`` uint8 with ``stack`` drawn, frame by frame with
    :func:`aimbot.augment` (every view of a frame sees the same jittered pose, as in the closed loop); adds to
    ``undrawn[camera]`` the frames whose core cue was not drawn (end-effector out of view or hidden).

    Convention:
        As :func:`aimbot.datasets.spec.episode_inputs` (upright images); ``ee`` the episode's batched
        end-effector; world metres.
    """
    wants_history = any(isinstance(cue, TrajectoryCue) for cue in stack.extras)
    actions, base = (None, None)
    horizon = 0
    if any(isinstance(cue, ChunkCue) for cue in stack.extras):
        assert spec.actions is not None  # dataset_stack refused it otherwise
        actions, base = episode_actions(spec, episode, metadata)
        horizon = spec.actions.horizon
    positions = np.asarray(ee.position, dtype=np.float64)
    out = {name: np.empty_like(c.rgb) for name, c in cameras.items()}
    for t in range(episode.length):
        inputs = CueInputs(
            history=positions[max(0, t - EPISODE_HISTORY_LENGTH) : t] if wants_history else None,
            chunk=None if actions is None else actions[t : t + horizon],
            world_from_base=base,
        )
        views = {
            name: View(
                c.rgb[t], c.depth[t], c.camera.frame(t) if c.camera.num_frames else c.camera, c.kind, c.depth_scale
            )  # fmt: skip
            for name, c in cameras.items()
        }
        result = augment(views, ee.frame(t), style=stack, inputs=inputs)
        for name, image in result.images.items():
            out[name][t] = image
            trace = result.traces[name]
            if undrawn is not None and trace is not None and not trace.start_visible:
                undrawn[name] = undrawn.get(name, 0) + 1
    return out
