"""Overhead of AimBot's gymnasium wrapper on ``env.step`` (robosuite Lift, Panda, two cameras with depth).

Both variants run in this process on the same env, interleaved step by step (plain, wrapped, plain, ...)
so that drift in machine load hits both alike; depth is rendered in both (AimBot needs it). The first
wrapped steps (numba compilation) are excluded as warm-up.

    python benchmarks/bench_sim_wrapper.py [--steps 20] [--size 256]

Target: the wrapper adds at most 5 % to env.step.
"""

from __future__ import annotations

import argparse
import statistics
import time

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
    times: dict[str, list[float]] = {"plain": [], "wrapped": []}
    for i in range(args.warmup + args.steps):
        for name, target in (("plain", plain), ("wrapped", wrapped)):
            action = np.clip(rng.normal(scale=0.3, size=7), -1, 1)
            start = time.perf_counter()
            target.step(action)
            elapsed = time.perf_counter() - start
            if i >= args.warmup:
                times[name].append(elapsed)
    # The wrapper's own work on the last observation, timed alone (less sensitive to machine load).
    obs, *_ = plain.step(np.zeros(7))
    alone = []
    for _ in range(args.steps):
        start = time.perf_counter()
        wrapped.observation(obs)
        alone.append(time.perf_counter() - start)
    env.close()

    plain_s = statistics.median(times["plain"])
    wrapped_s = statistics.median(times["wrapped"])
    ratio = wrapped_s / plain_s
    print(f"robosuite Lift, Panda, {len(cameras)} cameras {args.size}x{args.size} RGB + depth, "
          f"MUJOCO_GL={backend}, {args.steps} interleaved steps per variant (median)")  # fmt: skip
    print(f"  env.step            : {1000 * plain_s:8.1f} ms  (mean {1000 * statistics.mean(times['plain']):.1f})")
    print(f"  env.step + AimBot   : {1000 * wrapped_s:8.1f} ms  (mean {1000 * statistics.mean(times['wrapped']):.1f})")
    alone_s = statistics.median(alone)
    print(f"  wrapper work alone  : {1000 * alone_s:8.2f} ms  ({100 * alone_s / plain_s:.2f} % of env.step)")
    print(f"  ratio wrapped/plain : {ratio:.4f}  (overhead {100 * (ratio - 1):+.2f} %, target <= "
          f"{100 * TARGET_OVERHEAD:.0f} %: {'met' if ratio - 1 <= TARGET_OVERHEAD else 'NOT met'})")  # fmt: skip
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
