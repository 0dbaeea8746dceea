"""``aimbot augment --engine ray`` on a real Ray cluster on loopback (``ray start --head`` on 127.0.0.1):
joined with ``--ray-address`` from another working directory with a relative output, submitted with
``ray job submit`` (``RAY_ADDRESS`` set, no ``--ray-address``) with a Ray worker killed mid-job, and an
address nobody answers at. Every output holds exactly the local engine's data (every HDF5 dataset and
attribute, no stray files); every socket of the cluster stays on 127.0.0.1 (see ``ray_cluster.py`` for
why one raylet)."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

pytest.importorskip("ray", reason="Ray is needed for engine='ray' (pip install aimbot[ray])")
pytest.importorskip("h5py", reason="h5py is needed for HDF5 datasets (pip install aimbot[datasets])")
pytest.importorskip("av", reason="PyAV is needed for LeRobot videos (pip install aimbot[datasets])")
psutil = pytest.importorskip("psutil", reason="psutil (installed with aimbot[ray]) finds the Ray workers to kill")

from .conftest import EPISODES, Cli  # noqa: E402
from .ray_cluster import LoopbackCluster, free_port  # noqa: E402


def contents(output: Path) -> dict[str, object]:
    """Every dataset (values) and attribute of an HDF5 output, and the names of the files beside it
    (the job's lock file and temporary files must be gone). HDF5, not mp4: libx264 does not always
    encode the same frames to the same bytes, even in one process (measured on this machine), so only
    a lossless sink shows that two engines wrote the same data."""
    import h5py

    out: dict[str, object] = {"files": sorted(p.name for p in output.parent.iterdir())}
    with h5py.File(output) as f:
        out["attrs"] = {k: str(v) for k, v in f["data"].attrs.items()}

        def visit(name: str, obj: object) -> None:
            if isinstance(obj, h5py.Dataset):
                out[name] = (obj.dtype.str, obj.shape, obj[()].tobytes())
            out[f"{name}@attrs"] = {k: str(v) for k, v in obj.attrs.items()}  # type: ignore[attr-defined]

        f.visititems(visit)
    return out


def augment_args(source: Path, spec: Path, destination: str | Path) -> list[str]:
    return [sys.executable, "-m", "aimbot.cli", "augment", str(source), str(destination), "--spec", str(spec),
            "--format", "hdf5", "--quiet"]  # fmt: skip


@pytest.fixture(scope="module")
def cluster():
    """A one-node Ray cluster on 127.0.0.1 with 2 CPUs; stopped (all its processes) at the end."""
    with LoopbackCluster(num_cpus=2, env=Cli.env()) as head:
        yield head
    assert not head.processes()


@pytest.fixture(scope="module")
def local_output(regenerated, tmp_path_factory) -> dict[str, object]:
    """The local engine's output, the reference for every Ray run."""
    source, spec = regenerated
    out = tmp_path_factory.mktemp("local") / "out.hdf5"
    done = subprocess.run(augment_args(source, spec, out), env=Cli.env(), capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    return contents(out)


def test_joining_with_ray_address_from_another_directory_equals_local(
    cluster, local_output, regenerated, tmp_path
) -> None:
    source, spec = regenerated
    workdir = tmp_path / "sub"
    workdir.mkdir()
    command = [*augment_args(source, spec, "out.hdf5"), "--engine", "ray", "--ray-address", cluster.address,
               "--workers", "2"]  # fmt: skip
    done = subprocess.run(command, cwd=workdir, env=cluster.env, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-3000:]
    assert f"verified {EPISODES} episodes" in done.stdout
    assert contents(workdir / "out.hdf5") == local_output  # relative output resolved before the workers saw it
    assert cluster.check_loopback() == []


def ray_workers_running(name_prefix: str) -> list[psutil.Process]:
    """Ray worker processes whose title (``ray::<task name>``) starts with ``ray::<name_prefix>``."""
    found = []
    for process in psutil.process_iter(["cmdline"]):
        cmdline = process.info.get("cmdline") or []
        if cmdline and cmdline[0].startswith(f"ray::{name_prefix}"):
            found.append(process)
    return found


def test_ray_job_submit_with_a_worker_killed_mid_job_completes_identically(
    cluster, local_output, regenerated, tmp_path
) -> None:
    source, spec = regenerated
    out = tmp_path / "out.hdf5"
    runtime_env = {"env_vars": {"AIMBOT_AUGMENT_EPISODE_DELAY_S": "6"}}  # tasks sleep after writing: time to kill
    submit = [cluster.ray(), "job", "submit", "--address", cluster.dashboard, "--runtime-env-json",
              json.dumps(runtime_env), "--", *augment_args(source, spec, out), "--engine", "ray"]  # fmt: skip
    job = subprocess.Popen(submit, env=cluster.env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    killed: list[str] = []
    deadline = time.monotonic() + 240
    while not killed and job.poll() is None and time.monotonic() < deadline:
        for worker in ray_workers_running("augment_episode["):
            killed.append(worker.cmdline()[0])
            worker.send_signal(signal.SIGKILL)
            break
        time.sleep(0.2)
    log, _ = job.communicate(timeout=600)
    assert killed, f"no Ray worker running an episode was seen:\n{log[-3000:]}"
    assert job.returncode == 0, log[-4000:]
    assert f"verified {EPISODES} episodes" in log
    assert contents(out) == local_output  # the killed task was retried by Ray; nothing partial left
    assert cluster.check_loopback() == []


@pytest.mark.parametrize("how", ["--ray-address", "RAY_ADDRESS"])
def test_an_address_nobody_answers_at_fails_in_seconds_and_writes_nothing(regenerated, tmp_path, how) -> None:
    source, spec = regenerated
    address = f"127.0.0.1:{free_port()}"
    out = tmp_path / "never.hdf5"
    command = [*augment_args(source, spec, out), "--engine", "ray", "--ray-connect-timeout", "2"]
    env = Cli.env(RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER="0")
    if how == "--ray-address":
        command += ["--ray-address", address]
    else:
        env["RAY_ADDRESS"] = address
    start = time.monotonic()
    done = subprocess.run(command, env=env, capture_output=True, text=True, timeout=120)
    seconds = time.monotonic() - start
    assert done.returncode == 2, done.stderr[-3000:]
    assert f"Ray cluster at '{address}' does not answer" in done.stderr and "Traceback" not in done.stderr
    assert seconds < 60  # connection timeout 2 s; the rest is Python start-up on a loaded machine
    assert list(tmp_path.iterdir()) == []  # connected (or failed) before writing anything


@pytest.mark.slow
def test_without_retries_a_killed_worker_is_reported_as_lost_not_as_bad_input(
    cluster, local_output, regenerated, tmp_path
) -> None:
    source, spec = regenerated
    out = tmp_path / "out.hdf5"
    command = [*augment_args(source, spec, out), "--engine", "ray", "--ray-address", cluster.address,
               "--ray-retries", "0"]  # fmt: skip
    env = {**cluster.env, "AIMBOT_AUGMENT_EPISODE_DELAY_S": "6"}
    job = subprocess.Popen(command, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 240
    killed = []
    while not killed and job.poll() is None and time.monotonic() < deadline:
        killed = ray_workers_running("augment_episode[")[:1]
        for worker in killed:
            worker.send_signal(signal.SIGKILL)
        time.sleep(0.2)
    _, stderr = job.communicate(timeout=600)
    assert killed and job.returncode == 2, stderr[-3000:]
    assert "lost to an infrastructure failure after 0 retries" in stderr and "not an input error" in stderr
    assert "fix the input" not in stderr
    assert sorted(p.name for p in tmp_path.iterdir() if not p.name.endswith(".parts")) == [".out.hdf5.aimbot_job.json"]
    done = subprocess.run(command, env=cluster.env, capture_output=True, text=True, timeout=600)  # resumes
    assert done.returncode == 0, done.stderr[-3000:]
    assert contents(out) == local_output
