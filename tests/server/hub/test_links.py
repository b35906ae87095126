"""The hub on its own: a worker's sessions over a socket the test plays, on real SQLite.

The socket is the test's (:class:`Socket`: what the hub reads, what it sends); the hub,
its store and the database are the real ones."""

from __future__ import annotations

import asyncio
from collections.abc import Awaitable, Callable

from fastapi import WebSocketDisconnect

from controller import __version__
from controller.protocol import (
    Ack,
    Heartbeat,
    Hello,
    Message,
    RunEnd,
    RunState,
    ServerMessage,
    Start,
    decode_from_server,
    encode,
)
from server.db.models import Run
from server.db.runstore import read_rows
from server.hub import Hub
from server.settings import Settings
from tests.server.hub.conftest import BATCH_ROWS, COLUMNS, BenchDb, batch, run_async

N = BATCH_ROWS


class Socket:
    """A worker's end of the websocket: messages for the hub, and what it sent back."""

    def __init__(self) -> None:
        self.incoming: asyncio.Queue[str | None] = asyncio.Queue()
        self.sent: list[ServerMessage] = []
        self.closed: tuple[int, str | None] | None = None

    async def receive_text(self) -> str:
        text = await self.incoming.get()
        if text is None:
            raise WebSocketDisconnect(1006)
        return text

    async def send_text(self, data: str) -> None:
        self.sent.append(decode_from_server(data))

    async def close(self, code: int = 1000, reason: str | None = None) -> None:
        self.closed = (code, reason)
        self.incoming.put_nowait(None)

    def put(self, *msgs: Message) -> None:
        for msg in msgs:
            self.incoming.put_nowait(encode(msg))

    def drop(self) -> None:
        """The connection is gone."""
        self.incoming.put_nowait(None)

    def acks(self) -> list[tuple[int, bool]]:
        return [(m.seq, m.ended) for m in self.sent if isinstance(m, Ack)]


async def until(cond: Callable[[], object], what: str) -> None:
    for _ in range(500):
        if cond():
            return
        await asyncio.sleep(0.01)
    raise AssertionError(f"timed out waiting for {what}")


def hello(active: str | None = None) -> Hello:
    return Hello(bench="b-1", software_version="worker-1", active_run_id=active)


def connect(hub: Hub, db: BenchDb) -> tuple[Socket, asyncio.Task[None]]:
    """A worker's new session with the hub (its hello still to send)."""
    ws = Socket()
    return ws, asyncio.create_task(hub.serve_bench(ws, db.bench_id, "b-1"))


async def started(ws: Socket) -> Start:
    """Say hello with no run going on: the start the hub answers with."""
    ws.put(hello())
    await until(lambda: ws.sent, "the start")
    start = ws.sent[0]
    assert isinstance(start, Start)
    return start


def run_hub(
    settings: Settings,
    db: BenchDb,
    body: Callable[[Hub], Awaitable[None]],
    ended: list[int] | None = None,
) -> list[int]:
    """Run ``body`` with a started hub on ``db``; the runs it handed on as ended (into
    ``ended`` as they end, for a body that waits for one)."""
    ended = [] if ended is None else ended

    async def main() -> None:
        hub = Hub(settings, db.store, after_run=ended.append)
        await hub.start()
        try:
            await body(hub)
        finally:
            await hub.stop()

    run_async(main())
    return ended


def state_of(db: BenchDb, run_id: int) -> str | None:
    with db.sessions() as s:
        run = s.get(Run, run_id)
        return run.state if run is not None else None


def pending_rows(hub: Hub, bench_id: int) -> int:
    run = hub.active_run(bench_id)
    return run.pending_rows if run is not None else -1


