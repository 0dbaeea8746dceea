"""Does a small image policy gain from the AimBot cues? Stack-place: demos -> calibration gate -> paired cells ->
cue-readability probe -> analysis (results/, plot.png, loss.png, README).

    python benchmarks/policy/run.py --commit   # the full run (hours): commits each finished cell, resumes from them
    python benchmarks/policy/run.py --smoke --out /tmp/policy_smoke   # tiny budget, what CI runs

robosuite Stack, with the scripted privileged expert grasping and lifting cube A (cameras off); the policy then
carries, aligns, lowers and releases from images only (fixed and wrist camera). The cues of each condition are drawn
by aimbot's ``AimBotObservationWrapper`` on the same demonstration frames and, online, in closed-loop evaluation. An
ACT-style chunked behaviour-cloning CNN is trained per (condition, seed) and evaluated from the same hand-off states
in every cell. Settings: ``config.toml``. Each finished cell writes ``results/cells/<condition>_seed<k>.json``;
demonstrations and checkpoints live in ``cache/`` (git-ignored); a rerun continues from the finished cells.
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
import hashlib
import json
import os
import subprocess
import sys
import time
import traceback
from collections import deque
from collections.abc import Callable
from concurrent.futures import Future, ProcessPoolExecutor
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
import tomllib

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))

from policy import report, stats  # noqa: E402
from policy.bc import TrainConfig  # noqa: E402
from policy.report import write_json  # noqa: E402
from policy.stack import APPROACH_PHASES, CONDITIONS, PLACE_PHASES, SceneConfig  # noqa: E402

CONFIG_PATH = HERE / "config.toml"


@dataclass(frozen=True)
class DemoConfig:
    """Demonstrations (``[demos]``): successful episodes, initial-state seed, DART noise, recording processes."""

    episodes: int = 200
    seed: int = 10_000
    noisy_every: int = 2
    noise_std: float = 0.3
    shards: int = 2


@dataclass(frozen=True)
class ProbeConfig:
    """Cue-readability probe (``[probe]``): full expert episodes, how many of them are held out, training steps."""

    episodes: int = 48
    held_out: int = 16
    seed: int = 20_000
    steps: int = 1500
    bootstrap_rounds: int = 2000


@dataclass(frozen=True)
class EvalConfig:
    """Cells (``[evaluation]``): held-out states, training seeds, the order of the conditions, statistics."""

    states: int = 40
    state_seed: int = 500_000
    seeds: int = 10
    condition_order: tuple[tuple[str, ...], ...] = (("plain", "aimbot"), ("random",), ("fixed_only", "wrist_only"))
    workers: int = 2
    bootstrap_rounds: int = 10_000
    permutation_rounds: int = 20_000
    power_simulations: int = 400


@dataclass(frozen=True)
class CalibrationConfig:
    """The calibration gate (``[calibration]``) and its adjustment rule (README): below the gate, one retry with
    ``train_steps_below`` steps; above it, the first ``demos_ladder[k]`` demonstrations, rung by rung, up to the
    first rung inside the gate (a rung below it ends the ladder: failed)."""

    states: int = 20
    state_seed: int = 600_000
    seed: int = 0
    gate_low: float = 0.30
    gate_high: float = 0.70
    train_steps_below: int = 6000
    demos_ladder: tuple[int, ...] = (100, 70, 50, 35, 25, 18, 12)


@dataclass(frozen=True)
class RunConfig:
    """Every setting of a run (``config.toml``)."""

    scene: SceneConfig = field(default_factory=SceneConfig)
    demos: DemoConfig = field(default_factory=DemoConfig)
    probe: ProbeConfig = field(default_factory=ProbeConfig)
    train: TrainConfig = field(default_factory=TrainConfig)
    evaluation: EvalConfig = field(default_factory=EvalConfig)
    calibration: CalibrationConfig = field(default_factory=CalibrationConfig)
    smoke: bool = False


SECTIONS: dict[str, type] = {
    "scene": SceneConfig,
    "demos": DemoConfig,
    "probe": ProbeConfig,
    "train": TrainConfig,
    "evaluation": EvalConfig,
    "calibration": CalibrationConfig,
}


def load_config(path: Path, smoke: bool) -> RunConfig:
    """The :class:`RunConfig` of ``path`` (TOML), with its ``[smoke]`` overrides when ``smoke``. An unknown section
    or key is an error (a typo must not fall back to a default)."""
    raw = tomllib.loads(path.read_text())
    overrides = raw.pop("smoke", {})
    unknown = set(raw) - set(SECTIONS) | set(overrides) - set(SECTIONS)
    if unknown:
        raise ValueError(f"{path}: unknown section(s) {sorted(unknown)}; known: {sorted(SECTIONS)}")
    sections = {}
    for name, kind in SECTIONS.items():
        values = dict(raw.get(name, {}))
        if smoke:
            values.update(overrides.get(name, {}))
        names = {f.name for f in dataclasses.fields(kind)}
        if set(values) - names:
            raise ValueError(
                f"{path}: [{name}] has unknown key(s) {sorted(set(values) - names)}; known: {sorted(names)}"
            )
        if "condition_order" in values:
            values["condition_order"] = tuple(tuple(group) for group in values["condition_order"])
        if "demos_ladder" in values:
            values["demos_ladder"] = tuple(values["demos_ladder"])
        sections[name] = kind(**values)
    order = [c for group in sections["evaluation"].condition_order for c in group]
    if sorted(order) != sorted(CONDITIONS):
        raise ValueError(f"{path}: [evaluation] condition_order must name each of {CONDITIONS} once, got {order}")
    return RunConfig(**sections, smoke=smoke)


@dataclass(frozen=True)
class Paths:
    """Where a run keeps what: ``results`` (small, committed) and ``cache`` (demonstrations, checkpoints)."""

    out: Path
    results: Path
    cache: Path

    @classmethod
    def at(cls, out: Path) -> Paths:
        return cls(out, out / "results", out / "cache")

    def demo_shards(self, shards: int) -> list[Path]:
        return [self.cache / f"demos_shard{k}.npz" for k in range(shards)]

    @property
    def probe_frames(self) -> Path:
        return self.cache / "probe.npz"

    def cell(self, condition: str, seed: int) -> Path:
        return self.results / "cells" / f"{condition}_seed{seed}.json"

    def probe(self, condition: str) -> Path:
        return self.results / "probe" / f"{condition}.json"


class Log:
    """Timestamped progress lines to stdout and ``<cache>/progress.log``."""

    def __init__(self, path: Path) -> None:
        self.path = path
        path.parent.mkdir(parents=True, exist_ok=True)

    def __call__(self, message: str) -> None:
        line = f"{time.strftime('%H:%M:%S')} {message}"
        print(line, flush=True)
        with self.path.open("a") as f:
            f.write(line + "\n")


def sha256(*arrays: np.ndarray) -> str:
    """SHA-256 (first 16 hex digits) of the arrays' bytes, in order."""
    digest = hashlib.sha256()
    for array in arrays:
        digest.update(np.ascontiguousarray(array).tobytes())
    return digest.hexdigest()[:16]


