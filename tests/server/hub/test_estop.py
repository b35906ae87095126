"""E-stop orders in the hub, over sockets the test plays: confirmed or loudly not, kept
until the bench confirms, sent first on every connection, and a start held back meanwhile;
one connection per bench; bad input that never ends a link."""

from __future__ import annotations

import asyncio
import json
from typing import Any

from sqlalchemy.exc import OperationalError
from sqlalchemy.orm import Session, sessionmaker

from controller.protocol import (
    EStop,
    EStopAck,
    Heartbeat,
    Hello,
    Refused,
    RunState,
    Start,
    Stop,
    Telemetry,
)
from server.db.models import Run
from server.db.runstore import read_rows
from server.hub import Hub, HubStore
from server.hub.estop import OrderState
from server.hub.links import DUPLICATE_CLOSE_CODE, LINK_SILENT_S, REFUSED_LIMIT
from server.hub.run_messages import STORE_FAILURES_LIMIT
from server.local_bench import ensure_bench
from server.settings import Settings
from tests.server.hub.conftest import BATCH_ROWS, COLUMNS, BenchDb, batch
from tests.server.hub.test_links import Socket, hello, run_hub, started, until

TASKS: set[asyncio.Task[None]] = set()
"""The bench sessions a test starts and does not await (each ends with its socket)."""


def ack_of(msg: EStop, outcome: str = "estop", run_id: str | None = None) -> EStopAck:
    assert msg.order_id is not None
    return EStopAck(order_id=msg.order_id, run_id=run_id, outcome=outcome, time=1.0)  # type: ignore[arg-type]


def estops(ws: Socket) -> list[EStop]:
    return [m for m in ws.sent if isinstance(m, EStop)]


def test_an_estop_is_confirmed_by_the_bench(sqlite_settings: Settings, sqlite_db: BenchDb) -> None:
    _, wire = sqlite_db.queue_run()

    async def body(hub: Hub) -> None:
        ws = Socket()
        TASKS.add(asyncio.create_task(hub.serve_bench(ws, sqlite_db.bench_id, "b-1")))
        assert (await started(ws)).run_id == wire
        ws.put(RunState(run_id=wire, state="running"))
        await until(lambda: hub.phase(wire) == "running", "the run going")
        answer = asyncio.create_task(hub.estop_all("e-stop by test"))
        await until(lambda: estops(ws), "the e-stop")
        order_msg = estops(ws)[0]
        assert order_msg.order_id is not None and len(order_msg.order_id) == 32
        ws.put(ack_of(order_msg, run_id=wire))
        (order,) = await answer
        assert order.state is OrderState.CONFIRMED and order.bench_name == "b-1"
        assert order.ack is not None and order.ack.run_id == wire
        assert order.latency_s is not None and 0 <= order.latency_s < 2.0
        assert not hub.orders.has_pending(sqlite_db.bench_id)
        ws.drop()

    run_hub(sqlite_settings, sqlite_db, body)


def test_an_unconfirmed_estop_goes_first_on_the_next_connection(
    settings: Settings, db: BenchDb
) -> None:
    """The bench never answers (its link is dead but not closed): after the timeout the
    order is NOT confirmed and stays pending. The bench comes back with a new connection:
    the order goes out before anything else, and no queued run starts until it is
    confirmed."""
    _, wire = db.queue_run()
    db.queue_run()  # the next one, which must wait

    async def body(hub: Hub) -> None:
        dead = Socket()
        first = asyncio.create_task(hub.serve_bench(dead, db.bench_id, "b-1"))
        assert (await started(dead)).run_id == wire
        dead.put(RunState(run_id=wire, state="running"))
        await until(lambda: hub.phase(wire) == "running", "the run going")
        (order,) = await hub.estop_all("e-stop by test", confirm_timeout_s=0.3)
        assert order.state is OrderState.PENDING and order.sends == 1
        assert hub.orders.pending(db.bench_id) == [order]
        # the dead link goes silent past its heartbeat timeout; the worker reconnects
        hub.links[db.bench_id].last_heard -= LINK_SILENT_S + 1
        ws = Socket()
        second = asyncio.create_task(hub.serve_bench(ws, db.bench_id, "b-1"))
        ws.put(hello(active=wire))
        await until(lambda: ws.sent, "the first message")
        assert isinstance(ws.sent[0], EStop) and ws.sent[0].order_id == order.order_id
        await asyncio.sleep(0.3)  # two supervisor rounds: still nothing else
        assert not any(isinstance(m, Start) for m in ws.sent)
        ws.put(ack_of(ws.sent[0], run_id=wire))
        await order.done.wait()
        assert order.ack is not None and order.sends == 2  # confirmed now
        assert dead.closed is not None  # the silent link was replaced
        ws.drop()
        await asyncio.gather(first, second)

    run_hub(settings, db, body)