def test_a_run_through_a_reconnect_stores_every_batch_once(
    sqlite_settings: Settings, sqlite_db: BenchDb
) -> None:
    settings = sqlite_settings.model_copy(update={"chunk_rows": 2 * N})
    run_id, wire = sqlite_db.queue_run()

    async def body(hub: Hub) -> None:
        first, session = connect(hub, sqlite_db)
        assert (await started(first)).run_id == wire
        assert hub.starting == {sqlite_db.bench_id: wire}
        assert hub.bench_state(sqlite_db.bench_id) == "idle"
        first.put(RunState(run_id=wire, state="running"), batch(wire, 0), batch(wire, 1))
        await until(lambda: first.acks(), "the first ack")
        assert first.acks() == [(1, False)]  # chunk_rows reached: stored, acknowledged
        assert hub.starting == {} and hub.phase(wire) == "running"
        assert hub.bench_state(sqlite_db.bench_id) == "running"
        first.put(batch(wire, 2))
        await until(lambda: pending_rows(hub, sqlite_db.bench_id) == N, "batch 2")
        first.drop()
        await session
        assert not hub.connected(sqlite_db.bench_id)
        # the disconnect stored batch 2 (its ack had nowhere to go)

        second, session = connect(hub, sqlite_db)
        # the worker never saw the ack of 1: it resends 0.. and goes on
        second.put(hello(active=wire), *(batch(wire, seq) for seq in range(5)))
        second.put(
            RunEnd(run_id=wire, status="completed", samples=5 * N, safe_state=True, batches=5)
        )
        await until(lambda: (4, True) in second.acks(), "the end's ack")
        # 0..2 are repeats; 3 and 4 make a chunk; the end flushes (nothing new) and is stored
        assert second.acks() == [(2, False)] * 3 + [(4, False)] * 2 + [(4, True)]
        assert hub.phase(wire) is None and hub.bench_state(sqlite_db.bench_id) == "idle"
        second.drop()
        await session

    assert run_hub(settings, sqlite_db, body) == [run_id]
    rows = read_rows(sqlite_db.sessions, run_id, len(COLUMNS))
    assert [int(k) for k in rows[:, 0]] == list(range(5 * N))
    with sqlite_db.sessions() as s:
        run = s.get(Run, run_id)
        assert run is not None
        assert (run.state, run.samples, run.stored_seq, run.end_received) == (
            "completed",
            5 * N,
            4,
            True,
        )
        assert run.worker_software_version == "worker-1"
        assert run.server_software_version == __version__


def test_a_hello_of_another_protocol_is_refused(
    sqlite_settings: Settings, sqlite_db: BenchDb
) -> None:
    async def body(hub: Hub) -> None:
        ws = Socket()
        ws.put(hello().model_copy(update={"protocol_version": 0}))
        await hub.serve_bench(ws, sqlite_db.bench_id, "b-1")
        assert ws.closed is not None and ws.closed[0] == 1002
        assert not hub.connected(sqlite_db.bench_id)

    run_hub(sqlite_settings, sqlite_db, body)


def rejoin_settings(settings: Settings, grace_s: float) -> Settings:
    """``settings`` with a rejoin grace of ``grace_s`` (s), a lost link far off and quick
    timed flushes: for the tests of a bench that is connected but does not name its run."""
    return settings.model_copy(
        update={"rejoin_grace_s": grace_s, "lost_link_s": 60.0, "chunk_flush_s": 0.05}
    )


def test_a_bench_away_too_long_loses_its_run(sqlite_settings: Settings, sqlite_db: BenchDb) -> None:
    settings = sqlite_settings.model_copy(update={"lost_link_s": 0.3, "chunk_flush_s": 0.1})
    run_id, wire = sqlite_db.queue_run()
    ended: list[int] = []

    async def body(hub: Hub) -> None:
        ws, session = connect(hub, sqlite_db)
        assert (await started(ws)).run_id == wire
        ws.put(RunState(run_id=wire, state="running"), batch(wire, 0))
        await until(lambda: ws.acks(), "the timed flush's ack")  # chunk_rows is not reached
        assert ws.acks() == [(0, False)]
        ws.drop()
        await session
        await until(lambda: state_of(sqlite_db, run_id) == "aborted", "the lost link")
        # the abort is stored before the hub hands the run on: stopping the hub in between
        # would cancel that (a race of this test, seen once under CI load)
        await until(lambda: ended, "the run handed on as ended")

    assert run_hub(settings, sqlite_db, body, ended) == [run_id]
    with sqlite_db.sessions() as s:
        run = s.get(Run, run_id)
        assert run is not None
        assert (run.state, run.reason, run.samples, run.end_received) == (
            "aborted",
            "lost link",
            N,
            False,
        )


