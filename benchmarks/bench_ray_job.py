"""What a user pays for ``aimbot augment`` on each engine, beside a plain decode + re-encode on the same
engine, in one run; and the LeRobot v3.0 read-back's growth with size.

Every measurement runs in a fresh Python process, timed from outside (interpreter start, imports, kernel
loading, engine start-up, writing, finalizing: what one ``aimbot augment`` command costs), on the same
source and codec settings (the source of ``bench_dataset_pipeline.py``, its demos repeated). A row is an
engine and a number of workers:

1. the local engine with 1 and 2 workers;
2. joining a running two-node Ray cluster on 127.0.0.1 (``LoopbackCluster``: ``ray start --head`` plus a
   second raylet, 1 CPU each; started and settled before the rows, as a user's cluster is up before the
   job) with 1 and 2 tasks in flight;
3. with ``--local-ray``, a local Ray instance started by the job (``--engine ray``, no address), 1 and 2 CPUs.

Each row pairs the job with its baseline: the same episodes read and written with the same writer on the
same engine, with as many workers, without AimBot (``run_tasks`` of the job's engine over a plain
"read, write" function: the same processes, pool, Ray tasks, runtime_env and in-flight cap). So the job's
own share ``1 - baseline / job`` is what AimBot adds (kernel loading, drawing, the changed-pixel figure,
its job record, lock and manifest), with the engine's own cost on both sides; a Ray row also prints the
engine's cost, its baseline against the local baseline with as many processes.

Wall times of identical runs differ by tens of percent on a shared machine, so every row runs ``--trials``
times, job and baseline back to back in alternating order, and prints medians and the range of the
paired shares; and beside wall time, CPU seconds (other processes' load hardly changes them): the row's
process tree (user + system of the fresh process and every local process it started and waited for: pool
workers, a local Ray instance's daemons) with the job's verification tasks taken out and, on a joined
cluster, the tasks' own CPU added (they run in the cluster's worker processes, outside the tree; the
baseline's tasks report theirs the same way). The job runs with its final verification (a second,
independent decode of the whole output on the job's engine), whose wall and CPU seconds are taken out of
the share and printed apart.

4. the v3.0 read-back (the final verification's independent reader) for N and 4N episodes: its
   seconds should grow 4x (linear), not 16x.

Usage: ``python benchmarks/bench_ray_job.py [--size 128] [--steps 40] [--repeat 20] [--trials 3]
[--format lerobot-v21] [--no-read-back] [--local-only] [--local-ray]``.
Needs robosuite + MUJOCO_GL (osmesa/egl), h5py, pyarrow, PyAV, psutil and ``aimbot[ray]``.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

HERE = Path(__file__).resolve().parent
sys.path[:0] = [str(HERE), str(HERE.parent / "tests" / "datasets")]

from ray_cluster import LoopbackCluster  # noqa: E402

from bench_dataset_pipeline import make_source, repeat_demos  # noqa: E402


def run_job(source: Path, spec: Path, out: Path, sink: str, verify: bool = False, **engine: Any) -> Any:
    """One augmentation job; its :class:`~aimbot.datasets.job.AugmentReport`."""
    from aimbot.datasets.hdf5 import Hdf5Reader
    from aimbot.datasets.job import augment_dataset, open_sink

    reader = Hdf5Reader(source)
    writer, layout = open_sink(out, sink, reader.metadata)
    return augment_dataset(reader, writer, spec, "default", layout=layout, progress=False, verify=verify, **engine)


def plain_episode(task: tuple[Any, Any, Any, int]) -> tuple[int, float]:
    """Read one episode and write it with the job's writer, without AimBot: the baseline's unit of work
    (as the job's ``augment_episode``); (frames, CPU seconds of this task)."""
    from aimbot.datasets.job import output_columns

    cpu_start = time.process_time()
    reader, writer, spec, index = task
    episode = reader.read_episode(index)
    writer.write_episode(output_columns(episode, spec, None, keep_raw=False))
    return episode.length, time.process_time() - cpu_start


def run_plain(source: Path, spec_path: Path, out: Path, sink: str, **engine: Any) -> tuple[int, float]:
    """The baseline on the job's engine (``run_tasks`` with the job's arguments); (frames, tasks' CPU s)."""
    from aimbot.datasets.engines import RayOptions, run_tasks
    from aimbot.datasets.hdf5 import Hdf5Reader
    from aimbot.datasets.job import open_sink
    from aimbot.datasets.spec import load_spec

    reader = Hdf5Reader(source)
    spec = load_spec(spec_path)
    writer, _ = open_sink(out, sink, reader.metadata)
    tasks = [(reader, writer, spec, index) for index in reader.episode_indices()]
    ray = RayOptions(address=engine.pop("ray_address", None))
    frames, cpu_s = 0, 0.0
    for outcome in run_tasks(plain_episode, tasks, ray=ray, name=lambda t: f"plain_episode[{t[3]}]", **engine):
        if outcome.error is not None:
            raise RuntimeError(outcome.traceback)
        frames += outcome.result[0]
        cpu_s += outcome.result[1]
    writer.finalize({})
    return frames, cpu_s


def child(config: dict[str, Any]) -> dict[str, Any]:
    """One measurement, in this fresh process: the baseline or the job; what it did, as JSON."""
    source, spec, out, sink = Path(config["source"]), Path(config["spec"]), Path(config["out"]), config["format"]
    engine = {k: config[k] for k in ("workers", "engine", "ray_address") if config.get(k) is not None}
    if config["kind"] == "plain":
        frames, cpu_s = run_plain(source, spec, out, sink, **engine)
        return {"frames": frames, "cpu_s": cpu_s, "verify_s": 0.0, "verify_cpu_s": 0.0}
    report = run_job(source, spec, out, sink, verify=True, **engine)
    return {"frames": report.frames, "verify_s": report.verify_s, "startup_s": report.startup_s,
            "render_s": report.render_s, "task_s": report.task_s, "episode_s": report.seconds,
            "cpu_s": report.cpu_s, "verify_cpu_s": report.verify_cpu_s}  # fmt: skip


def tree_cpu_s() -> float:
    """CPU seconds (user + system) of this process's finished and waited-for descendants."""
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def measure(config: dict[str, Any], env: dict[str, str]) -> tuple[float, float, dict[str, Any]]:
    """Run one row in a fresh process; (wall seconds from outside, CPU seconds of its process tree,
    what it reported)."""
    start, cpu_start = time.perf_counter(), tree_cpu_s()
    done = subprocess.run([sys.executable, __file__, "--child", json.dumps(config)], env=env,
                          capture_output=True, text=True, timeout=3600)  # fmt: skip
    seconds, cpu_s = time.perf_counter() - start, tree_cpu_s() - cpu_start
    if done.returncode != 0:
        raise RuntimeError(f"row {config} failed:\n{done.stderr[-4000:]}")
    return seconds, cpu_s, json.loads(done.stdout.strip().splitlines()[-1])


def wait_until_idle(cluster: LoopbackCluster, cpu_percent: float = 20.0, timeout_s: float = 120.0) -> float:
    """Wait until the cluster's processes use under ``cpu_percent`` of a CPU together (its dashboard and
    agents start for a while after it answers); seconds waited."""
    import psutil

    start = time.monotonic()
    while time.monotonic() - start < timeout_s:
        processes = cluster.processes()
        for process in processes:
            try:
                process.cpu_percent(None)
            except psutil.NoSuchProcess:
                pass
        time.sleep(2.0)
        used = 0.0
        for process in processes:
            try:
                used += process.cpu_percent(None)
            except psutil.NoSuchProcess:
                pass
        if used < cpu_percent:
            break
    return time.monotonic() - start


def read_back_seconds(source: Path, spec: Path, folder: Path, repeat: int) -> tuple[int, float]:
    """Episodes and seconds to read a v3.0 output of the source repeated ``repeat`` times back."""
    from aimbot.datasets.verify import read_output

    big = folder / f"rb{repeat}.hdf5"
    repeat_demos(source, big, repeat)
    shutil.copy(spec, big.with_name(big.stem + ".aimbot.toml"))
    out = folder / f"rb{repeat}"
    run_job(big, spec, out, "lerobot-v30")
    start = time.perf_counter()
    episodes = sum(1 for _ in read_output(out))
    return episodes, time.perf_counter() - start


class Row:
    """One engine and worker count: its paired measurements, trial by trial."""

    def __init__(self, label: str, workers: int, config: dict[str, Any], env: dict[str, str]):
        self.label, self.workers, self.config, self.env = label, workers, config, env
        self.trials: list[dict[str, Any]] = []

    def run(self, common: dict[str, Any], folder: Path, job_first: bool) -> None:
        """One trial: the baseline and the job back to back, in the given order, each a fresh process."""
        n = len(self.trials)
        kinds = ("job", "plain") if job_first else ("plain", "job")
        trial: dict[str, Any] = {}
        for kind in kinds:
            config = {**common, **self.config, "kind": kind, "workers": self.workers,
                      "out": str(folder / f"{self.label.replace(' ', '_')}-{kind}{n}")}  # fmt: skip
            seconds, tree_cpu, done = measure(config, self.env)
            # On a joined cluster the tasks run in the cluster's workers, outside the process tree.
            on_cluster = self.config.get("ray_address") is not None
            cpu = tree_cpu + done["cpu_s"] if on_cluster else tree_cpu - done["verify_cpu_s"]
            trial[kind] = {"wall_s": seconds - done["verify_s"], "cpu_s": cpu, **done}
            shutil.rmtree(config["out"], ignore_errors=True)
        self.trials.append(trial)

    def shares(self, measure_key: str) -> list[float]:
        """The job's own share per trial, percent: wall ``1 - base / job``, CPU ``(job - base) / base``."""
        if measure_key == "wall_s":
            return [100 * (1 - t["plain"]["wall_s"] / t["job"]["wall_s"]) for t in self.trials]
        return [100 * (t["job"]["cpu_s"] - t["plain"]["cpu_s"]) / t["plain"]["cpu_s"] for t in self.trials]

    def median(self, kind: str, key: str) -> float:
        return statistics.median(t[kind][key] for t in self.trials)

    def report(self, local_plain_wall: dict[int, float]) -> str:
        frames = self.trials[0]["job"]["frames"]
        wall, cpu = self.shares("wall_s"), self.shares("cpu_s")
        job_s, plain_s = self.median("job", "wall_s"), self.median("plain", "wall_s")
        # Timed inside the job's tasks, summed over its workers, so against the baseline's CPU seconds.
        own, plain_cpu = self.median("job", "startup_s") + self.median("job", "render_s"), self.median("plain", "cpu_s")
        text = (
            f"{self.label:32s} job {frames / job_s:6.1f} frames/s ({job_s:5.2f} s), baseline {frames / plain_s:6.1f} "
            f"frames/s ({plain_s:5.2f} s); job's own share, wall: median {statistics.median(wall):5.1f} % "
            f"[{min(wall):5.1f}, {max(wall):5.1f}], CPU: median {statistics.median(cpu):5.1f} % "
            f"[{min(cpu):5.1f}, {max(cpu):5.1f}] ({self.median('job', 'cpu_s'):5.2f} vs "
            f"{self.median('plain', 'cpu_s'):5.2f} s); kernel loading {self.median('job', 'startup_s'):.2f} s, "
            f"drawing {self.median('job', 'render_s'):.2f} s (together {100 * own / plain_cpu:.1f} % of the "
            f"baseline's CPU); verification +{self.median('job', 'verify_s'):.2f} s wall, "
            f"{self.median('job', 'verify_cpu_s'):.2f} s CPU"
        )
        if self.config.get("engine") == "ray" and self.workers in local_plain_wall:
            local = local_plain_wall[self.workers]
            text += f"; engine's own cost: baseline {100 * (1 - local / plain_s):.1f} % slower than locally"
        pairs = ", ".join(f"{t['job']['wall_s']:.1f}/{t['plain']['wall_s']:.1f}" for t in self.trials)
        cpu_pairs = ", ".join(f"{t['job']['cpu_s']:.1f}/{t['plain']['cpu_s']:.1f}" for t in self.trials)
        return text + f"\n    trials, job/baseline wall s: {pairs}\n    trials, job/baseline CPU s: {cpu_pairs}"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--size", type=int, default=128, help="square render size")
    parser.add_argument("--episodes", type=int, default=3, help="demos to record and regenerate")
    parser.add_argument("--steps", type=int, default=40, help="steps per demo")
    parser.add_argument("--repeat", type=int, default=20, help="repeat the regenerated demos this many times")
    parser.add_argument("--trials", type=int, default=3, help="paired job / baseline runs per row")
    parser.add_argument("--format", default="lerobot-v21", help="sink of the throughput runs")
    parser.add_argument("--no-read-back", dest="read_back", action="store_false", help="skip the read-back timing")
    parser.add_argument("--local-only", action="store_true", help="only the local engine's rows (no Ray)")
    parser.add_argument("--local-ray", action="store_true", help="also rows on a local Ray instance")
    parser.add_argument("--child", help=argparse.SUPPRESS)
    args = parser.parse_args()
    os.environ.setdefault("MUJOCO_GL", "osmesa")
    os.environ["RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER"] = "0"  # Ray on 127.0.0.1 only
    if args.child:
        print(json.dumps(child(json.loads(args.child))), flush=True)
        return

    folder = Path(tempfile.mkdtemp(prefix="aimbot-bench-ray-"))
    try:
        source, spec = make_source(folder, args.size, args.episodes, args.steps, args.repeat)
        run_job(source, spec, folder / "warm", args.format)  # numba's on-disk kernel cache warm, as after install
        if args.read_back:
            small = read_back_seconds(source, spec, folder, 1)
            large = read_back_seconds(source, spec, folder, 4)
            print(
                f"v3.0 read-back: {small[0]} episodes {small[1]:.2f} s, {large[0]} episodes {large[1]:.2f} s -> "
                f"{large[1] / small[1]:.1f}x for {large[0] / small[0]:.0f}x the episodes (linear: ~4x)",
                flush=True,
            )
        common = {"source": str(source), "spec": str(spec), "format": args.format}
        env = {
            **os.environ,
            "PYTHONPATH": os.pathsep.join(filter(None, [str(HERE.parent / "src"), os.environ.get("PYTHONPATH")])),
        }
        env.pop("RAY_ADDRESS", None)
        print(
            f"dataset: {args.episodes * args.repeat} episodes of {args.steps} steps, {args.size}x{args.size}, "
            f"2 cameras, sink {args.format}, {os.cpu_count()} CPUs; {args.trials} trials per row, every run a "
            "fresh process",
            flush=True,
        )
        local = [Row(f"local engine, {w} worker(s)", w, {}, env) for w in (1, 2)]
        ray_local = [
            Row(f"Ray, local instance, {w} CPU(s)", w, {"engine": "ray"}, env)
            for w in ((1, 2) if args.local_ray and not args.local_only else ())
        ]

        def run_trials(rows: list[Row]) -> None:
            for trial in range(args.trials):
                for row in rows:
                    row.run(common, folder, job_first=trial % 2 == 1)

        run_trials(local + ray_local)
        local_plain = {row.workers: row.median("plain", "wall_s") for row in local}
        for row in local + ray_local:
            print(row.report(local_plain), flush=True)
        if not args.local_only:
            with LoopbackCluster(num_cpus=1, nodes=2) as cluster:
                waited = wait_until_idle(cluster)
                print(
                    f"two-node Ray cluster on 127.0.0.1 (1 CPU per node) started, settled after {waited:.0f} s",
                    flush=True,
                )
                cluster_env = {**env, "RAY_AUTH_TOKEN_PATH": cluster.env["RAY_AUTH_TOKEN_PATH"]}
                joined = {"engine": "ray", "ray_address": cluster.address}
                rows = [Row(f"Ray cluster, {w} in flight", w, joined, cluster_env) for w in (1, 2)]
                run_trials(rows)
                for row in rows:
                    print(row.report(local_plain), flush=True)
                print(f"cluster sockets off loopback: {cluster.check_loopback() or 'none'}", flush=True)
    finally:
        shutil.rmtree(folder, ignore_errors=True)


if __name__ == "__main__":
    main()
