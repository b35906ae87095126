"""The hub's database work: every read and write the hub makes, one short transaction each.

:class:`HubStore` is synchronous (the hub calls it from worker threads, never on the event
loop) and needs nothing but a session factory, so it can be tested on a database of its
own. Every method takes keyword arguments only. A run comes back as a :class:`StoredRun`,
a snapshot of how far its data and its end have got.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt
from pydantic import ValidationError
from sqlalchemy import select, update
from sqlalchemy.orm import Session, sessionmaker

from controller import __version__
from controller.data.errors import first_problem
from controller.protocol import Start
from controller.vocabulary import QUEUED, EndStatus, Pace, Phase, Reason
from server.db.base import transaction
from server.db.models import Bench, Run, utcnow
from server.db.runstore import add_event, store_chunk
from server.terrains import cycle_spec, start_terrain

log = logging.getLogger("ddtv.hub")

FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True)
class StoredRun:
    """What the database says of a run's progress."""

    run_id: int
    wire_id: str
    bench_id: int | None
    state: str
    stored_seq: int
    """Telemetry stored: every seq 0..stored_seq (-1: none)."""
    stored_rows: int
    columns: list[str] | None
    end_received: bool
    """The worker delivered the run's end (``run_end``), not the server's lost-link verdict."""
    reason: str | None

    @classmethod
    def of(cls, run: Run) -> StoredRun:
        return cls(
            run_id=run.id,
            wire_id=run.wire_id,
            bench_id=run.bench_id,
            state=run.state,
            stored_seq=run.stored_seq,
            stored_rows=run.stored_rows,
            columns=run.columns,
            end_received=run.end_received,
            reason=run.reason,
        )


def _end(
    db: Session,
    run: Run,
    status: str,
    reason: str | None,
    detail: str,
    samples: int,
    from_worker: bool,
    final: bool,
    summary: dict[str, Any] | None = None,
) -> None:
    """Record the run's end and its ``end`` event; ``final``: no other end will come (a
    worker's, or a run never sent to one). ``samples`` 0: the rows stored."""
    run.state, run.reason, run.detail = status, reason, detail
    if summary:
        run.summary = summary
    run.samples = samples or run.stored_rows
    run.end_received = final
    if run.ended_at is None or final:
        run.ended_at = utcnow()
    add_event(
        db,
        run.id,
        "end",
        None,
        {"status": status, "reason": reason, "detail": detail, "from_worker": from_worker},
    )


