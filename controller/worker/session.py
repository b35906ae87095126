"""The controller worker's link to the campaign server: the bench's end of its websocket.

:meth:`Worker.serve` connects to the server (token in the ``Authorization: Bearer`` header,
per-message compression off), says ``hello`` and then does what the server asks
(``controller.protocol``): one run at a time (:mod:`controller.worker.runs`). It reconnects
with backoff (0.5 s doubling to 5 s) for as long as it runs. After a reconnect everything
unacknowledged (:mod:`controller.worker.outbox`) is sent again in seq order.

The server link during a run: with the bench's ``safety.on_server_link_lost = "stop"`` the
worker asks for a controlled stop (reason ``lost link``) once it has been without a
connection for ``safety.server_link_timeout_s``; with ``"finish"`` the run goes on and its
data and end are delivered after the reconnect.

Stopping the worker (cancelling :meth:`Worker.serve`, SIGINT or SIGTERM for the CLI) while a
run goes on e-stops the run and waits for its safe state before returning.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import time
from collections import deque
from pathlib import Path
from typing import Any

from websockets.asyncio.client import ClientConnection, connect
from websockets.exceptions import InvalidStatus, WebSocketException
from websockets.frames import CloseCode
from websockets.uri import parse_uri

from controller import __version__
from controller.data.rundata import RUN_FILE_COLUMNS
from controller.jsonsafe import json_safe
from controller.procs import start_fork_server
from controller.protocol import (
    BENCH_SOCKET_PATH,
    Ack,
    EStop,
    Heartbeat,
    Hello,
    LoopStatsMsg,
    Message,
    Ping,
    ProtocolError,
    Refused,
    Start,
    Stop,
    Telemetry,
    decode_from_server,
    encode,
    rows_to_json,
)
from controller.rt.engine import Outcome
from controller.vocabulary import Pace, Reason
from controller.worker.outbox import OUTBOX_BLOCKS, Outbox
from controller.worker.runs import EVENT_QUEUE, Run, Runs
from controller.worker.start import BackendFactory

log = logging.getLogger("ddtv.worker")

REFUSED_HINT = (
    f"is the token this bench's, and the URL the server's ws://HOST:PORT{BENCH_SOCKET_PATH}?"
)
"""What a refused connection (HTTP 403: an unknown token, or another path) most likely means."""
BACKOFF_INITIAL_S = 0.5
"""First wait before reconnecting (s)."""
BACKOFF_MAX_S = 5.0
"""Longest wait before reconnecting (s); a connection that lasted this long resets the wait."""
BACKOFF_FACTOR = 2.0
"""Each wait before reconnecting is this many times the last one (up to the longest)."""
STATS_INTERVAL_S = 1.0
"""Heartbeat and loop statistics every this many seconds."""
LINK_WATCH_S = 0.05
"""How often the link watch looks whether the server has been away too long (s)."""
FILE_RETRY_S = 0.1
"""Wait before reading rows again that are not in ``run.csv`` yet (s)."""
OPEN_TIMEOUT_S = 5.0
"""Longest wait for the websocket's opening handshake (s)."""
PING_INTERVAL_S = 1.0
"""Websocket pings every this many seconds."""
PING_TIMEOUT_S = 5.0
"""The link is down when a ping is not answered within this (s)."""
CLOSE_TIMEOUT_S = 2.0
"""Longest wait for the websocket's closing handshake (s)."""
MAX_MESSAGE_BYTES = 256 * 2**20
"""Largest message the worker accepts (a ``start`` carries the cycle CSV: 1 h is ~50 MB)."""
CAN_LOG_NAME = "can.asc"
"""The CAN log's file name in a run's directory."""
COLUMNS = list(RUN_FILE_COLUMNS)


