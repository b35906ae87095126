"""Run ownership: no bench can change a run that is not its own, and no message changes a
run whose end is stored. Every bench message kind is tried, for another bench's run and for
an ended run, on SQLite and PostgreSQL; the stored run, its rows, its summary and its
events are compared before and after."""

from __future__ import annotations

import asyncio
from collections.abc import Callable
from typing import Any

import pytest
from sqlalchemy import func, select

from controller.protocol import (
    Ack,
    Alarm,
    EStopAck,
    Heartbeat,
    Hello,
    LoopStatsMsg,
    Message,
    Refused,
    RunEnd,
    RunState,
)
from server.db.models import Run, RunEvent
from server.db.runstore import read_rows
from server.hub import Hub
from server.local_bench import ensure_bench
from server.runs import WIRE_ID_BYTES
from server.settings import Settings
from tests.server.hub.conftest import BATCH_ROWS, COLUMNS, BenchDb, batch
from tests.server.hub.test_links import Socket, run_hub, started, until

SUMMARY = {"mu": {"filtered": {"within_2pct": 99.9}}}

TASKS: set[asyncio.Task[None]] = set()
"""The bench sessions a test starts and does not await (each ends with its socket)."""


def _messages(wire: str) -> dict[str, Callable[[], Message]]:
    """One message of every kind a bench sends about a run, each trying to change it."""
    return {
        "telemetry new seq": lambda: batch(wire, 2),
        "telemetry repeated seq": lambda: batch(wire, 0).model_copy(
            update={"rows": [[-1.0, -1.0]] * BATCH_ROWS}
        ),
        "run_state": lambda: RunState(run_id=wire, state="aborted", detail="rewritten"),
        "run_state failed": lambda: RunState(run_id=wire, state="failed", detail="rewritten"),
        "alarm": lambda: Alarm(
            run_id=wire, k=1, t_s=0.0, quantity="x", level="estop", value=1, threshold=0
        ),
        "loop_stats": lambda: LoopStatsMsg(run_id=wire, stats={"ticks": 1, "overruns": 999}),
        "run_end": lambda: RunEnd(
            run_id=wire,
            status="failed",
            detail="rewritten",
            samples=1,
            safe_state=False,
            batches=1,
            summary={"forged": True},
        ),
        "heartbeat": lambda: Heartbeat(time=1.0, active_run_id=wire),
        "estop_ack": lambda: EStopAck(order_id="f" * 32, run_id=wire, outcome="idle", time=1.0),
    }


KINDS = list(_messages("x"))


def _snapshot(db: BenchDb, run_id: int) -> dict[str, Any]:
    with db.sessions() as s:
        run = s.get(Run, run_id)
        assert run is not None
        doc = {
            name: getattr(run, name)
            for name in (
                "state",
                "reason",
                "detail",
                "samples",
                "summary",
                "loop_stats",
                "stored_seq",
                "stored_rows",
                "end_received",
                "safe_state",
                "ended_at",
            )
        }
        events = s.scalar(select(func.count()).where(RunEvent.run_id == run_id))
    rows = read_rows(db.sessions, run_id, len(COLUMNS))
    return {**doc, "events": events, "rows": rows.tolist()}


async def _complete(hub: Hub, db: BenchDb, wire: str) -> Socket:
    """Bench b-1 runs ``wire`` to its end (two batches); its socket, still connected."""
    ws = Socket()
    TASKS.add(asyncio.create_task(hub.serve_bench(ws, db.bench_id, "b-1")))
    assert (await started(ws)).run_id == wire
    ws.put(RunState(run_id=wire, state="running"), batch(wire, 0), batch(wire, 1))
    ws.put(
        RunEnd(
            run_id=wire,
            status="completed",
            detail="cycle complete",
            samples=2 * BATCH_ROWS,
            safe_state=True,
            batches=2,
            summary=SUMMARY,
        )
    )
    await until(lambda: (1, True) in ws.acks(), "the end's ack")
    return ws


def _answers(ws: Socket, since: int) -> list[Message]:
    return list(ws.sent[since:])


@pytest.mark.parametrize("kind", KINDS)
def test_another_bench_changes_nothing_of_a_run(kind: str, settings: Settings, db: BenchDb) -> None:
    run_id, wire = db.queue_run()
    other_id, _ = ensure_bench(db.sessions, "b-2", local=False)
    before: dict[str, Any] = {}

    async def body(hub: Hub) -> None:
        await _complete(hub, db, wire)
        await until(lambda: hub.phase(wire) is None, "the run handed on")
        before.update(_snapshot(db, run_id))
        intruder = Socket()
        session = asyncio.create_task(hub.serve_bench(intruder, other_id, "b-2"))
        intruder.put(Hello(bench="b-2", software_version="w"))
        await until(lambda: hub.connected(other_id), "b-2 connected")
        mark = len(intruder.sent)
        refused_before = hub.refused_total
        intruder.put(_messages(wire)[kind]())
        if kind in ("heartbeat", "loop_stats"):  # the sender's bench only: no answer
            intruder.put(batch("probe", 0))  # refused: once answered, the one before is done
            await until(lambda: intruder.sent[mark:], "the probe's answer")
            probe = intruder.sent[mark:]
            assert [(type(m), getattr(m, "run_id", None)) for m in probe] == [(Refused, "probe")]
        else:
            await until(lambda: intruder.sent[mark:], "the answer")
            answers = _answers(intruder, mark)
            assert all(isinstance(m, Refused) for m in answers), answers
            assert not any(isinstance(m, Ack) for m in answers)
            assert hub.refused_total == refused_before + 1
        intruder.drop()
        await session

    run_hub(settings, db, body)
    assert _snapshot(db, run_id) == before


