"""What a user pays for ``aimbot augment`` on each engine, beside a plain decode + re-encode, in one run;
and the LeRobot v3.0 read-back's growth with size.

Every row runs in a fresh Python process, timed from outside (interpreter start, imports, kernel
loading, engine start-up, writing, finalizing: what one ``aimbot augment`` command costs), on the same
source and codec settings (the source of ``bench_dataset_pipeline.py``, its demos repeated):

1. baseline with 1 and 2 processes, run right before each job row (this machine's load changes from
   minute to minute): read every episode and write it with the same writer, without AimBot (2
   processes: a spawned pool, each process writing every other episode);
2. the job on the local engine with 1 and 2 workers;
3. the job on a local Ray instance (``--engine ray``, no address) with 1 and 2 CPUs;
4. the job joining a running Ray cluster on 127.0.0.1 (``ray start --head``, 2 CPUs, started and
   settled before the rows: a user's cluster is up before the job) with 1 and 2 tasks in flight.

Each job row prints frames/s without the final verification, the job's own share of the wall time
``1 - baseline / job`` against the baseline with as many processes (drawing, kernel loading, engine
start-up and scheduling), and beside it the verification's seconds (a second, independent decode of the
whole output, in parallel on the job's engine) and the kernels' loading time summed over worker processes.

Wall times of identical runs differ by up to 2x on a shared machine, so each row also prints CPU seconds,
which other processes' load hardly changes, and the job's own CPU share ``(job - baseline) / baseline``:
the row's whole process tree (user + system of the fresh process and every local process it started and
waited for: pool workers, a local Ray instance's daemons), with the job's verification tasks taken out
and, on Ray, the episode tasks' own CPU added (they run in Ray's worker processes, outside the tree; the
CPU of those processes outside tasks and of the cluster's daemons is not counted). The verification's
CPU seconds are printed apart.

5. the v3.0 read-back (the final verification's independent reader) for N and 4N episodes: its
   seconds should grow 4x (linear), not 16x.

Usage: ``python benchmarks/bench_ray_job.py [--size 128] [--steps 40] [--repeat 20] [--format lerobot-v21]
[--no-read-back] [--local-only]``.
Needs robosuite + MUJOCO_GL (osmesa/egl), h5py, pyarrow, PyAV, psutil and ``aimbot[ray]``.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

HERE = Path(__file__).resolve().parent
sys.path[:0] = [str(HERE), str(HERE.parent / "tests" / "datasets")]

from ray_cluster import LoopbackCluster  # noqa: E402

from bench_dataset_pipeline import make_source, plain_copy, repeat_demos  # noqa: E402


def run_job(source: Path, spec: Path, out: Path, sink: str, verify: bool = False, **engine: Any) -> Any:
    """One augmentation job; its :class:`~aimbot.datasets.job.AugmentReport`."""
    from aimbot.datasets.hdf5 import Hdf5Reader
    from aimbot.datasets.job import augment_dataset, open_sink

    reader = Hdf5Reader(source)
    writer, layout = open_sink(out, sink, reader.metadata)
    return augment_dataset(reader, writer, spec, "default", layout=layout, progress=False, verify=verify, **engine)


def plain_share(source: Path, out: Path, sink: str, indices: list[int]) -> int:
    """Decode and re-encode the episodes ``indices`` with the job's writer, without AimBot; frames written."""
    from aimbot.datasets.hdf5 import Hdf5Reader
    from aimbot.datasets.job import open_sink, output_columns
    from aimbot.datasets.spec import load_spec

    reader = Hdf5Reader(source)
    spec = load_spec(source.with_name(source.stem + ".aimbot.toml"))
    writer, layout = open_sink(out, sink, reader.metadata)
    frames = 0
    for index in indices:
        episode = reader.read_episode(index)
        writer.write_episode(layout(output_columns(episode, spec, None, keep_raw=False)))
        frames += episode.length
    return frames


