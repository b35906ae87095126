"""Telemetry ingest: each seq stored exactly once and in order, acknowledged only once
stored, whatever the worker repeats, skips or resends (real SQLite, the hub's own store)."""

from __future__ import annotations

import asyncio
import threading
from typing import Any

import pytest

from controller.protocol import Ack
from server.db.runstore import read_rows
from server.hub import HubStore
from server.hub.ingest import Ingest, Ingests, Verdict
from tests.server.hub.conftest import BATCH_ROWS, COLUMNS, BenchDb, batch, run_async

N = BATCH_ROWS


async def started(db: BenchDb) -> Ingest:
    """The ingest of a new run, as the dispatcher makes it when it sends the start."""
    db.queue_run()
    got = db.store.next_start(bench_id=db.bench_id)
    assert got is not None
    return Ingest.of(got[1])


def feed(ingest: Ingest, *seqs: int) -> list[Verdict]:
    """Offer batches ``seqs``; take the ones found NEXT."""
    verdicts = []
    for seq in seqs:
        msg = batch(ingest.wire_id, seq)
        verdict = ingest.check(msg)
        if verdict is Verdict.NEXT:
            ingest.take(msg)
        verdicts.append(verdict)
    return verdicts


def stored_k(db: BenchDb, ingest: Ingest) -> list[int]:
    return [int(k) for k in read_rows(db.sessions, ingest.run_id, len(COLUMNS))[:, 0]]


def test_in_order_batches_are_acknowledged_once_stored(sqlite_db: BenchDb) -> None:
    async def main() -> None:
        ingest = await started(sqlite_db)
        assert feed(ingest, 0, 1, 2) == [Verdict.NEXT] * 3
        assert ingest.pending_rows == 3 * N and ingest.next_seq == 3 and ingest.next_k == 3 * N
        assert stored_k(sqlite_db, ingest) == []  # nothing stored yet: nothing acknowledged
        ack = await ingest.flush(sqlite_db.store)
        assert ack == Ack(run_id=ingest.wire_id, seq=2, ended=False)
        assert stored_k(sqlite_db, ingest) == list(range(3 * N))
        assert ingest.pending_rows == 0 and ingest.next_seq == 3
        # a flush with nothing new acknowledges what is stored again
        assert await ingest.flush(sqlite_db.store) == ack

    run_async(main())


def test_nothing_stored_is_not_acknowledged(sqlite_db: BenchDb) -> None:
    async def main() -> None:
        ingest = await started(sqlite_db)
        assert await ingest.flush(sqlite_db.store) is None

    run_async(main())


def test_duplicates_are_answered_with_what_is_stored_and_dropped(sqlite_db: BenchDb) -> None:
    async def main() -> None:
        ingest = await started(sqlite_db)
        assert feed(ingest, 0, 1, 0, 1) == [Verdict.NEXT, Verdict.NEXT] + [Verdict.REPEAT] * 2
        assert ingest.ack().seq == -1  # received, not stored: not acknowledged
        await ingest.flush(sqlite_db.store)
        assert feed(ingest, 1, 0, 2, 2) == [
            Verdict.REPEAT,
            Verdict.REPEAT,
            Verdict.NEXT,
            Verdict.REPEAT,
        ]
        assert ingest.ack().seq == 1
        assert (await ingest.flush(sqlite_db.store)) == Ack(run_id=ingest.wire_id, seq=2)
        assert stored_k(sqlite_db, ingest) == list(range(3 * N))

    run_async(main())


def test_a_gap_is_dropped_until_the_missing_batch_comes(sqlite_db: BenchDb) -> None:
    async def main() -> None:
        ingest = await started(sqlite_db)
        assert feed(ingest, 0, 1, 3, 4) == [Verdict.NEXT, Verdict.NEXT, Verdict.GAP, Verdict.GAP]
        assert ingest.next_seq == 2 and ingest.pending_rows == 2 * N
        assert (await ingest.flush(sqlite_db.store)) == Ack(run_id=ingest.wire_id, seq=1)
        assert feed(ingest, 2, 3, 4) == [Verdict.NEXT] * 3
        await ingest.flush(sqlite_db.store)
        assert stored_k(sqlite_db, ingest) == list(range(5 * N))

    run_async(main())


