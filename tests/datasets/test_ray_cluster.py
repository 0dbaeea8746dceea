"""``aimbot augment --engine ray`` on a real two-node Ray cluster on loopback (``ray start --head`` on
127.0.0.1 and a second raylet on 127.0.0.1, 1 CPU each, so two tasks run one on each node; see
``ray_cluster.py`` for how the second raylet is started without patching Ray): joined with
``--ray-address`` from another working directory with a relative output (the episode tasks ran on both
nodes, by Ray's state API), submitted with ``ray job submit`` (``RAY_ADDRESS`` set, no ``--ray-address``)
with a Ray worker killed mid-job, the second node killed mid-job (its tasks rerun on the head), and an
address nobody answers at. Every output holds exactly the local engine's data (every HDF5 dataset and
attribute, no stray files); every socket of the cluster stays on 127.0.0.1. One cluster for the module."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from datetime import datetime
from pathlib import Path

import pytest

pytest.importorskip("ray", reason="Ray is needed for engine='ray' (pip install aimbot[ray])")
pytest.importorskip("h5py", reason="h5py is needed for HDF5 datasets (pip install aimbot[datasets])")
pytest.importorskip("av", reason="PyAV is needed for LeRobot videos (pip install aimbot[datasets])")
psutil = pytest.importorskip("psutil", reason="psutil (installed with aimbot[ray]) finds the Ray workers to kill")

from .conftest import EPISODES, Cli, running  # noqa: E402
from .ray_cluster import LoopbackCluster, free_port  # noqa: E402


def contents(output: Path) -> dict[str, object]:
    """Every dataset (values) and attribute of an HDF5 output, and the names of the files beside it
    (the job's lock file and temporary files must be gone). An HDF5 sink holds every value as written,
    so the comparison says the engines wrote the same data whatever the video encoders do (their bytes
    are the same too since they run single-threaded by default: tests/datasets/test_video.py)."""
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


def joining(cluster: LoopbackCluster, source: Path, spec: Path, destination: str | Path, *more: str) -> list[str]:
    """``aimbot augment`` joining ``cluster`` with ``--ray-address``, plus ``more`` arguments."""
    return [*augment_args(source, spec, destination), "--engine", "ray", "--ray-address", cluster.address, *more]


NODES = 2


@pytest.fixture(scope="module")
def two_nodes():
    """A Ray cluster on 127.0.0.1: the head and a second raylet, 1 CPU each; stopped (all its processes) at the end."""
    with LoopbackCluster(num_cpus=1, nodes=NODES, env=Cli.env()) as started:
        yield started
    assert not started.processes()


@pytest.fixture
def cluster(two_nodes):
    """The module's cluster with both nodes running (a test that killed one leaves a replacement started here)."""
    while len(two_nodes.nodes) < NODES:
        two_nodes.add_node()
    return two_nodes


@pytest.fixture(scope="module")
def local_output(regenerated, tmp_path_factory) -> dict[str, object]:
    """The local engine's output, the reference for every Ray run."""
    source, spec = regenerated
    out = tmp_path_factory.mktemp("local") / "out.hdf5"
    done = subprocess.run(augment_args(source, spec, out), env=Cli.env(), capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    return contents(out)


def episode_task_nodes(cluster: LoopbackCluster, since: datetime) -> dict[str, set[str]]:
    """The node ids on which Ray ran each ``augment_episode[i]`` task that started after ``since``
    (local time, as ``ray list`` prints it) and finished, from Ray's state API (``ray list tasks``).
    Waits up to 60 s for all :data:`EPISODES` to be reported (workers send task events about once a second)."""
    command = [cluster.ray(), "list", "tasks", "--address", cluster.address, "--detail", "--format", "json",
               "--limit", "10000", "--filter", "state=FINISHED"]  # fmt: skip
    deadline = time.monotonic() + 60
    while True:
        listed = subprocess.run(command, env=cluster.env, capture_output=True, text=True, timeout=120)
        assert listed.returncode == 0, listed.stderr[-3000:]
        nodes: dict[str, set[str]] = {}
        for task in json.loads(listed.stdout):
            started = task.get("start_time_ms")
            if task["name"].startswith("augment_episode[") and started and datetime.fromisoformat(started) >= since:
                nodes.setdefault(task["name"], set()).add(task["node_id"])
        if len(nodes) == EPISODES or time.monotonic() > deadline:
            return nodes
        time.sleep(1)


def test_joining_with_ray_address_from_another_directory_equals_local_and_uses_both_nodes(
    cluster, local_output, regenerated, tmp_path
) -> None:
    source, spec = regenerated
    workdir = tmp_path / "sub"
    workdir.mkdir()
    command = joining(cluster, source, spec, "out.hdf5", "--workers", "2")
    # Each task sleeps 2 s after writing, so the head's worker cannot run every episode before the second
    # node's worker has started.
    env = {**cluster.env, "AIMBOT_AUGMENT_EPISODE_DELAY_S": "2"}
    since = datetime.now()
    done = subprocess.run(command, cwd=workdir, env=env, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-3000:]
    assert f"verified {EPISODES} episodes" in done.stdout
    assert contents(workdir / "out.hdf5") == local_output  # relative output resolved before the workers saw it
    head, second = cluster.nodes
    ran_on = episode_task_nodes(cluster, since)
    assert len(ran_on) == EPISODES, ran_on
    assert set().union(*ran_on.values()) == {head.node_id, second.node_id}  # both raylets ran episodes
    assert cluster.check_loopback() == []


def episode_worker(
    cluster: LoopbackCluster, job: subprocess.Popen[str], node: int | None = None, after: Path | None = None
) -> tuple[psutil.Process, str] | None:
    """``(process, title)`` of the first of the cluster's Ray workers (of node ``node`` only, when given;
    never another Ray's on the machine) seen running an episode task (title ``ray::augment_episode[i]``)
    while ``job`` runs, once the part folder ``after`` (when given) holds a written episode; None when the job
    ends or 240 s pass first."""
    deadline = time.monotonic() + 240
    while job.poll() is None and time.monotonic() < deadline:
        if after is not None and not list(after.glob("demo_*.hdf5")):
            time.sleep(0.1)
            continue
        for process in cluster.processes() if node is None else cluster.nodes[node].processes():
            try:
                title = (process.cmdline() or [""])[0]
            except psutil.NoSuchProcess:
                continue
            if title.startswith("ray::augment_episode["):
                return process, title
        time.sleep(0.2)
    return None


def test_ray_job_submit_with_a_worker_killed_mid_job_completes_identically(
    cluster, local_output, regenerated, tmp_path
) -> None:
    source, spec = regenerated
    out = tmp_path / "out.hdf5"
    runtime_env = {"env_vars": {"AIMBOT_AUGMENT_EPISODE_DELAY_S": "6"}}  # tasks sleep after writing: time to kill
    submit = [cluster.ray(), "job", "submit", "--address", cluster.dashboard, "--runtime-env-json",
              json.dumps(runtime_env), "--", *augment_args(source, spec, out), "--engine", "ray"]  # fmt: skip
    job = subprocess.Popen(submit, env=cluster.env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    killed = episode_worker(cluster, job)
    if killed:
        killed[0].send_signal(signal.SIGKILL)
    log, _ = job.communicate(timeout=600)
    assert killed, f"no Ray worker running an episode was seen:\n{log[-3000:]}"
    assert job.returncode == 0, log[-4000:]
    assert f"verified {EPISODES} episodes" in log
    assert contents(out) == local_output  # the killed task was retried by Ray; nothing partial left
    assert cluster.check_loopback() == []


@pytest.mark.slow  # 20 s; CI keeps the killed-worker recovery above (make test-all runs this one)
def test_killing_the_second_node_mid_job_completes_identically_on_the_head(
    cluster, local_output, regenerated, tmp_path
) -> None:
    source, spec = regenerated
    out = tmp_path / "out.hdf5"
    command = joining(cluster, source, spec, out, "--workers", "2")
    env = {**cluster.env, "AIMBOT_AUGMENT_EPISODE_DELAY_S": "4"}  # tasks sleep after writing: time to kill
    head, second = cluster.nodes
    since = datetime.now()
    job = subprocess.Popen(command, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    running_there = episode_worker(cluster, job, node=1)
    assert running_there, f"no episode task was seen running on the second node:\n{job.communicate()[1][-3000:]}"
    second_processes = second.processes()
    cluster.kill_node(1)  # its raylet, agents and the worker running the episode, at once
    stdout, stderr = job.communicate(timeout=600)
    assert job.returncode == 0, stderr[-4000:]
    assert f"verified {EPISODES} episodes" in stdout
    assert contents(out) == local_output  # the lost task reran on the head; no lock, temp or partial file left
    assert not [p.pid for p in second_processes if running(p.pid)]
    ran_on = episode_task_nodes(cluster, since)
    lost = running_there[1].removeprefix("ray::").strip()
    assert ran_on.get(lost) == {head.node_id}, ran_on  # its only finished attempt is the head's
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
    command = joining(cluster, source, spec, out, "--ray-retries", "0")
    env = {**cluster.env, "AIMBOT_AUGMENT_EPISODE_DELAY_S": "6"}
    job = subprocess.Popen(command, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    # Kill a worker once some episode is on disk (its task sleeps 6 s after writing it): the run then leaves a
    # written episode and its manifest to resume from. Killed before any was written, the run would rightly
    # leave nothing, and which of the two happens would depend on the machine's speed.
    killed = episode_worker(cluster, job, after=tmp_path / "out.hdf5.parts")
    if killed:
        killed[0].send_signal(signal.SIGKILL)
    _, stderr = job.communicate(timeout=600)
    assert killed and job.returncode == 2, stderr[-3000:]
    assert "lost to an infrastructure failure after 0 retries" in stderr and "not an input error" in stderr
    assert "fix the input" not in stderr
    assert sorted(p.name for p in tmp_path.iterdir() if not p.name.endswith(".parts")) == [".out.hdf5.aimbot_job.json"]
    done = subprocess.run(command, env=cluster.env, capture_output=True, text=True, timeout=600)  # resumes
    assert done.returncode == 0, done.stderr[-3000:]
    assert contents(out) == local_output
