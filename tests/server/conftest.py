"""Server fixtures: a clean database per test (SQLite file or a new PostgreSQL database),
the app in process (TestClient), a live server (uvicorn in a thread) and a live controller
worker (the real worker and simulated bench, in a thread)."""

from __future__ import annotations

import asyncio
import contextlib
import secrets
import socket
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import httpx
import httpx2
import pytest
import uvicorn
from fastapi.testclient import TestClient
from sqlalchemy import create_engine, text

from controller.hw.interface import BenchBackend
from controller.hw.sim_backend import SimBackend
from controller.worker.session import Worker
from server.auth import new_token
from server.context import AppContext
from server.db.base import transaction
from server.local_bench import ensure_bench
from server.main import create_app
from server.settings import Settings
from tests.helpers import cycle_csv_text

PG_ADMIN_URL = "postgresql+psycopg://postgres@127.0.0.1:5432/test"


def _pg_available() -> bool:
    try:
        with socket.create_connection(("127.0.0.1", 5432), timeout=1):
            return True
    except OSError:
        return False


@pytest.fixture(params=["sqlite", "postgresql"])
def database_url(request: pytest.FixtureRequest, tmp_path: Path) -> Iterator[str | None]:
    """None (SQLite in the data dir) or a fresh PostgreSQL database, dropped afterwards."""
    if request.param == "sqlite":
        yield None
        return
    if not _pg_available():
        pytest.fail("PostgreSQL is not running on 127.0.0.1:5432 (it is part of CI)")
    name = f"ddtv_test_{secrets.token_hex(6)}"
    admin = create_engine(PG_ADMIN_URL, isolation_level="AUTOCOMMIT")
    with admin.connect() as conn:
        conn.execute(text(f'CREATE DATABASE "{name}"'))
    try:
        yield f"postgresql://postgres@127.0.0.1:5432/{name}"
    finally:
        with admin.connect() as conn:
            conn.execute(text(f'DROP DATABASE IF EXISTS "{name}" WITH (FORCE)'))
        admin.dispose()


@pytest.fixture
def settings(tmp_path: Path, database_url: str | None) -> Settings:
    return Settings(data_dir=tmp_path / "data", database_url=database_url, lost_link_s=2.0)


@pytest.fixture
def sqlite_settings(tmp_path: Path) -> Settings:
    return Settings(data_dir=tmp_path / "data", lost_link_s=2.0, rejoin_grace_s=1.0)


def token_for(ctx: AppContext, role: str) -> str:
    with transaction(ctx.sessions) as db:
        secret, _ = new_token(db, "api", role, name=f"test {role}")
    return secret


@dataclass
class Api:
    """The app in process with one token per role."""

    client: TestClient
    ctx: AppContext
    tokens: dict[str, str]

    def as_(self, role: str) -> dict[str, str]:
        return {"Authorization": f"Bearer {self.tokens[role]}"}

    def get(self, url: str, role: str = "viewer", **kw: Any) -> httpx2.Response:
        return self.client.get(url, headers=self.as_(role), **kw)

    def post(self, url: str, role: str = "operator", **kw: Any) -> httpx2.Response:
        return self.client.post(url, headers=self.as_(role), **kw)

    def put(self, url: str, role: str = "operator", **kw: Any) -> httpx2.Response:
        return self.client.put(url, headers=self.as_(role), **kw)

    def delete(self, url: str, role: str = "operator", **kw: Any) -> httpx2.Response:
        return self.client.delete(url, headers=self.as_(role), **kw)


def make_api(settings: Settings) -> Iterator[Api]:
    app = create_app(settings)
    with TestClient(app) as client:
        ctx: AppContext = app.state.ctx
        tokens = {role: token_for(ctx, role) for role in ("viewer", "operator", "admin")}
        yield Api(client, ctx, tokens)


@pytest.fixture
def api(settings: Settings) -> Iterator[Api]:
    """On SQLite and on PostgreSQL."""
    yield from make_api(settings)


@pytest.fixture
def sqlite_api(sqlite_settings: Settings) -> Iterator[Api]:
    yield from make_api(sqlite_settings)


# --- live server and worker ------------------------------------------------------------


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


class Local:
    """A server listening on ``port`` of this machine: its HTTP and bench websocket URLs."""

    port: int

    @property
    def url(self) -> str:
        return f"http://127.0.0.1:{self.port}"

    @property
    def ws_url(self) -> str:
        return f"ws://127.0.0.1:{self.port}/ws/bench"