@pytest.mark.parametrize("kind", KINDS)
def test_an_ended_run_is_immutable(kind: str, settings: Settings, db: BenchDb) -> None:
    run_id, wire = db.queue_run()
    before: dict[str, Any] = {}

    async def body(hub: Hub) -> None:
        ws = await _complete(hub, db, wire)
        await until(lambda: hub.phase(wire) is None, "the run handed on")
        before.update(_snapshot(db, run_id))
        mark = len(ws.sent)
        ws.put(_messages(wire)[kind]())
        # a probe the hub always refuses: once its answer is in, the message before it has
        # been handled (the hub handles a link's messages in order)
        ws.put(batch("probe", 0))
        await until(
            lambda: any(getattr(m, "run_id", None) == "probe" for m in ws.sent[mark:]),
            "the probe's answer",
        )
        answers = [m for m in _answers(ws, mark) if getattr(m, "run_id", None) != "probe"]
        if kind in ("run_end", "telemetry repeated seq"):  # the same answer as the first time
            assert [(m.seq, m.ended) for m in answers if isinstance(m, Ack)] == [(1, True)]
        elif kind in ("heartbeat", "loop_stats"):
            assert not any(isinstance(m, Ack) for m in answers)
        else:
            assert answers and all(isinstance(m, Refused) for m in answers), answers
        ws.drop()

    run_hub(settings, db, body)
    assert _snapshot(db, run_id) == before


def test_a_run_under_way_is_its_bench_s_alone(settings: Settings, db: BenchDb) -> None:
    """While b-1's run goes on, b-2's telemetry, state and end for it are refused and its
    data stay b-1's; an unknown wire id gets a refusal, never an ack."""
    run_id, wire = db.queue_run()
    other_id, _ = ensure_bench(db.sessions, "b-2", local=False)

    async def body(hub: Hub) -> None:
        owner = Socket()
        TASKS.add(asyncio.create_task(hub.serve_bench(owner, db.bench_id, "b-1")))
        assert (await started(owner)).run_id == wire
        owner.put(RunState(run_id=wire, state="running"), batch(wire, 0))
        await until(lambda: hub.active_run(db.bench_id) is not None, "the run going")
        intruder = Socket()
        TASKS.add(asyncio.create_task(hub.serve_bench(intruder, other_id, "b-2")))
        intruder.put(Hello(bench="b-2", software_version="w"))
        intruder.put(batch(wire, 1).model_copy(update={"rows": [[-1.0, -1.0]] * BATCH_ROWS}))
        intruder.put(RunEnd(run_id=wire, status="failed", safe_state=False, batches=1))
        intruder.put(batch("run999999-" + "0" * 2 * WIRE_ID_BYTES, 0))
        await until(lambda: len(intruder.sent) >= 3, "three answers")
        assert [type(m) for m in intruder.sent] == [Refused] * 3
        assert "not this bench's" in intruder.sent[0].rule  # type: ignore[union-attr]
        assert "no such run" in intruder.sent[2].rule  # type: ignore[union-attr]
        owner.put(
            batch(wire, 1),
            RunEnd(run_id=wire, status="completed", samples=10, safe_state=True, batches=2),
        )
        await until(lambda: (1, True) in owner.acks(), "the owner's end")
        owner.drop()
        intruder.drop()

    run_hub(settings, db, body)
    with db.sessions() as s:
        run = s.get(Run, run_id)
        assert run is not None and (run.state, run.samples) == ("completed", 10)
    rows = read_rows(db.sessions, run_id, len(COLUMNS))
    assert [int(k) for k in rows[:, 0]] == list(range(2 * BATCH_ROWS))
    assert (rows[:, 1] >= 0).all()


def test_wire_ids_carry_128_random_bits(sqlite_db: BenchDb) -> None:
    wires = {sqlite_db.queue_run()[1] for _ in range(3)}
    assert len(wires) == 3
    for wire in wires:
        random_part = wire.rsplit("-", 1)[1]
        assert len(random_part) == 2 * WIRE_ID_BYTES and WIRE_ID_BYTES * 8 >= 128
        int(random_part, 16)
