"""The hub's handling of what a worker says about its runs: telemetry, states, alarms, loop
statistics and ends (each taken only from the run's own bench, an ended run unchanged), the
timed flushes and the supervisor's lost-link and failed-store verdicts.

:class:`RunMessages` is the part of :class:`~server.hub.links.Hub` that does this; the hub
holds the links, the e-stop orders and the connection handling.
"""

from __future__ import annotations

import asyncio
import logging
import time
from collections.abc import Callable
from typing import Any

from controller.protocol import (
    Ack,
    Alarm,
    LoopStatsMsg,
    Message,
    RunEnd,
    RunState,
    Telemetry,
)
from controller.vocabulary import QUEUED, EndStatus, Phase, Reason
from server.fanout import Fanout
from server.hub.bench_link import BenchLink
from server.hub.dispatch import Dispatcher
from server.hub.ingest import Ingest, Ingests, Verdict
from server.hub.storage import HubStore
from server.settings import Settings

log = logging.getLogger("ddtv.hub")
SUPERVISE_S = 0.25
STORE_FAILURES_LIMIT = 5
"""A run whose chunk could not be stored this many times in a row is ended ``failed``."""


class RefusedError(Exception):
    """A bench message the hub does not take: ``rule`` says why; nothing was changed."""

    def __init__(self, msg: Message, rule: str) -> None:
        super().__init__(rule)
        self.msg = msg
        self.rule = rule