def limit_threads() -> None:
    """One torch / BLAS thread per process (more are several times slower on a shared 2-core machine)."""
    os.environ["OMP_NUM_THREADS"] = "1"
    import torch

    torch.set_num_threads(1)


# --- stages run in worker processes ----------------------------------------------------------------------------------


def record_shard(config: RunConfig, path: Path, shard: int, episodes: int) -> dict[str, Any]:
    """Record one shard of the demonstrations to ``path``; returns its meta."""
    from policy.stack import record_frames, save_frames

    limit_threads()
    log = Log(path.parent / "progress.log")
    seed = config.demos.seed + 1000 * shard
    frames = record_frames(config.scene, episodes, seed, full_episode=False, noisy_every=config.demos.noisy_every,
                           noise_std=config.demos.noise_std, log=log)  # fmt: skip
    save_frames(frames, path)
    return {"shard": shard, "frames": len(frames.actions), "seconds": frames.seconds}


@dataclass(frozen=True)
class CellSettings:
    """What a cell's policy was trained with: the (possibly calibrated) training settings and demos used."""

    train: TrainConfig
    demos_used: int

    def key(self) -> str:
        return sha256(np.frombuffer(json.dumps(asdict(self), sort_keys=True).encode(), dtype=np.uint8))


def train_or_load(condition: str, seed: int, config: RunConfig, paths: Paths, settings: CellSettings, log: Log) -> Any:
    """The EMA policy of (condition, seed, settings) and its training figures: from ``cache/checkpoints`` when it is
    there (the calibration's plain policy is the plain cell's), else trained and saved there."""
    import torch

    from policy.bc import ChunkPolicy, train_policy
    from policy.stack import load_frames

    checkpoint = paths.cache / "checkpoints" / f"{condition}_seed{seed}_{settings.key()}.pt"
    frames = load_frames(paths.demo_shards(config.demos.shards), (condition,))
    keep = frames.episode < settings.demos_used
    actions, episode = frames.actions[keep], frames.episode[keep]
    identity = {"actions_sha256": sha256(actions, episode), "frames": int(keep.sum()),
                "demo_state_hashes_sha256": sha256(np.array(frames.state_hashes[: settings.demos_used]))}  # fmt: skip
    if checkpoint.exists():
        saved = torch.load(checkpoint, weights_only=False)
        policy = ChunkPolicy(config.scene.size, settings.train.chunk)
        policy.load_state_dict(saved["state_dict"])
        log(f"cell {condition} seed {seed}: policy from {checkpoint.name}")
        return policy.eval(), saved["figures"], identity
    log(f"cell {condition} seed {seed}: training on {identity['frames']} frames of {settings.demos_used} demos")
    policy, figures = train_policy(frames.images[condition][keep], actions, episode, settings.train, seed, log)
    checkpoint.parent.mkdir(parents=True, exist_ok=True)
    tmp = checkpoint.with_name(checkpoint.name + ".tmp")
    torch.save({"state_dict": policy.state_dict(), "figures": figures}, tmp)
    tmp.replace(checkpoint)
    return policy, figures, identity


