"""The controller worker process: the bench's end of the campaign server's websocket.

``ddtv controller --server URL --token T [--bench sim|can ...] [--runs-dir DIR]`` runs
:meth:`Worker.serve`: it connects to the server (token in the ``Authorization: Bearer``
header, per-message compression off), says ``hello`` and then does what the server asks
(``controller.protocol``): one run at a time, each in its own thread (the event loop only
talks), with its authoritative record in ``<runs-dir>/<run_id>/`` (``run.csv``,
``meta.json``, ``summary.json``, ``loop_stats.json``, the CAN log). It reconnects with
backoff (0.5 s doubling to 5 s) for as long as it runs.

Telemetry. The recorder hands every block of completed rows to the run's :class:`Outbox`
(thread-safe, never blocks: a lock held for a few list operations). Blocks become batches
with consecutive seqs; they stay until the server's ``ack`` covers them. At most
``outbox_limit`` batches (default 600, 30 s of data) stay in memory: beyond that the oldest
are dropped from memory and only remembered as (seq, first row, row count), and the sender
re-reads their rows from ``run.csv`` when it (re)sends them. After a reconnect everything
unacknowledged is sent again in seq order. So memory stays bounded when the server is slow
or away, and the server stores each seq once.

The server link during a run: with the bench's ``safety.on_server_link_lost = "stop"`` the
worker asks for a controlled stop (reason ``lost link``) once it has been without a
connection for ``safety.server_link_timeout_s``; with ``"finish"`` the run goes on and its
data and end are delivered after the reconnect.

Stopping the worker (cancelling :meth:`Worker.serve`, SIGINT or SIGTERM for the CLI) while a
run goes on e-stops the run and waits for its safe state before returning.
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import functools
import logging
import os
import signal
import socket
import threading
import time
from array import array
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any, cast

import numpy as np
import numpy.typing as npt
from pydantic import ValidationError
from websockets.asyncio.client import ClientConnection, connect
from websockets.exceptions import InvalidStatus, InvalidURI, WebSocketException
from websockets.uri import parse_uri

from controller import __version__
from controller.data.bench import BenchConfig
from controller.data.builtin import cycle_names, load_cycle
from controller.data.cycle import Cycle, parse_cycle_csv
from controller.data.errors import InputError, from_validation_error
from controller.data.profile import VehicleProfile
from controller.data.rundata import RUN_FILE_COLUMNS
from controller.hw.interface import BenchBackend, open_backend
from controller.jsonsafe import json_safe
from controller.procs import start_fork_server
from controller.protocol import (
    REASONS,
    Ack,
    Alarm,
    EndStatus,
    EStop,
    Heartbeat,
    Hello,
    LoopStatsMsg,
    Message,
    Ping,
    ProtocolError,
    Reason,
    RunEnd,
    RunState,
    Start,
    Stop,
    Telemetry,
    decode_from_server,
    encode,
    rows_to_json,
)
from controller.rt.engine import Outcome, RunEngine

log = logging.getLogger("ddtv.worker")

FloatArray = npt.NDArray[np.float64]
BackendFactory = Callable[[str, Path | None], BenchBackend]
"""``backend_factory(pace, log_path)``: a new, unopened backend for one run."""

OUTBOX_BLOCKS = 600  # 30 s of 50 ms batches
BACKOFF_INITIAL_S = 0.5
BACKOFF_MAX_S = 5.0
STATS_INTERVAL_S = 1.0
LINK_WATCH_S = 0.05
FILE_RETRY_S = 0.1
MAX_MESSAGE_BYTES = 256 * 2**20
"""Largest message the worker accepts (a ``start`` carries the cycle CSV: 1 h is ~50 MB)."""
EVENT_QUEUE = 1000
KEEP_OUTCOMES = 50
COLUMNS = list(RUN_FILE_COLUMNS)


# --- the telemetry outbox --------------------------------------------------------------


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
            if self._sp_start > 1024 and 2 * self._sp_start > len(self._sp_first):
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


class RunFileReader:
    """Reads rows of a growing ``run.csv``: complete lines only (the recorder may be half
    way through writing one), so rows that are not on disk yet read as None. Remembers where
    every ``INDEX_EVERY``-th row starts, so going back costs at most that many lines."""

    INDEX_EVERY = 1024

    def __init__(self, path: Path) -> None:
        self.path = path
        self._file: IO[bytes] | None = None
        self._row = 0  # index of the row at the file position (-1: the header)
        self._index: dict[int, int] = {}  # row -> byte offset of its line

    def read(self, first: int, count: int) -> FloatArray | None:
        if self._file is None or first < self._row:
            if self._file is None:
                try:
                    self._file = self.path.open("rb")
                except FileNotFoundError:
                    return None
            start = max((r for r in self._index if r <= first), default=None)
            if start is None:
                self._file.seek(0)
                self._row = -1
            else:
                self._file.seek(self._index[start])
                self._row = start
        f = self._file
        while self._row < first:
            if self._next_line(f) is None:
                return None
        pos, row = f.tell(), self._row
        lines: list[str] = []
        for _ in range(count):
            line = self._next_line(f)
            if line is None:
                f.seek(pos)
                self._row = row
                return None
            lines.append(line.decode("ascii"))
        rows: FloatArray = np.loadtxt(lines, delimiter=",", ndmin=2, dtype=np.float64)
        return rows

    def _next_line(self, f: IO[bytes]) -> bytes | None:
        """The line at the position (advancing), or None if it is not complete yet."""
        pos = f.tell()
        if self._row >= 0 and self._row % self.INDEX_EVERY == 0:
            self._index[self._row] = pos
        line = f.readline()
        if not line.endswith(b"\n"):
            f.seek(pos)
            return None
        self._row += 1
        return line

    def close(self) -> None:
        """Close the file (what was learnt of it stays: the next read opens it again)."""
        if self._file is not None:
            self._file.close()
            self._file = None


# --- runs ------------------------------------------------------------------------------


class _Run:
    """One run the worker knows of: going on, or ended with data or its end not yet
    acknowledged by the server."""

    def __init__(self, run_id: str, out_dir: Path, outbox: Outbox) -> None:
        self.run_id = run_id
        self.out_dir = out_dir
        self.outbox = outbox
        self.lock = threading.Lock()
        self.engine: RunEngine | None = None
        self.pending: tuple[str, str, str] | None = None  # request before the engine exists
        self.thread: threading.Thread | None = None
        self.events: deque[Message] = deque(maxlen=EVENT_QUEUE)
        self.end: RunEnd | None = None
        self.end_sent_on: int | None = None
        self.end_acked = False
        self.done = False
        self.link_stop_requested = False
        self.reader = RunFileReader(out_dir / "run.csv")

    def request(self, kind: str, reason: str, detail: str) -> None:
        """``stop`` or ``estop``, now or as soon as the engine exists."""
        with self.lock:
            engine = self.engine
            if engine is None:
                if self.pending is None or kind == "estop":
                    self.pending = (kind, reason, detail)
                return
        _apply(engine, kind, reason, detail)


def _apply(engine: RunEngine, kind: str, reason: str, detail: str) -> None:
    if kind == "estop":
        engine.request_estop(reason, detail)
    else:
        engine.request_stop(reason, detail)


def _reason(value: object) -> Reason | None:
    """The engine's reason in the protocol's vocabulary (anything unknown is a fault)."""
    if value is None:
        return None
    return cast(Reason, value) if value in REASONS else "fault"


# --- the worker ------------------------------------------------------------------------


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
        open_timeout_s: float = 5.0,
        ping_interval_s: float | None = 1.0,
        ping_timeout_s: float | None = 5.0,
        can_log_name: str | None = "can.asc",
    ) -> None:
        self.runs_dir = Path(runs_dir)
        self.outbox_limit = outbox_limit
        self.backoff_initial_s = backoff_initial_s
        self.backoff_max_s = backoff_max_s
        self.stats_interval_s = stats_interval_s
        self.open_timeout_s = open_timeout_s
        self.ping_interval_s = ping_interval_s
        self.ping_timeout_s = ping_timeout_s
        self.can_log_name = can_log_name
        self.runs: dict[str, _Run] = {}
        """Runs going on or not yet fully delivered, oldest first."""
        self.active: _Run | None = None
        self.outcomes: dict[str, Outcome] = {}
        """Outcomes of the last runs, by run id."""
        self.connected = False
        self.connections = 0
        """Connections made so far (each one began with ``hello``)."""
        self.capabilities: dict[str, Any] = {}
        self.bench_name = ""
        self._backend_factory: BackendFactory | None = None
        self._loop: asyncio.AbstractEventLoop | None = None
        self._wake: asyncio.Event | None = None
        self._send_lock: asyncio.Lock | None = None
        self._replies: deque[Message] = deque(maxlen=EVENT_QUEUE)
        self._link_down_since: float | None = time.monotonic()

    # --- public --------------------------------------------------------------------------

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
        self._loop = asyncio.get_running_loop()
        self._wake = asyncio.Event()
        self._send_lock = asyncio.Lock()
        self.bench_name = bench_name
        self._backend_factory = backend_factory
        self.capabilities = json_safe(self._probe_capabilities(backend_factory))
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
                        close_timeout=2.0,
                        max_size=MAX_MESSAGE_BYTES,
                    ) as ws:
                        opened = time.monotonic()
                        try:
                            await self._session(ws)
                        except asyncio.CancelledError:
                            await ws.close(1001, "worker shutting down")
                            raise
                        finally:
                            if time.monotonic() - opened >= self.backoff_max_s:
                                delay = self.backoff_initial_s  # it worked for a while
                except InvalidStatus as err:
                    log.error("server refused the connection: HTTP %s", err.response.status_code)
                except (OSError, TimeoutError, WebSocketException) as err:
                    log.warning("server link: %s", err or type(err).__name__)
                except Exception:
                    log.exception("server session failed")
                await asyncio.sleep(delay)
                delay = min(2.0 * delay, self.backoff_max_s)
        finally:
            watch.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await watch
            await self._shutdown()

    # --- connection ----------------------------------------------------------------------

    def _probe_capabilities(self, factory: BackendFactory) -> dict[str, Any]:
        backend = factory("realtime", None)
        try:
            return backend.capabilities()
        finally:
            backend.close()

    async def _session(self, ws: ClientConnection) -> None:
        self.connections += 1
        conn = self.connections
        active = self.active.run_id if self.active is not None else None
        await self._send(
            ws,
            Hello(
                bench=self.bench_name,
                capabilities=self.capabilities,
                software_version=__version__,
                active_run_id=active,
            ),
        )
        log.info("connected to the server (connection %d)", conn)
        for run in self.runs.values():
            run.outbox.rewind()
        self.connected = True
        self._link_down_since = None
        receiver = asyncio.create_task(self._receive(ws, conn), name="ddtv-receive")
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

    async def _receive(self, ws: ClientConnection, conn: int) -> None:
        async for text in ws:
            try:
                msg = decode_from_server(text)
            except ProtocolError as err:
                log.warning("ignoring a bad message from the server: %s", err)
                continue
            self._handle(msg)

    def _handle(self, msg: Message) -> None:
        if isinstance(msg, Start):
            self._start(msg)
        elif isinstance(msg, Stop):
            run = self.active
            if run is not None and run.run_id == msg.run_id:
                run.request("stop", msg.reason, msg.detail)
            else:
                log.warning("stop for run %s, which is not running: ignored", msg.run_id)
        elif isinstance(msg, EStop):
            run = self.active
            if run is not None and msg.run_id in (None, run.run_id):
                run.request("estop", msg.reason, msg.detail)
            else:
                log.warning("e-stop for run %s, which is not running: ignored", msg.run_id)
        elif isinstance(msg, Ack):
            known = self.runs.get(msg.run_id)
            if known is not None:
                known.outbox.ack(msg.seq)
                if msg.ended and known.end_sent_on is not None:
                    known.end_acked = True
                self._forget_if_delivered(known)
        elif isinstance(msg, Ping):
            self._replies.append(self._heartbeat())
        self._poke()

    def _heartbeat(self) -> Heartbeat:
        active = self.active.run_id if self.active is not None else None
        return Heartbeat(time=time.time(), active_run_id=active)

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
                await self._send(ws, self._heartbeat())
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
        """Send what is waiting; True if some rows are not on disk yet (try again soon)."""
        while self._replies:
            await self._send(ws, self._replies[0])
            self._replies.popleft()
        blocked = False
        for run in list(self.runs.values()):
            while run.events:
                await self._send(ws, run.events[0])
                run.events.popleft()
            while (batch := run.outbox.next_batch()) is not None:
                rows = batch.rows
                if rows is None:
                    rows = run.reader.read(batch.first_k, batch.count)
                    if rows is None:
                        if not run.done:
                            blocked = True
                            break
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
                engine.request_stop("lost link", "server link lost")

    # --- runs ----------------------------------------------------------------------------

    def _start(self, msg: Start) -> None:
        if msg.run_id in self.runs:
            log.warning("start for run %s, which this worker already has: ignored", msg.run_id)
            return
        if self.active is not None:
            self._replies.append(RunState(run_id=msg.run_id, state="failed", detail="bench busy"))
            return
        out_dir = self.runs_dir / msg.run_id
        if out_dir.exists():
            self._replies.append(
                RunState(
                    run_id=msg.run_id,
                    state="failed",
                    detail=f"run directory {out_dir} already exists on the worker",
                )
            )
            return
        for older in self.runs.values():
            older.outbox.spill_all()  # finished: their rows are on disk; keep memory bounded
        run = _Run(msg.run_id, out_dir, Outbox(self.outbox_limit, self._poke_threadsafe))
        self.runs[msg.run_id] = run
        self.active = run
        run.thread = threading.Thread(
            target=self._run_thread, args=(run, msg), name=f"ddtv-run-{msg.run_id}"
        )
        run.thread.start()
        log.info("run %s started", msg.run_id)

    def _call(self, fn: Callable[..., object], *args: Any) -> None:
        """Run ``fn(*args)`` in the event loop (from any thread)."""
        loop = self._loop
        if loop is None:
            return
        with contextlib.suppress(RuntimeError):  # the loop is closed: nobody to tell
            loop.call_soon_threadsafe(fn, *args)

    def _poke_threadsafe(self) -> None:
        self._call(self._poke)

    def _run_thread(self, run: _Run, msg: Start) -> None:
        try:
            engine = self._build(run, msg)
        except Exception as err:
            log.warning("run %s refused: %s", run.run_id, err)
            self._call(self._run_failed, run, f"bad start: {err}", 0, True)
            return
        with run.lock:
            run.engine = engine
            pending, run.pending = run.pending, None
        if pending is not None:
            _apply(engine, *pending)
        self._call(self._queue_state, run, {"phase": "running", "reason": None, "k": 0})
        try:
            outcome = engine.run()
        except Exception as err:
            log.exception("run %s failed", run.run_id)
            with contextlib.suppress(Exception):
                engine.backend.close()
            self._call(self._run_failed, run, f"run failed: {err!r}", engine.k, False)
            return
        self._call(self._run_finished, run, outcome)

    def _build(self, run: _Run, msg: Start) -> RunEngine:
        try:
            profile = VehicleProfile.model_validate(msg.profile)
        except ValidationError as err:
            raise from_validation_error("profile", err) from None
        try:
            bench = BenchConfig.model_validate(msg.bench)
        except ValidationError as err:
            raise from_validation_error("bench", err) from None
        cycle = _cycle(msg, bench.sample_rate_hz)
        paces = self.capabilities.get("paces")
        if isinstance(paces, list) and msg.pace not in paces:
            raise InputError("start", "pace", f"this bench runs at pace {', '.join(paces)}")
        assert self._backend_factory is not None
        log_path = run.out_dir / self.can_log_name if self.can_log_name else None
        backend = self._backend_factory(msg.pace, log_path)
        try:
            return RunEngine(
                backend,
                profile,
                bench,
                cycle,
                run.out_dir,
                law=msg.controller,
                pace=msg.pace,
                initial_speed_kmh=msg.initial_speed_kmh,
                on_rows=run.outbox.put,
                on_event=functools.partial(self._on_engine_event, run),
            )
        except Exception:
            backend.close()
            raise

    def _on_engine_event(self, run: _Run, kind: str, data: dict[str, Any]) -> None:
        """From the control loop's thread: hand over, nothing else."""
        if kind == "state":
            self._call(self._queue_state, run, dict(data))
        elif kind == "alarm":
            self._call(self._queue_alarm, run, dict(data))

    def _queue_state(self, run: _Run, data: dict[str, Any]) -> None:
        try:
            msg = RunState(
                run_id=run.run_id,
                state=data["phase"],
                reason=_reason(data.get("reason")),
                detail=str(data.get("detail", "")),
                k=int(data.get("k", 0)),
            )
        except (ValidationError, KeyError, TypeError, ValueError):
            log.exception("run %s: cannot report state %r", run.run_id, data)
            return
        run.events.append(msg)
        self._poke()

    def _queue_alarm(self, run: _Run, data: dict[str, Any]) -> None:
        try:
            msg = Alarm(
                run_id=run.run_id,
                k=int(data["k"]),
                t_s=float(data["t_s"]),
                quantity=str(data["quantity"]),
                level=data["level"],
                value=float(data["value"]),
                threshold=float(data["threshold"]),
            )
        except (ValidationError, KeyError, TypeError, ValueError):
            log.exception("run %s: cannot report alarm %r", run.run_id, data)
            return
        run.events.append(msg)
        self._poke()

    def _run_failed(self, run: _Run, detail: str, samples: int, safe_state: bool) -> None:
        run.outbox.close()
        run.events.append(RunState(run_id=run.run_id, state="failed", detail=detail, k=samples))
        run.end = RunEnd(
            run_id=run.run_id,
            status="failed",
            detail=detail,
            samples=samples,
            safe_state=safe_state,
            batches=run.outbox.next_seq,
        )
        self._ended(run)

    def _run_finished(self, run: _Run, outcome: Outcome) -> None:
        run.outbox.close()
        self.outcomes[run.run_id] = outcome
        while len(self.outcomes) > KEEP_OUTCOMES:
            del self.outcomes[next(iter(self.outcomes))]
        state: EndStatus = "failed"
        if outcome.status == "completed":
            state = "completed"
        elif outcome.status == "aborted":
            state = "aborted"
        reason = _reason(outcome.reason)
        # the run's final loop statistics (a fast run may end before the first periodic one)
        run.events.append(
            LoopStatsMsg(run_id=run.run_id, stats=json_safe(outcome.summary["loop_stats"]))
        )
        run.events.append(
            RunState(
                run_id=run.run_id,
                state=state,
                reason=reason,
                detail=outcome.detail,
                k=outcome.samples,
            )
        )
        run.end = RunEnd(
            run_id=run.run_id,
            status=state,
            reason=reason,
            detail=outcome.detail,
            samples=outcome.samples,
            safe_state=outcome.safe_state,
            batches=run.outbox.next_seq,
            summary=json_safe(outcome.summary),
        )
        log.info("run %s ended: %s, %s", run.run_id, outcome.label, outcome.detail)
        self._ended(run)

    def _ended(self, run: _Run) -> None:
        run.done = True
        if self.active is run:
            self.active = None
        if run.thread is not None:
            run.thread.join(timeout=5.0)  # it has handed over its outcome: ending now
        self._poke()

    def _forget_if_delivered(self, run: _Run) -> None:
        if run.done and run.end_acked and run.outbox.complete and not run.events:
            self.runs.pop(run.run_id, None)
            run.reader.close()
            log.info("run %s delivered", run.run_id)

    async def _shutdown(self) -> None:
        """Serving ends: e-stop a run that goes on and wait for its safe state."""
        run = self.active
        if run is None or run.thread is None:
            return
        log.warning("worker stopping during run %s: e-stop", run.run_id)
        run.request("estop", "e-stop", "worker shut down")
        while run.thread.is_alive():
            await asyncio.sleep(0.05)
        await asyncio.sleep(0)  # let the run's end be recorded


