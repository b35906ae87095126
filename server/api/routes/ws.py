"""Websockets: controller workers (bench token) and browsers (session or API token)."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Query, WebSocket

from controller.protocol import BENCH_SOCKET_PATH
from server.api.deps import RowId, bearer, websocket_principal
from server.auth import find_token
from server.context import AppContext
from server.db.models import Bench, Run

router = APIRouter(tags=["websockets"])


def _ctx(ws: WebSocket) -> AppContext:
    ctx: AppContext = ws.app.state.ctx
    return ctx


@router.websocket(BENCH_SOCKET_PATH)
async def bench_socket(ws: WebSocket) -> None:
    """A controller worker: ``Authorization: Bearer <bench token>``, then the protocol of
    ``controller.protocol``. A bad token is refused during the handshake (HTTP 403)."""
    ctx = _ctx(ws)
    secret = bearer(ws.headers.get("authorization"))
    with ctx.sessions() as db:
        row = find_token(db, secret or "", ("bench",))
        bench = (
            db.get(Bench, row.bench_id) if row is not None and row.bench_id is not None else None
        )
        ident = (bench.id, bench.name, row.id) if bench is not None and row is not None else None
    if ident is None:
        await ws.close(1008, "bench token required")
        return
    await ws.accept()
    await ctx.hub.serve_bench(ws, *ident)


async def _browser(ws: WebSocket, topic: tuple[str, int | None], hz: float | None) -> None:
    ctx = _ctx(ws)
    with ctx.sessions() as db:
        who = websocket_principal(ws, db)
        db.commit()
        exists = True
        if topic[0] == "run":
            exists = db.get(Run, topic[1]) is not None
        elif topic[0] == "bench":
            exists = db.get(Bench, topic[1]) is not None
    # accepted, then closed with the reason: a browser sees 1008 "sign in first", which a
    # refused handshake (1006) would not tell it
    await ws.accept()
    if who is None or not who.allows("viewer"):
        await ws.close(1008, "sign in first")
        return
    if not exists:
        await ws.close(1008, f"no such {topic[0]}")
        return
    await ctx.hub.fanout.serve(ws, topic, hz, who.token_id, who.user_id)


Hz = Annotated[float | None, Query(gt=0, le=500)]


@router.websocket("/ws/runs/{run_id}")
async def run_socket(ws: WebSocket, run_id: RowId, hz: Hz = None) -> None:
    """A run's decimated telemetry (``hz``, default 50) and events; first its history."""
    await _browser(ws, ("run", run_id), hz)


@router.websocket("/ws/benches/{bench_id}")
async def bench_watch_socket(ws: WebSocket, bench_id: int, hz: Hz = None) -> None:
    """Whatever the bench runs: decimated telemetry and events."""
    await _browser(ws, ("bench", bench_id), hz)


@router.websocket("/ws/events")
async def events_socket(ws: WebSocket) -> None:
    """Every run's and bench's events (no telemetry): for the dashboard."""
    await _browser(ws, ("all", None), None)
