"""A migrated, seeded database with a bench, for the hub's parts on their own: its
:class:`HubStore`, and queued runs made as ``POST /api/runs`` makes them."""

from __future__ import annotations

import asyncio
import threading
from collections.abc import Coroutine, Iterator
from dataclasses import dataclass
from typing import Any, TypeVar

import pytest
from sqlalchemy.orm import Session, sessionmaker

from controller.protocol import Telemetry
from server.db.base import make_engine, make_sessionmaker, transaction
from server.db.migrate import upgrade
from server.hub import HubStore
from server.local_bench import ensure_bench
from server.runs import RunCreate, create_run
from server.seed import seed
from server.settings import Settings

T = TypeVar("T")

COLUMNS = ["k", "x"]
BATCH_ROWS = 5


@dataclass
class BenchDb:
    sessions: sessionmaker[Session]
    store: HubStore
    bench_id: int

    def queue_run(self, cycle: str = "straight") -> tuple[int, str]:
        """A queued run on the bench: its id and wire id."""
        with transaction(self.sessions) as db:
            body = RunCreate.model_validate({"profile": "20t", "cycle": cycle})
            run = create_run(db, body, "test", set())
            return run.id, run.wire_id


def bench_db(settings: Settings) -> Iterator[BenchDb]:
    settings.data_dir.mkdir(parents=True, exist_ok=True)
    engine = make_engine(settings.sqlalchemy_url)
    try:
        upgrade(engine)
        sessions = make_sessionmaker(engine)
        with transaction(sessions) as db:
            seed(db)
        bench_id, _ = ensure_bench(sessions, "b-1", local=False)
        yield BenchDb(sessions, HubStore(sessions), bench_id)
    finally:
        engine.dispose()


@pytest.fixture
def db(settings: Settings) -> Iterator[BenchDb]:
    """On SQLite and on PostgreSQL."""
    yield from bench_db(settings)


@pytest.fixture
def sqlite_db(sqlite_settings: Settings) -> Iterator[BenchDb]:
    yield from bench_db(sqlite_settings)


def batch(
    wire_id: str, seq: int, n: int = BATCH_ROWS, columns: list[str] | None = None
) -> Telemetry:
    """Telemetry batch ``seq`` of ``n`` rows, samples ``seq * n`` on: column ``k`` is the
    sample index, ``x`` a tenth of it."""
    first = seq * n
    return Telemetry(
        run_id=wire_id,
        seq=seq,
        first_k=first,
        columns=columns or COLUMNS,
        rows=[[float(k), k / 10] for k in range(first, first + n)],
    )


def run_async(coro: Coroutine[Any, Any, T]) -> T:
    """``asyncio.run(coro)`` in a thread of its own: the browser tests' Playwright keeps an
    event loop marked running in the main thread for the rest of the session."""
    result: list[T] = []
    failure: list[BaseException] = []

    def target() -> None:
        try:
            result.append(asyncio.run(coro))
        except BaseException as err:
            failure.append(err)

    thread = threading.Thread(target=target, name="hub-test-loop")
    thread.start()
    thread.join()
    if failure:
        raise failure[0]
    return result[0]
