"""Benches: the controller workers, their state, capabilities, heartbeat and loop statistics."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Request
from pydantic import BaseModel, ConfigDict, Field
from sqlalchemy import select, update
from sqlalchemy.orm import Session
from starlette.concurrency import run_in_threadpool

from controller.vocabulary import QUEUED, EndStatus, Reason
from server.api.deps import Admin, CtxDep, DbDep, Viewer
from server.auth import new_token
from server.context import AppContext
from server.db.models import ACTIVE_STATES, Bench, Run, Token
from server.db.runstore import iso
from server.errors import conflict
from server.resolve import by_ref, name_free
from server.schemas.benches import BenchPublic, BenchToken, BenchWithToken
from server.uploads import (
    BENCH_JSON_MAX_BYTES,
    BODY_RESPONSES,
    end_read_transaction,
    json_body,
    json_openapi,
)

router = APIRouter(prefix="/api", tags=["benches"])


class BenchCreate(BaseModel):
    model_config = ConfigDict(extra="forbid")
    name: Annotated[
        str, Field(min_length=1, max_length=128, pattern=r"^[A-Za-z0-9][A-Za-z0-9._-]*$")
    ]
    description: Annotated[str, Field(max_length=2000)] = ""


def bench_public(ctx: AppContext, db: DbDep, bench: Bench) -> BenchPublic:
    hub = ctx.hub
    active = hub.active_run(bench.id)
    state = hub.bench_state(bench.id)
    if state == "idle":
        last = db.scalars(
            select(Run)
            .where(Run.bench_id == bench.id, Run.state.in_(tuple(EndStatus)))
            .order_by(Run.ended_at.desc())
            .limit(1)
        ).first()
        if last is not None and last.reason == Reason.FAULT:
            state = "fault"
    queued = db.scalars(
        select(Run.id).where(Run.bench_id == bench.id, Run.state == QUEUED).order_by(Run.id)
    ).all()
    return BenchPublic(
        id=bench.id,
        name=bench.name,
        description=bench.description,
        local=bench.local,
        state=state,
        connected=hub.connected(bench.id),
        current_run=active.run_id if active is not None else None,
        queued_runs=list(queued),
        capabilities=bench.capabilities,
        software_version=bench.software_version,
        last_heartbeat_at=iso(bench.last_heartbeat_at),
        loop_stats=bench.loop_stats,
        refused_messages=hub.refused_by_bench.get(bench.id, 0),
        pending_estops=len(hub.orders.pending(bench.id)),
    )


@router.get("/benches")
def list_benches(_: Viewer, ctx: CtxDep, db: DbDep) -> list[BenchPublic]:
    return [bench_public(ctx, db, b) for b in db.scalars(select(Bench).order_by(Bench.id))]


@router.get("/benches/{ref}")
def read_bench(ref: str, _: Viewer, ctx: CtxDep, db: DbDep) -> BenchPublic:
    return bench_public(ctx, db, by_ref(db, Bench, ref, "bench"))


@router.post(
    "/benches",
    status_code=201,
    openapi_extra=json_openapi(BenchCreate),
    responses=BODY_RESPONSES,
)
async def create_bench(_: Admin, ctx: CtxDep, db: DbDep, request: Request) -> BenchWithToken:
    """Register a bench (``BenchCreate``); the answer carries its token (shown once) for
    ``ddtv controller``. The role is checked before the body is read."""
    await end_read_transaction(db)
    body = await json_body(request, BenchCreate, BENCH_JSON_MAX_BYTES, "bench JSON")
    return await run_in_threadpool(_create_bench, ctx, db, body)


def _create_bench(ctx: AppContext, db: Session, body: BenchCreate) -> BenchWithToken:
    name_free(db, Bench, body.name, "bench")
    bench = Bench(name=body.name, description=body.description)
    db.add(bench)
    db.flush()
    secret, _row = new_token(db, "bench", "bench", name=f"bench {bench.name}", bench_id=bench.id)
    return BenchWithToken(**dict(bench_public(ctx, db, bench)), token=secret)


@router.post("/benches/{ref}/token", status_code=201)
def renew_bench_token(ref: str, _: Admin, ctx: CtxDep, db: DbDep) -> BenchToken:
    """A new token for the bench; its older tokens stop working, and its worker's link
    (opened with one of them) is closed: it reconnects with the new token."""
    bench = by_ref(db, Bench, ref, "bench")
    db.execute(
        update(Token).where(Token.bench_id == bench.id, Token.kind == "bench").values(revoked=True)
    )
    secret, _row = new_token(db, "bench", "bench", name=f"bench {bench.name}", bench_id=bench.id)
    db.commit()
    ctx.drop_credentials(bench_ids=[bench.id])
    return BenchToken(id=bench.id, name=bench.name, token=secret)


@router.delete("/benches/{ref}", status_code=204)
def delete_bench(ref: str, _: Admin, ctx: CtxDep, db: DbDep) -> None:
    bench = by_ref(db, Bench, ref, "bench")
    if ctx.hub.connected(bench.id):
        raise conflict("the bench is connected: stop its worker first")
    if db.scalars(
        select(Run.id).where(Run.bench_id == bench.id, Run.state.in_(ACTIVE_STATES))
    ).first():
        raise conflict("the bench has queued or running runs")
    db.delete(bench)
