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
from collections import deque
from collections.abc import Callable

from fastapi import WebSocketDisconnect

from controller.protocol import (
    ACCEPTED_PROTOCOL_VERSIONS,
    CONFIRMING_VERSION,
    Alarm,
    EStopAck,
    Heartbeat,
    Hello,
    LoopStatsMsg,
    Message,
    ProtocolError,
    Refused,
    RunEnd,
    RunState,
    Telemetry,
    decode_from_worker,
)
from server.fanout import Fanout
from server.hub.bench_link import BenchLink, BenchSocket
from server.hub.dispatch import Dispatcher
from server.hub.estop import ESTOP_CONFIRM_TIMEOUT_S, ESTOP_SEND_TIMEOUT_S, EStopOrders, Order
from server.hub.ingest import Ingest, Ingests
from server.hub.run_messages import RefusedError, RunMessages
from server.hub.storage import HubStore
from server.settings import Settings

log = logging.getLogger("ddtv.hub")
LINK_SILENT_S = 5.0
"""A bench link that said nothing for this long (s; the worker sends a heartbeat every
second) may be replaced by a new connection of that bench; before that a second connection
is refused."""
DUPLICATE_CLOSE_CODE = 4409
"""Close code for a second connection of a bench that is connected (a conflict)."""
REFUSED_WINDOW_S = 10.0
REFUSED_LIMIT = 200
"""A connection that had more than this many messages refused within ``REFUSED_WINDOW_S``
is closed (a flood; code 1008)."""


def _no_analysis(run_id: int) -> None:
    pass


