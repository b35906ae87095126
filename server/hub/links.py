"""The hub itself: each worker's websocket session, the runs' states, and supervision.

:class:`Hub` composes the other parts of :mod:`server.hub`: it reads every message a
worker sends, hands telemetry to the run's :class:`~server.hub.ingest.Ingest` (and the
decimated copy to the browsers' :class:`~server.fanout.Fanout`), records states, alarms
and ends through the :class:`~server.hub.storage.HubStore`, and lets the
:class:`~server.hub.dispatch.Dispatcher` start what is queued. Its supervisor, every
``SUPERVISE_S``, stores the batches that waited ``chunk_flush_s`` and ends the runs whose
link was lost.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import time
from collections.abc import Callable
from typing import Any

from fastapi import WebSocketDisconnect

from controller.protocol import (
    PROTOCOL_VERSION,
    Ack,
    Alarm,
    Heartbeat,
    Hello,
    LoopStatsMsg,
    Message,
    ProtocolError,
    RunEnd,
    RunState,
    Telemetry,
    decode_from_worker,
)
from controller.vocabulary import EndStatus, Phase, Reason
from server.fanout import Fanout
from server.hub.bench_link import BenchLink, BenchSocket
from server.hub.dispatch import Dispatcher
from server.hub.ingest import Ingest, Ingests, Verdict
from server.hub.storage import HubStore
from server.settings import Settings

log = logging.getLogger("ddtv.hub")
SUPERVISE_S = 0.25


def _no_analysis(run_id: int) -> None:
    pass


class Hub:
    """Connected benches, runs in progress, and the browsers watching them.

    ``settings``: chunk size and flush time, the lost-link and rejoin times, the browsers'
    stream. ``store``: the database. ``after_run(run_id)`` is called once a run has ended
    with its data (by the worker, or lost link), on the event loop: it must not block.
    """

    def __init__(
        self,
        settings: Settings,
        store: HubStore,
        after_run: Callable[[int], None] = _no_analysis,
    ) -> None:
        self.settings = settings
        self.store = store
        self.after_run = after_run
        self.links: dict[int, BenchLink] = {}
        self.offline_since: dict[int, float] = {}
        self.ingests = Ingests(store)
        self.dispatcher = Dispatcher(store, self.links, self.ingests)
        self.fanout = Fanout(settings)
        self._task: asyncio.Task[None] | None = None
        self.started = time.monotonic()

    # --- lifecycle -----------------------------------------------------------------------

    async def start(self) -> None:
        """Take up the runs the database says are running (they wait for their bench),
        then supervise."""
        now = time.monotonic()
        for ingest in await self.ingests.load_running():
            if ingest.bench_id is not None:
                self.offline_since.setdefault(ingest.bench_id, now)
        self._task = asyncio.create_task(self._supervise(), name="ddtv-hub")

    async def stop(self) -> None:
        if self._task is not None:
            self._task.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await self._task
        for ingest in self.ingests:
            with contextlib.suppress(Exception):
                await self._flush(ingest)
        for link in list(self.links.values()):
            with contextlib.suppress(Exception):
                await link.ws.close(1001, "server shutting down")
        await self.fanout.close_all()

    async def _db(self, fn: Callable[..., None], **kwargs: Any) -> None:
        await asyncio.to_thread(fn, **kwargs)

    # --- public queries ------------------------------------------------------------------

    @property
    def starting(self) -> dict[int, str]:
        """bench id -> wire id of a run sent ``start`` and not yet confirmed."""
        return self.dispatcher.starting

    def connected(self, bench_id: int) -> bool:
        return bench_id in self.links

    def bench_state(self, bench_id: int) -> str:
        if bench_id not in self.links:
            return "offline"
        if self.active_run(bench_id) is not None:
            return "running"
        return "idle"

    def active_run(self, bench_id: int) -> Ingest | None:
        return self.ingests.active(bench_id)

    def phase(self, wire_id: str) -> str | None:
        ingest = self.ingests.get(wire_id)
        return ingest.phase if ingest is not None else None

    # --- commands ------------------------------------------------------------------------

    async def dispatch(self) -> None:
        """Send the oldest queued run of every idle connected bench its ``start``."""
        await self.dispatcher.dispatch()

    async def stop_run(self, run_id: int, wire_id: str, bench_id: int | None, detail: str) -> bool:
        """Ask the run's bench for a controlled stop; False when it cannot be reached."""
        return await self.dispatcher.stop_run(wire_id, bench_id, detail)

    async def estop_all(self, detail: str) -> list[str]:
        """E-stop every connected bench (whatever it runs); names of the benches told."""
        return await self.dispatcher.estop_all(detail)

    # --- the worker's websocket ----------------------------------------------------------

    async def serve_bench(self, ws: BenchSocket, bench_id: int, bench_name: str) -> None:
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
        await self._db(
            self.store.bench_hello,
            bench_id=bench_id,
            capabilities=first.capabilities,
            software_version=first.software_version,
        )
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
                for ingest in self.ingests.of_bench(bench_id):
                    with contextlib.suppress(Exception):
                        await self._flush(ingest)
                self.fanout.bench_event(
                    bench_id, {"type": "bench", "bench_id": bench_id, "state": "offline"}
                )
                log.info("bench %s disconnected", bench_name)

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
                await self._db(
                    self.store.add_event, run_id=ingest.run_id, kind="alarm", k=msg.k, data=doc
                )
                self.fanout.run_event(
                    ingest.run_id, link.bench_id, {**doc, "run_id": ingest.run_id}
                )
        elif isinstance(msg, LoopStatsMsg):
            ingest = self.ingests.get(msg.run_id)
            await self._db(
                self.store.loop_stats,
                bench_id=link.bench_id,
                run_id=ingest.run_id if ingest else None,
                stats=msg.stats,
            )
            if ingest is not None:
                self.fanout.run_event(
                    ingest.run_id,
                    link.bench_id,
                    {"type": "loop_stats", "run_id": ingest.run_id, "stats": msg.stats},
                )
        elif isinstance(msg, Heartbeat):
            link.active_wire = msg.active_run_id
            await self._db(self.store.heartbeat, bench_id=link.bench_id)

    # --- telemetry -----------------------------------------------------------------------

    async def _telemetry(self, link: BenchLink, msg: Telemetry) -> None:
        ingest = await self.ingests.find(msg.run_id)
        if ingest is None:
            log.warning("telemetry for unknown run %s: acknowledged and dropped", msg.run_id)
            await link.send(Ack(run_id=msg.run_id, seq=msg.seq, ended=False))
            return
        ingest.last_message = time.monotonic()
        verdict = ingest.check(msg)
        if verdict is Verdict.REPEAT:
            await link.send(ingest.ack())
        if verdict is not Verdict.NEXT:
            return
        if ingest.phase == "queued":
            # data before (or without) the run_state: the start's answer was lost with a
            # server restart; the run is evidently running
            ingest.phase = Phase.RUNNING
            self.dispatcher.confirmed(link.bench_id, msg.run_id)
            doc = {
                "type": "run_state",
                "run_id": msg.run_id,
                "state": Phase.RUNNING,
                "k": msg.first_k,
            }
            await self._db(
                self.store.mark_running,
                run_id=ingest.run_id,
                worker_version=link.hello.software_version,
                doc=doc,
            )
        rows = ingest.take(msg)
        assert ingest.columns is not None
        self.fanout.telemetry(ingest.run_id, link.bench_id, ingest.columns, rows)
        if ingest.pending_rows >= self.settings.chunk_rows:
            await self._flush(ingest, link)

    async def _flush(self, ingest: Ingest, link: BenchLink | None = None) -> None:
        """Store the pending batches as one chunk, then acknowledge them."""
        ack = await ingest.flush(self.store)
        link = link or (self.links.get(ingest.bench_id) if ingest.bench_id is not None else None)
        if link is not None and ack is not None:
            await link.send(ack)

    # --- run states ----------------------------------------------------------------------

    async def _run_state(self, link: BenchLink, msg: RunState) -> None:
        # a state after the run's end is taken up again (an older worker sends it so)
        ingest = await self.ingests.find(msg.run_id)
        if ingest is None:
            log.warning("run_state for unknown run %s ignored", msg.run_id)
            return
        ingest.last_message = time.monotonic()
        doc = msg.model_dump()
        self.dispatcher.confirmed(link.bench_id, msg.run_id)
        if msg.state == EndStatus.FAILED.value and not ingest.ended:
            # refused at start ("bench busy", a bad start): no run_end follows
            ingest.ended = True
            if link.active_wire == msg.run_id:
                link.active_wire = None
            await self._db(
                self.store.finish,
                run_id=ingest.run_id,
                status=EndStatus.FAILED,
                reason=msg.reason,
                detail=msg.detail or "refused by the bench",
                samples=0,
                from_worker=True,
            )
            self.ingests.remove(msg.run_id)
            self.fanout.run_event(
                ingest.run_id,
                link.bench_id,
                {
                    "type": "run_state",
                    "run_id": ingest.run_id,
                    "state": EndStatus.FAILED,
                    "reason": msg.reason,
                    "detail": msg.detail,
                },
            )
            await self.dispatch()
            return
        if msg.state in (Phase.RUNNING, Phase.STOPPING, Phase.ESTOP):
            ingest.phase = msg.state
            await self._db(
                self.store.mark_running,
                run_id=ingest.run_id,
                worker_version=link.hello.software_version,
                doc=doc,
            )
        self.fanout.run_event(
            ingest.run_id, link.bench_id, {**doc, "run_id": ingest.run_id, "wire_id": msg.run_id}
        )

    async def _run_end(self, link: BenchLink, msg: RunEnd) -> None:
        ingest = await self.ingests.find(msg.run_id)
        if ingest is None:
            log.warning("run_end for unknown run %s: acknowledged", msg.run_id)
            await link.send(Ack(run_id=msg.run_id, seq=msg.batches - 1, ended=True))
            return
        self.dispatcher.confirmed(link.bench_id, msg.run_id)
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
        ingest.phase = msg.status
        if link.active_wire == msg.run_id:
            link.active_wire = None
        await self._db(
            self.store.finish,
            run_id=ingest.run_id,
            status=msg.status,
            reason=msg.reason,
            detail=msg.detail,
            samples=msg.samples,
            from_worker=True,
            summary=msg.summary,
            safe_state=msg.safe_state,
        )
        await link.send(Ack(run_id=msg.run_id, seq=ingest.stored_seq, ended=True))
        self.ingests.remove(msg.run_id)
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
        self.after_run(ingest.run_id)
        await self.dispatch()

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
        s = self.settings
        for ingest in self.ingests:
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
            self.store.finish,
            run_id=ingest.run_id,
            status=EndStatus.ABORTED,
            reason=Reason.LOST_LINK,
            detail=detail,
            samples=ingest.stored_rows,
            from_worker=False,
        )
        log.warning("run %s aborted: %s", ingest.wire_id, detail)
        self.fanout.run_event(
            ingest.run_id,
            ingest.bench_id,
            {
                "type": "run_end",
                "run_id": ingest.run_id,
                "status": EndStatus.ABORTED,
                "reason": Reason.LOST_LINK,
                "detail": detail,
                "samples": ingest.stored_rows,
            },
        )
        self.after_run(ingest.run_id)
