"""Overhead of AimBot's gymnasium wrapper on ``env.step`` (robosuite Lift, Panda, two cameras with depth).

Both variants run in this process on the same env, interleaved step by step (plain, wrapped, plain, ...)
so that drift in machine load hits both alike; depth is rendered in both (AimBot needs it). The first
wrapped steps (numba compilation) are excluded as warm-up.

    python benchmarks/bench_sim_wrapper.py [--steps 20] [--size 256]

Target: the wrapper adds at most 5 % to env.step.
"""

from __future__ import annotations

import argparse
import time

from step_overhead import interleaved_times, print_overhead

TARGET_OVERHEAD = 0.05


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--steps", type=int, default=20, help="timed steps per variant (default 20)")
    parser.add_argument("--size", type=int, default=256, help="camera width and height (default 256)")
    parser.add_argument("--warmup", type=int, default=3, help="untimed steps per variant first (default 3)")
    args = parser.parse_args()

    from aimbot.sim.gl import configure_headless_gl

    backend = configure_headless_gl()
    import numpy as np
    import robosuite
    from robosuite.wrappers import GymWrapper

    from aimbot.sim.gl import fix_robosuite_render_contexts
    from aimbot.sim.wrappers import AimBotObservationWrapper

    fix_robosuite_render_contexts()
    cameras = ["agentview", "robot0_eye_in_hand"]
    env = robosuite.make(
        "Lift",
        robots="Panda",
        has_renderer=False,
        has_offscreen_renderer=True,
        use_camera_obs=True,
        camera_names=cameras,
        camera_heights=args.size,
        camera_widths=args.size,
        camera_depths=True,
        control_freq=20,
        horizon=10_000,
        ignore_done=True,
    )
    keys = [f"{c}_{kind}" for c in cameras for kind in ("image", "depth")]
    keys += ["robot0_eef_pos", "robot0_eef_quat", "robot0_gripper_qpos"]
    plain = GymWrapper(env, keys=keys, flatten_obs=False)
    wrapped = AimBotObservationWrapper(plain)
    wrapped.reset(seed=0)
    rng = np.random.default_rng(0)
    variants = {"plain": lambda: plain.step(np.clip(rng.normal(scale=0.3, size=7), -1, 1)),
                "wrapped": lambda: wrapped.step(np.clip(rng.normal(scale=0.3, size=7), -1, 1))}  # fmt: skip
    times = interleaved_times(variants, args.steps, args.warmup)
    # The wrapper's own work on the last observation, timed alone (less sensitive to machine load).
    obs, *_ = plain.step(np.zeros(7))
    alone = []
    for _ in range(args.steps):
        start = time.perf_counter()
        wrapped.observation(obs)
        alone.append(time.perf_counter() - start)
    env.close()

    print(f"robosuite Lift, Panda, {len(cameras)} cameras {args.size}x{args.size} RGB + depth, "
          f"MUJOCO_GL={backend}, {args.steps} interleaved steps per variant (median)")  # fmt: skip
    print_overhead(times["plain"], times["wrapped"], alone, TARGET_OVERHEAD)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
