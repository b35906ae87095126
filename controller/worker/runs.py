"""The runs of a controller worker: one at a time, each in its own thread, kept until the
server holds all of it.

A ``start`` from the server becomes a :class:`~controller.rt.engine.RunEngine` in a thread of
its own (the event loop only talks), with its authoritative record in
``<runs-dir>/<run_id>/`` (``run.csv``, ``meta.json``, ``summary.json``, ``loop_stats.json``,
the CAN log). The run's telemetry goes to its :class:`~controller.worker.outbox.Outbox`; its
phase changes, alarms and end become messages queued for the server. A run is forgotten once
the server has acknowledged its every batch and its end.
"""

from __future__ import annotations

import asyncio
import contextlib
import functools
import logging
import threading
import time
from collections import deque
from collections.abc import Callable, Iterator, Mapping
from pathlib import Path
from typing import Any, Literal, cast

from pydantic import ValidationError

from controller.jsonsafe import json_safe
from controller.protocol import (
    REASONS,
    Ack,
    Alarm,
    EStop,
    EStopAck,
    EStopOutcome,
    LoopStatsMsg,
    Message,
    RunEnd,
    RunState,
    Start,
    Stop,
)
from controller.protocol import EndStatus as EndStatusName
from controller.protocol import Reason as ReasonName
from controller.rt.engine import Outcome, RunEngine
from controller.vocabulary import EndStatus, Phase, Reason
from controller.worker.outbox import Outbox
from controller.worker.run_file import RunFileReader
from controller.worker.start import BackendFactory, engine_for

log = logging.getLogger("ddtv.worker")

Request = Literal["stop", "estop"]
"""What the server (or the worker) asks of a run: a controlled stop or an e-stop."""

ESTOP_CONFIRMED: dict[object, EStopOutcome] = {
    Phase.ESTOP: "estop",
    Phase.SETTLING: "at rest",
    Phase.SAFE: "at rest",
}
"""The run phases in which an e-stop order is confirmed, and what the confirmation says."""
EVENT_QUEUE = 1000
"""Messages (phase changes, alarms, loop statistics) a run keeps for the server, at most."""
KEEP_OUTCOMES = 50
"""Runs whose outcomes the worker remembers."""
THREAD_JOIN_S = 5.0
"""How long an ended run's thread is waited for (s); it has handed over its outcome."""
SHUTDOWN_POLL_S = 0.05
"""How often a shutdown looks whether the e-stopped run has reached its safe state (s)."""


class Run:
    """One run the worker knows of: going on, or ended with data or its end not yet
    acknowledged by the server."""

    def __init__(self, run_id: str, out_dir: Path, outbox: Outbox) -> None:
        self.run_id = run_id
        self.out_dir = out_dir
        self.outbox = outbox
        self.lock = threading.Lock()
        self.engine: RunEngine | None = None
        self.pending: tuple[Request, str, str] | None = None  # request before the engine exists
        self.thread: threading.Thread | None = None
        self.events: deque[Message] = deque(maxlen=EVENT_QUEUE)
        """Messages for the server, oldest first."""
        self.end: RunEnd | None = None
        self.end_sent_on: int | None = None
        """The connection the end went out on."""
        self.end_acked = False
        self.done = False
        self.link_stop_requested = False
        self.reader = RunFileReader(out_dir / "run.csv")
        self.estop_orders: list[str] = []
        """E-stop orders taken and not yet confirmed: their ids (the loop has not said it is
        in its e-stop yet)."""

    def request(self, kind: Request, reason: str, detail: str) -> None:
        """``stop`` or ``estop``, now or as soon as the engine exists."""
        with self.lock:
            engine = self.engine
            if engine is None:
                if self.pending is None or kind == "estop":
                    self.pending = (kind, reason, detail)
                return
        _apply(engine, kind, reason, detail)


def _apply(engine: RunEngine, kind: Request, reason: str, detail: str) -> None:
    if kind == "estop":
        engine.request_estop(reason, detail)
    else:
        engine.request_stop(reason, detail)


def _reason(value: object) -> ReasonName | None:
    """The engine's reason in the protocol's vocabulary (anything unknown is a fault)."""
    if value is None:
        return None
    return cast(ReasonName, value) if value in REASONS else Reason.FAULT.value


def _end_status(status: str) -> EndStatusName:
    """The engine's end status in the protocol's vocabulary (anything unknown failed)."""
    if status == EndStatus.COMPLETED:
        return EndStatus.COMPLETED.value
    if status == EndStatus.ABORTED:
        return EndStatus.ABORTED.value
    return EndStatus.FAILED.value


