"""``ddtv backup --out FILE``: SQLite by the online backup API while the database is in use,
PostgreSQL by ``pg_dump``; each copy restored and read back."""

from __future__ import annotations

import contextlib
import io
import secrets
import shutil
import sqlite3
import subprocess
from collections.abc import Iterator
from pathlib import Path

import pytest
from sqlalchemy import create_engine, select, text

from controller.cli import main as cli_main
from server.context import AppContext
from server.db.base import make_engine, make_sessionmaker, transaction
from server.db.models import Bench
from server.local_bench import ensure_bench
from server.settings import Settings
from tests.server.conftest import PG_ADMIN_URL


def ddtv(*argv: str) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = cli_main(list(argv))
    return code, out.getvalue(), err.getvalue()


@pytest.fixture
def server_db(tmp_path: Path) -> Iterator[AppContext]:
    """A migrated and seeded SQLite database in ``tmp_path/data`` with the benches
    ``rig-1`` and ``rig-2``."""
    ctx = AppContext(Settings(data_dir=tmp_path / "data"))
    ctx.prepare()
    for name in ("rig-1", "rig-2"):
        ensure_bench(ctx.sessions, name, local=False)
    yield ctx
    ctx.engine.dispose()


def benches_in(path: Path) -> list[str]:
    with contextlib.closing(sqlite3.connect(path)) as db:
        assert db.execute("PRAGMA integrity_check").fetchone() == ("ok",)
        return [row[0] for row in db.execute("SELECT name FROM benches ORDER BY name")]


def test_sqlite_backup_while_a_writer_holds_the_database(
    server_db: AppContext, tmp_path: Path
) -> None:
    out = tmp_path / "copy.sqlite3"
    # a write transaction of the server's own engine open the whole time, as the hub's
    # storing a chunk
    with server_db.sessions() as db, db.begin():
        db.add(Bench(name="mid"))
        db.flush()
        code, printed, err = ddtv("backup", "--data-dir", str(tmp_path / "data"), "--out", str(out))
        assert code == 0, err
    assert f"to {out}" in printed
    assert benches_in(out) == ["rig-1", "rig-2"]  # committed rows, not the one in flight
    assert benches_in(tmp_path / "data" / "ddtv.sqlite3") == ["mid", "rig-1", "rig-2"]
    with contextlib.closing(sqlite3.connect(out)) as copy:
        assert copy.execute("PRAGMA journal_mode").fetchone() == ("delete",)  # one file
    assert sorted(p.name for p in tmp_path.iterdir()) == ["copy.sqlite3", "data"]


def test_a_sqlite_copy_restored_serves(server_db: AppContext, tmp_path: Path) -> None:
    out = tmp_path / "copy.sqlite3"
    assert ddtv("backup", "--data-dir", str(tmp_path / "data"), "--out", str(out))[0] == 0
    restored = tmp_path / "restored"
    restored.mkdir()
    shutil.copy(out, restored / "ddtv.sqlite3")
    ctx = AppContext(Settings(data_dir=restored))
    try:
        ctx.prepare()  # migrates (nothing to do) and seeds (already seeded) the copy
        with transaction(ctx.sessions) as db:
            assert set(db.scalars(select(Bench.name))) == {"rig-1", "rig-2"}
    finally:
        ctx.engine.dispose()


def test_sqlite_backup_refuses_bad_targets_and_writes_nothing(
    server_db: AppContext, tmp_path: Path
) -> None:
    data = tmp_path / "data"
    database = data / "ddtv.sqlite3"
    before = database.read_bytes()
    cases = [
        (str(database), "--out: is the database itself"),
        (str(tmp_path / "no-such-dir" / "copy.sqlite3"), "--out: directory"),
        (str(tmp_path), "is a directory"),
    ]
    for out, message in cases:
        code, _, err = ddtv("backup", "--data-dir", str(data), "--out", out)
        assert code == 2, out
        assert message in err, err
    assert database.read_bytes() == before
    code, _, err = ddtv(
        "backup", "--data-dir", str(tmp_path / "empty"), "--out", str(tmp_path / "x.sqlite3")
    )
    assert code == 2 and "there is no database at" in err
    assert not (tmp_path / "x.sqlite3").exists()
    assert not (tmp_path / "empty" / "ddtv.sqlite3").exists()


@pytest.fixture
def pg_url() -> Iterator[tuple[str, str]]:
    """Two fresh PostgreSQL databases: the server's (migrated, with rows) and an empty one
    to restore into; dropped afterwards."""
    names = [f"ddtv_backup_{secrets.token_hex(6)}" for _ in range(2)]
    admin = create_engine(PG_ADMIN_URL, isolation_level="AUTOCOMMIT")
    with admin.connect() as conn:
        for name in names:
            conn.execute(text(f'CREATE DATABASE "{name}"'))
    try:
        yield tuple(f"postgresql://postgres@127.0.0.1:5432/{n}" for n in names)  # type: ignore[misc]
    finally:
        with admin.connect() as conn:
            for name in names:
                conn.execute(text(f'DROP DATABASE IF EXISTS "{name}" WITH (FORCE)'))
        admin.dispose()


@pytest.mark.skipif(
    shutil.which("pg_dump") is None, reason="pg_dump not on PATH (Debian: postgresql-client)"
)
def test_postgresql_backup_by_pg_dump_restores(tmp_path: Path, pg_url: tuple[str, str]) -> None:
    source, target = pg_url
    ctx = AppContext(Settings(data_dir=tmp_path / "data", database_url=source))
    try:
        ctx.prepare()
        ensure_bench(ctx.sessions, "rig-1", local=False)
        with ctx.engine.connect():  # the server's connection open meanwhile
            out = tmp_path / "ddtv.dump"
            code, _, err = ddtv("backup", "--database-url", source, "--out", str(out))
    finally:
        ctx.engine.dispose()
    assert code == 0, err
    assert out.read_bytes()[:5] == b"PGDMP"  # pg_dump's custom format
    subprocess.run(["pg_restore", "--no-owner", "--dbname", target, str(out)], check=True)
    engine = make_engine(Settings(database_url=target).sqlalchemy_url)
    try:
        with transaction(make_sessionmaker(engine)) as db:
            assert db.scalars(select(Bench.name)).all() == ["rig-1"]
    finally:
        engine.dispose()


def test_postgresql_backup_without_pg_dump_says_so(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("PATH", str(tmp_path))  # no pg_dump here
    out = tmp_path / "ddtv.dump"
    url = "postgresql://ddtv:hunter2-secret@127.0.0.1:5432/ddtv"
    code, printed, err = ddtv("backup", "--database-url", url, "--out", str(out))
    assert code == 1
    assert "pg_dump is not on PATH" in err and "postgresql-client" in err
    assert "hunter2" not in printed + err
    assert not out.exists()


def test_postgresql_password_stays_off_the_command_line(
    tmp_path: Path, pg_url: tuple[str, str]
) -> None:
    """A wrong password: pg_dump fails, the message names neither the password nor leaves
    a file; the password went by PGPASSWORD (``ps`` shows pg_dump's arguments)."""
    if shutil.which("pg_dump") is None:
        pytest.skip("pg_dump not on PATH (Debian: postgresql-client)")
    url = pg_url[0].replace("postgres@", "nobody:hunter2-secret@")
    out = tmp_path / "ddtv.dump"
    code, printed, err = ddtv("backup", "--database-url", url, "--out", str(out))
    assert code == 1
    assert "pg_dump failed" in err
    assert "hunter2" not in printed + err
    assert not out.exists() and not list(tmp_path.glob(".*partial"))