class RunMessages:
    """The run messages' handlers and the supervisor, for :class:`~server.hub.links.Hub`."""

    settings: Settings
    store: HubStore
    after_run: Callable[[int], None]
    links: dict[int, BenchLink]
    offline_since: dict[int, float]
    ingests: Ingests
    dispatcher: Dispatcher
    fanout: Fanout
    started: float

    async def dispatch(self) -> None:
        """Send the oldest queued run of every idle connected bench its ``start``."""
        await self.dispatcher.dispatch()

    async def _db(self, fn: Callable[..., None], **kwargs: Any) -> None:
        await asyncio.to_thread(fn, **kwargs)

    async def _own(self, link: BenchLink, msg: Telemetry | RunState | RunEnd | Alarm) -> Ingest:
        """The run ``msg`` is about, if it is this bench's; :class:`RefusedError` otherwise."""
        ingest = await self.ingests.find(msg.run_id)
        if ingest is None:
            raise RefusedError(msg, f"no such run: {msg.run_id}")
        if ingest.bench_id != link.bench_id:
            log.error(
                "bench %s sent %s for run %s, which is not its run",
                link.name,
                msg.type,
                msg.run_id,
            )
            raise RefusedError(msg, f"run {msg.run_id} is not this bench's")
        return ingest

    async def _alarm(self, link: BenchLink, msg: Alarm) -> None:
        ingest = await self._own(link, msg)
        if ingest.ended:
            raise RefusedError(msg, f"run {msg.run_id} has ended")
        doc = msg.model_dump()
        await self._db(self.store.add_event, run_id=ingest.run_id, kind="alarm", k=msg.k, data=doc)
        self.fanout.run_event(ingest.run_id, link.bench_id, {**doc, "run_id": ingest.run_id})

    async def _loop_stats(self, link: BenchLink, msg: LoopStatsMsg) -> None:
        """The bench's loop statistics; also the run's while it is under way (a run the hub
        no longer holds, or ended, is not changed: they go on the bench only)."""
        ingest = self.ingests.get(msg.run_id)
        if ingest is not None and ingest.bench_id != link.bench_id:
            raise RefusedError(msg, f"run {msg.run_id} is not this bench's")
        if ingest is not None and ingest.ended:
            ingest = None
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

    async def _telemetry(self, link: BenchLink, msg: Telemetry) -> None:
        ingest = await self._own(link, msg)
        verdict = ingest.check(msg)
        if verdict is Verdict.REPEAT:
            ingest.last_message = time.monotonic()  # the bench is still delivering the run
            await link.send(ingest.ack())
            return
        if ingest.ended:
            raise RefusedError(msg, f"run {msg.run_id} has ended: its data are final")
        if verdict is Verdict.OTHER_COLUMNS:
            raise RefusedError(msg, "not the run's columns")
        if verdict is not Verdict.NEXT:
            return
        ingest.last_message = time.monotonic()
        if ingest.phase == QUEUED:
            # data before (or without) the run_state: the start's answer was lost with a
            # server restart; the run is evidently running
            ingest.phase = Phase.RUNNING
            ingest.confirmed_at = ingest.last_message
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
        try:
            self.fanout.telemetry(ingest.run_id, link.bench_id, ingest.columns, rows)
        except Exception:  # the browsers' view; the data are taken all the same
            log.exception("run %s: fan-out of batch %d failed", msg.run_id, msg.seq)
        if ingest.pending_rows >= self.settings.chunk_rows:
            await self._flush(ingest, link)

    async def _flush(self, ingest: Ingest, link: BenchLink | None = None) -> None:
        """Store the pending batches as one chunk, then acknowledge them. A run whose
        chunks failed to store ``STORE_FAILURES_LIMIT`` times in a row ends ``failed``."""
        ack = await ingest.flush(self.store)
        link = link or (self.links.get(ingest.bench_id) if ingest.bench_id is not None else None)
        if link is not None and ack is not None:
            await link.send(ack)
        if ingest.store_failures >= STORE_FAILURES_LIMIT and not ingest.ended:
            await self._store_failed(ingest, link)

    async def _run_state(self, link: BenchLink, msg: RunState) -> None:
        ingest = await self._own(link, msg)
        if ingest.ended:
            raise RefusedError(msg, f"run {msg.run_id} has ended")
        ingest.last_message = ingest.confirmed_at = time.monotonic()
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
        ingest = await self._own(link, msg)
        if ingest.ended:  # stored already: the same answer, nothing changes
            await link.send(Ack(run_id=msg.run_id, seq=ingest.stored_seq, ended=True))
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
        self._announce_end(ingest, msg.status, msg.reason, msg.detail, msg.samples)
        self.after_run(ingest.run_id)
        await self.dispatch()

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
            if ingest.ended or ingest.phase == QUEUED or ingest.lost_link:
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
                # heard after the bench took the run on: a heartbeat sent before the start
                # reached it, then a starved process, must not read as a bench come back
                and link.named_at > ingest.confirmed_at
                and now - max(link.connected_at, ingest.last_message) >= s.rejoin_grace_s
            ):
                await self._lost_link(ingest, "the bench came back without the run")
        if self.links:
            await self.dispatch()

    async def _verdict(self, ingest: Ingest, status: str, reason: str, detail: str) -> None:
        """The server's own end of a run (not the worker's): stored with the rows stored so
        far, then told to the browsers."""
        await self._db(
            self.store.finish,
            run_id=ingest.run_id,
            status=status,
            reason=reason,
            detail=detail,
            samples=ingest.stored_rows,
            from_worker=False,
        )
        self._announce_end(ingest, status, reason, detail, ingest.stored_rows)

    def _announce_end(
        self, ingest: Ingest, status: str, reason: str | None, detail: str, samples: int
    ) -> None:
        """The browsers' ``run_end`` event of a run."""
        self.fanout.run_event(
            ingest.run_id,
            ingest.bench_id,
            {
                "type": "run_end",
                "run_id": ingest.run_id,
                "status": status,
                "reason": reason,
                "detail": detail,
                "samples": samples,
            },
        )

    async def _store_failed(self, ingest: Ingest, link: BenchLink | None) -> None:
        """The database keeps refusing the run's data (a full disk, say): the run ends
        ``failed`` with what is stored, and its bench is asked for a controlled stop (the
        worker keeps its own run file)."""
        detail = (
            f"storing the run's data failed {ingest.store_failures} times"
            f" ({ingest.store_error}); data kept up to sample {ingest.stored_rows}"
        )
        try:
            await self._verdict(ingest, EndStatus.FAILED, Reason.FAULT, detail)
        except Exception:  # the database may refuse this too: the supervisor tries again
            log.exception("run %s: cannot record its failure", ingest.wire_id)
            return
        ingest.ended = True
        ingest.pending = []
        log.error("run %s failed: %s", ingest.wire_id, detail)
        if link is not None:
            await self.dispatcher.stop_run(
                ingest.wire_id, ingest.bench_id, "the server cannot store the run's data"
            )
        self.ingests.remove(ingest.wire_id)

    async def _lost_link(self, ingest: Ingest, why: str) -> None:
        await self._flush(ingest)
        ingest.lost_link = True
        detail = f"lost link: {why}; data kept up to sample {ingest.stored_rows}"
        await self._verdict(ingest, EndStatus.ABORTED, Reason.LOST_LINK, detail)
        log.warning("run %s aborted: %s", ingest.wire_id, detail)
        self.after_run(ingest.run_id)