class Runs(Mapping[str, Run]):
    """The runs a worker knows of, by run id, oldest first: going on (:attr:`active`, at
    most one) or not yet fully delivered.

    Everything here runs in the worker's event loop but the run threads, which hand over
    through :meth:`_call`. ``on_change()`` (in the event loop) is told whenever there is
    something new for the server. Each run's outbox holds at most ``outbox_limit`` batches
    in memory; its CAN log is ``can_log_name`` in its directory (None: no CAN log).
    """

    def __init__(
        self,
        runs_dir: Path,
        on_change: Callable[[], None],
        *,
        outbox_limit: int,
        can_log_name: str | None,
    ) -> None:
        self.runs_dir = runs_dir
        self.outbox_limit = outbox_limit
        self.can_log_name = can_log_name
        self.active: Run | None = None
        self.outcomes: dict[str, Outcome] = {}
        """Outcomes of the last runs, by run id."""
        self.estop_acks: deque[EStopAck] = deque(maxlen=EVENT_QUEUE)
        """Confirmations of e-stop orders for the server: sent before anything else."""
        self._on_change = on_change
        self._runs: dict[str, Run] = {}
        self._loop: asyncio.AbstractEventLoop | None = None
        self._backend_factory: BackendFactory | None = None
        self._capabilities: Mapping[str, Any] = {}

    def __getitem__(self, run_id: str) -> Run:
        return self._runs[run_id]

    def __iter__(self) -> Iterator[str]:
        return iter(self._runs)

    def __len__(self) -> int:
        return len(self._runs)

    def bind(
        self,
        loop: asyncio.AbstractEventLoop,
        backend_factory: BackendFactory,
        capabilities: Mapping[str, Any],
    ) -> None:
        """Runs from now on: their threads report to ``loop``, each runs on a backend from
        ``backend_factory``, at one of the ``paces`` of the bench's ``capabilities``."""
        self._loop = loop
        self._backend_factory = backend_factory
        self._capabilities = capabilities

    def named(self, conn: int) -> Run | None:
        """The run a heartbeat or hello on connection ``conn`` names: the one going on, else
        the oldest whose end has not been sent on ``conn`` yet. The server gives a run its
        bench no longer names ``rejoin_grace_s`` before it ends it with a lost link, so a run
        that has ended here is named until its last message is on its way."""
        if self.active is not None:
            return self.active
        for run in self._runs.values():
            if run.end_sent_on != conn:
                return run
        return None

    # --- what the server asks ------------------------------------------------------------

    def start(self, msg: Start) -> RunState | None:
        """Start the run ``msg`` asks for; the refusal to send back if it cannot start."""
        if msg.run_id in self._runs:
            log.warning("start for run %s, which this worker already has: ignored", msg.run_id)
            return None
        if self.active is not None:
            return RunState(run_id=msg.run_id, state=EndStatus.FAILED.value, detail="bench busy")
        out_dir = self.runs_dir / msg.run_id
        if out_dir.exists():
            return RunState(
                run_id=msg.run_id,
                state=EndStatus.FAILED.value,
                detail=f"run directory {out_dir} already exists on the worker",
            )
        for older in self._runs.values():
            older.outbox.spill_all()  # finished: their rows are on disk; keep memory bounded
        run = Run(msg.run_id, out_dir, Outbox(self.outbox_limit, self._on_change_threadsafe))
        self._runs[msg.run_id] = run
        self.active = run
        run.thread = threading.Thread(
            target=self._run_thread, args=(run, msg), name=f"ddtv-run-{msg.run_id}"
        )
        run.thread.start()
        log.info("run %s started", msg.run_id)
        return None

    def stop(self, msg: Stop) -> None:
        run = self.active
        if run is not None and run.run_id == msg.run_id:
            run.request("stop", msg.reason, msg.detail)
        else:
            log.warning("stop for run %s, which is not running: ignored", msg.run_id)

    def estop(self, msg: EStop) -> None:
        """E-stop the run going on; an order (``order_id``) is confirmed once the loop says
        it is in its e-stop (or at rest, or the run ended), at once when no run goes on."""
        run = self.active
        if run is not None and msg.run_id in (None, run.run_id):
            run.request("estop", msg.reason, msg.detail)
            if msg.order_id is None:
                return
            engine = run.engine
            phase = engine.phase if engine is not None else None
            if phase in ESTOP_CONFIRMED:
                self._confirm(msg.order_id, run.run_id, ESTOP_CONFIRMED[phase])
            else:
                run.estop_orders.append(msg.order_id)
            return
        log.warning("e-stop for run %s, which is not running: nothing to stop", msg.run_id)
        if msg.order_id is not None:
            self._confirm(msg.order_id, None, "idle")

    def _confirm(self, order_id: str, run_id: str | None, outcome: EStopOutcome) -> None:
        self.estop_acks.append(
            EStopAck(order_id=order_id, run_id=run_id, outcome=outcome, time=time.time())
        )
        log.warning("e-stop order %s confirmed: %s", order_id, outcome)
        self._on_change()

    def _confirm_orders(self, run: Run, outcome: EStopOutcome) -> None:
        orders, run.estop_orders = run.estop_orders, []
        for order_id in orders:
            self._confirm(order_id, run.run_id, outcome)

    def ack(self, msg: Ack) -> None:
        """The server holds the run's batches up to ``msg.seq`` (and its end if ``ended``)."""
        run = self._runs.get(msg.run_id)
        if run is None:
            return
        run.outbox.ack(msg.seq)
        if msg.ended and run.end_sent_on is not None:
            run.end_acked = True
        if run.done and run.end_acked and run.outbox.complete and not run.events:
            self._runs.pop(run.run_id, None)
            run.reader.close()
            log.info("run %s delivered", run.run_id)

    async def shutdown(self) -> None:
        """Serving ends: e-stop a run that goes on and wait for its safe state."""
        run = self.active
        if run is None or run.thread is None:
            return
        log.warning("worker stopping during run %s: e-stop", run.run_id)
        run.request("estop", Reason.ESTOP, "worker shut down")
        while run.thread.is_alive():
            await asyncio.sleep(SHUTDOWN_POLL_S)
        await asyncio.sleep(0)  # let the run's end be recorded

    # --- the run's thread ----------------------------------------------------------------

    def _call(self, fn: Callable[..., object], *args: Any) -> None:
        """Run ``fn(*args)`` in the event loop (from any thread)."""
        loop = self._loop
        if loop is None:
            return
        with contextlib.suppress(RuntimeError):  # the loop is closed: nobody to tell
            loop.call_soon_threadsafe(fn, *args)

    def _on_change_threadsafe(self) -> None:
        self._call(self._on_change)

    def _run_thread(self, run: Run, msg: Start) -> None:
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
        self._call(self._queue_state, run, {"phase": Phase.RUNNING, "reason": None, "k": 0})
        try:
            outcome = engine.run()
        except Exception as err:
            log.exception("run %s failed", run.run_id)
            with contextlib.suppress(Exception):
                engine.backend.close()
            self._call(self._run_failed, run, f"run failed: {err!r}", engine.k, False)
            return
        self._call(self._run_finished, run, outcome)

    def _build(self, run: Run, msg: Start) -> RunEngine:
        assert self._backend_factory is not None
        return engine_for(
            msg,
            run.out_dir,
            self._backend_factory,
            paces=self._capabilities.get("paces"),
            can_log_name=self.can_log_name,
            on_rows=run.outbox.put,
            on_event=functools.partial(self._on_engine_event, run),
        )

    def _on_engine_event(self, run: Run, kind: str, data: dict[str, Any]) -> None:
        """From the control loop's thread: hand over, nothing else."""
        if kind == "state":
            self._call(self._queue_state, run, dict(data))
        elif kind == "alarm":
            self._call(self._queue_alarm, run, dict(data))

    # --- in the event loop: messages for the server --------------------------------------

    def _queue_state(self, run: Run, data: dict[str, Any]) -> None:
        outcome = ESTOP_CONFIRMED.get(data.get("phase"))
        if outcome is not None and run.estop_orders:
            self._confirm_orders(run, outcome)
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
        self._on_change()

    def _queue_alarm(self, run: Run, data: dict[str, Any]) -> None:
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
        self._on_change()

    def _run_failed(self, run: Run, detail: str, samples: int, safe_state: bool) -> None:
        run.outbox.close()
        failed: EndStatusName = EndStatus.FAILED.value
        run.events.append(RunState(run_id=run.run_id, state=failed, detail=detail, k=samples))
        run.end = RunEnd(
            run_id=run.run_id,
            status=failed,
            detail=detail,
            samples=samples,
            safe_state=safe_state,
            batches=run.outbox.next_seq,
        )
        self._ended(run)

    def _run_finished(self, run: Run, outcome: Outcome) -> None:
        run.outbox.close()
        self.outcomes[run.run_id] = outcome
        while len(self.outcomes) > KEEP_OUTCOMES:
            del self.outcomes[next(iter(self.outcomes))]
        state = _end_status(outcome.status)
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

    def _ended(self, run: Run) -> None:
        if run.estop_orders:
            self._confirm_orders(run, "ended")
        run.done = True
        if self.active is run:
            self.active = None
        if run.thread is not None:
            run.thread.join(timeout=THREAD_JOIN_S)
        self._on_change()