class LiveServer(Local):
    """uvicorn serving the app (of ``ctx``, if given) in a thread, on a free port."""

    def __init__(self, settings: Settings, ctx: AppContext | None = None) -> None:
        self.port = settings.port
        self.app = create_app(settings, ctx)
        self.ctx: AppContext = self.app.state.ctx
        config = uvicorn.Config(
            self.app,
            host="127.0.0.1",
            port=self.port,
            ws_per_message_deflate=False,
            log_level="warning",
            ws_max_size=64 * 2**20,
        )
        self.server = uvicorn.Server(config)
        self.thread = threading.Thread(target=self.server.run, name="test-uvicorn", daemon=True)

    def start(self) -> LiveServer:
        self.thread.start()
        deadline = time.monotonic() + 30
        while not self.server.started:
            if time.monotonic() > deadline or not self.thread.is_alive():
                raise RuntimeError("the test server did not start")
            time.sleep(0.02)
        self.tokens = {role: token_for(self.ctx, role) for role in ("viewer", "operator", "admin")}
        self.http = httpx.Client(base_url=self.url, timeout=30)
        return self

    def headers(self, role: str = "operator") -> dict[str, str]:
        return {"Authorization": f"Bearer {self.tokens[role]}"}

    def bench_token(self, name: str) -> str:
        return ensure_bench(self.ctx.sessions, name, local=False)[1]

    def stop(self) -> None:
        self.http.close()
        self.server.should_exit = True
        self.thread.join(30)


def sim_factory(pace: str, log_path: Path | None) -> BenchBackend:
    return SimBackend(pace=pace, log_path=log_path)


class WorkerThread:
    """The real controller worker serving ``url`` from a thread, on the simulated bench (or
    on the backends ``factory`` makes)."""

    def __init__(
        self,
        url: str,
        token: str,
        name: str,
        runs_dir: Path,
        factory: Callable[[str, Path | None], BenchBackend] = sim_factory,
        **options: Any,
    ) -> None:
        self.worker = Worker(runs_dir, **options)
        self.factory = factory
        self.url, self.token, self.name = url, token, name
        self.loop: asyncio.AbstractEventLoop | None = None
        self.task: asyncio.Task[None] | None = None
        self.thread = threading.Thread(target=self._main, name=f"test-worker-{name}", daemon=True)

    def _main(self) -> None:
        async def main() -> None:
            self.loop = asyncio.get_running_loop()
            self.task = asyncio.current_task()
            with contextlib.suppress(asyncio.CancelledError):
                await self.worker.serve(self.url, self.token, self.name, self.factory)

        asyncio.run(main())

    def start(self) -> WorkerThread:
        self.thread.start()
        return self

    def stop(self) -> None:
        if self.loop is not None and self.task is not None:
            self.loop.call_soon_threadsafe(self.task.cancel)
        self.thread.join(60)


@pytest.fixture
def live(tmp_path: Path) -> Iterator[LiveServer]:
    settings = Settings(
        data_dir=tmp_path / "data", port=free_port(), lost_link_s=2.0, rejoin_grace_s=1.0
    )
    server = LiveServer(settings).start()
    try:
        yield server
    finally:
        server.stop()


@pytest.fixture
def live_bench(live: LiveServer, tmp_path: Path) -> Iterator[WorkerThread]:
    worker = WorkerThread(live.ws_url, live.bench_token("sim-1"), "sim-1", tmp_path / "runs")
    worker.start()
    wait_for(lambda: live.ctx.hub.links, "the worker to connect")
    try:
        yield worker
    finally:
        worker.stop()


def wait_for(cond: Callable[[], Any], what: str, timeout: float = 60.0) -> Any:
    deadline = time.monotonic() + timeout
    while True:
        value = cond()
        if value:
            return value
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out waiting for {what}")
        time.sleep(0.05)


def cycle_csv(seconds: float, name: str = "slopes") -> bytes:
    """The first ``seconds`` of a built-in cycle as cycle CSV bytes."""
    return cycle_csv_text(seconds, name).encode()


def upload_cycle(post: Callable[..., Any], name: str, seconds: float) -> dict[str, Any]:
    r = post(
        "/api/cycles",
        data={"name": name},
        files={"file": (f"{name}.csv", cycle_csv(seconds), "text/csv")},
    )
    assert r.status_code == 201, r.text
    doc: dict[str, Any] = r.json()
    return doc


def fast_run(
    live: LiveServer, cycle: str, seconds: float, profile: str = "20t", **run: Any
) -> dict[str, Any]:
    """Upload the first ``seconds`` of ``slopes`` as ``cycle``, run it fast (``run``: more
    fields of the request) and wait for its end: the finished run."""
    hdr = live.headers()
    upload_cycle(lambda u, **kw: live.http.post(u, headers=hdr, **kw), cycle, seconds)
    r = live.http.post(
        "/api/runs",
        headers=hdr,
        json={"profile": profile, "cycle": cycle, "pace": "fast", **run},
    )
    assert r.status_code == 201, r.text
    return wait_run(live, r.json()["id"], ("completed", "aborted", "failed"))


def wait_run(
    live: LiveServer, run_id: int, states: tuple[str, ...], timeout: float = 120.0
) -> dict[str, Any]:
    def check() -> dict[str, Any] | None:
        doc: dict[str, Any] = live.http.get(
            f"/api/runs/{run_id}", headers=live.headers("viewer")
        ).json()
        return doc if doc["state"] in states else None

    result: dict[str, Any] = wait_for(check, f"run {run_id} to be {states}", timeout)
    return result