def run_cell(
    condition: str, seed: int, config: RunConfig, paths: Paths, settings: CellSettings, states: list[int]
) -> dict[str, Any]:
    """Train (or load) the policy of one (condition, seed) and evaluate it closed loop from each state's hand-off."""
    from policy.bc import EnsembleActor
    from policy.stack import evaluate, make_scene

    limit_threads()
    log = Log(paths.cache / "progress.log")
    started, load = time.time(), os.getloadavg()
    policy, figures, identity = train_or_load(condition, seed, config, paths, settings, log)
    env = make_scene(config.scene)
    try:
        start = time.perf_counter()
        episodes = evaluate(env, condition, config.scene, EnsembleActor(policy, settings.train.ensemble_decay),
                            states, log)  # fmt: skip
        eval_seconds = time.perf_counter() - start
    finally:
        env.close()
    cell = {
        "condition": condition,
        "seed": seed,
        "settings": asdict(settings),
        "train": figures,
        **identity,
        "eval_seconds": eval_seconds,
        "eval_steps": sum(e.steps for e in episodes),
        "cell_seconds": time.time() - started,
        "load_average_at_start": load,
        "finished": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        "episodes": [asdict(e) for e in episodes],
        "successes": int(sum(e.success for e in episodes)),
        "n": len(episodes),
    }
    log(f"cell {condition} seed {seed}: {cell['successes']}/{cell['n']} successes "
        f"(train {figures['train_seconds']:.0f} s, eval {eval_seconds:.0f} s)")  # fmt: skip
    return cell


def record_probe_episodes(config: RunConfig, paths: Paths) -> dict[str, Any]:
    """Record the probe's full expert episodes (approach included, no noise) to the cache."""
    from policy.stack import record_frames, save_frames

    limit_threads()
    log = Log(paths.cache / "progress.log")
    log(f"recording {config.probe.episodes} probe episodes")
    frames = record_frames(config.scene, config.probe.episodes, config.probe.seed, full_episode=True, log=log)
    save_frames(frames, paths.probe_frames)
    return {"frames": len(frames.actions), "seconds": frames.seconds}


def probe_targets(phase: np.ndarray, eef: np.ndarray, cube_a: np.ndarray, cube_b: np.ndarray) -> tuple[Any, Any]:
    """The probe's ``(N, 6)`` targets in decimetres, ``[A-to-B offset (B - A), EE-to-object offset (A - EE)]``, and
    ``(N, 6)`` mask: the first three supervised on place frames (carry, lower), the last three on approach frames
    (approach, descend)."""
    targets = np.concatenate([cube_b - cube_a, cube_a - eef], axis=1) * 10.0
    place = np.isin(phase, PLACE_PHASES)
    approach = np.isin(phase, APPROACH_PHASES)
    mask = np.concatenate([np.repeat(place[:, None], 3, 1), np.repeat(approach[:, None], 3, 1)], axis=1)
    return targets.astype(np.float32), mask


