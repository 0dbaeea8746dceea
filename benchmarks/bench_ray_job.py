"""Frames/s of ``augment_dataset`` on Ray (a local instance and a loopback cluster) beside the local
engine and a plain decode + re-encode, in one run; and the LeRobot v3.0 read-back's growth with size.

Measured on the same source and codec settings (the source of ``bench_dataset_pipeline.py``):

1. baseline: read every episode and write it with the same writer, without AimBot;
2. the job on the local engine with 1 and 2 workers;
3. the job on a local Ray instance (``--engine ray``, no address) with 1 and 2 CPUs;
4. the job joining a Ray cluster on 127.0.0.1 (``ray start --head``, 2 CPUs) with 1 and 2 tasks in flight;
   for each: frames/s and the job's own share, ``1 - baseline / job`` (drawing, scheduling, verification off);
5. the v3.0 read-back (the final verification's independent reader) for N and 4N episodes: its
   seconds should grow 4x (linear), not 16x.

Usage: ``python benchmarks/bench_ray_job.py [--size 128] [--repeat 4] [--format lerobot-v21]``.
Needs robosuite + MUJOCO_GL (osmesa/egl), h5py, pyarrow, PyAV and ``aimbot[ray]``.
"""

from __future__ import annotations

import argparse
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path[:0] = [str(HERE), str(HERE.parent / "tests" / "datasets")]

from ray_cluster import LoopbackCluster  # noqa: E402

from bench_dataset_pipeline import make_source, plain_copy, repeat_demos  # noqa: E402


def run_job(source: Path, spec: Path, out: Path, sink: str, **engine: object) -> tuple[int, float]:
    """One augmentation job (verification off); (frames written, seconds including engine start-up)."""
    from aimbot.datasets.hdf5 import Hdf5Reader
    from aimbot.datasets.job import augment_dataset, open_sink

    reader = Hdf5Reader(source)
    writer, layout = open_sink(out, sink, reader.metadata)
    start = time.perf_counter()
    report = augment_dataset(reader, writer, spec, "default", layout=layout, progress=False, verify=False,
                             **engine)  # type: ignore[arg-type]  # fmt: skip
    return report.frames, time.perf_counter() - start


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
    parser.add_argument("--repeat", type=int, default=4, help="repeat the regenerated demos this many times")
    parser.add_argument("--format", default="lerobot-v21", help="sink of the throughput runs")
    parser.add_argument("--no-read-back", dest="read_back", action="store_false", help="skip the read-back timing")
    args = parser.parse_args()
    os.environ.setdefault("MUJOCO_GL", "osmesa")
    os.environ["RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER"] = "0"  # Ray on 127.0.0.1 only

    folder = Path(tempfile.mkdtemp(prefix="aimbot-bench-ray-"))
    try:
        source, spec = make_source(folder, args.size, args.episodes, args.steps, args.repeat)
        run_job(source, spec, folder / "warm", args.format)  # numba cache and codecs warm
        small = read_back_seconds(source, spec, folder, 1) if args.read_back else (1, 1.0)
        large = read_back_seconds(source, spec, folder, 4) if args.read_back else (1, 1.0)
        growth = f"{large[1] / small[1]:.1f}x for {large[0] / small[0]:.0f}x the episodes (linear: ~4x)"
        growth = growth if args.read_back else "skipped"
        print(f"v3.0 read-back: {small[0]} episodes {small[1]:.2f} s, {large[0]} episodes {large[1]:.2f} s -> {growth}",
              flush=True)  # fmt: skip
        frames, base_s = plain_copy(source, folder / "plain", args.format, "same")
        cpus = os.cpu_count()
        print(f"dataset: {frames} frames, {args.size}x{args.size}, 2 cameras, sink {args.format}, {cpus} CPUs")

        def row(label: str, n: int, seconds: float) -> None:
            share = "" if seconds == base_s else f"  job's own share {100 * (1 - base_s / seconds):6.2f} %"
            print(f"{label:42s} {n / seconds:8.1f} frames/s ({seconds:6.2f} s){share}", flush=True)

        row("plain decode + re-encode (baseline)", frames, base_s)
        # The cluster first: Ray caches the first authentication token a process loads, and the
        # cluster's token (RAY_AUTH_TOKEN_PATH) then also serves the local instances started later.
        with LoopbackCluster(num_cpus=2) as cluster:
            token = folder / "ray_token"  # outlives the cluster's folder: the local instances below use it too
            shutil.copy(cluster.env["RAY_AUTH_TOKEN_PATH"], token)
            os.environ["RAY_AUTH_TOKEN_PATH"] = str(token)
            for workers in (1, 2):
                row(f"Ray cluster on 127.0.0.1, {workers} in flight",
                    *run_job(source, spec, folder / f"rayc{workers}", args.format, workers=workers, engine="ray",
                             ray_address=cluster.address))  # fmt: skip
            print(f"cluster sockets off loopback: {cluster.check_loopback() or 'none'}")
        for workers in (1, 2):
            row(f"local engine, {workers} worker(s)", *run_job(source, spec, folder / f"local{workers}", args.format,
                                                              workers=workers))  # fmt: skip
        for workers in (1, 2):
            row(f"Ray, local instance, {workers} CPU(s)", *run_job(source, spec, folder / f"rayl{workers}", args.format,
                                                                  workers=workers, engine="ray"))  # fmt: skip
    finally:
        shutil.rmtree(folder, ignore_errors=True)


if __name__ == "__main__":
    main()