def test_an_estop_for_a_bench_that_is_away_waits_for_it(
    sqlite_settings: Settings, sqlite_db: BenchDb
) -> None:
    _, wire = sqlite_db.queue_run()

    async def body(hub: Hub) -> None:
        ws = Socket()
        session = asyncio.create_task(hub.serve_bench(ws, sqlite_db.bench_id, "b-1"))
        assert (await started(ws)).run_id == wire
        ws.put(RunState(run_id=wire, state="running"))
        await until(lambda: hub.phase(wire) == "running", "the run going")
        ws.drop()
        await session
        (order,) = await hub.estop_all("e-stop by test", confirm_timeout_s=0.1)
        assert order.state is OrderState.PENDING and order.sends == 0  # not connected
        back = Socket()
        TASKS.add(asyncio.create_task(hub.serve_bench(back, sqlite_db.bench_id, "b-1")))
        back.put(hello(active=wire))
        await until(lambda: back.sent, "the first message")
        assert back.sent[0] == EStop(detail="e-stop by test", order_id=order.order_id)
        back.put(ack_of(back.sent[0], "estop", wire))
        await order.done.wait()
        back.drop()

    run_hub(sqlite_settings, sqlite_db, body)


def test_a_version_3_worker_gets_the_estop_and_is_reported_not_confirming(
    sqlite_settings: Settings, sqlite_db: BenchDb
) -> None:
    async def body(hub: Hub) -> None:
        raw: list[str] = []
        ws = Socket()
        send = ws.send_text

        async def keep(data: str) -> None:
            raw.append(data)
            await send(data)

        ws.send_text = keep  # type: ignore[method-assign]
        TASKS.add(asyncio.create_task(hub.serve_bench(ws, sqlite_db.bench_id, "b-1")))
        ws.put(hello().model_copy(update={"protocol_version": 3}))
        await until(lambda: hub.connected(sqlite_db.bench_id), "b-1 connected")
        await until(lambda: raw, "the start")
        (order,) = await hub.estop_all("e-stop by test", confirm_timeout_s=0.2)
        assert order.state is OrderState.UNCONFIRMABLE
        assert not hub.orders.has_pending(sqlite_db.bench_id)
        estop_text = next(t for t in raw if json.loads(t)["type"] == "estop")
        assert "order_id" not in json.loads(estop_text)
        ws.drop()

    sqlite_db.queue_run()
    run_hub(sqlite_settings, sqlite_db, body)


def test_an_estop_ack_of_another_bench_confirms_nothing(
    sqlite_settings: Settings, sqlite_db: BenchDb
) -> None:
    other_id, _ = ensure_bench(sqlite_db.sessions, "b-2", local=False)

    async def body(hub: Hub) -> None:
        ws = Socket()
        TASKS.add(asyncio.create_task(hub.serve_bench(ws, sqlite_db.bench_id, "b-1")))
        ws.put(hello())
        intruder = Socket()
        TASKS.add(asyncio.create_task(hub.serve_bench(intruder, other_id, "b-2")))
        intruder.put(Hello(bench="b-2", software_version="w"))
        await until(
            lambda: hub.connected(other_id) and hub.connected(sqlite_db.bench_id), "both connected"
        )
        orders = await hub.estop_all("e-stop by test", confirm_timeout_s=0.2)
        mine = next(o for o in orders if o.bench_id == sqlite_db.bench_id)
        theirs = next(o for o in orders if o.bench_id == other_id)
        assert theirs.state is OrderState.PENDING  # the test's b-2 does not answer
        intruder.put(ack_of(mine.message))
        await until(lambda: intruder.sent and isinstance(intruder.sent[-1], Refused), "refusal")
        assert mine.state is OrderState.PENDING
        ws.put(ack_of(mine.message, "idle"))
        await mine.done.wait()
        assert mine.ack is not None and mine.ack.outcome == "idle"
        ws.drop()
        intruder.drop()

    run_hub(sqlite_settings, sqlite_db, body)


def test_a_second_connection_of_a_connected_bench_is_refused(
    sqlite_settings: Settings, sqlite_db: BenchDb
) -> None:
    async def body(hub: Hub) -> None:
        ws = Socket()
        first = asyncio.create_task(hub.serve_bench(ws, sqlite_db.bench_id, "b-1"))
        ws.put(hello())
        await until(lambda: hub.connected(sqlite_db.bench_id), "b-1 connected")
        link = hub.links[sqlite_db.bench_id]
        hijack = Socket()
        hijack.put(hello())
        await hub.serve_bench(hijack, sqlite_db.bench_id, "b-1")
        assert hijack.closed == (DUPLICATE_CLOSE_CODE, "bench b-1 is connected already")
        assert hub.links[sqlite_db.bench_id] is link and ws.closed is None
        ws.put(Heartbeat(time=1.0))  # the first still works
        ws.drop()
        await first

    run_hub(sqlite_settings, sqlite_db, body)