def test_a_bench_back_naming_its_run_keeps_it_past_the_rejoin_grace(
    sqlite_settings: Settings, sqlite_db: BenchDb
) -> None:
    """A bench back from a dropped link whose hello names the run (it ended there and is
    still to be delivered) keeps the run however long the rest takes; one that names none
    but resends the run's batches (repeats) keeps it while they come, and loses it
    ``rejoin_grace_s`` after they stop."""
    grace_s = 1.0  # ten times the repeats' spacing: a busy machine's late wake-ups fit in
    settings = rejoin_settings(sqlite_settings, grace_s)
    run_id, wire = sqlite_db.queue_run()
    ended: list[int] = []

    async def body(hub: Hub) -> None:
        first, session = connect(hub, sqlite_db)
        assert (await started(first)).run_id == wire
        first.put(RunState(run_id=wire, state="running"), batch(wire, 0))
        await until(lambda: first.acks(), "the timed flush's ack")
        first.drop()
        await session

        second, session = connect(hub, sqlite_db)
        second.put(hello(active=wire))
        await asyncio.sleep(2 * grace_s)  # nothing of the run: the bench still names it
        assert state_of(sqlite_db, run_id) == "running"
        second.drop()
        await session

        third, session = connect(hub, sqlite_db)
        third.put(hello())
        for _ in range(12):  # more than the grace of repeats of batch 0, then silence
            third.put(batch(wire, 0))
            await asyncio.sleep(grace_s / 10)
            assert state_of(sqlite_db, run_id) == "running"
        await until(lambda: state_of(sqlite_db, run_id) == "aborted", "the lost link")
        await until(lambda: ended, "the run handed on as ended")
        third.drop()
        await session

    assert run_hub(settings, sqlite_db, body, ended) == [run_id]
    with sqlite_db.sessions() as s:
        run = s.get(Run, run_id)
        assert run is not None
        assert (run.state, run.reason, run.samples) == ("aborted", "lost link", N)
        assert "came back without the run" in (run.detail or "")


def test_a_heartbeat_from_before_the_start_does_not_lose_the_run(
    sqlite_settings: Settings, sqlite_db: BenchDb
) -> None:
    """A heartbeat the worker sent before the start reached it names no run. Heard before
    the run's ``run_state``, it says nothing about the run: a silent bench after that (a
    starved process, seen in CI) keeps it past the grace. A heartbeat heard after the
    ``run_state`` that names no run ends it ``rejoin_grace_s`` after the run's last
    message."""
    grace_s = 0.5
    settings = rejoin_settings(sqlite_settings, grace_s)
    run_id, wire = sqlite_db.queue_run()
    ended: list[int] = []

    async def body(hub: Hub) -> None:
        ws, session = connect(hub, sqlite_db)
        assert (await started(ws)).run_id == wire
        ws.put(Heartbeat(time=0.0, active_run_id=None), RunState(run_id=wire, state="running"))
        await until(lambda: state_of(sqlite_db, run_id) == "running", "the run running")
        await asyncio.sleep(4 * grace_s)
        assert state_of(sqlite_db, run_id) == "running"
        ws.put(Heartbeat(time=0.0, active_run_id=wire))
        await asyncio.sleep(2 * grace_s)
        assert state_of(sqlite_db, run_id) == "running"
        ws.put(Heartbeat(time=0.0, active_run_id=None))  # it lost the run
        await until(lambda: state_of(sqlite_db, run_id) == "aborted", "the lost link")
        await until(lambda: ended, "the run handed on as ended")
        ws.drop()
        await session

    assert run_hub(settings, sqlite_db, body, ended) == [run_id]
    with sqlite_db.sessions() as s:
        run = s.get(Run, run_id)
        assert run is not None
        assert (run.state, run.reason) == ("aborted", "lost link")
        assert "came back without the run" in (run.detail or "")
