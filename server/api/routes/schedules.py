"""Schedules (ordered test groups with acceptance criteria) and their campaigns."""

from __future__ import annotations

from typing import Annotated, Any

from fastapi import APIRouter, Query
from fastapi.responses import FileResponse, StreamingResponse
from pydantic import BaseModel, ConfigDict, Field, field_validator
from sqlalchemy import select

from controller.data.profile import VehicleProfile
from controller.data.terrain import HARD
from controller.vocabulary import QUEUED, ControlLaw, EndStatus, Pace, Phase
from server.api.deps import MAX_ID, CtxDep, DbDep, Operator, RowId, Viewer
from server.criteria import Criterion
from server.db.models import (
    ACTIVE_STATES,
    Campaign,
    Cycle,
    Profile,
    Run,
    Schedule,
    ScheduleGroup,
    utcnow,
)
from server.db.runstore import iso
from server.errors import conflict, not_found
from server.resolve import bench_config, by_ref, current_profile_version, name_free
from server.runs import (
    PACE_PATTERN,
    campaign_record,
    check_controller,
    run_brief,
    start_schedule,
)
from server.schemas.base import file_answer, stamp
from server.schemas.runs import CriterionSpec
from server.schemas.schedules import (
    CampaignPublic,
    CampaignStarted,
    ScheduleGroupPublic,
    SchedulePublic,
)
from server.terrains import check_tracks, course_soil, resolve_terrain

router = APIRouter(prefix="/api", tags=["schedules"])
CampaignQuery = Annotated[
    int | None, Query(ge=1, le=MAX_ID, description="campaign id (default latest)")
]


class GroupIn(BaseModel):
    model_config = ConfigDict(extra="forbid")
    name: Annotated[str, Field(min_length=1, max_length=128)]
    profile: str | int
    cycle: str | int
    bench_parameters: str | dict[str, Any] = "combined"
    controller: str = ControlLaw.SPEED_TRACKING
    repetitions: Annotated[int, Field(ge=1, le=100)] = 1
    criteria: list[Criterion] = Field(default_factory=list)
    terrain: Annotated[
        str | None,
        Field(
            max_length=64,
            description="built-in terrain name or an uploaded terrain's (default hard)",
        ),
    ] = None


class ScheduleIn(BaseModel):
    model_config = ConfigDict(extra="forbid")
    name: Annotated[str, Field(min_length=1, max_length=128)]
    description: Annotated[str, Field(max_length=5000)] = ""
    groups: Annotated[list[GroupIn], Field(min_length=1, max_length=200)]


class StartIn(BaseModel):
    model_config = ConfigDict(extra="forbid")
    pace: Annotated[str, Field(pattern=PACE_PATTERN)] = Pace.REALTIME
    bench: str | int | None = None
    groups: Annotated[
        list[Annotated[int, Field(ge=1, le=200)]] | None,
        Field(
            min_length=1,
            max_length=200,
            description="1-based positions of the groups to run (in schedule order,"
            " each once); default: every group",
        ),
    ] = None

    @field_validator("groups")
    @classmethod
    def _distinct(cls, v: list[int] | None) -> list[int] | None:
        if v is not None and len(set(v)) != len(v):
            raise ValueError("must name each group at most once")
        return v


def group_public(g: ScheduleGroup) -> ScheduleGroupPublic:
    return ScheduleGroupPublic(
        id=g.id,
        position=g.position,
        name=g.name,
        profile=g.profile.name,
        profile_id=g.profile_id,
        cycle=g.cycle.name,
        cycle_id=g.cycle_id,
        duration_s=g.cycle.duration_s,
        bench_parameters=g.bench_parameters,
        controller=g.controller,
        repetitions=g.repetitions,
        criteria=[CriterionSpec.model_validate(c) for c in g.criteria],
        terrain=g.terrain or HARD,
    )


def schedule_public(s: Schedule) -> SchedulePublic:
    return SchedulePublic(
        id=s.id,
        name=s.name,
        description=s.description,
        groups=[group_public(g) for g in s.groups],
        created_at=stamp(s.created_at),
        updated_at=stamp(s.updated_at),
    )