def _cycle(msg: Start, sample_rate_hz: float) -> Cycle:
    spec = msg.cycle
    if spec.builtin is not None:
        if spec.builtin not in cycle_names():
            raise InputError(
                "start",
                "cycle.builtin",
                f"no built-in cycle {spec.builtin!r} (built-in: {', '.join(cycle_names())})",
            )
        return load_cycle(spec.builtin, sample_rate_hz)
    assert spec.csv is not None
    source = spec.name or f"cycle of run {msg.run_id}"
    return parse_cycle_csv(source, spec.csv.encode("utf-8"), sample_rate_hz)


# --- command line ----------------------------------------------------------------------


def add_controller_arguments(parser: argparse.ArgumentParser) -> None:
    """The options of ``ddtv controller`` (serving a server)."""
    from controller.rt.cli import add_backend_arguments

    add_backend_arguments(parser)
    parser.add_argument("--server", help="campaign server websocket URL (ws:// or wss://)")
    parser.add_argument("--token", help="the bench's access token (default: $DDTV_TOKEN)")
    parser.add_argument("--runs-dir", default="runs", help="where run directories are written")
    parser.add_argument(
        "--name", default=None, help="this bench's name for the server (default: host name)"
    )


def _open_backend(args: argparse.Namespace, pace: str, log_path: Path | None) -> BenchBackend:
    from controller.rt.cli import backend_options

    return open_backend(args.bench, **backend_options(args, pace, log_path))


