"""The telemetry outbox (controller.worker.outbox)."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from controller.worker.outbox import Outbox


def _rows(first: int, n: int) -> np.ndarray[Any, np.dtype[np.float64]]:
    return np.arange(first, first + n, dtype=np.float64).reshape(n, 1)


def test_outbox_spills_oldest_and_trims_on_ack() -> None:
    pokes: list[int] = []
    box = Outbox(limit=3, on_put=lambda: pokes.append(1))
    for i in range(5):
        box.put(_rows(10 * i, 10))
    box.put(_rows(50, 0))  # empty blocks are no batch
    assert len(box) == 3 and box.spilled == 2 and box.peak == 3 and len(pokes) == 5
    sent = []
    while (b := box.next_batch()) is not None:
        sent.append((b.seq, b.first_k, b.count, b.rows is None))
        box.sent(b.seq)
    assert sent == [
        (0, 0, 10, True),
        (1, 10, 10, True),
        (2, 20, 10, False),
        (3, 30, 10, False),
        (4, 40, 10, False),
    ]
    box.ack(1)
    assert box.spilled == 0 and len(box) == 3
    box.rewind()
    first = box.next_batch()
    assert first is not None and first.seq == 2 and first.rows is not None
    box.ack(3)
    assert len(box) == 1
    box.ack(2)  # older acks change nothing
    assert box.acked == 3
    box.spill_all()
    assert len(box) == 0 and box.spilled == 1
    last = box.next_batch()
    assert last is not None and (last.seq, last.first_k, last.rows) == (4, 40, None)
    assert not box.all_sent
    box.close()
    box.sent(4)
    assert box.all_sent and not box.complete
    box.ack(99)  # beyond what exists: clamped
    assert box.complete and box.acked == 4 and box.next_batch() is None
    with pytest.raises(ValueError):
        Outbox(limit=0)