class HubStore:
    """The hub's reads and writes on the database ``sessions`` open."""

    def __init__(self, sessions: sessionmaker[Session]) -> None:
        self.sessions = sessions

    # --- runs ----------------------------------------------------------------------------

    def running_runs(self) -> list[StoredRun]:
        """Runs the database says are running (after a server start: they wait for their
        bench to come back)."""
        with transaction(self.sessions) as db:
            return [
                StoredRun.of(r) for r in db.scalars(select(Run).where(Run.state == Phase.RUNNING))
            ]

    def find_run(self, *, wire_id: str) -> StoredRun | None:
        with self.sessions() as db:
            run = db.scalars(select(Run).where(Run.wire_id == wire_id)).first()
            return StoredRun.of(run) if run is not None else None

    def next_start(self, *, bench_id: int) -> tuple[Start, StoredRun] | None:
        """The bench's oldest queued run as the ``start`` to send it; marks the run with this
        server's software version. A queued run that cannot be made a ``start`` (a request
        this software no longer accepts) is failed, saying why, and the next one is taken:
        it must not hold up the bench's queue."""
        while True:
            with transaction(self.sessions) as db:
                run = db.scalars(
                    select(Run)
                    .where(Run.bench_id == bench_id, Run.state == QUEUED)
                    .order_by(Run.id)
                    .limit(1)
                ).first()
                if run is None:
                    return None
                spec = cycle_spec(run.cycle)
                try:
                    msg = Start(
                        run_id=run.wire_id,
                        profile=run.profile_version.data,
                        bench=run.bench_parameters,
                        cycle=spec,
                        controller=run.controller,
                        pace=Pace(run.pace),
                        initial_speed_kmh=run.initial_speed_kmh,
                        open_loop=run.open_loop,
                        **start_terrain(run),
                    )
                except ValidationError as err:
                    field, rule = first_problem(err, "(start)")
                    detail = f"not started: its start message is refused: {field}: {rule}"
                    # never sent to a worker: no end will come from one, this is the last word
                    _end(db, run, EndStatus.FAILED, Reason.FAULT, detail, 0, False, final=True)
                    log.error("run %s: %s", run.id, detail)
                    continue
                run.server_software_version = __version__
                return msg, StoredRun.of(run)

    def store_chunk(
        self,
        *,
        run_id: int,
        seq_first: int,
        seq_last: int,
        k_first: int,
        rows: FloatArray,
        columns: list[str],
    ) -> None:
        """Store telemetry batches ``seq_first..seq_last`` (``rows`` from sample ``k_first``)
        as one chunk; raises ValueError unless ``seq_first`` follows the stored seqs."""
        with transaction(self.sessions) as db:
            store_chunk(db, run_id, seq_first, seq_last, k_first, rows, columns)

    def mark_running(self, *, run_id: int, worker_version: str, doc: dict[str, Any]) -> None:
        """The worker runs it: ``running`` (if it was queued), its start time (if none yet),
        the worker's version, and the state event ``doc``."""
        with transaction(self.sessions) as db:
            run = db.get(Run, run_id)
            if run is None:
                return
            if run.state == QUEUED:
                run.state = Phase.RUNNING
            if run.started_at is None:
                run.started_at = utcnow()
            run.worker_software_version = worker_version
            add_event(db, run_id, "state", doc.get("k"), doc)

    def finish(
        self,
        *,
        run_id: int,
        status: str,
        reason: str | None,
        detail: str,
        samples: int,
        from_worker: bool,
        summary: dict[str, Any] | None = None,
        safe_state: bool | None = None,
    ) -> None:
        """The run's end: ``from_worker`` (its ``run_end`` or refusal) or the server's verdict
        (lost link). ``samples`` 0: the rows stored. Adds the ``end`` event."""
        with transaction(self.sessions) as db:
            run = db.get(Run, run_id)
            if run is None:
                return
            _end(db, run, status, reason, detail, samples, from_worker, from_worker, summary)
            run.safe_state = safe_state

    def add_event(self, *, run_id: int, kind: str, k: int | None, data: dict[str, Any]) -> None:
        with transaction(self.sessions) as db:
            add_event(db, run_id, kind, k, data)

    # --- benches -------------------------------------------------------------------------

    def bench_hello(
        self, *, bench_id: int, capabilities: dict[str, Any], software_version: str
    ) -> None:
        """A worker connected: its capabilities and version; it was heard from now."""
        with transaction(self.sessions) as db:
            db.execute(
                update(Bench)
                .where(Bench.id == bench_id)
                .values(
                    capabilities=capabilities,
                    software_version=software_version,
                    last_heartbeat_at=utcnow(),
                )
            )

    def loop_stats(self, *, bench_id: int, run_id: int | None, stats: dict[str, Any]) -> None:
        """The control loop's statistics, on the bench and (while it runs one) the run."""
        with transaction(self.sessions) as db:
            db.execute(
                update(Bench)
                .where(Bench.id == bench_id)
                .values(loop_stats=stats, last_heartbeat_at=utcnow())
            )
            if run_id is not None:
                db.execute(update(Run).where(Run.id == run_id).values(loop_stats=stats))

    def bench_names(self) -> dict[int, str]:
        """Every bench's name, by id."""
        with self.sessions() as db:
            return {b.id: b.name for b in db.scalars(select(Bench))}

    def heartbeat(self, *, bench_id: int) -> None:
        with transaction(self.sessions) as db:
            db.execute(update(Bench).where(Bench.id == bench_id).values(last_heartbeat_at=utcnow()))
