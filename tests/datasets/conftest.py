"""Dataset pipeline fixtures: scripted robosuite Lift demos recorded once per session, regenerated
with depth and cameras, and helpers to run the ``aimbot`` command in a subprocess.

The demos are tiny (3 demos x 40 steps, rendered at 64 x 80, portrait) so recording plus
regeneration take ~25 s with software rendering (MUJOCO_GL=osmesa).
"""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import pytest

from aimbot.sim.gl import GLUnavailableError, configure_headless_gl

# Every Ray these tests start (local instances, the loopback cluster, their workers and drivers) stays on 127.0.0.1.
os.environ["RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER"] = "0"

try:
    configure_headless_gl()
except GLUnavailableError:
    pass  # the simulator fixtures skip with the install hint

#: Render size of the regenerated test demos (width, height): non-square on purpose.
WIDTH, HEIGHT = 64, 80
CAMERAS = ("agentview", "robot0_eye_in_hand")
EPISODES, STEPS = 3, 40


def _need_simulator() -> None:
    pytest.importorskip("robosuite", reason="robosuite is needed to record demos (pip install aimbot[sim])")
    pytest.importorskip("h5py", reason="h5py is needed for HDF5 datasets (pip install aimbot[datasets])")
    try:
        configure_headless_gl()
    except GLUnavailableError as error:
        pytest.skip(f"no offscreen OpenGL to render demos: {error}")


@pytest.fixture(scope="session")
def recorded_demos(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """robomimic HDF5 of 3 scripted Lift demos (robosuite's DataCollectionWrapper + gather script)."""
    _need_simulator()
    from aimbot.datasets.regenerate import record_scripted_lift

    return record_scripted_lift(tmp_path_factory.mktemp("recorded"), episodes=EPISODES, steps=STEPS)


@pytest.fixture(scope="session")
def regenerated(recorded_demos: Path, tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """``(hdf5, spec)``: the recorded demos replayed from states with RGB, depth and cameras."""
    from aimbot.datasets.regenerate import RegenerateConfig, regenerate_dataset, spec_path_for

    out = tmp_path_factory.mktemp("regenerated") / "lift_depth.hdf5"
    config = RegenerateConfig(CAMERAS, WIDTH, HEIGHT, "states")
    regenerate_dataset(recorded_demos, out, config, workers=2, progress=False)  # also tests process workers
    return out, spec_path_for(out)


@pytest.fixture
def regenerated_copy(regenerated: tuple[Path, Path], tmp_path: Path) -> tuple[Path, Path]:
    """A private copy of the regenerated file and its spec (safe to corrupt)."""
    src, spec = regenerated
    dst = tmp_path / "source" / src.name
    dst.parent.mkdir()
    shutil.copy(src, dst)
    spec_copy = dst.with_name(spec.name)
    shutil.copy(spec, spec_copy)
    return dst, spec_copy


def running(pid: int) -> bool:
    """Whether process ``pid`` exists and is not a zombie (a dead orphan not yet reaped)."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except FileNotFoundError:
        return False
    except OSError:  # no /proc: ask the kernel (a zombie counts as running here)
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            return False
        return True
    return stat.rsplit(")", 1)[1].split()[0] != "Z"


def children(pid: int) -> list[int]:
    """The running child processes of ``pid``, from ``/proc`` (Linux)."""
    found = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                fields = (entry / "stat").read_text().rsplit(")", 1)[1].split()
            except OSError:
                continue
            if int(fields[1]) == pid and fields[0] != "Z":
                found.append(int(entry.name))
    return found


def check_kill_9_ends(parent: subprocess.Popen[str], pids: list[int], within_s: float = 15.0) -> None:
    """SIGKILL ``parent`` alone (as ``kill -9 PID`` does, not its process group) and check that the
    processes ``pids`` end within ``within_s`` seconds."""
    os.kill(parent.pid, signal.SIGKILL)
    parent.wait(timeout=30)
    deadline = time.monotonic() + within_s
    while any(running(pid) for pid in pids) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not [pid for pid in pids if running(pid)], f"processes outlived their killed parent {parent.pid}"


@contextmanager
def killed_at_exit(process: subprocess.Popen[str]) -> Iterator[subprocess.Popen[str]]:
    """Yield ``process`` (started with ``start_new_session=True``); SIGKILL what is left of its process
    group at the end, so a failing test leaves no process behind."""
    try:
        yield process
    finally:
        try:
            os.killpg(process.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass


class Cli:
    """Runs ``aimbot ARGS`` as ``python -m aimbot.cli`` in a subprocess, with this checkout importable."""

    @staticmethod
    def env(**extra: str) -> dict[str, str]:
        """The subprocess environment: PYTHONPATH with this checkout's ``src``, headless GL, ``extra``."""
        import aimbot

        src = str(Path(aimbot.__file__).resolve().parents[1])
        env = dict(os.environ)
        env["PYTHONPATH"] = os.pathsep.join([src, *filter(None, env.get("PYTHONPATH", "").split(os.pathsep))])
        env.setdefault("MUJOCO_GL", "osmesa")
        env.update(extra)
        return env

    def run(self, *args: str, **env: str) -> subprocess.CompletedProcess[str]:
        """Run to completion; returns the finished process (stdout, stderr, returncode)."""
        return subprocess.run([sys.executable, "-m", "aimbot.cli", *args], env=self.env(**env),
                              capture_output=True, text=True, timeout=300)  # fmt: skip

    def start(self, *args: str, **env: str) -> subprocess.Popen[str]:
        """Start in a new process group (kill it and its workers with ``os.killpg``)."""
        return subprocess.Popen([sys.executable, "-m", "aimbot.cli", *args], env=self.env(**env),
                                stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                                start_new_session=True)  # fmt: skip


@pytest.fixture(scope="session")
def cli() -> Cli:
    """The ``aimbot`` command in a subprocess."""
    return Cli()


@pytest.fixture(scope="session")
def augmented_v30(regenerated: tuple[Path, Path], tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The regenerated demos augmented to LeRobot v3.0 with ``keep_raw`` (default style, ``same`` layout):
    a "drawable" dataset (depth, cameras, EE, raw RGB and the spec of its own columns)."""
    from aimbot.datasets.hdf5 import Hdf5Reader
    from aimbot.datasets.job import augment_dataset, open_sink

    source, spec = regenerated
    reader = Hdf5Reader(source)
    out = tmp_path_factory.mktemp("augmented") / "v30"
    writer, layout = open_sink(out, "lerobot-v30", reader.metadata, layout="same")  # --keep-raw needs `same`
    augment_dataset(reader, writer, spec, "default", keep_raw=True, layout=layout, progress=False)
    return out
