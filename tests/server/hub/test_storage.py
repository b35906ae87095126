"""The hub's database reads and writes (``HubStore``), on SQLite and PostgreSQL."""

from __future__ import annotations

import numpy as np
import pytest
from sqlalchemy import select

from controller import __version__
from controller.protocol import CycleSpec
from server.db.models import Bench, Run, RunEvent
from server.db.runstore import read_rows
from server.hub.storage import StoredRun
from tests.server.hub.conftest import COLUMNS, BenchDb


def run_row(db: BenchDb, run_id: int) -> Run:
    with db.sessions() as s:
        run = s.get(Run, run_id)
        assert run is not None
        return run


def events(db: BenchDb, run_id: int) -> list[tuple[str, int | None, dict[str, object]]]:
    with db.sessions() as s:
        rows = s.scalars(select(RunEvent).where(RunEvent.run_id == run_id).order_by(RunEvent.id))
        return [(e.kind, e.k, e.data) for e in rows]


def test_next_start_is_the_oldest_queued_run_of_the_bench(db: BenchDb) -> None:
    first, first_wire = db.queue_run()
    db.queue_run()
    got = db.store.next_start(bench_id=db.bench_id)
    assert got is not None
    start, run = got
    assert start.run_id == first_wire
    assert start.cycle == CycleSpec(builtin="straight")
    assert start.pace == "realtime" and start.controller == "speed-tracking"
    assert start.profile["name"] == "20t"
    assert run == StoredRun(
        run_id=first,
        wire_id=first_wire,
        bench_id=db.bench_id,
        state="queued",
        stored_seq=-1,
        stored_rows=0,
        columns=None,
        end_received=False,
        reason=None,
    )
    assert run_row(db, first).server_software_version == __version__
    assert db.store.next_start(bench_id=db.bench_id + 1) is None


def test_a_queued_run_that_cannot_be_started_fails_and_the_next_one_goes(db: BenchDb) -> None:
    """A stored request this software refuses as a ``start`` (here an open-loop experiment
    it does not know) fails its run, saying why, instead of holding up the bench's queue."""
    bad, _ = db.queue_run()
    good, good_wire = db.queue_run()
    with db.sessions() as s, s.begin():
        run = s.get(Run, bad)
        assert run is not None
        run.open_loop = "no such experiment"
    got = db.store.next_start(bench_id=db.bench_id)
    assert got is not None and got[0].run_id == good_wire and got[1].run_id == good
    failed = run_row(db, bad)
    assert (failed.state, failed.reason) == ("failed", "fault")
    assert failed.detail.startswith("not started: its start message is refused: open_loop:")
    assert "unknown experiment" in failed.detail
    assert failed.end_received and failed.samples == 0 and failed.ended_at is not None
    kind, _, data = events(db, bad)[-1]
    assert kind == "end" and data["status"] == "failed" and data["from_worker"] is False
    assert db.store.next_start(bench_id=db.bench_id) is not None  # the good one, still queued


def test_chunks_advance_the_stored_seq_and_must_follow_it(db: BenchDb) -> None:
    run_id, wire = db.queue_run()
    rows = np.column_stack([np.arange(30.0), np.arange(30.0) / 10])
    db.store.store_chunk(
        run_id=run_id, seq_first=0, seq_last=1, k_first=0, rows=rows[:10], columns=COLUMNS
    )
    db.store.store_chunk(
        run_id=run_id, seq_first=2, seq_last=5, k_first=10, rows=rows[10:], columns=COLUMNS
    )
    with pytest.raises(ValueError, match="starts at seq 5"):
        db.store.store_chunk(
            run_id=run_id, seq_first=5, seq_last=5, k_first=30, rows=rows[:1], columns=COLUMNS
        )
    found = db.store.find_run(wire_id=wire)
    assert found is not None
    assert (found.stored_seq, found.stored_rows, found.columns) == (5, 30, COLUMNS)
    np.testing.assert_array_equal(read_rows(db.sessions, run_id, 2), rows)
    assert db.store.find_run(wire_id="no-such-run") is None


