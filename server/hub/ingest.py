"""Telemetry ingest: the seq/ack bookkeeping of the runs whose data are arriving.

A worker numbers each run's telemetry batches 0, 1, 2, ... and keeps every batch until the
server acknowledges it; after a lost connection it sends the unacknowledged ones again. So
the server takes each seq exactly once, in order:

* the batch it expects next (:attr:`Ingest.next_seq`) is taken (:meth:`Ingest.take`);
* a batch it has already (stored, being stored, or waiting to be) is a repeat: answered
  with an ack of what is stored, and dropped;
* a later batch is a gap (one went missing on the way): dropped, unanswered; the worker
  sends the missing one and everything after it again.

Taken batches wait in memory until :meth:`Ingest.flush` stores them as one chunk
(:meth:`server.hub.storage.HubStore.store_chunk`); only then are they acknowledged, so an
ack always means "stored". A failed store puts the batches back in front.
"""

from __future__ import annotations

import asyncio
import enum
import logging
import time
from collections.abc import Iterator
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from controller.protocol import Ack, Telemetry, rows_to_array
from controller.vocabulary import QUEUED, Reason
from server.hub.storage import HubStore, StoredRun

log = logging.getLogger("ddtv.hub")
FloatArray = npt.NDArray[np.float64]


class Verdict(enum.Enum):
    """What :meth:`Ingest.check` makes of a telemetry batch."""

    NEXT = "next"
    """The batch expected next: take it."""
    REPEAT = "repeat"
    """Received before: answer with :meth:`Ingest.ack`, drop it."""
    GAP = "gap"
    """Later than the one expected: drop it (the worker sends the missing ones again)."""
    OTHER_COLUMNS = "other columns"
    """Not the run's columns: drop it."""


@dataclass
class Ingest:
    """A run whose data are arriving (or may still arrive)."""

    run_id: int
    wire_id: str
    bench_id: int | None
    stored_seq: int
    stored_rows: int
    columns: list[str] | None
    pending: list[tuple[int, int, FloatArray]] = field(default_factory=list)
    """Batches taken and not yet stored: (seq, first k, rows)."""
    storing: list[tuple[int, int, FloatArray]] = field(default_factory=list)
    """Batches taken from ``pending`` whose chunk is being stored right now."""
    flush_lock: asyncio.Lock = field(default_factory=asyncio.Lock)
    """One flush at a time (the supervisor's timer and the receive loop both flush)."""
    pending_since: float = 0.0
    phase: str = QUEUED
    last_message: float = field(default_factory=time.monotonic)
    confirmed_at: float = field(default_factory=time.monotonic)
    """When the bench last said it runs the run (its ``run_state``, or data before one;
    else when the ingest was made; monotonic s): a heartbeat heard before that may predate
    the start."""
    ended: bool = False
    lost_link: bool = False
    store_failures: int = 0
    """Flushes in a row whose chunk could not be stored."""
    store_error: str = ""
    """Why the last one failed."""

    @classmethod
    def of(cls, run: StoredRun) -> Ingest:
        """The ingest of a run as stored: it goes on after the stored seqs."""
        return cls(
            run_id=run.run_id,
            wire_id=run.wire_id,
            bench_id=run.bench_id,
            stored_seq=run.stored_seq,
            stored_rows=run.stored_rows,
            columns=run.columns,
            phase=run.state,
            ended=run.end_received,
            lost_link=run.reason == Reason.LOST_LINK and not run.end_received,
        )

    @property
    def next_seq(self) -> int:
        return self.stored_seq + 1 + len(self.storing) + len(self.pending)

    @property
    def next_k(self) -> int:
        return self.stored_rows + sum(int(b.shape[0]) for _, _, b in (*self.storing, *self.pending))

    @property
    def pending_rows(self) -> int:
        """Rows taken and waiting for the next flush."""
        return sum(int(b.shape[0]) for _, _, b in self.pending)

    def ack(self) -> Ack:
        """The acknowledgement of what is stored."""
        return Ack(run_id=self.wire_id, seq=self.stored_seq, ended=self.ended)

    def check(self, msg: Telemetry) -> Verdict:
        """Whether ``msg`` is the batch to take next. The run's first batch names its
        columns; a batch that starts at another sample than expected is taken (logged)."""
        if msg.seq < self.next_seq:
            return Verdict.REPEAT
        if msg.seq > self.next_seq:
            log.warning(
                "run %s: seq %d while %d was expected: ignored",
                msg.run_id,
                msg.seq,
                self.next_seq,
            )
            return Verdict.GAP
        if self.columns is None:
            self.columns = list(msg.columns)
        elif list(msg.columns) != self.columns:
            log.warning("run %s: batch %d has other columns: ignored", msg.run_id, msg.seq)
            return Verdict.OTHER_COLUMNS
        if msg.first_k != self.next_k:
            log.warning(
                "run %s: batch %d starts at k=%d, expected %d",
                msg.run_id,
                msg.seq,
                msg.first_k,
                self.next_k,
            )
        return Verdict.NEXT

    def take(self, msg: Telemetry) -> FloatArray:
        """Add the batch ``check`` found ``NEXT`` to the pending ones: its rows."""
        rows = rows_to_array(msg.rows)
        if not self.pending:
            self.pending_since = time.monotonic()
        self.pending.append((msg.seq, msg.first_k, rows))
        return rows

    async def flush(self, store: HubStore) -> Ack | None:
        """Store the pending batches as one chunk: the ack to send then (None while nothing
        is stored, or when storing failed: the batches wait for the next flush)."""
        async with self.flush_lock:
            if self.pending:
                batches, self.pending = self.pending, []
                self.storing = batches  # still counted by next_seq while being stored
                rows = np.vstack([b for _, _, b in batches])
                seq_first, seq_last = batches[0][0], batches[-1][0]
                assert self.columns is not None
                try:
                    await asyncio.to_thread(
                        store.store_chunk,
                        run_id=self.run_id,
                        seq_first=seq_first,
                        seq_last=seq_last,
                        k_first=batches[0][1],
                        rows=rows,
                        columns=self.columns,
                    )
                except Exception as err:
                    log.exception(
                        "run %s: storing seqs %d-%d failed", self.wire_id, seq_first, seq_last
                    )
                    self.storing = []
                    self.pending = batches + self.pending
                    self.store_failures += 1
                    self.store_error = f"{type(err).__name__}: {err}"[:300]
                    return None
                self.store_failures = 0
                self.storing = []
                self.stored_seq = seq_last
                self.stored_rows += int(rows.shape[0])
        return self.ack() if self.stored_seq >= 0 else None