def test_bad_bench_input_is_refused_and_the_link_lives(
    sqlite_settings: Settings, sqlite_db: BenchDb
) -> None:
    """Null and huge times, numbers past the protocol's bounds, garbage: each answered with
    ``refused`` and counted, the data of the run what the bench sent validly; a flood of
    refusals closes the link."""
    settings = sqlite_settings.model_copy(update={"chunk_rows": BATCH_ROWS})
    run_id, wire = sqlite_db.queue_run()

    async def body(hub: Hub) -> None:
        ws = Socket()
        session = asyncio.create_task(hub.serve_bench(ws, sqlite_db.bench_id, "b-1"))
        assert (await started(ws)).run_id == wire
        ws.put(RunState(run_id=wire, state="running"))
        columns = ["t_s", *COLUMNS[1:]]
        rows: list[list[float | None]] = [[None, 0.0]]
        rows += [[0.002 * k, k / 10] for k in range(1, BATCH_ROWS)]
        null_t = Telemetry(run_id=wire, seq=0, first_k=0, columns=columns, rows=rows)
        ws.put(null_t)  # valid (a null is a NaN): stored, and the fan-out takes no harm
        huge = batch(wire, 1, columns=columns).model_dump()
        huge["rows"][0][0] = 1e308
        ws.incoming.put_nowait(json.dumps(huge))
        ws.incoming.put_nowait('{"type": "telemetry", "run_id": null}')
        ws.incoming.put_nowait("not json")
        await until(lambda: len([m for m in ws.sent if isinstance(m, Refused)]) == 3, "3")
        assert hub.links[sqlite_db.bench_id].refused == 3
        assert hub.refused_by_bench[sqlite_db.bench_id] == 3
        refusals = [m.rule for m in ws.sent if isinstance(m, Refused)]
        assert "telemetry.rows.0.0" in refusals[0] and "telemetry.run_id" in refusals[1]
        assert "not valid JSON" in refusals[2]
        await until(lambda: ws.acks(), "the null-time batch stored")
        for _ in range(REFUSED_LIMIT + 1):
            ws.incoming.put_nowait("{}")
        await session
        assert ws.closed == (1008, "too many refused messages")

    run_hub(settings, sqlite_db, body)
    rows = read_rows(sqlite_db.sessions, run_id, 2)
    assert rows.shape == (BATCH_ROWS, 2) and rows[1:, 1].tolist() == [0.1, 0.2, 0.3, 0.4]
    with sqlite_db.sessions() as s:
        assert s.get(Run, run_id) is not None


class FullDisk(HubStore):
    """A database whose disk fills up after ``good`` chunks: every later chunk fails as
    SQLite fails on a full disk."""

    def __init__(self, sessions: sessionmaker[Session], good: int) -> None:
        super().__init__(sessions)
        self.good = good

    def store_chunk(self, **chunk: Any) -> None:
        if self.good <= 0:
            raise OperationalError("INSERT INTO run_chunks", {}, Exception("disk is full"))
        self.good -= 1
        super().store_chunk(**chunk)


def test_a_run_whose_data_cannot_be_stored_ends_failed_with_what_is_stored(
    sqlite_settings: Settings, sqlite_db: BenchDb
) -> None:
    settings = sqlite_settings.model_copy(update={"chunk_rows": BATCH_ROWS})
    run_id, wire = sqlite_db.queue_run()
    store = FullDisk(sqlite_db.sessions, good=2)

    async def body(hub: Hub) -> None:
        ws = Socket()
        TASKS.add(asyncio.create_task(hub.serve_bench(ws, sqlite_db.bench_id, "b-1")))
        assert (await started(ws)).run_id == wire
        ws.put(RunState(run_id=wire, state="running"))
        for seq in range(2 + STORE_FAILURES_LIMIT):
            ws.put(batch(wire, seq))
        await until(lambda: any(isinstance(m, Stop) for m in ws.sent), "the bench stopped")
        stop = next(m for m in ws.sent if isinstance(m, Stop))
        assert stop.run_id == wire and "cannot store" in stop.detail
        ws.drop()

    run_hub(settings, BenchDb(sqlite_db.sessions, store, sqlite_db.bench_id), body)
    with sqlite_db.sessions() as s:
        run = s.get(Run, run_id)
        assert run is not None
        assert (run.state, run.reason, run.samples) == ("failed", "fault", 2 * BATCH_ROWS)
        assert "disk is full" in run.detail and f"up to sample {2 * BATCH_ROWS}" in run.detail
    rows = read_rows(sqlite_db.sessions, run_id, len(COLUMNS))
    assert [int(k) for k in rows[:, 0]] == list(range(2 * BATCH_ROWS))  # what was stored
