"""A real uvicorn process (``hierctl serve``) on a free port and a real SQLite file."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import httpx
import pytest

ROOT = Path(__file__).resolve().parents[2]


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Server:
    """``hierctl serve`` in a subprocess; ``stop`` ends it with SIGTERM (or SIGKILL: a crash)."""

    def __init__(
        self,
        data_dir: Path,
        run_workers: int = 2,
        env: dict[str, str] | None = None,
        new_session: bool = False,
    ) -> None:
        self.data_dir = data_dir
        self.run_workers = run_workers
        self.extra_env = env or {}
        self.new_session = new_session  # its own process group: signal it with os.killpg
        self.proc: subprocess.Popen | None = None
        self.port = 0

    @property
    def url(self) -> str:
        return f"http://127.0.0.1:{self.port}"

    def start(self, timeout: float = 60.0) -> Server:
        self.port = free_port()
        env = {k: v for k, v in os.environ.items() if not k.startswith("HIERCTL_")}
        env.update(self.extra_env)
        cmd = [
            sys.executable,
            "-m",
            "app.cli",
            "serve",
            "--port",
            str(self.port),
            "--data-dir",
            str(self.data_dir),
            "--run-workers",
            str(self.run_workers),
            "--log-level",
            "warning",
        ]
        log = open(self.data_dir / f"server-{self.port}.log", "w")  # noqa: SIM115
        self.proc = subprocess.Popen(
            cmd, cwd=ROOT, env=env, stdout=log, stderr=log, start_new_session=self.new_session
        )
        t0 = time.monotonic()
        while time.monotonic() - t0 < timeout:
            if self.proc.poll() is not None:
                raise RuntimeError(f"server exited: {(self.data_dir / log.name).read_text()}")
            try:
                if httpx.get(f"{self.url}/healthz", timeout=1.0).status_code == 200:
                    return self
            except httpx.HTTPError:
                pass
            time.sleep(0.1)
        raise RuntimeError("server did not start")

    def stop(self, sig: int = signal.SIGTERM) -> None:
        if self.proc is not None and self.proc.poll() is None:
            self.proc.send_signal(sig)
            try:
                self.proc.wait(timeout=30)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        self.proc = None

    def client(self) -> httpx.Client:
        return httpx.Client(base_url=f"{self.url}/api/v1", timeout=30.0)


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Server]:
    srv = Server(tmp_path_factory.mktemp("hierctl-data")).start()
    yield srv
    srv.stop()


def wait_for(client: httpx.Client, run_id: int, pred, timeout: float = 300.0) -> dict:
    """Poll GET /runs/{id} until ``pred(run)``; the run's JSON."""
    t0 = time.monotonic()
    while True:
        run = client.get(f"/runs/{run_id}").json()
        if pred(run):
            return run
        if time.monotonic() - t0 > timeout:
            raise AssertionError(f"run {run_id} still {run['status']} after {timeout} s: {run}")
        time.sleep(0.1)


def finished(run: dict) -> bool:
    return run["status"] not in ("queued", "running")