def test_mark_running_starts_the_run_once(db: BenchDb) -> None:
    run_id, wire = db.queue_run()
    doc = {"type": "run_state", "run_id": wire, "state": "running", "k": 0}
    db.store.mark_running(run_id=run_id, worker_version="w-1", doc=doc)
    started = run_row(db, run_id)
    assert started.state == "running" and started.started_at is not None
    assert started.worker_software_version == "w-1"
    assert [r.run_id for r in db.store.running_runs()] == [run_id]
    stopping = {**doc, "state": "stopping", "k": 700}
    db.store.mark_running(run_id=run_id, worker_version="w-2", doc=stopping)
    again = run_row(db, run_id)
    assert again.state == "running"  # the run's state changes at its end, not here
    assert again.started_at == started.started_at
    assert again.worker_software_version == "w-2"
    assert events(db, run_id) == [("state", 0, doc), ("state", 700, stopping)]
    db.store.mark_running(run_id=run_id + 100, worker_version="w", doc=doc)  # no such run


def test_finish_by_the_worker_and_by_lost_link(db: BenchDb) -> None:
    run_id, wire = db.queue_run()
    db.store.store_chunk(
        run_id=run_id, seq_first=0, seq_last=0, k_first=0, rows=np.ones((7, 2)), columns=COLUMNS
    )
    db.store.finish(
        run_id=run_id,
        status="aborted",
        reason="lost link",
        detail="lost link: gone",
        samples=0,
        from_worker=False,
    )
    lost = run_row(db, run_id)
    assert (lost.state, lost.reason, lost.samples, lost.end_received) == (
        "aborted",
        "lost link",
        7,  # samples 0: the rows stored
        False,
    )
    assert lost.ended_at is not None and lost.safe_state is None and lost.summary is None
    found = db.store.find_run(wire_id=wire)
    assert found is not None and found.reason == "lost link" and not found.end_received
    # the worker delivers the end later: its end replaces the server's verdict
    db.store.finish(
        run_id=run_id,
        status="completed",
        reason=None,
        detail="",
        samples=9,
        from_worker=True,
        summary={"n_samples": 9},
        safe_state=True,
    )
    done = run_row(db, run_id)
    assert (done.state, done.reason, done.samples, done.end_received) == (
        "completed",
        None,
        9,
        True,
    )
    assert done.summary == {"n_samples": 9} and done.safe_state is True
    assert done.ended_at is not None and lost.ended_at is not None
    assert done.ended_at >= lost.ended_at
    assert [(kind, data) for kind, _, data in events(db, run_id)] == [
        (
            "end",
            {
                "status": "aborted",
                "reason": "lost link",
                "detail": "lost link: gone",
                "from_worker": False,
            },
        ),
        ("end", {"status": "completed", "reason": None, "detail": "", "from_worker": True}),
    ]
    assert db.store.running_runs() == []


def test_a_second_server_verdict_keeps_the_first_end_time(db: BenchDb) -> None:
    run_id, _ = db.queue_run()
    ends = []
    for detail in ("first", "second"):
        db.store.finish(
            run_id=run_id,
            status="aborted",
            reason="lost link",
            detail=detail,
            samples=0,
            from_worker=False,
        )
        ends.append(run_row(db, run_id).ended_at)
    assert ends[0] is not None and ends[1] == ends[0]
    assert run_row(db, run_id).detail == "second"


def test_bench_hello_heartbeat_loop_stats_and_events(db: BenchDb) -> None:
    run_id, _ = db.queue_run()
    db.store.bench_hello(bench_id=db.bench_id, capabilities={"can": True}, software_version="9")
    with db.sessions() as s:
        bench = s.get(Bench, db.bench_id)
        assert bench is not None
        assert (bench.capabilities, bench.software_version) == ({"can": True}, "9")
        hello_at = bench.last_heartbeat_at
    assert hello_at is not None
    db.store.heartbeat(bench_id=db.bench_id)
    db.store.loop_stats(bench_id=db.bench_id, run_id=run_id, stats={"ticks": 10})
    db.store.loop_stats(bench_id=db.bench_id, run_id=None, stats={"ticks": 20})
    with db.sessions() as s:
        bench = s.get(Bench, db.bench_id)
        assert bench is not None and bench.loop_stats == {"ticks": 20}
        assert bench.last_heartbeat_at is not None and bench.last_heartbeat_at >= hello_at
    assert run_row(db, run_id).loop_stats == {"ticks": 10}
    db.store.add_event(run_id=run_id, kind="alarm", k=42, data={"quantity": "T"})
    assert events(db, run_id) == [("alarm", 42, {"quantity": "T"})]