def run_controller(args: argparse.Namespace) -> int:
    """``ddtv controller --server URL --token T ...``: serve until SIGINT or SIGTERM."""
    server = getattr(args, "server", None)
    token = getattr(args, "token", None) or os.environ.get("DDTV_TOKEN")
    if not server:
        raise InputError("command line", "--server", "the server's websocket URL is required")
    if not token:
        raise InputError("command line", "--token", "required (or set DDTV_TOKEN)")
    try:
        parse_uri(server)
    except InvalidURI as err:
        raise InputError("command line", "--server", str(err)) from None
    factory: BackendFactory = functools.partial(_open_backend, args)
    factory("realtime", None).close()  # bad backend options fail here, as InputError
    name = getattr(args, "name", None) or socket.gethostname()
    if not logging.getLogger().handlers:
        logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s %(message)s")
    worker = Worker(Path(getattr(args, "runs_dir", None) or "runs"))
    asyncio.run(serve_until_signal(worker, server, token, name, factory))
    return 0


async def serve_until_signal(
    worker: Worker, url: str, token: str, name: str, factory: BackendFactory
) -> None:
    task = asyncio.current_task()
    assert task is not None
    loop = asyncio.get_running_loop()
    for sig in (signal.SIGINT, signal.SIGTERM):
        loop.add_signal_handler(sig, task.cancel)
    try:
        await worker.serve(url, token, name, factory)
    except asyncio.CancelledError:
        log.info("worker stopped")
    finally:
        for sig in (signal.SIGINT, signal.SIGTERM):
            loop.remove_signal_handler(sig)


def main_controller(argv: Sequence[str] | None = None) -> int:
    """``ddtv controller`` on its own (exit 2 with one line on stderr for bad input)."""
    import sys

    parser = argparse.ArgumentParser(prog="ddtv controller")
    add_controller_arguments(parser)
    args = parser.parse_args(argv)
    try:
        return run_controller(args)
    except InputError as err:
        print(f"ddtv: error: {err}", file=sys.stderr)
        return 2
