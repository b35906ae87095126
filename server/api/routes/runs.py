"""Runs: start, list, read, stop, events and stored series (the e-stop: ``estop``)."""

from __future__ import annotations

import math
from datetime import datetime
from typing import Annotated

import numpy as np
from fastapi import APIRouter, HTTPException, Query
from sqlalchemy import select
from sqlalchemy.orm import selectinload

from controller.vocabulary import QUEUED, EndStatus, Reason
from server.api.deps import MAX_ID, CtxDep, DbDep, Operator, RowId, Viewer
from server.db.models import (
    ACTIVE_STATES,
    RUN_STATES,
    Campaign,
    Profile,
    ProfileVersion,
    Run,
    RunEvent,
    Schedule,
    utcnow,
)
from server.db.runstore import iter_rows
from server.errors import not_found, unprocessable
from server.resolve import by_ref
from server.runs import RunCreate, create_run, run_brief, run_public
from server.schemas.base import stamp
from server.schemas.runs import RunBrief, RunEventPublic, RunPublic, RunSeries

router = APIRouter(prefix="/api", tags=["runs"])
SERIES_DEFAULT = (
    "t_s,omega_ref_rad_s,omega_act_l_rad_s,omega_act_r_rad_s,T_ref_total_Nm,T_act_total_Nm,"
    "mu_pct,slope_deg"
)


def get_run(db: DbDep, run_id: int) -> Run:
    run = db.get(Run, run_id)
    if run is None:
        raise not_found("run", run_id)
    return run


@router.post("/runs", status_code=201)
async def start_run(body: RunCreate, who: Operator, ctx: CtxDep, db: DbDep) -> RunPublic:
    """Queue a single test on a bench; it starts when the bench is free."""
    run = create_run(db, body, who.name, set(ctx.hub.links))
    db.commit()
    await ctx.hub.dispatch()
    db.refresh(run)
    return run_public(run, ctx.hub.phase(run.wire_id))


@router.get("/runs")
def list_runs(
    _: Viewer,
    ctx: CtxDep,
    db: DbDep,
    state: Annotated[str | None, Query(pattern=f"^({'|'.join(RUN_STATES)})$")] = None,
    profile: str | None = None,
    schedule: str | None = None,
    bench: Annotated[int | None, Query(ge=1, le=MAX_ID)] = None,
    campaign: Annotated[int | None, Query(ge=1, le=MAX_ID)] = None,
    since: datetime | None = None,
    until: datetime | None = None,
    limit: Annotated[int, Query(ge=1, le=1000)] = 100,
    offset: Annotated[int, Query(ge=0, le=MAX_ID)] = 0,
) -> list[RunBrief]:
    """Newest first, with filters (profile and schedule by name or id; dates ISO 8601)."""
    q = select(Run).options(
        selectinload(Run.profile_version),
        selectinload(Run.cycle),
        selectinload(Run.bench),
        selectinload(Run.campaign),
    )
    if state:
        q = q.where(Run.state == state)
    if profile:
        pid = by_ref(db, Profile, profile, "profile", field="profile").id
        q = q.join(ProfileVersion, Run.profile_version_id == ProfileVersion.id).where(
            ProfileVersion.profile_id == pid
        )
    if schedule:
        sid = by_ref(db, Schedule, schedule, "schedule", field="schedule").id
        q = q.join(Campaign, Run.campaign_id == Campaign.id).where(Campaign.schedule_id == sid)
    if bench is not None:
        q = q.where(Run.bench_id == bench)
    if campaign is not None:
        q = q.where(Run.campaign_id == campaign)
    for value, name in ((since, "since"), (until, "until")):
        if value is not None and value.tzinfo is None:
            raise unprocessable(name, "give a time zone (e.g. 2026-12-15T10:00:00Z)", "query")
    if since is not None:
        q = q.where(Run.created_at >= since)
    if until is not None:
        q = q.where(Run.created_at <= until)
    rows = db.scalars(q.order_by(Run.id.desc()).limit(limit).offset(offset))
    return [run_brief(r, ctx.hub.phase(r.wire_id)) for r in rows]


@router.get("/runs/{run_id}")
def read_run(run_id: RowId, _: Viewer, ctx: CtxDep, db: DbDep) -> RunPublic:
    run = get_run(db, run_id)
    return run_public(run, ctx.hub.phase(run.wire_id))