class Hub(RunMessages):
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
        self.orders = EStopOrders()
        self.dispatcher = Dispatcher(store, self.links, self.ingests, self.orders)
        self.fanout = Fanout(settings)
        self.bench_names: dict[int, str] = {}
        """Names of the benches the hub has seen (connected, or with a run under way)."""
        self.refused_total = 0
        """Bench messages refused since the start (every connection)."""
        self.refused_by_bench: dict[int, int] = {}
        """The same per bench (``GET /api/benches``: ``refused_messages``)."""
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
        self.bench_names.update(await asyncio.to_thread(self.store.bench_names))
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

    async def stop_run(self, run_id: int, wire_id: str, bench_id: int | None, detail: str) -> bool:
        """Ask the run's bench for a controlled stop; False when it cannot be reached."""
        return await self.dispatcher.stop_run(wire_id, bench_id, detail)

    async def estop_all(
        self, detail: str, confirm_timeout_s: float = ESTOP_CONFIRM_TIMEOUT_S
    ) -> list[Order]:
        """E-stop every bench the hub knows of (:meth:`send_estops`), then up to
        ``confirm_timeout_s`` for their confirmations (:meth:`confirmations`)."""
        orders = await self.send_estops(detail)
        await self.confirmations(orders, confirm_timeout_s)
        return orders

    async def send_estops(self, detail: str) -> list[Order]:
        """An e-stop order for every bench the hub knows of (connected, or away since it was
        last connected or with a run under way), whatever it runs, sent at once to every
        connected one (each send bounded). An order not confirmed stays pending and goes out
        first on the bench's next connection. No database, no thread: the orders."""
        benches = set(self.links) | set(self.offline_since)
        benches |= {i.bench_id for i in self.ingests if i.bench_id is not None and not i.ended}
        named = [(b, self._name(b)) for b in sorted(benches)]
        orders = self.orders.place(named, detail)
        if len(orders) == 1:  # no task to make: one trip less through a busy event loop
            await self._send_order(orders[0])
        else:
            await asyncio.gather(*(self._send_order(o) for o in orders))
        return orders

    async def confirmations(
        self, orders: list[Order], timeout_s: float = ESTOP_CONFIRM_TIMEOUT_S
    ) -> None:
        """Wait up to ``timeout_s`` for every order's confirmation."""
        with contextlib.suppress(TimeoutError):
            async with asyncio.timeout(timeout_s):
                for order in orders:  # one at a time: a confirmed one does not wait at all
                    await order.done.wait()

    async def close_links(self, token_ids: set[int], bench_ids: set[int]) -> int:
        """Close the bench links opened with one of ``token_ids`` or of one of ``bench_ids``
        (their token was revoked or renewed): how many."""
        gone = [
            link
            for link in list(self.links.values())
            if link.token_id in token_ids or link.bench_id in bench_ids
        ]
        for link in gone:
            log.warning("bench %s: its token no longer holds: link closed", link.name)
            link.closed = True
            with contextlib.suppress(Exception):
                await link.ws.close(1008, "bench token revoked")
        return len(gone)

    def hold_dispatch(self) -> contextlib.AbstractContextManager[None]:
        """While held, no queued run is started (an e-stop cancels the queue meanwhile)."""
        return self.dispatcher.held()

    def _name(self, bench_id: int) -> str:
        link = self.links.get(bench_id)
        return link.name if link is not None else self.bench_names.get(bench_id, str(bench_id))

    async def _send_order(self, order: Order, link: BenchLink | None = None) -> bool:
        link = link or self.links.get(order.bench_id)
        if link is None:
            return False
        try:
            async with asyncio.timeout(ESTOP_SEND_TIMEOUT_S):
                sent = await link.send(order.message)
        except TimeoutError:
            sent = False
        if sent:
            self.orders.sent(order, link.version)
            log.warning("bench %s: e-stop order %s sent", link.name, order.order_id)
        else:
            log.error("bench %s: e-stop order %s NOT sent", link.name, order.order_id)
        return sent

    # --- the worker's websocket ----------------------------------------------------------

    async def serve_bench(
        self, ws: BenchSocket, bench_id: int, bench_name: str, token_id: int | None = None
    ) -> None:
        """One worker connection, after its token (row ``token_id``) was accepted."""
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
        if first.protocol_version not in ACCEPTED_PROTOCOL_VERSIONS:
            versions = ", ".join(map(str, ACCEPTED_PROTOCOL_VERSIONS))
            await ws.close(1002, f"protocol versions {versions} only")
            return
        old = self.links.get(bench_id)
        if old is not None:
            silent_s = time.monotonic() - old.last_heard
            if silent_s < LINK_SILENT_S and not old.closed:
                log.warning(
                    "bench %s: a second connection refused (the first spoke %.1f s ago)",
                    bench_name,
                    silent_s,
                )
                await ws.close(DUPLICATE_CLOSE_CODE, f"bench {bench_name} is connected already")
                return
            old.closed = True
            with contextlib.suppress(Exception):
                await old.ws.close(1008, "replaced: silent past its heartbeat timeout")
        link = BenchLink(bench_id, bench_name, ws, first, first.active_run_id, token_id)
        self.links[bench_id] = link
        self.bench_names[bench_id] = bench_name
        self.offline_since.pop(bench_id, None)
        self.starting.pop(bench_id, None)
        for order in self.orders.pending(bench_id):  # before anything else
            await self._send_order(order, link)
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
        refusals: deque[float] = deque()
        try:
            while True:
                text = await ws.receive_text()
                link.last_heard = time.monotonic()
                try:
                    await self._handle(link, decode_from_worker(text))
                    continue
                except ProtocolError as err:
                    rule, kind, wire = f"bad message: {err}", "(message)", None
                except RefusedError as err:
                    rule, kind, wire = err.rule, err.msg.type, getattr(err.msg, "run_id", None)
                except Exception as err:  # a bug here must not end the bench's link
                    log.exception("bench %s: handling a message failed", bench_name)
                    rule, kind, wire = f"not handled: {type(err).__name__}", "(message)", None
                if not await self._refuse(link, kind, wire, rule, refusals):
                    await ws.close(1008, "too many refused messages")
                    break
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

    async def _refuse(
        self,
        link: BenchLink,
        kind: str,
        wire: str | None,
        rule: str,
        recent: deque[float],
    ) -> bool:
        """Count and log a refused message, tell a worker that understands; False when the
        connection refused too many lately (a flood)."""
        link.refused += 1
        self.refused_total += 1
        self.refused_by_bench[link.bench_id] = self.refused_by_bench.get(link.bench_id, 0) + 1
        now = time.monotonic()
        recent.append(now)
        while recent and now - recent[0] > REFUSED_WINDOW_S:
            recent.popleft()
        if link.refused <= 10 or link.refused % 100 == 0:  # a flood must not flood the log
            log.warning("bench %s: %s refused (%d so far): %s", link.name, kind, link.refused, rule)
        if link.version >= CONFIRMING_VERSION:
            await link.send(Refused(message=kind[:128], run_id=wire, rule=rule[:4000]))
        return len(recent) <= REFUSED_LIMIT

    async def _handle(self, link: BenchLink, msg: Message) -> None:
        if isinstance(msg, Telemetry):
            await self._telemetry(link, msg)
        elif isinstance(msg, RunState):
            await self._run_state(link, msg)
        elif isinstance(msg, RunEnd):
            await self._run_end(link, msg)
        elif isinstance(msg, Alarm):
            await self._alarm(link, msg)
        elif isinstance(msg, LoopStatsMsg):
            await self._loop_stats(link, msg)
        elif isinstance(msg, Heartbeat):
            link.active_wire = msg.active_run_id
            link.named_at = time.monotonic()
            await self._db(self.store.heartbeat, bench_id=link.bench_id)
        elif isinstance(msg, EStopAck):
            order = self.orders.confirm(link.bench_id, msg)
            if order is None:
                raise RefusedError(msg, f"no pending e-stop order {msg.order_id} of this bench")
            log.warning(
                "bench %s confirmed e-stop order %s in %.1f ms: %s",
                link.name,
                order.order_id,
                1000 * (order.latency_s or 0.0),
                msg.outcome,
            )
