"""Does a small image policy gain from the AimBot cues? Demos -> train -> closed-loop eval -> results.json, plot.png.

    python benchmarks/policy/run.py            # the full run (about 70 min on a loaded 2-core machine)
    python benchmarks/policy/run.py --smoke    # tiny budget, a couple of minutes: the pipeline end to end

Scripted privileged expert demonstrations on robosuite Stack (cube A onto cube B) with both cameras and depth;
the cues of each condition are drawn by aimbot's ``AimBotObservationWrapper`` on the demo frames and, online,
in closed-loop evaluation. A CNN behaviour-cloning policy (images only, no proprioception) is trained per
condition (plain, aimbot: default style, random: the misaligned control preset) and training seed, then
evaluated on the same seeded initial states in every condition. Each finished (condition, seed) cell is saved
under ``<work>/cells/``: a crashed or interrupted run resumes where it stopped.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))

from policy import stats  # noqa: E402
from policy.stack import CONDITIONS, SceneConfig  # noqa: E402


@dataclass(frozen=True)
class RunConfig:
    """Budget of one run.

    Attributes:
        demos: successful expert demonstrations recorded (shared by every condition).
        epochs: behaviour-cloning epochs per policy.
        seeds: training seeds per condition.
        episodes: closed-loop episodes per (condition, seed); the initial states are the same in every cell.
        scene: render size, control rate, horizon, cue scale.
        torch_threads: CPU threads of torch.
    """

    demos: int = 50
    epochs: int = 20
    seeds: int = 5
    episodes: int = 16
    scene: SceneConfig = field(default_factory=SceneConfig)
    # More than one thread is several times slower on a 2-core machine shared with other work (measured).
    torch_threads: int = 1


FULL = RunConfig()
SMOKE = RunConfig(demos=2, epochs=1, seeds=2, episodes=2, scene=SceneConfig(horizon=8))
# Initial states of the evaluation episodes: far from the demos' seeds (10_000, 10_001, ...).
EVAL_SEED_BASE = 500_000


class Log:
    """Timestamped progress lines to stdout and ``<work>/progress.log``."""

    def __init__(self, path: Path) -> None:
        self.path = path
        path.parent.mkdir(parents=True, exist_ok=True)

    def __call__(self, message: str) -> None:
        line = f"{time.strftime('%H:%M:%S')} {message}"
        print(line, flush=True)
        with self.path.open("a") as f:
            f.write(line + "\n")


def load_or_record_demos(config: RunConfig, work: Path, log: Log) -> dict[str, Any]:
    """The demonstrations at ``<work>/demos.npz``, recorded first when missing."""
    from policy.stack import record_demos

    path = work / "demos.npz"
    if not path.exists():
        log(f"recording {config.demos} expert demonstrations")
        demos = record_demos(config.scene, config.demos, log=log)
        meta = {"seconds": demos.seconds, "attempts": len(demos.successes), "kept": int(sum(demos.successes))}
        tmp = work / "demos.tmp.npz"
        np.savez(tmp, actions=demos.actions, episode=demos.episode, meta=json.dumps(meta),
                 **{f"images_{c}": v for c, v in demos.images.items()})  # fmt: skip
        tmp.replace(path)
    data = np.load(path)
    meta = json.loads(str(data["meta"]))
    out = {
        "actions": data["actions"],
        "episode": data["episode"],
        "images": {c: data[f"images_{c}"] for c in CONDITIONS},
        "meta": meta,
    }
    log(f"demos: {meta['kept']} kept of {meta['attempts']} expert attempts, {len(out['actions'])} frames, "
        f"recorded in {meta['seconds']:.0f} s")  # fmt: skip
    return out


def run_cell(
    condition: str, seed: int, demos: dict[str, Any], env: Any, config: RunConfig, work: Path, log: Log
) -> dict[str, Any]:
    """Train the policy of one (condition, seed) and evaluate it closed loop."""
    import torch

    from policy.bc import TrainConfig, actor, train
    from policy.stack import evaluate

    log(f"cell {condition} seed {seed}: training on {len(demos['actions'])} frames")
    policy, figures = train(demos["images"][condition], demos["actions"], TrainConfig(epochs=config.epochs), seed, log)
    torch.save(policy.state_dict(), work / "cells" / f"{condition}_seed{seed}.pt")
    episode_seeds = [EVAL_SEED_BASE + i for i in range(config.episodes)]
    start = time.perf_counter()
    episodes = evaluate(env, condition, config.scene, actor(policy), episode_seeds, log)
    eval_seconds = time.perf_counter() - start
    steps = sum(e.steps for e in episodes)
    cell = {
        "condition": condition,
        "seed": seed,
        "train": figures,
        "eval_seconds": eval_seconds,
        "eval_steps": steps,
        "seconds_per_eval_step": eval_seconds / max(steps, 1),
        "episodes": [asdict(e) for e in episodes],
        "successes": int(sum(e.success for e in episodes)),
        "grasped": int(sum(e.grasped for e in episodes)),
        "lifted": int(sum(e.lifted for e in episodes)),
        "n": len(episodes),
    }
    log(f"cell {condition} seed {seed}: {cell['successes']}/{cell['n']} successes "
        f"(train {figures['train_seconds']:.0f} s, eval {eval_seconds:.0f} s)")  # fmt: skip
    return cell


def summarise(cells: list[dict[str, Any]], config: RunConfig, demos_meta: dict[str, Any]) -> dict[str, Any]:
    """results.json's content: per cell, per condition (pooled over seeds), aimbot-vs-plain and
    random-vs-plain tests, and the episodes a 10-point gain would need."""
    by_condition: dict[str, Any] = {}
    outcomes: dict[str, np.ndarray] = {}
    lift_outcomes: dict[str, np.ndarray] = {}
    for condition in CONDITIONS:
        mine = sorted((c for c in cells if c["condition"] == condition), key=lambda c: c["seed"])
        s, n = sum(c["successes"] for c in mine), sum(c["n"] for c in mine)
        per_seed = [
            {
                "seed": c["seed"],
                "successes": c["successes"],
                "n": c["n"],
                "rate": c["successes"] / c["n"],
                "wilson95": stats.wilson_interval(c["successes"], c["n"]),
            }  # fmt: skip
            for c in mine
        ]
        rates = [p["rate"] for p in per_seed]
        episodes = [e for c in mine for e in c["episodes"]]
        lifted = sum(e["lifted"] for e in episodes)
        grasped = sum(e["grasped"] for e in episodes)
        distances = [e["min_lifted_xy_m"] for e in episodes if e["min_lifted_xy_m"] is not None]
        by_condition[condition] = {
            "successes": s,
            "n": n,
            "rate": s / n if n else float("nan"),
            "wilson95": stats.wilson_interval(s, n),
            "per_seed": per_seed,
            "seed_rate_std": float(np.std(rates, ddof=1)) if len(rates) > 1 else 0.0,
            "grasped": grasped,
            "grasped_wilson95": stats.wilson_interval(grasped, n),
            "lifted": lifted,
            "lifted_wilson95": stats.wilson_interval(lifted, n),
            "min_lifted_xy_m_median": float(np.median(distances)) if distances else None,
        }
        # Episodes in a fixed order (seed, initial state): position i is the same pair in every condition.
        outcomes[condition] = np.array([e["success"] for e in episodes], dtype=np.float64)
        lift_outcomes[condition] = np.array([e["lifted"] for e in episodes], dtype=np.float64)
    comparisons = {}
    for other in ("aimbot", "random"):
        a, b = by_condition[other], by_condition["plain"]
        z, p = stats.two_proportion_z_test(a["successes"], a["n"], b["successes"], b["n"])
        comparisons[f"{other}_vs_plain"] = {
            "difference": a["rate"] - b["rate"],
            "z": z,
            "p_two_proportion_z": p,
            "p_paired_permutation": stats.paired_permutation_p(outcomes[other], outcomes["plain"]),
            "seed_bootstrap95": stats.seed_bootstrap_interval(
                [q["rate"] for q in a["per_seed"]], [q["rate"] for q in b["per_seed"]]
            ),
            "lifted_difference": (a["lifted"] - b["lifted"]) / a["n"],
            "p_lifted_two_proportion_z": stats.two_proportion_z_test(a["lifted"], a["n"], b["lifted"], b["n"])[1],
            "p_lifted_paired_permutation": stats.paired_permutation_p(lift_outcomes[other], lift_outcomes["plain"]),
        }
    base = by_condition["plain"]["rate"]
    power = {
        "base_rate": base,
        "gain": 0.10,
        "alpha": 0.05,
        "power": 0.8,
        "episodes_per_condition": stats.episodes_for_gain(base if base <= 0.9 else 0.9),
    }
    return {
        "task": "robosuite Stack (Panda, OSC_POSE translation + gripper), images only (agentview + wrist)",
        "config": asdict(config),
        "demos": demos_meta,
        "conditions": by_condition,
        "comparisons": comparisons,
        "power": power,
        "cells": cells,
    }


def plot(results: dict[str, Any], path: Path) -> None:
    """Bar chart of success per condition (pooled, 95% Wilson) with each seed's rate as a dot."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5, 3.6), dpi=120)
    colours = {"plain": "#888888", "aimbot": "#2ca02c", "random": "#9467bd"}
    for i, condition in enumerate(CONDITIONS):
        c = results["conditions"][condition]
        low, high = c["wilson95"]
        ax.bar(i - 0.2, c["rate"], width=0.4, color=colours[condition], alpha=0.9,
               label="stacked" if i == 0 else None)  # fmt: skip
        ax.errorbar(i - 0.2, c["rate"], yerr=[[c["rate"] - low], [high - c["rate"]]], color="black", capsize=5)
        rates = [p["rate"] for p in c["per_seed"]]
        ax.scatter(i - 0.2 + np.linspace(-0.1, 0.1, len(rates)), rates, color="black", s=10, zorder=3)
        lift = c["lifted"] / c["n"] if c["n"] else 0.0
        lift_low, lift_high = c["lifted_wilson95"]
        ax.bar(i + 0.2, lift, width=0.4, color=colours[condition], alpha=0.35, hatch="//",
               label="cube A lifted" if i == 0 else None)  # fmt: skip
        ax.errorbar(i + 0.2, lift, yerr=[[lift - lift_low], [lift_high - lift]], color="black", capsize=5)
    ax.set_xticks(range(len(CONDITIONS)), [f"{k}\n{results['conditions'][k]['successes']}/"
                                         f"{results['conditions'][k]['n']}" for k in CONDITIONS])  # fmt: skip
    ax.set_ylim(0, 1)
    ax.set_ylabel("rate (95% Wilson; dots: seeds)")
    ax.legend(fontsize=7, loc="upper right")
    cmp = results["comparisons"]["aimbot_vs_plain"]
    ax.set_title(f"Stack, image BC: aimbot - plain = {cmp['difference']:+.2f} (p = {cmp['p_two_proportion_z']:.2f})",
                 fontsize=9)  # fmt: skip
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--smoke", action="store_true", help="tiny budget (CI): the pipeline end to end")
    parser.add_argument("--out", type=Path, default=None, help="results.json and plot.png (default: this folder)")
    parser.add_argument("--work", type=Path, default=None, help="demos, finished cells, progress.log")
    args = parser.parse_args(argv)
    config = SMOKE if args.smoke else FULL
    out = args.out or (HERE / "smoke" if args.smoke else HERE)
    work = args.work or (out / "work")
    log = Log(work / "progress.log")
    start = time.perf_counter()
    os.environ.setdefault("OMP_NUM_THREADS", str(config.torch_threads))
    import torch

    torch.set_num_threads(config.torch_threads)
    log(f"run {'smoke' if args.smoke else 'full'}: {config}")
    demos = load_or_record_demos(config, work, log)
    (work / "cells").mkdir(parents=True, exist_ok=True)
    env = None
    cells = []
    try:
        for seed in range(config.seeds):
            for condition in CONDITIONS:
                path = work / "cells" / f"{condition}_seed{seed}.json"
                if path.exists():
                    cells.append(json.loads(path.read_text()))
                    log(f"cell {condition} seed {seed}: done before, {cells[-1]['successes']}/{cells[-1]['n']}")
                    continue
                if env is None:
                    from policy.stack import make_scene

                    env = make_scene(config.scene)
                cell = run_cell(condition, seed, demos, env, config, work, log)
                path.write_text(json.dumps(cell, indent=1))
                cells.append(cell)
    finally:
        if env is not None:
            env.close()
    results = summarise(cells, config, demos["meta"])
    results["wall_seconds_this_invocation"] = time.perf_counter() - start
    results["wall_seconds_total"] = demos["meta"]["seconds"] + sum(
        c["train"]["train_seconds"] + c["eval_seconds"] for c in cells
    )
    out.mkdir(parents=True, exist_ok=True)
    (out / "results.json").write_text(json.dumps(results, indent=1))
    plot(results, out / "plot.png")
    for condition in CONDITIONS:
        c = results["conditions"][condition]
        log(f"{condition}: {c['successes']}/{c['n']} = {c['rate']:.3f} "
            f"[{c['wilson95'][0]:.3f}, {c['wilson95'][1]:.3f}]")  # fmt: skip
    cmp = results["comparisons"]["aimbot_vs_plain"]
    log(f"aimbot - plain = {cmp['difference']:+.3f}, z-test p = {cmp['p_two_proportion_z']:.3f}, "
        f"paired permutation p = {cmp['p_paired_permutation']:.3f}; episodes for +10 points: "
        f"{results['power']['episodes_per_condition']} per condition; wrote {out / 'results.json'}")  # fmt: skip
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