def run_probe(condition: str, config: RunConfig, paths: Paths) -> dict[str, Any]:
    """Train the probe of one condition on the probe's training episodes; per-frame squared errors (cm^2) and
    losses on training and held-out episodes."""
    from policy.bc import predict, train_probe
    from policy.stack import load_frames

    limit_threads()
    log = Log(paths.cache / "progress.log")
    frames = load_frames([paths.probe_frames], (condition,))
    targets, mask = probe_targets(frames.phase, frames.eef, frames.cube_a, frames.cube_b)
    held_out = frames.episode >= config.probe.episodes - config.probe.held_out
    train = ~held_out
    log(f"probe {condition}: {int(train.sum())} training frames, {int(held_out.sum())} held-out frames")
    probe, figures = train_probe(frames.images[condition][train], targets[train], mask[train], config.probe.steps,
                                 config.train.batch_size, config.train.lr, config.train.shift_px, 0, log)  # fmt: skip
    out = predict(probe, frames.images[condition])
    squared = (out - targets) ** 2

    def masked_loss(rows: np.ndarray) -> float:
        return float((squared[rows] * mask[rows]).sum() / max(1, mask[rows].sum()))

    # Per frame, squared 3-D error in cm^2 (targets are in decimetres).
    place_cm2, approach_cm2 = squared[:, :3].sum(axis=1) * 100, squared[:, 3:].sum(axis=1) * 100
    return {
        "condition": condition,
        "train": figures,
        "train_loss": masked_loss(train),
        "held_out_loss": masked_loss(held_out),
        "held_out": {
            "episode": frames.episode[held_out].tolist(),
            "phase": frames.phase[held_out].tolist(),
            "place_squared_cm2": np.round(place_cm2[held_out], 4).tolist(),
            "approach_squared_cm2": np.round(approach_cm2[held_out], 4).tolist(),
        },
    }


# --- the driver ------------------------------------------------------------------------------------------------------


class Runner:
    """Runs queued tasks in ``workers`` processes (in this process for one), in queue order, and hands each result
    to its callback in the main process as it finishes (results are written and committed there, one at a time); a
    callback may queue more tasks."""

    def __init__(self, workers: int, log: Log) -> None:
        self.log = log
        self.workers = workers
        self.pool = None
        if workers > 1:
            import multiprocessing

            self.pool = ProcessPoolExecutor(workers, mp_context=multiprocessing.get_context("spawn"))
        self.queue: deque[tuple[str, Callable[..., Any], tuple[Any, ...], Callable[[Any], None]]] = deque()
        self.running: dict[Future[Any], tuple[str, Callable[[Any], None]]] = {}
        self.failures: list[str] = []

    def submit(
        self,
        name: str,
        function: Callable[..., Any],
        args: tuple[Any, ...],
        done: Callable[[Any], None],
        first: bool = False,
    ) -> None:
        """Queue ``function(*args)``, at the end or (``first``) at the front; ``done(result)`` when it finishes."""
        task = (name, function, args, done)
        self.queue.appendleft(task) if first else self.queue.append(task)

    def _finish(self, name: str, done: Callable[[Any], None], result: Callable[[], Any]) -> None:
        try:
            done(result())
        except Exception:  # noqa: BLE001 - one failed task must not lose the others; reported at the end
            self.log(f"FAILED {name}:\n{traceback.format_exc()}")
            self.failures.append(name)

    def wait(self) -> None:
        """Run until the queue is empty and nothing is running."""
        from concurrent.futures import FIRST_COMPLETED
        from concurrent.futures import wait as wait_futures

        while self.queue or self.running:
            if self.pool is None:
                name, function, args, done = self.queue.popleft()
                self._finish(name, done, functools.partial(function, *args))
                continue
            while self.queue and len(self.running) < self.workers:
                name, function, args, done = self.queue.popleft()
                self.running[self.pool.submit(function, *args)] = (name, done)
            finished, _ = wait_futures(list(self.running), return_when=FIRST_COMPLETED)
            for future in finished:
                name, done = self.running.pop(future)
                self._finish(name, done, future.result)

    def close(self) -> None:
        if self.pool is not None:
            self.pool.shutdown(cancel_futures=True)


