""":func:`warmup`: every kernel the cue calls use, compiled (or loaded from numba's on-disk cache) before the first cue.

``python -m aimbot.warm`` runs it as a program: the background compile :mod:`aimbot.kernels` starts on a cold
cache (with ``--holding-lock``: it holds the machine's compile lock through a descriptor it inherited).
"""

from __future__ import annotations

import sys
import time
from typing import Any

import numpy as np

from aimbot.kernels import FIRST_CALLS, MACHINE_LOCK


def warmup() -> float:
    """Compile every kernel behind aimbot's cue calls now, or load it from numba's on-disk cache, so that no later
    call of this process waits for a compiler or draws with the slower uncompiled kernels.

    What it compiles: the shooting line and the reticle (one view, one view from raw arrays by
    :class:`aimbot.ViewDrawer`, and a batch with a contiguous and a strided depth stack), the march of
    :func:`aimbot.trace` / :func:`aimbot.trace_batch`, the extra cues of :func:`aimbot.draw_cues` and
    :func:`aimbot.chunk_positions`, the cue layers of :func:`aimbot.cue_layer` and :func:`aimbot.cue_layer_batch`,
    the drawing primitives (:func:`aimbot.draw_line`, ``draw_disc``, ``draw_circle``), the float-image route of
    :class:`aimbot.torch.DrawCues`, and the checks and derived matrices of :class:`aimbot.Camera` and
    :class:`aimbot.EndEffector` (one frame and many): each for the argument types those calls pass, on tiny 8x8
    inputs.

    How long it takes (benchmarks/bench_first_call.py): with an empty cache about a minute on 2 idle cores, 289 s
    on 2 cores under a load of 12-17 (the machine's one background compile, if one is running, is waited for instead of
    compiling twice; a notice says so once); with a warm cache a fraction of a second. Nobody needs to call
    it: without it the first calls draw with the uncompiled kernels while the compile runs in the background
    (see :mod:`aimbot.kernels`). A loop that must never be slower than compiled, e.g. a robot's control loop,
    calls it once at start-up.

    Returns:
        The seconds it took.
    """
    start = time.perf_counter()
    lock = MACHINE_LOCK.acquire()  # waits while another process compiles, then loads what it compiled
    try:
        with FIRST_CALLS.compiling():
            _call_every_kernel()
    finally:
        MACHINE_LOCK.release(lock)
    return time.perf_counter() - start


def _call_every_kernel() -> None:
    """Each public call that runs a kernel, once per argument layout it passes to one (tiny inputs)."""
    # From the defining modules, not the package: aimbot/__init__ imports this module (no import circle).
    from aimbot.camera import Camera
    from aimbot.cues import ChunkCue, CueInputs, chunk_positions, cue_layer, draw_cues
    from aimbot.draw import draw_circle, draw_disc, draw_line
    from aimbot.end_effector import EndEffector
    from aimbot.geometry import matrix_to_quat
    from aimbot.render import cue_layer_batch, render_batch, render_view, reticle, shooting_line
    from aimbot.stream import ViewDrawer
    from aimbot.style import DEFAULT_STYLE
    from aimbot.trace import trace, trace_batch

    size = 8
    k = np.array([[8.0, 0.0, 3.5], [0.0, 8.0, 3.5], [0.0, 0.0, 1.0]])
    camera = Camera(k, np.eye(4), size, size)
    moving = Camera(k, np.stack([np.eye(4)] * 2), size, size)
    Camera.from_world_from_cam(k, np.eye(4), size, size)
    ee = EndEffector([0.0, 0.0, 0.5], [0.0, 0.0, 0.0, 1.0], True, "xyzw", gripper_width_m=0.08)
    EndEffector([0.0, 0.0, 0.5], [1.0, 0.0, 0.0, 0.0], False, quat_order="wxyz")
    EndEffector.from_rotation_matrix([0.0, 0.0, 0.5], np.eye(3), True)
    frames = EndEffector(
        np.array([[0.0, 0.0, 0.5]] * 2), np.array([[0.0, 0.0, 0.0, 1.0]] * 2), np.array([True, False]), "xyzw",
        gripper_width_m=np.array([0.08, 0.04]),
    )  # fmt: skip
    for derived in (camera, moving):
        derived.projection, derived.world_from_cam  # noqa: B018 - computed by kernels on first access
    ee.rotation, frames.rotation  # noqa: B018
    rgb, depth = np.zeros((size, size, 3), np.uint8), np.ones((size, size), np.float32)
    stack, depths = np.zeros((2, size, size, 3), np.uint8), np.ones((2, size, size), np.float32)
    strided_depths = np.broadcast_to(depth, (2, size, size))  # a static depth, read in place
    floats: Any = np.zeros((3, size, size), np.float32).transpose(1, 2, 0)  # a (3, H, W) tensor's memory
    layer_canvas: Any = np.zeros((4, size, size), np.float32).transpose(1, 2, 0)  # DrawCues(output="layer")
    inputs = CueInputs(history=np.zeros((2, 3)), chunk=np.zeros((2, 3)))
    for kind in ("fixed", "wrist"):
        shooting_line(rgb, depth, camera, ee) if kind == "fixed" else reticle(rgb, depth, camera, ee)
        ViewDrawer(kind=kind, quat_order="xyzw").draw(rgb, depth.copy(), k, np.eye(4), np.array([0.0, 0.0, 0.5]),
                                                     np.array([0.0, 0.0, 0.0, 1.0]), True)  # fmt: skip
        trace(depth, camera, ee, kind=kind)
        trace_batch(depths, moving, frames, kind=kind)
        for cameras in (camera, moving):
            render_batch(stack, depths, cameras, frames, kind=kind)
            render_batch(stack, strided_depths, cameras, frames, kind=kind)
        draw_cues(rgb, depth, camera, ee, kind=kind, style="grasp_sense+trajectory+axes+chunk", inputs=inputs)
        cue_layer(depth, camera, ee, kind=kind, style="grasp_sense+trajectory+axes+chunk", inputs=inputs)
        for cameras in (camera, moving):
            cue_layer_batch(depths, cameras, frames, kind=kind)
            cue_layer_batch(strided_depths, cameras, frames, kind=kind)
        for canvas in (floats, layer_canvas):
            render_view(kind, canvas, depth, camera, ee, DEFAULT_STYLE, None, traced=False, float_canvas=True)
    chunk_positions(np.zeros((2, 3)), ee.position, ChunkCue())
    matrix_to_quat(np.eye(3))
    image = rgb.copy()
    draw_line(image, (1.0, 1.0), (6.0, 5.0), 2.0, (255, 0, 0))
    draw_disc(image, (4.0, 4.0), 2.0, (0, 255, 0))
    draw_circle(image, (4.0, 4.0), 3.0, 1.0, (0, 0, 255))


def main(argv: list[str]) -> int:
    """``python -m aimbot.warm [--holding-lock]``: compile every kernel; exit 0 when done."""
    if "--holding-lock" in argv:  # started by aimbot.kernels, which handed this process the machine lock
        with FIRST_CALLS.compiling():
            _call_every_kernel()
    else:
        warmup()
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