def _groups(db: DbDep, body: ScheduleIn) -> list[ScheduleGroup]:
    out = []
    for i, g in enumerate(body.groups):
        profile = by_ref(db, Profile, g.profile, "profile", field=f"groups.{i}.profile")
        cycle = by_ref(db, Cycle, g.cycle, "cycle", field=f"groups.{i}.cycle")
        bench_config(g.bench_parameters, f"groups.{i}.bench_parameters", db)
        check_controller(g.controller, f"groups.{i}.controller")
        terrain = resolve_terrain(db, g.terrain, f"groups.{i}.terrain")
        vehicle = VehicleProfile.model_validate(current_profile_version(db, profile).data)
        soft = f"terrain {terrain.name!r}" if terrain.soft else None
        check_tracks(vehicle, soft, f"groups.{i}.terrain")
        soil = course_soil(cycle)
        check_tracks(
            vehicle, f"the course's terrain {soil!r}" if soil else None, f"groups.{i}.cycle"
        )
        out.append(
            ScheduleGroup(
                position=i,
                name=g.name,
                profile_id=profile.id,
                cycle_id=cycle.id,
                bench_parameters=g.bench_parameters,
                controller=g.controller,
                repetitions=g.repetitions,
                criteria=[c.model_dump() for c in g.criteria],
                terrain=None if terrain.name == HARD else terrain.name,
            )
        )
    return out


@router.get("/schedules")
def list_schedules(_: Viewer, db: DbDep) -> list[SchedulePublic]:
    rows = db.scalars(select(Schedule).where(Schedule.deleted_at.is_(None)).order_by(Schedule.id))
    return [schedule_public(s) for s in rows]


@router.post("/schedules", status_code=201)
def create_schedule(body: ScheduleIn, _: Operator, db: DbDep) -> SchedulePublic:
    name_free(db, Schedule, body.name, "schedule")
    schedule = Schedule(name=body.name, description=body.description)
    schedule.groups = _groups(db, body)
    db.add(schedule)
    db.flush()
    return schedule_public(schedule)


@router.get("/schedules/{ref}")
def read_schedule(ref: str, _: Viewer, db: DbDep) -> SchedulePublic:
    return schedule_public(by_ref(db, Schedule, ref, "schedule"))


@router.put("/schedules/{ref}")
def update_schedule(ref: str, body: ScheduleIn, _: Operator, db: DbDep) -> SchedulePublic:
    """Replace name, description and groups (runs already made keep their parameters)."""
    schedule = by_ref(db, Schedule, ref, "schedule")
    name_free(db, Schedule, body.name, "schedule", schedule.id)
    groups = _groups(db, body)
    schedule.name, schedule.description = body.name, body.description
    schedule.groups.clear()
    db.flush()
    schedule.groups.extend(groups)
    schedule.updated_at = utcnow()
    db.flush()
    return schedule_public(schedule)


@router.delete("/schedules/{ref}", status_code=204)
def delete_schedule(ref: str, _: Operator, db: DbDep) -> None:
    schedule = by_ref(db, Schedule, ref, "schedule")
    active = db.scalars(
        select(Run.id)
        .join(Campaign, Run.campaign_id == Campaign.id)
        .where(Campaign.schedule_id == schedule.id, Run.state.in_(ACTIVE_STATES))
    ).first()
    if active is not None:
        raise conflict("the schedule has queued or running runs")
    schedule.deleted_at = utcnow()
    schedule.name = f"{schedule.name}~deleted-{schedule.id}"


@router.post("/schedules/{ref}/start", status_code=201)
async def start(ref: str, body: StartIn, who: Operator, ctx: CtxDep, db: DbDep) -> CampaignStarted:
    """Queue every group (or the ``groups`` named) x repetition on one bench, in schedule
    order; answers the run ids."""
    schedule = by_ref(db, Schedule, ref, "schedule")
    campaign, runs = start_schedule(
        db, schedule, body.pace, body.bench, who.name, set(ctx.hub.links), body.groups
    )
    db.commit()
    await ctx.hub.dispatch()
    return CampaignStarted(campaign_id=campaign.id, run_ids=[r.id for r in runs], state=QUEUED)