def git_commit(paths: list[Path], message: str, log: Log) -> None:
    """Commit ``paths`` (only those) on the checkout's current branch; skipped with a log line while a merge is in
    progress or on failure (the next commit picks the files up)."""
    root = HERE.parent.parent
    merge_head = subprocess.run(["git", "-C", str(root), "rev-parse", "--git-path", "MERGE_HEAD"],
                                capture_output=True, text=True).stdout.strip()  # fmt: skip
    if merge_head and (root / merge_head).exists():
        log(f"commit skipped (a merge is in progress): {message}")
        return
    existing = [str(p) for p in paths if p.exists()]
    for attempt in range(5):
        add = subprocess.run(["git", "-C", str(root), "add", "--", *existing], capture_output=True, text=True)
        staged = subprocess.run(["git", "-C", str(root), "diff", "--cached", "--quiet", "--", *existing])
        if add.returncode == 0 and staged.returncode == 0:
            return  # nothing changed
        commit = subprocess.run(["git", "-C", str(root), "commit", "-q", "-m", message, "--", *existing],
                                capture_output=True, text=True)  # fmt: skip
        if add.returncode == 0 and commit.returncode == 0:
            log(f"committed: {message}")
            return
        time.sleep(2 + 3 * attempt)
    log(f"commit FAILED (left for the next one): {message}: {add.stderr.strip()} {commit.stderr.strip()}")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--smoke", action="store_true", help="tiny budget (CI): the pipeline end to end")
    parser.add_argument("--out", type=Path, default=None, help="results/, cache/, plots (default: this folder)")
    parser.add_argument("--config", type=Path, default=CONFIG_PATH, help="settings (default: config.toml here)")
    parser.add_argument("--commit", action="store_true", help="git-commit each finished cell's results")
    args = parser.parse_args(argv)
    config = load_config(args.config, args.smoke)
    paths = Paths.at(args.out or (HERE / "smoke" if args.smoke else HERE))
    log = Log(paths.cache / "progress.log")
    # The top-level README and this folder's README carry the report only for the real run in this folder.
    readme = paths.out.resolve() == HERE and not args.smoke
    limit_threads()
    log(f"run {'smoke' if args.smoke else 'full'} -> {paths.out}")
    runner = Runner(config.evaluation.workers, log)
    try:
        code = run(config, paths, runner, log, commit=args.commit, readme=readme)
    finally:
        runner.close()
    return code


READMES = (HERE / "README.md", HERE.parent.parent / "README.md")


def analysis_outputs(paths: Paths, readme: bool) -> list[Path]:
    """What each commit of the real run holds: the results, the plots and (real run) both READMEs."""
    return [paths.results, paths.out / "plot.png", paths.out / "loss.png", *(READMES if readme else ())]


