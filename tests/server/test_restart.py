"""A server with pre-shared bench secrets (``DDTV_BENCHES``) starts again and again on the
same database: each secret stays its bench's one valid token, a token renewed through the
API survives a restart unless the secret names its bench, and a secret already taken by
another bench is refused without changing anything."""

from __future__ import annotations

import contextlib
import io
from collections.abc import Callable, Iterator
from pathlib import Path

import httpx
import pytest
from fastapi.testclient import TestClient
from sqlalchemy import func, select
from websockets.sync.client import connect

from controller.cli import main as cli_main
from controller.data.errors import InputError
from server.auth import find_token, token_digest
from server.context import AppContext
from server.db.base import transaction
from server.db.models import Bench, Token
from server.local_bench import ensure_bench
from server.main import create_app
from server.settings import Settings
from tests.server.conftest import free_port, token_for, wait_for
from tests.server.procs import Proc, bearer

RIG_1 = "rig-1-" + "a" * 40
RIG_2 = "rig-2-" + "b" * 40


Starts = Callable[[Settings], AppContext]


@pytest.fixture
def start_and_stop(database_url: str | None) -> Iterator[Starts]:
    """One start of the server (lifespan: migrate, seed, register benches), then its stop:
    its context, to look into its database (closed at the end of the test)."""
    started: list[AppContext] = []

    def start(settings: Settings) -> AppContext:
        app = create_app(settings)
        started.append(app.state.ctx)
        with TestClient(app):
            pass
        return started[-1]

    yield start
    for ctx in started:
        ctx.engine.dispose()


def bench_of(ctx: AppContext, secret: str) -> str | None:
    """The name of the bench whose live token ``secret`` is, if any."""
    with transaction(ctx.sessions) as db:
        row = find_token(db, secret, ("bench",))
        bench = db.get(Bench, row.bench_id) if row is not None and row.bench_id else None
        return bench.name if bench is not None else None


def live_bench_tokens(ctx: AppContext, name: str) -> int:
    with transaction(ctx.sessions) as db:
        bench_id = db.scalars(select(Bench.id).where(Bench.name == name)).one()
        return (
            db.scalar(
                select(func.count())
                .select_from(Token)
                .where(Token.bench_id == bench_id, Token.revoked.is_(False))
            )
            or 0
        )


def test_starts_three_times_with_the_same_bench_secrets(
    tmp_path: Path, database_url: str | None, start_and_stop: Starts
) -> None:
    settings = Settings(
        data_dir=tmp_path / "data",
        database_url=database_url,
        bench_tokens={"rig-1": RIG_1, "rig-2": RIG_2},
    )
    for _start in range(3):
        ctx = start_and_stop(settings)
        assert bench_of(ctx, RIG_1) == "rig-1"
        assert bench_of(ctx, RIG_2) == "rig-2"
        assert live_bench_tokens(ctx, "rig-1") == live_bench_tokens(ctx, "rig-2") == 1
    with transaction(ctx.sessions) as db:
        benches = db.scalars(select(Bench.name).order_by(Bench.name)).all()
        rows = db.scalars(select(Token).where(Token.token_hash == token_digest(RIG_1))).all()
    assert list(benches) == ["rig-1", "rig-2"]
    assert len(rows) == 1


def test_a_revoked_secret_is_revived_at_start(
    tmp_path: Path, database_url: str | None, start_and_stop: Starts
) -> None:
    settings = Settings(
        data_dir=tmp_path / "data", database_url=database_url, bench_tokens={"rig-1": RIG_1}
    )
    ctx = start_and_stop(settings)
    with transaction(ctx.sessions) as db:
        row = db.scalars(select(Token).where(Token.token_hash == token_digest(RIG_1))).one()
        row.revoked = True
    assert bench_of(ctx, RIG_1) is None
    ctx = start_and_stop(settings)
    assert bench_of(ctx, RIG_1) == "rig-1"


