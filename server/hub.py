"""The telemetry hub: the server's end of every controller worker's websocket.

It takes the workers' messages (``controller.protocol``), stores the full-rate telemetry
in chunks (``server.db.runstore``) and acknowledges each batch only once it is stored,
keeps the runs' states, sends ``start``, ``stop`` and ``estop`` down, and fans a decimated
stream out to browsers (:mod:`server.fanout`). It never runs the control loop.

Lost links. A bench that drops its connection during a run gets ``lost_link_s`` to come
back; a bench that comes back without the run gets ``rejoin_grace_s`` to deliver the
run's end. After that the run ends ``aborted`` with reason ``lost link``, keeping every
sample stored until then. If the worker later delivers the rest (it kept its run file),
the run's data are completed and its end is the worker's.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, TypeVar

import numpy as np
import numpy.typing as npt
from fastapi import WebSocket, WebSocketDisconnect
from sqlalchemy import select, update

from controller import __version__
from controller.protocol import (
    PROTOCOL_VERSION,
    Ack,
    Alarm,
    CycleSpec,
    EStop,
    Heartbeat,
    Hello,
    LoopStatsMsg,
    Message,
    ProtocolError,
    RunEnd,
    RunState,
    Start,
    Stop,
    Telemetry,
    decode_from_worker,
    encode,
    rows_to_array,
)
from server.db.base import transaction
from server.db.models import Bench, Run, utcnow
from server.db.runstore import add_event, store_chunk
from server.fanout import Fanout

if TYPE_CHECKING:
    from server.context import AppContext

log = logging.getLogger("ddtv.hub")
FloatArray = npt.NDArray[np.float64]
R = TypeVar("R")
SUPERVISE_S = 0.25


@dataclass
class BenchLink:
    """A connected worker."""

    bench_id: int
    name: str
    ws: WebSocket
    hello: Hello
    active_wire: str | None
    connected_at: float = field(default_factory=time.monotonic)
    send_lock: asyncio.Lock = field(default_factory=asyncio.Lock)
    closed: bool = False

    async def send(self, msg: Message) -> bool:
        if self.closed:
            return False
        try:
            async with self.send_lock:
                await self.ws.send_text(encode(msg))
            return True
        except Exception as err:  # a dead socket: the receive loop will notice
            log.info("bench %s: send failed: %s", self.name, err)
            self.closed = True
            return False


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
    storing: list[tuple[int, int, FloatArray]] = field(default_factory=list)
    """Batches taken from ``pending`` whose chunk is being stored right now."""
    flush_lock: asyncio.Lock = field(default_factory=asyncio.Lock)
    """One flush at a time (the supervisor's timer and the receive loop both flush)."""
    pending_since: float = 0.0
    phase: str = "queued"
    last_message: float = field(default_factory=time.monotonic)
    ended: bool = False
    end: RunEnd | None = None
    lost_link: bool = False

    @property
    def next_seq(self) -> int:
        return self.stored_seq + 1 + len(self.storing) + len(self.pending)

    @property
    def next_k(self) -> int:
        return self.stored_rows + sum(int(b.shape[0]) for _, _, b in (*self.storing, *self.pending))


class Hub:
    """Connected benches, runs in progress, and the browsers watching them."""

    def __init__(self, ctx: AppContext) -> None:
        self.ctx = ctx
        self.links: dict[int, BenchLink] = {}
        self.offline_since: dict[int, float] = {}
        self.ingests: dict[str, Ingest] = {}
        self.starting: dict[int, str] = {}
        """bench id -> wire id of a run sent ``start`` and not yet confirmed."""
        self.fanout = Fanout(ctx.settings)
        self._task: asyncio.Task[None] | None = None
        self._dispatch_lock = asyncio.Lock()
        self.started = time.monotonic()

    # --- lifecycle -----------------------------------------------------------------------

    async def start(self) -> None:
        await self._db(self._load_active)
        self._task = asyncio.create_task(self._supervise(), name="ddtv-hub")

    async def stop(self) -> None:
        if self._task is not None:
            self._task.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await self._task
        for ingest in list(self.ingests.values()):
            with contextlib.suppress(Exception):
                await self._flush(ingest)
        for link in list(self.links.values()):
            with contextlib.suppress(Exception):
                await link.ws.close(1001, "server shutting down")
        await self.fanout.close_all()

    def _load_active(self) -> None:
        """After a (re)start: runs the database says are running wait for their bench."""
        now = time.monotonic()
        with transaction(self.ctx.sessions) as db:
            for run in db.scalars(select(Run).where(Run.state == "running")):
                self.ingests[run.wire_id] = self._ingest_for(run)
                if run.bench_id is not None:
                    self.offline_since.setdefault(run.bench_id, now)

    @staticmethod
    def _ingest_for(run: Run) -> Ingest:
        return Ingest(
            run_id=run.id,
            wire_id=run.wire_id,
            bench_id=run.bench_id,
            stored_seq=run.stored_seq,
            stored_rows=run.stored_rows,
            columns=run.columns,
            phase=run.state,
            ended=run.end_received,
            lost_link=run.reason == "lost link" and not run.end_received,
        )

    async def _db(self, fn: Callable[..., R], *args: Any) -> R:
        return await asyncio.to_thread(fn, *args)

    # --- public queries ------------------------------------------------------------------

    def connected(self, bench_id: int) -> bool:
        return bench_id in self.links

    def bench_state(self, bench_id: int) -> str:
        if bench_id not in self.links:
            return "offline"
        if self.active_run(bench_id) is not None:
            return "running"
        return "idle"

    def active_run(self, bench_id: int) -> Ingest | None:
        for ingest in self.ingests.values():
            if ingest.bench_id == bench_id and not ingest.ended and ingest.phase != "queued":
                return ingest
        return None

    def phase(self, wire_id: str) -> str | None:
        ingest = self.ingests.get(wire_id)
        return ingest.phase if ingest is not None else None

    # --- the worker's websocket ----------------------------------------------------------

    async def serve_bench(self, ws: WebSocket, bench_id: int, bench_name: str) -> None:
        """One worker connection, after its token was accepted."""
        try:
            first = decode_from_worker(await ws.receive_text())
        except ProtocolError as err:
            await ws.close(1008, f"expected hello: {err}"[:120])
            return
        except WebSocketDisconnect:
            return
        if not isinstance(first, Hello):
            await ws.close(1008, "the first message must be hello")
            return
        if first.protocol_version != PROTOCOL_VERSION:
            await ws.close(1002, f"protocol version {PROTOCOL_VERSION} only")
            return
        old = self.links.get(bench_id)
        if old is not None:
            old.closed = True
            with contextlib.suppress(Exception):
                await old.ws.close(1008, "replaced by a newer connection")
        link = BenchLink(bench_id, bench_name, ws, first, first.active_run_id)
        self.links[bench_id] = link
        self.offline_since.pop(bench_id, None)
        self.starting.pop(bench_id, None)
        await self._db(self._bench_hello, bench_id, first)
        log.info("bench %s connected (active run %s)", bench_name, first.active_run_id)
        self.fanout.bench_event(
            bench_id, {"type": "bench", "bench_id": bench_id, "state": self.bench_state(bench_id)}
        )
        await self.dispatch()
        try:
            while True:
                text = await ws.receive_text()
                try:
                    msg = decode_from_worker(text)
                except ProtocolError as err:
                    log.warning("bench %s: bad message ignored: %s", bench_name, err)
                    continue
                await self._handle(link, msg)
        except WebSocketDisconnect:
            pass
        finally:
            if self.links.get(bench_id) is link:
                del self.links[bench_id]
                self.offline_since[bench_id] = time.monotonic()
                self.starting.pop(bench_id, None)
                for ingest in list(self.ingests.values()):
                    if ingest.bench_id == bench_id:
                        with contextlib.suppress(Exception):
                            await self._flush(ingest)
                self.fanout.bench_event(
                    bench_id, {"type": "bench", "bench_id": bench_id, "state": "offline"}
                )
                log.info("bench %s disconnected", bench_name)

    def _bench_hello(self, bench_id: int, hello: Hello) -> None:
        with transaction(self.ctx.sessions) as db:
            db.execute(
                update(Bench)
                .where(Bench.id == bench_id)
                .values(
                    capabilities=hello.capabilities,
                    software_version=hello.software_version,
                    last_heartbeat_at=utcnow(),
                )
            )

    async def _handle(self, link: BenchLink, msg: Message) -> None:
        if isinstance(msg, Telemetry):
            await self._telemetry(link, msg)
        elif isinstance(msg, RunState):
            await self._run_state(link, msg)
        elif isinstance(msg, RunEnd):
            await self._run_end(link, msg)
        elif isinstance(msg, Alarm):
            ingest = self.ingests.get(msg.run_id)
            if ingest is not None:
                doc = msg.model_dump()
                await self._db(self._event, ingest.run_id, "alarm", msg.k, doc)
                self.fanout.run_event(
                    ingest.run_id, link.bench_id, {**doc, "run_id": ingest.run_id}
                )
        elif isinstance(msg, LoopStatsMsg):
            ingest = self.ingests.get(msg.run_id)
            await self._db(
                self._loop_stats, link.bench_id, ingest.run_id if ingest else None, msg.stats
            )
            if ingest is not None:
                self.fanout.run_event(
                    ingest.run_id,
                    link.bench_id,
                    {"type": "loop_stats", "run_id": ingest.run_id, "stats": msg.stats},
                )
        elif isinstance(msg, Heartbeat):
            link.active_wire = msg.active_run_id
            await self._db(self._heartbeat, link.bench_id)

    def _event(self, run_id: int, kind: str, k: int | None, data: dict[str, Any]) -> None:
        with transaction(self.ctx.sessions) as db:
            add_event(db, run_id, kind, k, data)

    def _loop_stats(self, bench_id: int, run_id: int | None, stats: dict[str, Any]) -> None:
        with transaction(self.ctx.sessions) as db:
            db.execute(
                update(Bench)
                .where(Bench.id == bench_id)
                .values(loop_stats=stats, last_heartbeat_at=utcnow())
            )
            if run_id is not None:
                db.execute(update(Run).where(Run.id == run_id).values(loop_stats=stats))

    def _heartbeat(self, bench_id: int) -> None:
        with transaction(self.ctx.sessions) as db:
            db.execute(update(Bench).where(Bench.id == bench_id).values(last_heartbeat_at=utcnow()))

    # --- telemetry -----------------------------------------------------------------------

    async def _telemetry(self, link: BenchLink, msg: Telemetry) -> None:
        ingest = self.ingests.get(msg.run_id)
        if ingest is None:
            ingest = await self._db(self._reload_ingest, msg.run_id)
            if ingest is None:
                log.warning("telemetry for unknown run %s: acknowledged and dropped", msg.run_id)
                await link.send(Ack(run_id=msg.run_id, seq=msg.seq, ended=False))
                return
        ingest.last_message = time.monotonic()
        if msg.seq < ingest.next_seq:
            await link.send(Ack(run_id=msg.run_id, seq=ingest.stored_seq, ended=ingest.ended))
            return
        if msg.seq > ingest.next_seq:
            log.warning(
                "run %s: seq %d while %d was expected: ignored",
                msg.run_id,
                msg.seq,
                ingest.next_seq,
            )
            return
        if ingest.columns is None:
            ingest.columns = list(msg.columns)
        elif list(msg.columns) != ingest.columns:
            log.warning("run %s: batch %d has other columns: ignored", msg.run_id, msg.seq)
            return
        if msg.first_k != ingest.next_k:
            log.warning(
                "run %s: batch %d starts at k=%d, expected %d",
                msg.run_id,
                msg.seq,
                msg.first_k,
                ingest.next_k,
            )
        if ingest.phase == "queued":
            # data before (or without) the run_state: the start's answer was lost with a
            # server restart; the run is evidently running
            ingest.phase = "running"
            if self.starting.get(link.bench_id) == msg.run_id:
                del self.starting[link.bench_id]
            doc = {"type": "run_state", "run_id": msg.run_id, "state": "running", "k": msg.first_k}
            await self._db(
                self._mark_running, ingest.run_id, link.hello.software_version, True, doc
            )
        rows = rows_to_array(msg.rows)
        if not ingest.pending:
            ingest.pending_since = time.monotonic()
        ingest.pending.append((msg.seq, msg.first_k, rows))
        self.fanout.telemetry(ingest.run_id, link.bench_id, ingest.columns, rows)
        if sum(int(b.shape[0]) for _, _, b in ingest.pending) >= self.ctx.settings.chunk_rows:
            await self._flush(ingest, link)

    def _reload_ingest(self, wire_id: str) -> Ingest | None:
        with self.ctx.sessions() as db:
            run = db.scalars(select(Run).where(Run.wire_id == wire_id)).first()
            if run is None:
                return None
            ingest = self._ingest_for(run)
        self.ingests[wire_id] = ingest
        return ingest

    async def _flush(self, ingest: Ingest, link: BenchLink | None = None) -> None:
        """Store the pending batches as one chunk, then acknowledge them."""
        async with ingest.flush_lock:
            if ingest.pending:
                batches, ingest.pending = ingest.pending, []
                ingest.storing = batches  # still counted by next_seq while being stored
                rows = np.vstack([b for _, _, b in batches])
                seq_first, seq_last = batches[0][0], batches[-1][0]
                assert ingest.columns is not None
                try:
                    await self._db(
                        self._store,
                        ingest.run_id,
                        seq_first,
                        seq_last,
                        batches[0][1],
                        rows,
                        ingest.columns,
                    )
                except Exception:
                    log.exception(
                        "run %s: storing seqs %d-%d failed", ingest.wire_id, seq_first, seq_last
                    )
                    ingest.storing = []
                    ingest.pending = batches + ingest.pending
                    return
                ingest.storing = []
                ingest.stored_seq = seq_last
                ingest.stored_rows += int(rows.shape[0])
        link = link or (self.links.get(ingest.bench_id) if ingest.bench_id is not None else None)
        if link is not None and ingest.stored_seq >= 0:
            await link.send(Ack(run_id=ingest.wire_id, seq=ingest.stored_seq, ended=ingest.ended))

    def _store(
        self,
        run_id: int,
        seq_first: int,
        seq_last: int,
        k_first: int,
        rows: FloatArray,
        columns: list[str],
    ) -> None:
        with transaction(self.ctx.sessions) as db:
            store_chunk(db, run_id, seq_first, seq_last, k_first, rows, columns)

    # --- run states ----------------------------------------------------------------------

    async def _run_state(self, link: BenchLink, msg: RunState) -> None:
        ingest = self.ingests.get(msg.run_id)
        if ingest is None:  # a state after the run's end (an older worker sends it so)
            ingest = await self._db(self._reload_ingest, msg.run_id)
        if ingest is None:
            log.warning("run_state for unknown run %s ignored", msg.run_id)
            return
        ingest.last_message = time.monotonic()
        doc = msg.model_dump()
        if self.starting.get(link.bench_id) == msg.run_id:
            del self.starting[link.bench_id]
        if msg.state == "failed" and not ingest.ended:
            # refused at start ("bench busy", a bad start): no run_end follows
            ingest.ended = True
            if link.active_wire == msg.run_id:
                link.active_wire = None
            await self._db(
                self._finish,
                ingest.run_id,
                "failed",
                msg.reason,
                msg.detail or "refused by the bench",
                None,
                0,
                None,
                True,
            )
            self.ingests.pop(msg.run_id, None)
            self.fanout.run_event(
                ingest.run_id,
                link.bench_id,
                {
                    "type": "run_state",
                    "run_id": ingest.run_id,
                    "state": "failed",
                    "reason": msg.reason,
                    "detail": msg.detail,
                },
            )
            await self.dispatch()
            return
        if msg.state in ("running", "stopping", "estop"):
            first = ingest.phase == "queued"
            ingest.phase = msg.state
            await self._db(
                self._mark_running, ingest.run_id, link.hello.software_version, first, doc
            )
        self.fanout.run_event(
            ingest.run_id, link.bench_id, {**doc, "run_id": ingest.run_id, "wire_id": msg.run_id}
        )

    def _mark_running(
        self, run_id: int, worker_version: str, first: bool, doc: dict[str, Any]
    ) -> None:
        with transaction(self.ctx.sessions) as db:
            run = db.get(Run, run_id)
            if run is None:
                return
            if run.state == "queued":
                run.state = "running"
            if run.started_at is None:
                run.started_at = utcnow()
            run.worker_software_version = worker_version
            add_event(db, run_id, "state", doc.get("k"), doc)

    async def _run_end(self, link: BenchLink, msg: RunEnd) -> None:
        ingest = self.ingests.get(msg.run_id)
        if ingest is None:
            ingest = await self._db(self._reload_ingest, msg.run_id)
            if ingest is None:
                log.warning("run_end for unknown run %s: acknowledged", msg.run_id)
                await link.send(Ack(run_id=msg.run_id, seq=msg.batches - 1, ended=True))
                return
        if self.starting.get(link.bench_id) == msg.run_id:
            del self.starting[link.bench_id]
        await self._flush(ingest, link)
        complete = ingest.stored_seq >= msg.batches - 1
        if not complete:
            log.warning(
                "run %s ended with %d batches, %d stored: waiting for the rest",
                msg.run_id,
                msg.batches,
                ingest.stored_seq + 1,
            )
            return
        ingest.ended = True
        ingest.end = msg
        ingest.phase = msg.status
        if link.active_wire == msg.run_id:
            link.active_wire = None
        await self._db(
            self._finish,
            ingest.run_id,
            msg.status,
            msg.reason,
            msg.detail,
            msg.summary,
            msg.samples,
            msg.safe_state,
            True,
        )
        await link.send(Ack(run_id=msg.run_id, seq=ingest.stored_seq, ended=True))
        self.ingests.pop(msg.run_id, None)
        self.fanout.run_event(
            ingest.run_id,
            link.bench_id,
            {
                "type": "run_end",
                "run_id": ingest.run_id,
                "status": msg.status,
                "reason": msg.reason,
                "detail": msg.detail,
                "samples": msg.samples,
            },
        )
        self.ctx.after_run(ingest.run_id)
        await self.dispatch()

    def _finish(
        self,
        run_id: int,
        status: str,
        reason: str | None,
        detail: str,
        summary: dict[str, Any] | None,
        samples: int,
        safe_state: bool | None,
        from_worker: bool,
    ) -> None:
        with transaction(self.ctx.sessions) as db:
            run = db.get(Run, run_id)
            if run is None:
                return
            run.state = status
            run.reason = reason
            run.detail = detail
            if summary:
                run.summary = summary
            run.samples = samples or run.stored_rows
            run.safe_state = safe_state
            run.end_received = from_worker
            if run.ended_at is None or from_worker:
                run.ended_at = utcnow()
            add_event(
                db,
                run_id,
                "end",
                None,
                {"status": status, "reason": reason, "detail": detail, "from_worker": from_worker},
            )

    # --- commands ------------------------------------------------------------------------

    async def dispatch(self) -> None:
        """Send the oldest queued run of every idle connected bench its ``start``."""
        async with self._dispatch_lock:
            for bench_id, link in list(self.links.items()):
                if (
                    link.closed
                    or bench_id in self.starting
                    or self.active_run(bench_id) is not None
                ):
                    continue
                if link.active_wire is not None:
                    continue  # the worker still runs something the server may not know
                start = await self._db(self._next_start, bench_id)
                if start is None:
                    continue
                msg, run = start
                self.ingests[msg.run_id] = run
                self.starting[bench_id] = msg.run_id
                if not await link.send(msg):
                    self.starting.pop(bench_id, None)

    def _next_start(self, bench_id: int) -> tuple[Start, Ingest] | None:
        with transaction(self.ctx.sessions) as db:
            run = db.scalars(
                select(Run)
                .where(Run.bench_id == bench_id, Run.state == "queued")
                .order_by(Run.id)
                .limit(1)
            ).first()
            if run is None:
                return None
            cycle = run.cycle
            spec = (
                CycleSpec(builtin=cycle.name)
                if cycle.builtin
                else CycleSpec(csv=cycle.csv.decode("utf-8"), name=cycle.name)
            )
            msg = Start(
                run_id=run.wire_id,
                profile=run.profile_version.data,
                bench=run.bench_parameters,
                cycle=spec,
                controller=run.controller,
                pace=run.pace,  # type: ignore[arg-type]
                initial_speed_kmh=run.initial_speed_kmh,
            )
            run.server_software_version = __version__
            return msg, self._ingest_for(run)

    async def stop_run(self, run_id: int, wire_id: str, bench_id: int | None, detail: str) -> bool:
        """Ask the run's bench for a controlled stop; False when it cannot be reached."""
        link = self.links.get(bench_id) if bench_id is not None else None
        if link is None:
            return False
        return await link.send(Stop(run_id=wire_id, reason="operator", detail=detail))

    async def estop_all(self, detail: str) -> list[str]:
        """E-stop every connected bench (whatever it runs); names of the benches told."""
        told = []
        for link in list(self.links.values()):
            if await link.send(EStop(run_id=None, reason="e-stop", detail=detail)):
                told.append(link.name)
        return told

    # --- supervision ---------------------------------------------------------------------

    async def _supervise(self) -> None:
        while True:
            await asyncio.sleep(SUPERVISE_S)
            try:
                await self._tick()
            except asyncio.CancelledError:
                raise
            except Exception:
                log.exception("hub supervision failed")

    async def _tick(self) -> None:
        now = time.monotonic()
        s = self.ctx.settings
        for ingest in list(self.ingests.values()):
            if ingest.pending and now - ingest.pending_since >= s.chunk_flush_s:
                await self._flush(ingest)
            if ingest.ended or ingest.phase == "queued" or ingest.lost_link:
                continue
            bench_id = ingest.bench_id
            link = self.links.get(bench_id) if bench_id is not None else None
            if link is None:
                since = (
                    self.offline_since.get(bench_id, self.started)
                    if bench_id is not None
                    else self.started
                )
                if now - since >= s.lost_link_s:
                    await self._lost_link(ingest, f"bench away for {now - since:.1f} s")
            elif (
                link.active_wire != ingest.wire_id
                and now - max(link.connected_at, ingest.last_message) >= s.rejoin_grace_s
            ):
                await self._lost_link(ingest, "the bench came back without the run")
        if self.links:
            await self.dispatch()

    async def _lost_link(self, ingest: Ingest, why: str) -> None:
        await self._flush(ingest)
        ingest.lost_link = True
        detail = f"lost link: {why}; data kept up to sample {ingest.stored_rows}"
        await self._db(
            self._finish,
            ingest.run_id,
            "aborted",
            "lost link",
            detail,
            None,
            ingest.stored_rows,
            None,
            False,
        )
        log.warning("run %s aborted: %s", ingest.wire_id, detail)
        self.fanout.run_event(
            ingest.run_id,
            ingest.bench_id,
            {
                "type": "run_end",
                "run_id": ingest.run_id,
                "status": "aborted",
                "reason": "lost link",
                "detail": detail,
                "samples": ingest.stored_rows,
            },
        )
        self.ctx.after_run(ingest.run_id)