def run(config: RunConfig, paths: Paths, runner: Runner, log: Log, commit: bool, readme: bool) -> int:
    """Every stage in order, each skipped where its results exist: states, demonstrations, probe episodes,
    calibration gate, cells in (plain, aimbot) pairs, the probe, the rest of the cells; analysis after each cell."""
    from policy.stack import make_scene, usable_states

    def publish(message: str) -> None:
        report.write_all(config, paths, READMES if readme else None, log)
        if commit:
            git_commit(analysis_outputs(paths, readme), message, log)

    # 1. The evaluation and calibration states (expert hand-off succeeds), the same in every cell.
    states_path = paths.results / "states.json"
    if not states_path.exists():
        log("choosing the evaluation and calibration states")
        env = make_scene(config.scene)
        try:
            states = {
                "evaluation": usable_states(env, config.evaluation.state_seed, config.evaluation.states, log),
                "calibration": usable_states(env, config.calibration.state_seed, config.calibration.states, log),
            }
        finally:
            env.close()
        if set(states["evaluation"]) & set(states["calibration"]):
            raise RuntimeError("calibration and evaluation states overlap")
        write_json(states_path, states)
    states = json.loads(states_path.read_text())

    # 2. Demonstrations (cache), their identity in results/demos.json.
    shard_paths = paths.demo_shards(config.demos.shards)
    missing = [k for k, p in enumerate(shard_paths) if not p.exists()]
    per_shard = -(-config.demos.episodes // config.demos.shards)
    for k in missing:
        log(f"recording demonstration shard {k} ({per_shard} episodes)")
        runner.submit(
            f"demo shard {k}", record_shard, (config, shard_paths[k], k, per_shard), lambda meta: log(f"{meta}")
        )
    runner.wait()
    if runner.failures:
        return 1
    demos_path = paths.results / "demos.json"
    demos_meta = demo_identity(config, shard_paths)
    if demos_path.exists():
        committed = json.loads(demos_path.read_text())
        if committed["actions_sha256"] != demos_meta["actions_sha256"]:
            raise RuntimeError(f"the demonstrations in {paths.cache} differ from {demos_path} (recorded elsewhere?): "
                               "delete the cache's demos_shard*.npz and rerun, or results/ to start over")  # fmt: skip
    write_json(demos_path, demos_meta)

    # 3. Calibration gate on the plain condition, calibration states only (None: failed).
    settings = calibrate(config, paths, runner, states["calibration"], log)
    publish("policy run: calibration")

    # 4. The probe: its episodes recorded first (cache), then its five short trainings at the front of the queue.
    def queue_probes(meta: dict[str, Any] | None = None) -> None:
        if meta is not None:
            write_json(paths.results / "probe_episodes.json", meta)
        for condition in CONDITIONS:
            if paths.probe(condition).exists():
                continue

            def probe_done(result: dict[str, Any], condition: str = condition) -> None:
                write_json(paths.probe(condition), result)
                publish(f"policy run: probe {condition}")

            runner.submit(f"probe {condition}", run_probe, (condition, config, paths), probe_done, first=True)

    if paths.probe_frames.exists():
        queue_probes()
    else:
        runner.submit("probe episodes", record_probe_episodes, (config, paths), queue_probes)

    # A failed gate stops the closed-loop part; the probe, which involves no policy, still runs.
    if settings is None:
        runner.wait()
        report.write_all(config, paths, READMES if readme else None, log)
        log("calibration gate failed: no cells (results/calibration.json, README); the probe ran")
        return 3

    # 5. Cells in the configured order: (plain, aimbot) pairs of seeds 0, 1, ... first.
    total = config.evaluation.seeds * len(CONDITIONS)
    for group in config.evaluation.condition_order:
        for seed in range(config.evaluation.seeds):
            for condition in group:
                path = paths.cell(condition, seed)
                if path.exists():
                    continue

                def done(cell: dict[str, Any], path: Path = path) -> None:
                    write_json(path, cell)
                    finished = len(list((paths.results / "cells").glob("*.json")))
                    publish(f"policy run: cell {cell['condition']} seed {cell['seed']} ({finished} of {total}): "
                            f"{cell['successes']}/{cell['n']}")  # fmt: skip

                runner.submit(f"cell {condition} seed {seed}", run_cell,
                              (condition, seed, config, paths, settings, states["evaluation"]), done)  # fmt: skip
    runner.wait()
    report.write_all(config, paths, READMES if readme else None, log)
    if runner.failures:
        log(f"FAILED tasks: {runner.failures}")
        return 1
    log(f"run complete: {paths.results}")
    return 0


def demo_identity(config: RunConfig, shard_paths: list[Path]) -> dict[str, Any]:
    """What results/demos.json records of the demonstrations: counts, seeds, hashes of the actions and initial
    states, and per condition and view the share of frames whose image differs from the plain one."""
    from policy.stack import load_frames

    frames = load_frames(shard_paths)
    plain = frames.images["plain"]
    differs = {
        c: [float(np.mean((frames.images[c][:, v] != plain[:, v]).any(axis=(1, 2, 3)))) for v in range(2)]
        for c in CONDITIONS
    }
    same_as_aimbot = {
        "fixed_only_fixed_view": bool(np.array_equal(frames.images["fixed_only"][:, 0], frames.images["aimbot"][:, 0])),
        "wrist_only_wrist_view": bool(np.array_equal(frames.images["wrist_only"][:, 1], frames.images["aimbot"][:, 1])),
    }
    lengths = np.bincount(frames.episode)
    return {
        "episodes": len(frames.seeds),
        "attempts": frames.attempts,
        "frames": len(frames.actions),
        "frames_per_episode": [int(lengths.min()), float(lengths.mean()), int(lengths.max())],
        "phases": {str(p): int(n) for p, n in zip(*np.unique(frames.phase, return_counts=True), strict=True)},
        "seconds": frames.seconds,
        "actions_sha256": sha256(frames.actions, frames.episode),
        "state_hashes_sha256": sha256(np.array(frames.state_hashes)),
        "seeds": frames.seeds,
        "share_of_frames_with_cues_per_view": differs,
        "ablation_views_equal_aimbot": same_as_aimbot,
    }


def calibrate(
    config: RunConfig, paths: Paths, runner: Runner, calibration_states: list[int], log: Log
) -> CellSettings | None:
    """The calibration gate: the plain policy of the calibration seed on the calibration states, with the
    configured settings, then the adjustment rule (README, :class:`CalibrationConfig`). Returns the frozen
    settings, or None when the gate failed (both recorded in results/calibration.json). The smoke run records the
    gate without enforcing it (its tiny budget cannot pass it)."""
    path = paths.results / "calibration.json"
    record = json.loads(path.read_text()) if path.exists() else {"attempts": []}
    cal = config.calibration
    attempts = record["attempts"]
    while True:
        if attempts and (attempts[-1]["inside_gate"] or config.smoke):
            last = attempts[-1]
            settings = CellSettings(TrainConfig(**last["settings"]["train"]), last["settings"]["demos_used"])
            record.update(passed=bool(last["inside_gate"]), frozen=asdict(settings))
            write_json(path, record)
            if not last["inside_gate"]:
                log(f"smoke: calibration {last['successes']}/{last['n']} outside the gate, not enforced")
            return settings
        settings = next_calibration(config, attempts, record)
        if settings is None:
            record.update(passed=False, frozen=None)
            write_json(path, record)
            return None
        log(f"calibration attempt {len(attempts) + 1}: plain seed {cal.seed}, {settings.train.steps} steps, "
            f"{settings.demos_used} demos, {len(calibration_states)} calibration states")  # fmt: skip
        results: list[dict[str, Any]] = []
        runner.submit("calibration", run_cell, ("plain", cal.seed, config, paths, settings, calibration_states),
                      results.append)  # fmt: skip
        runner.wait()
        if not results:
            raise RuntimeError("the calibration cell failed (progress.log)")
        cell = results[0]
        rate = cell["successes"] / cell["n"]
        attempts.append({"settings": asdict(settings), "successes": cell["successes"], "n": cell["n"],
                         "rate": rate, "wilson95": stats.wilson_interval(cell["successes"], cell["n"]),
                         "inside_gate": cal.gate_low <= rate <= cal.gate_high, "cell": cell})  # fmt: skip
        record.update(gate=[cal.gate_low, cal.gate_high], enforced=not config.smoke)
        write_json(path, record)


def next_calibration(config: RunConfig, attempts: list[dict[str, Any]], record: dict[str, Any]) -> CellSettings | None:
    """The settings of the next calibration attempt after ``attempts`` (none inside the gate), or None when the rule
    is exhausted. The rule reads the first attempt (also on a resume): below the gate, one retry with more steps;
    above it, the demonstration ladder rung by rung, stopping at a rung that falls below the gate. Writes the rule
    applied into ``record["adjustment"]``."""
    cal = config.calibration
    if not attempts:
        return CellSettings(config.train, config.demos.episodes)
    first = attempts[0]
    if first["rate"] < cal.gate_low:
        record["adjustment"] = (f"plain {first['successes']}/{first['n']} below the gate: {cal.train_steps_below} "
                                "gradient steps")  # fmt: skip
        if len(attempts) > 1:
            return None
        return CellSettings(replace(config.train, steps=cal.train_steps_below), config.demos.episodes)
    record["adjustment"] = (f"plain {first['successes']}/{first['n']} above the gate: the first N demonstrations, N "
                            f"down the ladder {', '.join(map(str, cal.demos_ladder))} to the first rung inside the "
                            "gate")  # fmt: skip
    rung = len(attempts) - 1
    if rung >= len(cal.demos_ladder) or attempts[-1]["rate"] < cal.gate_low:
        return None
    return CellSettings(config.train, cal.demos_ladder[rung])


if __name__ == "__main__":
    raise SystemExit(main())
