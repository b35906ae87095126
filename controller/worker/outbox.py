"""The telemetry outbox of one run: batches kept until the server acknowledges them.

The recorder hands every block of completed rows to the run's :class:`Outbox` (thread-safe,
never blocks: a lock held for a few list operations). Blocks become batches with consecutive
seqs; they stay until the server's ``ack`` covers them. At most ``limit`` batches (default
:data:`OUTBOX_BLOCKS`, 30 s of data) stay in memory: beyond that the oldest are dropped from
memory and only remembered as (seq, first row, row count), and the sender re-reads their
rows from ``run.csv`` when it (re)sends them. After a reconnect everything unacknowledged is
sent again in seq order. So memory stays bounded when the server is slow or away, and the
server stores each seq once.
"""

from __future__ import annotations

import threading
from array import array
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]

OUTBOX_BLOCKS = 600
"""Batches an outbox keeps in memory by default (30 s of 50 ms batches)."""
SPILL_COMPACT_BATCHES = 1024
"""Acknowledged spilled batches (at least this many, and most of the record) after which the
record of spilled batches is compacted."""


@dataclass(frozen=True)
class Batch:
    """One telemetry batch to send: ``rows`` is None when it must be re-read from
    ``run.csv`` (rows ``first_k`` to ``first_k + count - 1``)."""

    seq: int
    first_k: int
    count: int
    rows: FloatArray | None


class Outbox:
    """The unacknowledged telemetry batches of one run, at most ``limit`` in memory.

    :meth:`put` is called from the recorder thread; the rest from the event loop. ``len()``
    is the number of batches held in memory.
    """

    def __init__(self, limit: int = OUTBOX_BLOCKS, on_put: Callable[[], None] | None = None):
        if limit < 1:
            raise ValueError(f"outbox limit must be at least 1, got {limit}")
        self.limit = limit
        self.on_put = on_put
        self._lock = threading.Lock()
        self._memory: deque[tuple[int, int, FloatArray]] = deque()  # (seq, first_k, rows)
        # batches dropped from memory, not acknowledged: seqs _sp_seq0, _sp_seq0 + 1, ...
        self._sp_first = array("q")
        self._sp_count = array("q")
        self._sp_start = 0
        self._sp_seq0 = 0
        self.next_seq = 0
        self.next_row = 0
        self.acked = -1
        self.cursor = 0
        """Next seq to send on the present connection."""
        self.closed = False
        self.peak = 0
        """Most batches ever held in memory at once."""
        self.spilled_total = 0

    def __len__(self) -> int:
        with self._lock:
            return len(self._memory)

    @property
    def spilled(self) -> int:
        """Unacknowledged batches that are only in ``run.csv``."""
        with self._lock:
            return len(self._sp_first) - self._sp_start

    def put(self, rows: FloatArray) -> None:
        """A block of completed rows from the recorder: the next batch (never blocks)."""
        n = int(rows.shape[0])
        if n == 0:
            return
        rows = rows.copy()  # the recorder's arrays stay the recorder's
        with self._lock:
            if len(self._memory) >= self.limit:
                self._spill_oldest()
            self._memory.append((self.next_seq, self.next_row, rows))
            self.next_seq += 1
            self.next_row += n
            self.peak = max(self.peak, len(self._memory))
        if self.on_put is not None:
            self.on_put()

    def _spill_oldest(self) -> None:
        seq, first, rows = self._memory.popleft()
        if self._sp_start == len(self._sp_first):
            self._sp_first, self._sp_count = array("q"), array("q")
            self._sp_start, self._sp_seq0 = 0, seq
        assert seq == self._sp_seq0 + len(self._sp_first) - self._sp_start
        self._sp_first.append(first)
        self._sp_count.append(int(rows.shape[0]))
        self.spilled_total += 1

    def spill_all(self) -> None:
        """Drop every batch from memory (their rows are in the finished run's file)."""
        with self._lock:
            while self._memory:
                self._spill_oldest()

    def close(self) -> None:
        """No more batches: the run has ended."""
        with self._lock:
            self.closed = True

    def ack(self, seq: int) -> None:
        """The server holds every batch up to ``seq``."""
        with self._lock:
            seq = min(seq, self.next_seq - 1)
            if seq <= self.acked:
                return
            self.acked = seq
            while self._memory and self._memory[0][0] <= seq:
                self._memory.popleft()
            while self._sp_start < len(self._sp_first) and self._sp_seq0 <= seq:
                self._sp_start += 1
                self._sp_seq0 += 1
            if self._sp_start > SPILL_COMPACT_BATCHES and 2 * self._sp_start > len(self._sp_first):
                del self._sp_first[: self._sp_start]
                del self._sp_count[: self._sp_start]
                self._sp_start = 0
            self.cursor = max(self.cursor, seq + 1)

    def rewind(self) -> None:
        """A new connection: send everything unacknowledged again."""
        with self._lock:
            self.cursor = self.acked + 1

    def next_batch(self) -> Batch | None:
        """The batch at the cursor, or None when everything has been sent."""
        with self._lock:
            self.cursor = max(self.cursor, self.acked + 1)
            seq = self.cursor
            if seq >= self.next_seq:
                return None
            n_spilled = len(self._sp_first) - self._sp_start
            if n_spilled and seq < self._sp_seq0 + n_spilled:
                i = self._sp_start + seq - self._sp_seq0
                return Batch(seq, self._sp_first[i], self._sp_count[i], None)
            m_seq, first, rows = self._memory[seq - self._memory[0][0]]
            assert m_seq == seq
            return Batch(seq, first, int(rows.shape[0]), rows)

    def sent(self, seq: int) -> None:
        with self._lock:
            self.cursor = max(self.cursor, seq + 1)

    @property
    def all_sent(self) -> bool:
        with self._lock:
            return self.closed and max(self.cursor, self.acked + 1) >= self.next_seq

    @property
    def complete(self) -> bool:
        """Closed and every batch acknowledged."""
        with self._lock:
            return self.closed and self.acked == self.next_seq - 1