@router.post("/runs/{run_id}/stop", status_code=202)
async def stop_run(run_id: RowId, who: Operator, ctx: CtxDep, db: DbDep) -> RunPublic:
    """A controlled stop (reason operator). A queued run is taken off the queue."""
    run = get_run(db, run_id)
    if run.state not in ACTIVE_STATES:
        raise HTTPException(409, detail=f"run {run_id} is {run.state}")
    detail = f"operator stop by {who.name}"
    sent = await ctx.hub.stop_run(run.id, run.wire_id, run.bench_id, detail)
    if run.state == QUEUED and ctx.hub.starting.get(run.bench_id or -1) != run.wire_id:
        run.state, run.reason, run.detail, run.ended_at = (
            EndStatus.ABORTED,
            Reason.OPERATOR,
            f"{detail} before it started",
            utcnow(),
        )
    elif not sent:
        raise HTTPException(
            409, detail="the bench is offline; its worker stops the run by its lost-link policy"
        )
    db.commit()
    return run_public(run, ctx.hub.phase(run.wire_id))


@router.get("/runs/{run_id}/events")
def run_events(run_id: RowId, _: Viewer, db: DbDep) -> list[RunEventPublic]:
    get_run(db, run_id)
    rows = db.scalars(select(RunEvent).where(RunEvent.run_id == run_id).order_by(RunEvent.id))
    return [RunEventPublic(id=e.id, kind=e.kind, at=stamp(e.at), k=e.k, data=e.data) for e in rows]


@router.get("/runs/{run_id}/series")
def run_series(
    run_id: RowId,
    _: Viewer,
    ctx: CtxDep,
    db: DbDep,
    columns: Annotated[str, Query(max_length=2000)] = SERIES_DEFAULT,
    points: Annotated[int, Query(ge=10, le=200_000)] = 4000,
    t_from: float | None = None,
    t_to: float | None = None,
) -> RunSeries:
    """Stored rows for plots: rows with ``t_s`` within ``[t_from, t_to]`` (default: all),
    every ``step``-th of them so that at most ``points`` come back (the min and max of each
    bucket of ``mu_pct`` are not kept: ask for more points to see more). A time range reads
    only the chunks that hold it, and its step follows the rows in the range, not in the
    run (the console fills a live window from here when its server lost the history)."""
    run = get_run(db, run_id)
    have = list(run.columns or [])
    wanted = [c for c in columns.split(",") if c]
    unknown = [c for c in wanted if c not in have]
    if have and unknown:
        raise unprocessable(
            "columns", f"unknown column {unknown[0]!r} (known: {', '.join(have)})", "query"
        )
    if not have:
        return RunSeries(run_id=run_id, columns=wanted, step=1, total_rows=0, rows=[])
    idx = [have.index(c) for c in wanted]
    t_col = have.index("t_s")
    total = run.stored_rows
    # rows are on the sample clock, t_s = (row - k0) h (k0: the rows of a spin-up before the
    # cycle's 0, negative t_s): the range in rows, for the step and chunks
    h = 1.0 / float(run.bench_parameters.get("sample_rate_hz", 500.0))
    k0 = 0
    if (t_from is not None or t_to is not None) and total:
        head = next(iter_rows(ctx.sessions, run_id, 0, 1), None)
        if head is not None and head.shape[0] and np.isfinite(head[0, t_col]):
            k0 = max(0, -round(float(head[0, t_col]) / h))
    k_from = 0 if t_from is None else max(0, math.floor(t_from / h) + k0 - 1)
    k_to = None if t_to is None else max(k_from, math.ceil(t_to / h) + k0 + 2)
    in_range = max(0, min(total, total if k_to is None else k_to) - k_from)
    step = max(1, math.ceil(in_range / points))  # at most ``points`` rows
    out: list[np.ndarray] = []
    offset = k_from
    for block in iter_rows(ctx.sessions, run_id, k_from, k_to):
        first = (-offset) % step
        picked = block[first::step]
        offset += block.shape[0]
        if t_from is not None:
            picked = picked[picked[:, t_col] >= t_from]
        if t_to is not None:
            picked = picked[picked[:, t_col] <= t_to]
        out.append(picked[:, idx])
    rows = np.vstack(out) if out else np.empty((0, len(idx)))
    return RunSeries(
        run_id=run_id,
        columns=wanted,
        step=step,
        total_rows=total,
        rows=[[v if np.isfinite(v) else None for v in r] for r in rows.tolist()],
    )
