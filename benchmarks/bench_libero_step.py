"""LIBERO (real scene) costs: ``env.step`` with and without AimBot's LIBERO wrapper, and regeneration frames/s.

Runs in the LIBERO venv (.venv-libero). Part 1 steps one ``OffScreenRenderEnv`` (agentview + wrist, RGB +
depth, ``--size``) directly and through :class:`aimbot.sim.wrappers.LiberoAimBotEnv`, interleaved step by
step so that machine load hits both alike; numba's first compilation is warm-up. Part 2 records a short
scripted-expert demo and regenerates it (``states`` mode, RGB + depth at ``--size``) with
:func:`aimbot.datasets.regenerate.regenerate_dataset`, beside the bare cost of setting a state and rendering
both cameras in the same env (what any regeneration pays).

    MUJOCO_GL=osmesa .venv-libero/bin/python benchmarks/bench_libero_step.py [--steps 20] [--size 256]
        [--style official_libero]   # the official rendering, with its own gripper rule

Target: the wrapper adds at most 2 % to env.step.
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

from step_overhead import interleaved_times, print_overhead

TARGET_OVERHEAD = 0.02
TASK = ("libero_object", 0)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--steps", type=int, default=20, help="timed steps per variant (default 20)")
    parser.add_argument("--size", type=int, default=256, help="camera width and height (default 256)")
    parser.add_argument("--warmup", type=int, default=3, help="untimed steps per variant first (default 3)")
    parser.add_argument("--frames", type=int, default=30, help="frames of the regenerated demo (default 30)")
    parser.add_argument("--style", default="default", help="style preset the wrapper draws (default: default)")
    args = parser.parse_args()

    from aimbot.sim.gl import configure_headless_gl, fix_robosuite_render_contexts

    backend = configure_headless_gl()
    import numpy as np
    from libero.libero import benchmark
    from libero.libero.envs import OffScreenRenderEnv

    from aimbot.datasets.regenerate import RegenerateConfig, regenerate_dataset
    from aimbot.sim.libero import LIBERO_CAMERAS
    from aimbot.sim.libero_data import bddl_path, record_demo, write_released_layout
    from aimbot.sim.libero_expert import make_physics_env, run_expert
    from aimbot.sim.obs import open_rule_for_style
    from aimbot.sim.wrappers import AugmentConfig, LiberoAimBotEnv

    fix_robosuite_render_contexts()
    bddl = bddl_path(*TASK)
    state = benchmark.get_benchmark_dict()[TASK[0]]().get_task_init_states(TASK[1])[0]
    env = OffScreenRenderEnv(bddl_file_name=str(bddl), camera_heights=args.size, camera_widths=args.size,
                             camera_depths=True)  # fmt: skip
    augment = AugmentConfig(views=dict(LIBERO_CAMERAS), style=args.style, open_rule=open_rule_for_style(args.style))
    wrapped = LiberoAimBotEnv(env, augment)
    env.reset()
    wrapped.set_init_state(state)
    rng = np.random.default_rng(0)
    variants = {"plain": lambda: env.step(np.clip(rng.normal(scale=0.3, size=7), -1, 1).tolist()),
                "wrapped": lambda: wrapped.step(np.clip(rng.normal(scale=0.3, size=7), -1, 1).tolist())}  # fmt: skip
    times = interleaved_times(variants, args.steps, args.warmup)
    obs, *_ = env.step([0.0] * 7)
    alone = []
    for _ in range(args.steps):
        start = time.perf_counter()
        wrapped.augmenter(env, obs)
        alone.append(time.perf_counter() - start)

    # Part 2: a short expert demo (first --frames actions) in LIBERO's layout, regenerated in states mode.
    physics = make_physics_env(str(bddl))
    actions = run_expert(physics, state).actions[: args.frames]
    physics.close()
    render_times = []
    demo = record_demo(env, state, actions)
    for recorded in demo.states:
        start = time.perf_counter()
        env.set_init_state(recorded)
        render_times.append(time.perf_counter() - start)
    env.close()
    with tempfile.TemporaryDirectory() as tmp:
        source = write_released_layout(Path(tmp) / f"{bddl.stem}_demo.hdf5", [demo], bddl)
        config = RegenerateConfig(width=args.size, height=args.size, mode="states")
        start = time.perf_counter()
        report = regenerate_dataset(source, Path(tmp) / "regenerated.hdf5", config, progress=False)
        regen_s = time.perf_counter() - start

    print(f"LIBERO {TASK[0]}:{TASK[1]} OffScreenRenderEnv, 2 cameras {args.size}x{args.size} RGB + depth, "
          f"MUJOCO_GL={backend}, style {args.style}, {args.steps} interleaved steps per variant (median)")  # fmt: skip
    print_overhead(times["plain"], times["wrapped"], alone, TARGET_OVERHEAD)
    bare_fps = 1.0 / statistics.median(render_times)
    print(f"regeneration (states mode, {args.size}x{args.size} RGB + depth, 2 cameras, env construction included): "
          f"{report.frames} frames in {regen_s:.1f} s = {report.frames / regen_s:.2f} frames/s; "
          f"bare set_init_state + render in the same env: {bare_fps:.2f} frames/s")  # fmt: skip
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