def child(config: dict[str, Any]) -> dict[str, Any]:
    """One row, in this fresh process: the plain copy or the job; what it did, as JSON."""
    source, spec, out, sink = Path(config["source"]), Path(config["spec"]), Path(config["out"]), config["format"]
    if config["kind"] == "plain":
        workers = int(config["workers"])
        if workers == 1:
            frames, _ = plain_copy(source, out, sink, "same")
            return {"frames": frames}
        import multiprocessing
        from concurrent.futures import ProcessPoolExecutor

        from aimbot.datasets.hdf5 import Hdf5Reader
        from aimbot.datasets.job import open_sink

        reader = Hdf5Reader(source)
        indices = reader.episode_indices()
        writer, _ = open_sink(out, sink, reader.metadata)
        with ProcessPoolExecutor(workers, mp_context=multiprocessing.get_context("spawn")) as pool:
            shares = [indices[k::workers] for k in range(workers)]
            frames = sum(pool.map(plain_share, [source] * workers, [out] * workers, [sink] * workers, shares))
        writer.finalize({})
        return {"frames": frames}
    engine = {k: config[k] for k in ("workers", "engine", "ray_address") if config.get(k) is not None}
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


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--size", type=int, default=128, help="square render size")
    parser.add_argument("--episodes", type=int, default=3, help="demos to record and regenerate")
    parser.add_argument("--steps", type=int, default=40, help="steps per demo")
    parser.add_argument("--repeat", type=int, default=20, help="repeat the regenerated demos this many times")
    parser.add_argument("--format", default="lerobot-v21", help="sink of the throughput runs")
    parser.add_argument("--no-read-back", dest="read_back", action="store_false", help="skip the read-back timing")
    parser.add_argument("--local-only", action="store_true", help="only the local engine's rows (no Ray)")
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
        count = {"n": 0}

        def row(label: str, workers: int, config: dict[str, Any], job_env: dict[str, str]) -> None:
            # The baseline right before each job: this machine's load changes from minute to minute.
            count["n"] += 1
            plain = {**common, "kind": "plain", "workers": workers, "out": str(folder / f"plain{count['n']}")}
            base_s, base_cpu, base = measure(plain, env)
            seconds, tree_cpu, done = measure({**common, "kind": "job", "workers": workers, **config}, job_env)
            job_s = seconds - done["verify_s"]
            on_ray = config.get("engine") == "ray"  # tasks in Ray's workers, outside the row's process tree
            job_cpu = tree_cpu + done["cpu_s"] if on_ray else tree_cpu - done["verify_cpu_s"]
            print(
                f"{label:38s} wall: {done['frames'] / job_s:6.1f} frames/s ({job_s:6.2f} s) vs plain decode + "
                f"re-encode with {workers} process(es) {base['frames'] / base_s:6.1f} frames/s ({base_s:6.2f} s), "
                f"job's own share {100 * (1 - base_s / job_s):5.1f} %; CPU: {job_cpu:6.2f} s vs {base_cpu:6.2f} s, "
                f"job's own share {100 * (job_cpu - base_cpu) / base_cpu:5.1f} % (kernel loading "
                f"{done['startup_s']:.2f} s, drawing {done['render_s']:.2f} s); verification +{done['verify_s']:.2f} s "
                f"wall, {done['verify_cpu_s']:.2f} s CPU",
                flush=True,
            )

        print(
            f"dataset: {args.episodes * args.repeat} episodes of {args.steps} steps, {args.size}x{args.size}, "
            f"2 cameras, sink {args.format}, {os.cpu_count()} CPUs; every row a fresh process",
            flush=True,
        )

        if not args.local_only:
            with LoopbackCluster(num_cpus=2) as cluster:
                waited = wait_until_idle(cluster)
                print(f"Ray cluster on 127.0.0.1 started, settled after {waited:.0f} s", flush=True)
                for workers in (1, 2):
                    row(
                        f"Ray cluster on 127.0.0.1, {workers} in flight",
                        workers,
                        {"engine": "ray", "ray_address": cluster.address, "out": str(folder / f"rayc{workers}")},
                        {**env, "RAY_AUTH_TOKEN_PATH": cluster.env["RAY_AUTH_TOKEN_PATH"]},
                    )
                print(f"cluster sockets off loopback: {cluster.check_loopback() or 'none'}", flush=True)
        for workers in (1, 2):
            row(f"local engine, {workers} worker(s)", workers, {"out": str(folder / f"local{workers}")}, env)
        for workers in () if args.local_only else (1, 2):
            row(
                f"Ray, local instance, {workers} CPU(s)",
                workers,
                {"engine": "ray", "out": str(folder / f"rayl{workers}")},
                env,
            )
    finally:
        shutil.rmtree(folder, ignore_errors=True)


if __name__ == "__main__":
    main()
