"""Success rate of the scripted LIBERO expert (aimbot.sim.libero_expert) over the benchmark's initial states.

Runs in the LIBERO venv (.venv-libero), physics only (no cameras):

    MUJOCO_GL=osmesa .venv-libero/bin/python benchmarks/bench_libero_expert.py \
        --task libero_object:0 --task libero_object:5 --states 20

Prints, per task, successes / episodes, mean steps and wall seconds per episode; writes JSON with --out.
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--task", action="append", default=None, help="SUITE:TASK_ID (repeatable)")
    parser.add_argument("--states", type=int, default=20, help="initial states per task (from the first)")
    parser.add_argument("--max-steps", type=int, default=300, help="expert steps per episode")
    parser.add_argument("--out", default=None, help="JSON file for the results")
    args = parser.parse_args()

    from libero.libero import benchmark

    from aimbot.sim.libero_data import bddl_path
    from aimbot.sim.libero_expert import make_physics_env, run_expert

    results = []
    for spec in args.task or ["libero_object:0", "libero_object:5"]:
        suite, task_id = spec.split(":")
        task_suite = benchmark.get_benchmark_dict()[suite]()
        states = task_suite.get_task_init_states(int(task_id))[: args.states]
        env = make_physics_env(str(bddl_path(suite, int(task_id))))
        outcomes, steps, seconds = [], [], []
        for i, state in enumerate(states):
            start = time.perf_counter()
            episode = run_expert(env, state, max_steps=args.max_steps)
            seconds.append(time.perf_counter() - start)
            outcomes.append(episode.success)
            steps.append(len(episode.actions))
            print(f"  {spec} state {i:2d}: {'success' if episode.success else 'FAIL'} "
                  f"{len(episode.actions)} steps {seconds[-1]:.1f} s", flush=True)  # fmt: skip
        env.close()
        record = {"task": spec, "name": task_suite.get_task(int(task_id)).name, "episodes": len(outcomes),
                  "successes": int(sum(outcomes)), "success_rate": float(np.mean(outcomes)),
                  "mean_steps": float(np.mean(steps)), "seconds_per_episode": float(np.mean(seconds)),
                  "failed_states": [i for i, ok in enumerate(outcomes) if not ok]}  # fmt: skip
        results.append(record)
        print(f"{spec} {record['name']}: {record['successes']}/{record['episodes']} "
              f"({100 * record['success_rate']:.0f}%), {record['mean_steps']:.0f} steps, "
              f"{record['seconds_per_episode']:.1f} s/episode", flush=True)  # fmt: skip
    if args.out:
        with open(args.out, "w") as f:
            json.dump(results, f, indent=2)


if __name__ == "__main__":
    main()
