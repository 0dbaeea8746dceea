"""A real Ray cluster on loopback for tests and benchmarks: ``ray start --head --block`` on 127.0.0.1.

Everything stays on 127.0.0.1: ``RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER=0`` keeps ``ray start`` from
rewriting ``--node-ip-address=127.0.0.1`` to the machine's outward address (and :meth:`check_loopback`
checks every socket of the cluster's processes). The same setting makes ``ray start --address``
refuse a second node ("Multi-node Ray clusters are not supported"), and allowing it
(``=1``) moves the node onto the outward address, so without patching Ray there is one raylet;
jobs on it still run their tasks in separate Ray worker processes, which the tests kill.

Token authentication (Ray's default) uses a token made for this cluster only
(``RAY_AUTH_TOKEN_PATH``). The cluster has its own temp dir and ports; teardown stops exactly the
processes it started (``ray stop`` would stop every Ray on the machine): SIGTERM to ``ray start
--block``, which drains and stops its processes, then SIGKILL for any that remain.
"""

from __future__ import annotations

import os
import secrets
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import psutil

LOOPBACK = "127.0.0.1"


def free_port() -> int:
    """A TCP port free on 127.0.0.1 right now."""
    with socket.socket() as s:
        s.bind((LOOPBACK, 0))
        return int(s.getsockname()[1])


def _answers(port: int) -> bool:
    try:
        socket.create_connection((LOOPBACK, port), timeout=1).close()
    except OSError:
        return False
    return True


class LoopbackCluster:
    """A one-node Ray cluster on 127.0.0.1; use as a context manager.

    Attributes:
        address: the GCS address (``127.0.0.1:PORT``) for ``--ray-address`` / ``RAY_ADDRESS``.
        dashboard: the job-submission address (``http://127.0.0.1:PORT``).
        env: the environment for drivers and ``ray`` commands joining it (loopback, its token).
    """

    def __init__(self, num_cpus: int = 2, env: dict[str, str] | None = None) -> None:
        # Short: Ray's unix socket paths live under it (108-byte limit).
        self.folder = Path(tempfile.mkdtemp(prefix="abray-", dir="/tmp"))
        token = self.folder / "token"
        token.write_text(secrets.token_hex(32))
        self.env = {**os.environ, **(env or {}), "RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER": "0",
                    "RAY_AUTH_TOKEN_PATH": str(token), "RAY_USAGE_STATS_ENABLED": "0"}  # fmt: skip
        self.env.pop("RAY_ADDRESS", None)
        self.port, self.dashboard_port = free_port(), free_port()
        self.address = f"{LOOPBACK}:{self.port}"
        self.dashboard = f"http://{LOOPBACK}:{self.dashboard_port}"
        self.num_cpus = num_cpus
        self.process: subprocess.Popen[bytes] | None = None
        self.log = self.folder / "head.log"

    def ray(self) -> str:
        """The ``ray`` command of this Python environment."""
        return str(Path(sys.executable).with_name("ray"))

    def start(self, timeout_s: float = 120.0) -> LoopbackCluster:
        """Start the head and wait until its GCS and job server answer."""
        command = [
            self.ray(), "start", "--head", "--block", f"--node-ip-address={LOOPBACK}", f"--port={self.port}",
            f"--num-cpus={self.num_cpus}", f"--dashboard-host={LOOPBACK}", f"--dashboard-port={self.dashboard_port}",
            f"--temp-dir={self.folder / 't'}", "--disable-usage-stats",
        ]  # fmt: skip
        with self.log.open("wb") as log:
            self.process = subprocess.Popen(command, env=self.env, stdout=log, stderr=subprocess.STDOUT,
                                            start_new_session=True)  # fmt: skip
        deadline = time.monotonic() + timeout_s
        while not (_answers(self.port) and _answers(self.dashboard_port) and self._job_server_ready()):
            if self.process.poll() is not None or time.monotonic() > deadline:
                text = self.log.read_text(errors="replace")[-3000:]
                self.stop()
                raise RuntimeError(f"the loopback Ray head did not start:\n{text}")
            time.sleep(1)
        return self

    def _job_server_ready(self) -> bool:
        import urllib.error
        import urllib.request

        try:
            with urllib.request.urlopen(f"{self.dashboard}/api/version", timeout=2):
                return True
        except urllib.error.HTTPError:  # e.g. 401 without the token: the server is up
            return True
        except OSError:
            return False

    def processes(self) -> list[psutil.Process]:
        """The head's ``ray start`` process and all its descendants (GCS, raylet, workers, agents)."""
        if self.process is None:
            return []
        try:
            root = psutil.Process(self.process.pid)
            return [root, *root.children(recursive=True)]
        except psutil.NoSuchProcess:
            return []

    def check_loopback(self) -> list[str]:
        """Sockets of the cluster's processes bound to or talking to anything but 127.0.0.1."""
        outside = []
        for process in self.processes():
            try:
                connections = process.net_connections(kind="inet")
            except (psutil.NoSuchProcess, psutil.AccessDenied):
                continue
            for c in connections:
                for address in (c.laddr, c.raddr):
                    if address and address.ip not in (LOOPBACK, "::ffff:127.0.0.1"):
                        outside.append(f"pid {process.pid} {process.name()}: {c.laddr} -> {c.raddr} ({c.status})")
        return outside

    def stop(self) -> None:
        """Stop every process of this cluster (and only those); remove its folder."""
        remaining = self.processes()
        if self.process is not None and self.process.poll() is None:
            self.process.send_signal(signal.SIGTERM)
            try:
                self.process.wait(timeout=60)
            except subprocess.TimeoutExpired:
                pass
        _, alive = psutil.wait_procs(remaining, timeout=10)
        for process in alive:
            try:
                process.kill()
            except psutil.NoSuchProcess:
                pass
        psutil.wait_procs(alive, timeout=10)
        if self.process is not None and self.process.poll() is None:
            self.process.kill()
            self.process.wait()
        self.process = None
        shutil.rmtree(self.folder, ignore_errors=True)

    def __enter__(self) -> LoopbackCluster:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()
