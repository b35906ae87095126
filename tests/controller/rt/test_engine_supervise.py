"""The engine's watch over the loop's process (RunEngine._supervise): a result the loop
sent just before its process ended is read, not taken for a death."""

from __future__ import annotations

import multiprocessing
from multiprocessing.connection import Connection
from pathlib import Path

from controller.data.builtin import load_bench, load_cycle, load_profile
from controller.hw.sim_backend import SimBackend
from controller.rt.engine import RunEngine
from controller.rt.loop import LoopResult
from controller.rt.ring import RowRing
from controller.rt.rows import RING_COLUMNS
from controller.vocabulary import Pace, Phase

RESULT = LoopResult(phase=Phase.SAFE, reason=None, detail="cycle complete", ticks=10, safe=True)


class EndsWhenLookedAt:
    """A loop process that sends its result and ends exactly between the engine's poll of
    the pipe (nothing yet) and its look at the process (gone)."""

    def __init__(self, conn: Connection) -> None:
        self.conn: Connection | None = conn

    def is_alive(self) -> bool:
        if self.conn is not None:
            self.conn.send(("result", RESULT, None))
            self.conn.close()
            self.conn = None
        return False


def test_a_result_sent_as_the_loop_s_process_ends_is_read(tmp_path: Path) -> None:
    engine = RunEngine(
        SimBackend(pace=Pace.LOCKSTEP),
        load_profile("20t"),
        load_bench("paper"),
        load_cycle("straight"),
        tmp_path,
        pace=Pace.LOCKSTEP,
    )
    ours, theirs = multiprocessing.Pipe()
    ring = RowRing.create(100, len(RING_COLUMNS))
    try:
        result, failure = engine._supervise(EndsWhenLookedAt(theirs), ours, ring, None, 0.0)  # type: ignore[arg-type]
    finally:
        ring.close()
        ring.unlink()
    assert result == RESULT and failure is None