def test_out_of_order_batches_are_taken_in_order(sqlite_db: BenchDb) -> None:
    async def main() -> None:
        ingest = await started(sqlite_db)
        verdicts = feed(ingest, 0, 2, 1, 3, 2, 4)
        assert verdicts == [
            Verdict.NEXT,
            Verdict.GAP,  # 2 before 1
            Verdict.NEXT,
            Verdict.GAP,  # 3 before 2 (the worker resends 2, 3, ...)
            Verdict.NEXT,
            Verdict.GAP,  # 4 before 3
        ]
        assert feed(ingest, 3, 4) == [Verdict.NEXT] * 2
        await ingest.flush(sqlite_db.store)
        assert stored_k(sqlite_db, ingest) == list(range(5 * N))

    run_async(main())


def test_other_columns_are_dropped_and_a_shifted_start_is_taken(sqlite_db: BenchDb) -> None:
    async def main() -> None:
        ingest = await started(sqlite_db)
        feed(ingest, 0)
        assert ingest.columns == COLUMNS  # named by the first batch
        other = batch(ingest.wire_id, 1, columns=["k", "y"])
        assert ingest.check(other) is Verdict.OTHER_COLUMNS
        shifted = batch(ingest.wire_id, 1).model_copy(update={"first_k": 99})
        assert ingest.check(shifted) is Verdict.NEXT  # logged; the rows are what they are
        ingest.take(shifted)
        assert ingest.next_k == 2 * N

    run_async(main())


def test_resend_after_a_reconnect_stores_each_seq_once(sqlite_db: BenchDb) -> None:
    """The worker lost its link before the ack of 0..2 reached it, with 3 and 4 received
    but not stored: it resends everything after its last ack."""

    async def main() -> None:
        ingest = await started(sqlite_db)
        feed(ingest, 0, 1, 2)
        await ingest.flush(sqlite_db.store)  # the ack is lost with the link
        feed(ingest, 3, 4)
        # reconnected: everything again, and one more
        assert feed(ingest, 0, 1, 2, 3, 4, 5) == [Verdict.REPEAT] * 5 + [Verdict.NEXT]
        assert (await ingest.flush(sqlite_db.store)) == Ack(run_id=ingest.wire_id, seq=5)
        assert stored_k(sqlite_db, ingest) == list(range(6 * N))

    run_async(main())


def test_resend_after_a_server_restart_goes_on_from_the_database(sqlite_db: BenchDb) -> None:
    """The server restarted after storing 0..2: batches received and not stored are lost
    with it; the worker resends from its last ack (0), and the stored ones are repeats."""

    async def main() -> None:
        ingest = await started(sqlite_db)
        feed(ingest, 0, 1, 2)
        await ingest.flush(sqlite_db.store)
        feed(ingest, 3)  # lost with the server
        restarted = Ingests(HubStore(sqlite_db.sessions))
        again = await restarted.find(ingest.wire_id)
        assert again is not None and again is restarted.get(ingest.wire_id)
        assert (again.run_id, again.stored_seq, again.next_seq, again.next_k) == (
            ingest.run_id,
            2,
            3,
            3 * N,
        )
        assert feed(again, 1, 2, 3, 4) == [Verdict.REPEAT] * 2 + [Verdict.NEXT] * 2
        assert again.ack().seq == 2
        assert (await again.flush(sqlite_db.store)) == Ack(run_id=ingest.wire_id, seq=4)
        assert stored_k(sqlite_db, ingest) == list(range(5 * N))
        assert await restarted.find("no-such-run") is None

    run_async(main())


class GatedStore(HubStore):
    """Stores a chunk only once the test opens the gate (a slow database)."""

    def __init__(self, db: BenchDb) -> None:
        super().__init__(db.sessions)
        self.entered = threading.Event()
        self.gate = threading.Event()

    def store_chunk(self, **chunk: Any) -> None:
        self.entered.set()
        assert self.gate.wait(10)
        super().store_chunk(**chunk)


