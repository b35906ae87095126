"""The emergency stop: ``POST /api/estop``, allowed to every signed-in user.

Nothing on its way to the benches is shared with the rest of the server: the caller comes
from the in-memory token cache (``estop_principal``), the orders go to every connected bench
at once (:meth:`server.hub.Hub.estop_all`), and only then is anything written: the queued
runs cancelled and the order recorded on each run under way, on the e-stop's own thread.
The answer says per bench whether the bench confirmed (with the time) or NOT.
"""

from __future__ import annotations

import asyncio
import logging
import time
from typing import Any

from fastapi import APIRouter, Request, Response
from pydantic import BaseModel
from sqlalchemy import select

from controller.vocabulary import QUEUED, EndStatus, Phase, Reason
from server.api.deps import EStopCaller
from server.context import AppContext
from server.db.base import transaction
from server.db.models import Run, utcnow
from server.db.runstore import add_event, iso
from server.hub.estop import ESTOP_CONFIRM_TIMEOUT_S, Order, OrderState

router = APIRouter(prefix="/api", tags=["runs"])
log = logging.getLogger("ddtv.server")


class BenchEStop(BaseModel):
    """One bench's e-stop order and whether the bench confirmed it."""

    bench: str
    bench_id: int
    order_id: str
    confirmed: bool
    confirmed_at: str | None
    """When the confirmation arrived (ISO 8601, UTC)."""
    latency_ms: float | None
    """From the request to the bench's confirmation."""
    outcome: str | None
    """The bench's word: ``estop`` (its loop is in the e-stop), ``at rest``, ``ended``, ``idle``."""
    run_id: int | None
    """The run the bench e-stopped (server id)."""
    why_not: str | None
    """Why it is not confirmed: not connected, no answer in time, an older worker."""


class EStopAnswer(BaseModel):
    estopped_benches: list[str]
    """The benches that confirmed."""
    unreachable_benches: list[str]
    """The benches that did NOT confirm (each keeps its order until it does)."""
    running_runs: list[int]
    cancelled_runs: list[int]
    all_confirmed: bool
    benches: list[BenchEStop]


@router.post("/estop")
async def estop(request: Request, response: Response, who: EStopCaller) -> EStopAnswer:
    """Emergency stop of every bench (whatever it runs) and of the queue: the answer comes
    once every bench confirmed or ``ESTOP_CONFIRM_TIMEOUT_S`` (2 s) passed. Its
    ``Server-Timing`` header says how long the orders took to go out and be confirmed
    (``orders``) and how much longer the queue's cancellation took (``queue``)."""
    ctx: AppContext = request.app.state.ctx
    hub = ctx.hub
    detail = f"e-stop by {who.name}"
    t0 = time.perf_counter()
    loop = asyncio.get_running_loop()
    with hub.hold_dispatch():
        orders = await hub.send_estops(detail)
        # the queue is cancelled on the e-stop's own thread while the benches confirm
        starting = set(hub.starting.values())
        cancelling = loop.run_in_executor(ctx.estop_lookups, _cancel_queue, ctx, detail, starting)
        await hub.confirmations(orders)
        t1 = time.perf_counter()
        running, cancelled = await cancelling
    t2 = time.perf_counter()
    benches = [_bench_answer(ctx, o) for o in orders]
    # the record of each order on the runs under way: after the answer, on the same thread
    loop.run_in_executor(ctx.estop_lookups, _record, ctx, detail, running, benches)
    response.headers["Server-Timing"] = (
        f"orders;dur={1000 * (t1 - t0):.1f}, queue;dur={1000 * (t2 - t1):.1f}"
    )
    confirmed = [b.bench for b in benches if b.confirmed]
    return EStopAnswer(
        estopped_benches=confirmed,
        unreachable_benches=[b.bench for b in benches if not b.confirmed],
        running_runs=running,
        cancelled_runs=cancelled,
        all_confirmed=len(confirmed) == len(benches),
        benches=benches,
    )


def _bench_answer(ctx: AppContext, order: Order) -> BenchEStop:
    ack = order.ack
    run = ctx.hub.ingests.get(ack.run_id) if ack is not None and ack.run_id else None
    why = None
    if order.state is OrderState.UNCONFIRMABLE:
        why = "sent; its worker (protocol 3) cannot confirm"
    elif order.state is OrderState.PENDING:
        why = (
            f"no answer within {ESTOP_CONFIRM_TIMEOUT_S:g} s"
            if order.sends
            else "not connected: sent as it reconnects"
        )
    latency = order.latency_s
    return BenchEStop(
        bench=order.bench_name,
        bench_id=order.bench_id,
        order_id=order.order_id,
        confirmed=order.state is OrderState.CONFIRMED,
        confirmed_at=iso(order.confirmed_wall) if order.confirmed_wall else None,
        latency_ms=round(1000 * latency, 3) if latency is not None else None,
        outcome=ack.outcome if ack is not None else None,
        run_id=run.run_id if run is not None else None,
        why_not=why,
    )


def _cancel_queue(ctx: AppContext, detail: str, starting: set[str]) -> tuple[list[int], list[int]]:
    """The runs under way, and the queued runs cancelled (but those whose start is on the
    way: the bench's e-stop ends them)."""
    with transaction(ctx.sessions) as db:
        running = [r.id for r in db.scalars(select(Run).where(Run.state == Phase.RUNNING))]
        cancelled = []
        for run in db.scalars(select(Run).where(Run.state == QUEUED)):
            if run.wire_id in starting:
                continue
            run.state, run.reason, run.detail, run.ended_at = (
                EndStatus.ABORTED,
                Reason.ESTOP,
                f"{detail} before it started",
                utcnow(),
            )
            cancelled.append(run.id)
        return running, cancelled


def _record(ctx: AppContext, detail: str, running: list[int], benches: list[BenchEStop]) -> None:
    """Each order, with its bench's confirmation, on the runs under way (event ``estop``)."""
    try:
        with transaction(ctx.sessions) as db:
            for run in db.scalars(select(Run).where(Run.id.in_(running))):
                answer = next((b for b in benches if b.bench_id == run.bench_id), None)
                doc: dict[str, Any] = {"detail": detail}
                if answer is not None:
                    doc |= answer.model_dump(include={"order_id", "confirmed", "confirmed_at"})
                    doc |= answer.model_dump(include={"latency_ms", "outcome", "why_not"})
                add_event(db, run.id, "estop", None, doc)
    except Exception:  # the e-stop has been answered; the record is its log's
        log.exception("recording the e-stop on runs %s failed", running)