def test_a_renewed_token_survives_a_restart_unless_the_secret_names_its_bench(
    tmp_path: Path, database_url: str | None, start_and_stop: Starts
) -> None:
    settings = Settings(
        data_dir=tmp_path / "data", database_url=database_url, bench_tokens={"rig-1": RIG_1}
    )
    app = create_app(settings)
    with TestClient(app) as client:
        admin = {"Authorization": f"Bearer {token_for(app.state.ctx, 'admin')}"}
        assert client.post("/api/benches", headers=admin, json={"name": "rig-2"}).is_success
        r2 = client.post("/api/benches/rig-2/token", headers=admin)
        r1 = client.post("/api/benches/rig-1/token", headers=admin)
        assert r1.status_code == r2.status_code == 201, (r1.text, r2.text)
    renewed_2, renewed_1 = r2.json()["token"], r1.json()["token"]
    ctx: AppContext = app.state.ctx
    assert bench_of(ctx, renewed_1) == "rig-1" and bench_of(ctx, RIG_1) is None

    ctx = start_and_stop(settings)
    assert bench_of(ctx, renewed_2) == "rig-2"  # not named by bench_tokens: kept
    assert bench_of(ctx, RIG_1) == "rig-1"  # named: the pre-shared secret wins
    assert bench_of(ctx, renewed_1) is None
    assert live_bench_tokens(ctx, "rig-1") == 1
    app.state.ctx.engine.dispose()


def test_a_secret_of_another_bench_is_refused_and_changes_nothing(
    tmp_path: Path, database_url: str | None, start_and_stop: Starts
) -> None:
    data_dir = tmp_path / "data"
    ctx = start_and_stop(
        Settings(data_dir=data_dir, database_url=database_url, bench_tokens={"rig-1": RIG_1})
    )
    taken = Settings(data_dir=data_dir, database_url=database_url, bench_tokens={"rig-2": RIG_1})
    with pytest.raises(InputError) as refused:
        start_and_stop(taken)
    assert refused.value.field == "bench_tokens.rig-2"
    assert "already in use, by bench 'rig-1'" in refused.value.rule
    with transaction(ctx.sessions) as db:
        assert db.scalars(select(Bench.name)).all() == ["rig-1"]
    assert bench_of(ctx, RIG_1) == "rig-1"


def test_an_api_tokens_secret_is_refused_as_a_bench_secret(
    tmp_path: Path, database_url: str | None, start_and_stop: Starts
) -> None:
    data_dir = tmp_path / "data"
    ctx = start_and_stop(Settings(data_dir=data_dir, database_url=database_url))
    api_token = token_for(ctx, "admin")
    taken = Settings(
        data_dir=data_dir, database_url=database_url, bench_tokens={"rig-1": api_token}
    )
    with pytest.raises(InputError, match="already in use, by a token of kind api"):
        start_and_stop(taken)


def serve(data_dir: Path, port: int, log: Path) -> Proc:
    proc = Proc(["serve", "--port", str(port), "--data-dir", str(data_dir)], log)

    def healthy() -> bool:
        with contextlib.suppress(httpx.TransportError):
            return httpx.get(f"http://127.0.0.1:{port}/api/health", timeout=5).is_success
        assert proc.alive, proc.tail()
        return False

    wait_for(healthy, "the server to answer", 60)
    return proc


def test_ddtv_serve_starts_again_with_ddtv_benches(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The reported failure: the second ``ddtv serve`` stopped at an IntegrityError."""
    monkeypatch.setenv("DDTV_BENCHES", f"sim-1={RIG_1}")
    data_dir, port = tmp_path / "data", free_port()
    for start in range(2):
        proc = serve(data_dir, port, tmp_path / f"server-{start}.log")
        try:
            # the bench's websocket takes the secret (a refused token fails the handshake)
            url = f"ws://127.0.0.1:{port}/ws/bench"
            with connect(url, additional_headers=bearer(RIG_1), open_timeout=10):
                pass
        finally:
            proc.stop()
        assert proc.popen.returncode in (0, -15), proc.tail()
        assert "IntegrityError" not in proc.tail()


def test_ddtv_serve_names_a_taken_secret_and_exits(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    data_dir = tmp_path / "data"
    ctx = AppContext(Settings(data_dir=data_dir))
    ctx.prepare()
    ensure_bench(ctx.sessions, "rig-1", False, RIG_1)
    ctx.engine.dispose()
    monkeypatch.setenv("DDTV_BENCHES", f"rig-2={RIG_1}")
    err = io.StringIO()
    with contextlib.redirect_stderr(err):
        code = cli_main(["serve", "--data-dir", str(data_dir), "--port", str(free_port())])
    assert code == 2
    assert "bench_tokens.rig-2" in err.getvalue()
    assert "already in use, by bench 'rig-1'" in err.getvalue()