def campaign_public(ctx: CtxDep, db: DbDep, c: Campaign) -> CampaignPublic:
    runs = db.scalars(select(Run).where(Run.campaign_id == c.id).order_by(Run.id)).all()
    total = sum(r.cycle.duration_s for r in runs)
    done_s = sum(r.cycle.duration_s for r in runs if r.state in tuple(EndStatus))
    running = [r for r in runs if r.state == Phase.RUNNING]
    if running:
        done_s += min(running[0].cycle.duration_s, running[0].stored_rows / 500.0)
    ended = [r for r in runs if r.ended_at is not None]
    return CampaignPublic(
        id=c.id,
        schedule_id=c.schedule_id,
        schedule=c.schedule_name,
        pace=c.pace,
        created_at=stamp(c.created_at),
        created_by=c.created_by,
        state="running" if any(r.state in ACTIVE_STATES for r in runs) else "finished",
        progress=done_s / total if total > 0 else 1.0,
        cycle_time_total_s=total,
        cycle_time_done_s=done_s,
        ended_at=iso(max(r.ended_at for r in ended if r.ended_at))
        if ended and len(ended) == len(runs)
        else None,
        runs=[run_brief(r, ctx.hub.phase(r.wire_id)) for r in runs],
    )


@router.get("/campaigns")
def list_campaigns(
    _: Viewer,
    ctx: CtxDep,
    db: DbDep,
    limit: Annotated[int, Query(ge=1, le=500)] = 50,
    schedule: Annotated[str | None, Query(max_length=128, description="name or id")] = None,
) -> list[CampaignPublic]:
    """Newest first; ``schedule`` keeps one schedule's campaigns."""
    q = select(Campaign)
    if schedule:
        q = q.where(
            Campaign.schedule_id == by_ref(db, Schedule, schedule, "schedule", "schedule").id
        )
    rows = db.scalars(q.order_by(Campaign.id.desc()).limit(limit))
    return [campaign_public(ctx, db, c) for c in rows]


@router.get("/campaigns/{campaign_id}")
def read_campaign(campaign_id: RowId, _: Viewer, ctx: CtxDep, db: DbDep) -> CampaignPublic:
    c = db.get(Campaign, campaign_id)
    if c is None:
        raise not_found("campaign", campaign_id)
    return campaign_public(ctx, db, c)


def _campaign_of(db: DbDep, ref: str, campaign: int | None) -> Campaign:
    schedule = by_ref(db, Schedule, ref, "schedule")
    query = select(Campaign).where(Campaign.schedule_id == schedule.id)
    if campaign is not None:
        query = query.where(Campaign.id == campaign)
    row = db.scalars(query.order_by(Campaign.id.desc()).limit(1)).first()
    if row is None:
        raise conflict(f"schedule {schedule.name!r} has not been started yet")
    return row


@router.get(
    "/schedules/{ref}/report.csv",
    response_class=StreamingResponse,
    responses=file_answer("text/csv", "One row per run of the campaign"),
)
def schedule_csv(
    ref: str, _: Viewer, ctx: CtxDep, db: DbDep, campaign: CampaignQuery = None
) -> StreamingResponse:
    """One row per run of the schedule's latest campaign (or ``?campaign=ID``)."""
    from server.reports.csv import campaign_csv

    record = campaign_record(ctx.sessions, db, _campaign_of(db, ref, campaign))
    name = f"campaign-{record.meta['campaign_id']}.csv"
    return StreamingResponse(
        campaign_csv(record),
        media_type="text/csv",
        headers={"Content-Disposition": f'attachment; filename="{name}"'},
    )


@router.get(
    "/schedules/{ref}/report.pdf",
    response_class=FileResponse,
    responses=file_answer("application/pdf", "The campaign report"),
)
def schedule_pdf(
    ref: str, _: Viewer, ctx: CtxDep, db: DbDep, campaign: CampaignQuery = None
) -> FileResponse:
    from server.api.routes.reports import written_file
    from server.reports.pdf import write_campaign_pdf

    record = campaign_record(ctx.sessions, db, _campaign_of(db, ref, campaign))
    name = f"campaign-{record.meta['campaign_id']}.pdf"
    return written_file(ctx, name, "application/pdf", lambda p: write_campaign_pdf(record, p))