def test_batches_being_stored_are_repeats_and_new_ones_wait(sqlite_db: BenchDb) -> None:
    async def main() -> None:
        ingest = await started(sqlite_db)
        store = GatedStore(sqlite_db)
        feed(ingest, 0, 1)
        flushing = asyncio.create_task(ingest.flush(store))
        assert await asyncio.to_thread(store.entered.wait, 10)
        # 0 and 1 are being stored: repeats; 2 is the next one
        assert feed(ingest, 1, 2, 3) == [Verdict.REPEAT, Verdict.NEXT, Verdict.NEXT]
        assert ingest.ack().seq == -1
        store.gate.set()
        assert (await flushing) == Ack(run_id=ingest.wire_id, seq=1)
        assert (await ingest.flush(store)) == Ack(run_id=ingest.wire_id, seq=3)
        assert stored_k(sqlite_db, ingest) == list(range(4 * N))

    run_async(main())


class FailingOnceStore(HubStore):
    """The database refuses the first chunk (a connection lost mid-transaction, say)."""

    failed = False

    def store_chunk(self, **chunk: Any) -> None:
        if not self.failed:
            self.failed = True
            raise OSError("the database went away")
        super().store_chunk(**chunk)


def test_a_failed_store_keeps_the_batches_for_the_next_flush(
    sqlite_db: BenchDb, caplog: pytest.LogCaptureFixture
) -> None:
    async def main() -> None:
        ingest = await started(sqlite_db)
        store = FailingOnceStore(sqlite_db.sessions)
        feed(ingest, 0, 1)
        assert await ingest.flush(store) is None  # not stored: not acknowledged
        assert "storing seqs 0-1 failed" in caplog.text
        assert ingest.pending_rows == 2 * N and ingest.next_seq == 2
        assert feed(ingest, 1, 2) == [Verdict.REPEAT, Verdict.NEXT]
        assert (await ingest.flush(store)) == Ack(run_id=ingest.wire_id, seq=2)
        assert stored_k(sqlite_db, ingest) == list(range(3 * N))

    run_async(main())


def test_the_runs_under_way(sqlite_db: BenchDb) -> None:
    async def main() -> None:
        ingests = Ingests(sqlite_db.store)
        queued = await started(sqlite_db)
        ingests.add(queued)
        assert ingests.active(sqlite_db.bench_id) is None  # sent start, not confirmed
        run_id, wire = sqlite_db.queue_run()
        sqlite_db.store.mark_running(run_id=run_id, worker_version="w", doc={})
        # a server start takes up the runs the database says are running
        assert [i.wire_id for i in await ingests.load_running()] == [wire]
        running = ingests.get(wire)
        assert running is not None and running.phase == "running"
        assert ingests.active(sqlite_db.bench_id) is running
        assert {i.wire_id for i in ingests.of_bench(sqlite_db.bench_id)} == {queued.wire_id, wire}
        assert len(ingests) == 2
        ingests.remove(wire)
        assert [i.wire_id for i in ingests] == [queued.wire_id]
        assert ingests.active(sqlite_db.bench_id) is None

    run_async(main())


def test_a_run_lost_by_link_is_taken_up_as_such(sqlite_db: BenchDb) -> None:
    async def main() -> None:
        run_id, wire = sqlite_db.queue_run()
        sqlite_db.store.mark_running(run_id=run_id, worker_version="w", doc={})
        sqlite_db.store.finish(
            run_id=run_id,
            status="aborted",
            reason="lost link",
            detail="",
            samples=0,
            from_worker=False,
        )
        ingest = await Ingests(sqlite_db.store).find(wire)
        assert ingest is not None
        assert ingest.lost_link and not ingest.ended and ingest.phase == "aborted"
        # the worker delivers the rest: it is stored after all
        assert feed(ingest, 0) == [Verdict.NEXT]
        assert (await ingest.flush(sqlite_db.store)) == Ack(run_id=wire, seq=0)
        assert stored_k(sqlite_db, ingest) == list(range(N))

    run_async(main())
