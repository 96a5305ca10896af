"""The service under test: a real uvicorn process (``hierctl serve``) on a free port for the
end-to-end tests, or the app in this process (FastAPI's TestClient) for the contract tests;
each on SQLite or PostgreSQL."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import httpx
import pytest
from sqlalchemy import create_engine, text
from sqlalchemy.pool import NullPool
from starlette.testclient import TestClient

from app.main import create_app
from app.settings import Settings
from tests.db_backends import BACKENDS, db_url, fresh_database, module_db_url

__all__ = ["db_url", "module_db_url"]  # fixtures for every test module under tests/app

ROOT = Path(__file__).resolve().parents[2]


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Server:
    """``hierctl serve`` in a subprocess; ``stop`` ends it with SIGTERM (or SIGKILL: a crash).

    ``database_url``: ``--database-url`` (default: the SQLite file in ``data_dir``);
    ``extra_args`` are appended to the command line (e.g. ``--scheduler``).
    """

    def __init__(
        self,
        data_dir: Path,
        run_workers: int = 2,
        env: dict[str, str] | None = None,
        new_session: bool = False,
        database_url: str | None = None,
        extra_args: list[str] | None = None,
    ) -> None:
        self.data_dir = data_dir
        self.run_workers = run_workers
        self.extra_env = env or {}
        self.new_session = new_session  # its own process group: signal it with os.killpg
        self.database_url = database_url
        self.extra_args = list(extra_args or [])
        self.proc: subprocess.Popen | None = None
        self.port = 0

    @property
    def db_url(self) -> str:
        """The URL of the server's database, whichever the backend."""
        return self.database_url or f"sqlite:///{self.data_dir / 'hierctl.db'}"

    def query(self, sql: str, **params: object) -> list[tuple]:
        """Rows of ``sql`` (``:name`` parameters) read from the server's database directly,
        on a connection of its own: what is stored, whatever the API says."""
        engine = create_engine(self.db_url, poolclass=NullPool)
        try:
            with engine.connect() as conn:
                return [tuple(r) for r in conn.execute(text(sql), params)]
        finally:
            engine.dispose()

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
            *(["--database-url", self.database_url] if self.database_url else []),
            *self.extra_args,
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


def pytest_generate_tests(metafunc: pytest.Metafunc) -> None:
    """Every test on ``server`` or ``app_server`` runs once per backend (ids ``sqlite``,
    ``postgresql``); a module may narrow that with ``SERVER_BACKENDS = ["sqlite"]``."""
    for name in ("server", "app_server"):
        if name in metafunc.fixturenames:
            backends = getattr(metafunc.module, "SERVER_BACKENDS", BACKENDS)
            metafunc.parametrize(name, backends, indirect=True, scope="module")


@pytest.fixture(scope="module")
def server(
    request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory
) -> Iterator[Server]:
    """One server per module and backend: SQLite in its data dir, or a fresh PostgreSQL
    database (skipped without one, see tests/db_backends.py). A module's ``SERVER_ENV`` is
    added to its environment (e.g. ``HIERCTL_TEST_FAULT``, app/execution/faults.py)."""
    backend = getattr(request, "param", "sqlite")
    data_dir = tmp_path_factory.mktemp("hierctl-data")
    with fresh_database(backend, data_dir) as url:
        # a lost worker's run resumes 3 s after its last renewal (default 30 s)
        srv = Server(
            data_dir,
            database_url=None if backend == "sqlite" else url,
            env={"HIERCTL_LEASE_S": "3", **getattr(request.module, "SERVER_ENV", {})},
        )
        srv.start()
        try:
            yield srv
        finally:
            srv.stop()


class InProcess:
    """The app in this process through FastAPI's TestClient, its lifespan run (the database
    upgraded, an embedded Dask cluster of one worker, the planner pool): the server of the
    contract tests, with :class:`Server`'s ``client()`` but no uvicorn process or socket."""

    def __init__(self, settings: Settings) -> None:
        self._client = TestClient(create_app(settings), base_url="http://testserver/api/v1")

    def __enter__(self) -> InProcess:
        self._client.__enter__()
        return self

    def __exit__(self, *exc: object) -> None:
        self._client.__exit__(*exc)

    @contextmanager
    def client(self) -> Iterator[httpx.Client]:
        yield self._client


@pytest.fixture(scope="module")
def app_server(
    request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory
) -> Iterator[InProcess]:
    """The app in-process, one per module and backend (as ``server``)."""
    backend = getattr(request, "param", "sqlite")
    data_dir = tmp_path_factory.mktemp("hierctl-app")
    with fresh_database(backend, data_dir) as url:
        settings = Settings(
            data_dir=data_dir,
            database_url=None if backend == "sqlite" else url,
            run_workers=1,
            **getattr(request.module, "APP_SETTINGS", {}),
        )
        with InProcess(settings) as srv:
            yield srv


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


def finished_run(srv: Server | InProcess, body: dict) -> dict:
    """POST ``body`` as a run (202, its Location), wait for it to end; it must succeed."""
    with srv.client() as c:
        r = c.post("/runs", json=body)
        assert r.status_code == 202, r.text
        assert r.headers["location"] == f"/api/v1/runs/{r.json()['id']}"
        run = wait_for(c, r.json()["id"], finished)
    assert run["status"] == "succeeded", run["error"]
    return run


def finished(run: dict) -> bool:
    return run["status"] not in ("queued", "running")
