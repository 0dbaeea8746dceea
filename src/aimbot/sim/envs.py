"""Creating robosuite scenes that render what AimBot needs (RGB + depth), with the render-context fix."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from aimbot.errors import fail

DEFAULT_CAMERAS = ("agentview", "robot0_eye_in_hand")


def make_env(
    task: str = "Lift",
    cameras: Sequence[str] = DEFAULT_CAMERAS,
    width: int = 256,
    height: int = 256,
    *,
    seed: int | None = None,
    **kwargs: Any,
) -> Any:
    """A robosuite ``task`` with a Panda whose ``cameras`` render RGB and depth at ``width`` x ``height``.

    Offscreen only, OSC_POSE control (7-D delta pose + gripper actions on robosuite 1.4 and 1.5, see
    :func:`aimbot.sim.compat.osc_pose_controller_config`), 20 Hz, a horizon of 10,000 steps and
    ``ignore_done``; ``kwargs`` override these or pass more of ``robosuite.make``'s arguments. Applies
    :func:`aimbot.sim.fix_robosuite_render_contexts` first.

    Args:
        seed: makes the scene reproducible: robosuite 1.5's own generator (object sizes, placements; without
            a seed it draws fresh entropy, so Lift's cube changes size from one env to the next) and
            numpy's global generator, which robosuite 1.4 (and older 1.5 code) draws from.
    """
    import robosuite

    from aimbot.sim.compat import make_kwargs
    from aimbot.sim.gl import fix_robosuite_render_contexts

    if task not in robosuite.ALL_ENVIRONMENTS:
        raise fail("task", f"is {task!r}", f"pick one of {sorted(robosuite.ALL_ENVIRONMENTS)}")
    fix_robosuite_render_contexts()
    if seed is not None:
        np.random.seed(seed)  # noqa: NPY002 - robosuite draws from numpy's global RNG
    options: dict[str, Any] = {
        "robots": "Panda",
        "has_renderer": False,
        "has_offscreen_renderer": True,
        "use_camera_obs": True,
        "camera_names": list(cameras),
        "camera_heights": height,
        "camera_widths": width,
        "camera_depths": True,
        "control_freq": 20,
        "horizon": 10_000,
        "ignore_done": True,
        **make_kwargs(seed),
    }
    return robosuite.make(task, **(options | kwargs))