class Worker:
    """The controller worker: serves one campaign server, runs one test at a time."""

    def __init__(
        self,
        runs_dir: Path | str = "runs",
        *,
        outbox_limit: int = OUTBOX_BLOCKS,
        backoff_initial_s: float = BACKOFF_INITIAL_S,
        backoff_max_s: float = BACKOFF_MAX_S,
        stats_interval_s: float = STATS_INTERVAL_S,
        open_timeout_s: float = OPEN_TIMEOUT_S,
        ping_interval_s: float | None = PING_INTERVAL_S,
        ping_timeout_s: float | None = PING_TIMEOUT_S,
        can_log_name: str | None = CAN_LOG_NAME,
    ) -> None:
        self.backoff_initial_s = backoff_initial_s
        self.backoff_max_s = backoff_max_s
        self.stats_interval_s = stats_interval_s
        self.open_timeout_s = open_timeout_s
        self.ping_interval_s = ping_interval_s
        self.ping_timeout_s = ping_timeout_s
        self.runs = Runs(
            Path(runs_dir), self._poke, outbox_limit=outbox_limit, can_log_name=can_log_name
        )
        """Runs going on or not yet fully delivered, oldest first."""
        self.connected = False
        self.connections = 0
        """Connections made so far (each one began with ``hello``)."""
        self.capabilities: dict[str, Any] = {}
        self.bench_name = ""
        self._wake: asyncio.Event | None = None
        self._send_lock: asyncio.Lock | None = None
        self._replies: deque[Message] = deque(maxlen=EVENT_QUEUE)
        self._ping_answer_due = False
        """A ping came in: a heartbeat goes with the next flush."""
        self._link_down_since: float | None = time.monotonic()

    # --- public --------------------------------------------------------------------------

    @property
    def runs_dir(self) -> Path:
        return self.runs.runs_dir

    @property
    def active(self) -> Run | None:
        """The run going on, if any."""
        return self.runs.active

    @property
    def outcomes(self) -> dict[str, Outcome]:
        """Outcomes of the last runs, by run id."""
        return self.runs.outcomes

    def outbox(self, run_id: str) -> Outbox | None:
        run = self.runs.get(run_id)
        return run.outbox if run is not None else None

    async def serve(
        self, url: str, token: str, bench_name: str, backend_factory: BackendFactory
    ) -> None:
        """Serve the server at ``url`` until cancelled.

        Reconnects after every failed attempt or lost connection, waiting
        ``backoff_initial_s`` (0.5 s), doubled after each wait up to ``backoff_max_s``
        (5 s); a connection that lasted ``backoff_max_s`` starts the waits again from
        ``backoff_initial_s``. ``backend_factory(pace, log_path)`` makes each run's backend
        (and once, here, one whose ``capabilities()`` go into ``hello``).
        """
        parse_uri(url)  # InvalidURI for a URL that can never work
        self._wake = asyncio.Event()
        self._send_lock = asyncio.Lock()
        self.bench_name = bench_name
        self.capabilities = json_safe(self._probe_capabilities(backend_factory))
        self.runs.bind(asyncio.get_running_loop(), backend_factory, self.capabilities)
        # the loop's and the simulated bench's fork server, with the core compiled: the
        # first run pays no compilation inside its loop
        warm_s = await asyncio.to_thread(start_fork_server)
        log.info("fork server ready in %.2f s (the emulation core compiled)", warm_s)
        self.capabilities["startup_s"] = round(warm_s, 3)
        watch = asyncio.create_task(self._watch_link(), name="ddtv-link-watch")
        delay = self.backoff_initial_s
        try:
            while True:
                try:
                    async with connect(
                        url,
                        additional_headers={"Authorization": f"Bearer {token}"},
                        compression=None,
                        open_timeout=self.open_timeout_s,
                        ping_interval=self.ping_interval_s,
                        ping_timeout=self.ping_timeout_s,
                        close_timeout=CLOSE_TIMEOUT_S,
                        max_size=MAX_MESSAGE_BYTES,
                    ) as ws:
                        opened = time.monotonic()
                        try:
                            await self._session(ws)
                        except asyncio.CancelledError:
                            await ws.close(CloseCode.GOING_AWAY, "worker shutting down")
                            raise
                        finally:
                            if time.monotonic() - opened >= self.backoff_max_s:
                                delay = self.backoff_initial_s  # it worked for a while
                except InvalidStatus as err:
                    log.error(
                        "server refused the connection: HTTP %s (%s)",
                        err.response.status_code,
                        REFUSED_HINT,
                    )
                except (OSError, TimeoutError, WebSocketException) as err:
                    log.warning("server link: %s", err or type(err).__name__)
                except Exception:
                    log.exception("server session failed")
                await asyncio.sleep(delay)
                delay = min(BACKOFF_FACTOR * delay, self.backoff_max_s)
        finally:
            watch.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await watch
            await self.runs.shutdown()

    # --- connection ----------------------------------------------------------------------

    def _probe_capabilities(self, factory: BackendFactory) -> dict[str, Any]:
        backend = factory(Pace.REALTIME, None)
        try:
            return backend.capabilities()
        finally:
            backend.close()

    async def _session(self, ws: ClientConnection) -> None:
        self.connections += 1
        conn = self.connections
        await self._send(
            ws,
            Hello(
                bench=self.bench_name,
                capabilities=self.capabilities,
                software_version=__version__,
                active_run_id=self._named_run_id(conn),
            ),
        )
        log.info("connected to the server (connection %d)", conn)
        for run in self.runs.values():
            run.outbox.rewind()
        self.connected = True
        self._link_down_since = None
        receiver = asyncio.create_task(self._receive(ws), name="ddtv-receive")
        sender = asyncio.create_task(self._send_loop(ws, conn), name="ddtv-send")
        try:
            done, _ = await asyncio.wait({receiver, sender}, return_when=asyncio.FIRST_COMPLETED)
            for task in done:
                task.result()
        finally:
            self.connected = False
            self._link_down_since = time.monotonic()
            for task in (receiver, sender):
                task.cancel()
            await asyncio.gather(receiver, sender, return_exceptions=True)
            for run in self.runs.values():
                run.reader.close()
            log.info("server link down (connection %d)", conn)

    async def _send(self, ws: ClientConnection, msg: Message) -> None:
        assert self._send_lock is not None
        async with self._send_lock:
            await ws.send(encode(msg))

    async def _receive(self, ws: ClientConnection) -> None:
        async for text in ws:
            try:
                msg = decode_from_server(text)
            except ProtocolError as err:
                log.warning("ignoring a bad message from the server: %s", err)
                continue
            self._handle(msg)

    def _handle(self, msg: Message) -> None:
        if isinstance(msg, Start):
            refusal = self.runs.start(msg)
            if refusal is not None:
                self._replies.append(refusal)
        elif isinstance(msg, Stop):
            self.runs.stop(msg)
        elif isinstance(msg, EStop):
            self.runs.estop(msg)
        elif isinstance(msg, Ack):
            self.runs.ack(msg)
        elif isinstance(msg, Ping):
            self._ping_answer_due = True  # written when sent: it names the run of that moment
        elif isinstance(msg, Refused):
            log.error("the server refused our %s (run %s): %s", msg.message, msg.run_id, msg.rule)
        self._poke()

    def _named_run_id(self, conn: int) -> str | None:
        named = self.runs.named(conn)
        return named.run_id if named is not None else None

    def _heartbeat(self, conn: int) -> Heartbeat:
        return Heartbeat(time=time.time(), active_run_id=self._named_run_id(conn))

    def _poke(self) -> None:
        if self._wake is not None:
            self._wake.set()

    async def _send_loop(self, ws: ClientConnection, conn: int) -> None:
        assert self._wake is not None
        next_tick = 0.0
        while True:
            self._wake.clear()
            blocked = await self._flush(ws, conn)
            now = time.monotonic()
            if now >= next_tick:
                await self._send(ws, self._heartbeat(conn))
                run = self.active
                if run is not None and run.engine is not None and not run.done:
                    stats = json_safe(run.engine.stats.snapshot())
                    await self._send(ws, LoopStatsMsg(run_id=run.run_id, stats=stats))
                next_tick = now + self.stats_interval_s
            timeout = max(0.0, next_tick - time.monotonic())
            if blocked:
                timeout = min(timeout, FILE_RETRY_S)
            with contextlib.suppress(TimeoutError):
                async with asyncio.timeout(timeout):  # not wait_for: 3.11's loses cancels
                    await self._wake.wait()

    async def _flush(self, ws: ClientConnection, conn: int) -> bool:
        """Send what is waiting, e-stop confirmations first; True if some rows are not on
        disk yet (try again soon)."""
        await self._send_confirmations(ws)
        while self._replies:
            await self._send(ws, self._replies[0])
            self._replies.popleft()
        if self._ping_answer_due:
            self._ping_answer_due = False
            await self._send(ws, self._heartbeat(conn))
        blocked = False
        for run in list(self.runs.values()):
            while run.events:
                await self._send(ws, run.events[0])
                run.events.popleft()
            if not await self._send_batches(ws, run):
                blocked = True
            # the end goes last: after its final run_state (queued while this pass sent
            # batches) and after every batch
            if (
                run.end is not None
                and run.end_sent_on != conn
                and run.outbox.all_sent
                and not run.events
            ):
                await self._send(ws, run.end)
                run.end_sent_on = conn
        return blocked

    async def _send_confirmations(self, ws: ClientConnection) -> None:
        """The e-stop confirmations waiting: they go before anything else."""
        acks = self.runs.estop_acks
        while acks:
            await self._send(ws, acks[0])
            acks.popleft()

    async def _send_batches(self, ws: ClientConnection, run: Run) -> bool:
        """Send the run's telemetry batches from its outbox's cursor on; False if the next
        one's rows are not on disk yet."""
        while (batch := run.outbox.next_batch()) is not None:
            rows = batch.rows
            if rows is None:
                rows = run.reader.read(batch.first_k, batch.count)
                if rows is None:
                    if not run.done:
                        return False
                    log.error(
                        "run %s: rows %d-%d of batch %d are missing from run.csv",
                        run.run_id,
                        batch.first_k,
                        batch.first_k + batch.count - 1,
                        batch.seq,
                    )
                    run.outbox.sent(batch.seq)
                    continue
            msg = Telemetry(
                run_id=run.run_id,
                seq=batch.seq,
                first_k=batch.first_k,
                columns=COLUMNS,
                rows=rows_to_json(rows),
            )
            await self._send(ws, msg)
            run.outbox.sent(batch.seq)
            await asyncio.sleep(0)  # let acks, pings and commands in
            await self._send_confirmations(ws)  # an e-stop that came in goes first
        return True

    async def _watch_link(self) -> None:
        """Controlled stop of the run when the server has been away too long (if the bench
        says so)."""
        while True:
            await asyncio.sleep(LINK_WATCH_S)
            run = self.active
            if run is None or run.done or run.link_stop_requested:
                continue
            engine = run.engine
            down = self._link_down_since
            if engine is None or down is None:
                continue
            safety = engine.bench.safety
            if safety.on_server_link_lost != "stop":
                continue
            if time.monotonic() - down >= safety.server_link_timeout_s:
                log.warning(
                    "run %s: no server link for %.1f s: controlled stop",
                    run.run_id,
                    safety.server_link_timeout_s,
                )
                run.link_stop_requested = True
                engine.request_stop(Reason.LOST_LINK, "server link lost")
