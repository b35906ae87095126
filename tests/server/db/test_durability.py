"""SQLite commits are durable: ``synchronous=FULL`` on every connection of the engine."""

from __future__ import annotations

from server.db.base import make_engine
from server.settings import Settings

SYNCHRONOUS_FULL = 2
"""What ``PRAGMA synchronous`` reads back for FULL (0 OFF, 1 NORMAL, 2 FULL, 3 EXTRA)."""


def test_sqlite_commits_with_synchronous_full(sqlite_settings: Settings) -> None:
    sqlite_settings.data_dir.mkdir(parents=True)
    engine = make_engine(sqlite_settings.sqlalchemy_url)
    try:
        # two connections at once: each new one of the pool gets the pragma
        with engine.connect() as first, engine.connect() as second:
            for conn in (first, second):
                assert conn.exec_driver_sql("PRAGMA synchronous").scalar() == SYNCHRONOUS_FULL
                assert conn.exec_driver_sql("PRAGMA journal_mode").scalar() == "wal"
    finally:
        engine.dispose()