class Ingests:
    """The runs whose data are arriving (or may still arrive), by wire id."""

    def __init__(self, store: HubStore) -> None:
        self.store = store
        self._by_wire: dict[str, Ingest] = {}

    def __iter__(self) -> Iterator[Ingest]:
        """Every ingest (a copy of the list: the loop may add or remove some)."""
        return iter(list(self._by_wire.values()))

    def __len__(self) -> int:
        return len(self._by_wire)

    def get(self, wire_id: str) -> Ingest | None:
        return self._by_wire.get(wire_id)

    def add(self, ingest: Ingest) -> None:
        self._by_wire[ingest.wire_id] = ingest

    def remove(self, wire_id: str) -> None:
        self._by_wire.pop(wire_id, None)

    async def find(self, wire_id: str) -> Ingest | None:
        """The run's ingest; one the server no longer (or not yet) holds is taken up again
        as stored (a message after its end, or after a server restart). None: no such run."""
        ingest = self._by_wire.get(wire_id)
        if ingest is None:
            run = await asyncio.to_thread(self.store.find_run, wire_id=wire_id)
            if run is None:
                return None
            ingest = Ingest.of(run)
            self._by_wire[wire_id] = ingest
        return ingest

    async def load_running(self) -> list[Ingest]:
        """Take up the runs the database says are running (a server start): them."""
        loaded = [Ingest.of(r) for r in await asyncio.to_thread(self.store.running_runs)]
        for ingest in loaded:
            self.add(ingest)
        return loaded

    def active(self, bench_id: int) -> Ingest | None:
        """The bench's run that has started and not ended."""
        for ingest in self._by_wire.values():
            if ingest.bench_id == bench_id and not ingest.ended and ingest.phase != QUEUED:
                return ingest
        return None

    def of_bench(self, bench_id: int) -> list[Ingest]:
        return [i for i in self._by_wire.values() if i.bench_id == bench_id]
