"""Runs: creating them (single tests and campaigns), their public form, their reports'
records, and the post-run model validation."""

from __future__ import annotations

import logging
import secrets
from typing import Any

from pydantic import BaseModel, ConfigDict, Field
from sqlalchemy import func, select
from sqlalchemy.orm import Session, sessionmaker

from controller import __version__
from controller.control.records import LAWS
from controller.data.bench import BenchConfig
from controller.data.course import parse_course_csv
from controller.data.cycle import TURN_COLUMNS, check_turns, parse_cycle_csv
from controller.data.errors import InputError
from controller.data.profile import VehicleProfile
from controller.data.rundata import RUN_FILE_COLUMNS
from controller.data.terrain import HARD
from controller.vocabulary import QUEUED, ControlLaw, EndStatus, Pace
from server.criteria import Criterion, evaluate
from server.db.models import (
    ACTIVE_STATES,
    Bench,
    Campaign,
    Cycle,
    Profile,
    Run,
    RunEvent,
    Schedule,
)
from server.db.runstore import iso, iter_rows
from server.errors import unprocessable
from server.reports.record import CampaignRecord, RunRecord
from server.resolve import bench_config, by_ref, current_profile_version
from server.schemas.base import stamp
from server.schemas.runs import CriterionOutcome, CriterionSpec, Reproduction, RunBrief, RunPublic
from server.terrains import (
    COURSE_KIND,
    RunTerrain,
    check_tracks,
    course_soil,
    resolve_terrain,
    run_terrain_name,
    start_terrain,
)

log = logging.getLogger("ddtv.runs")
WIRE_ID_BYTES = 16
"""Random bytes in a run's wire id (128 bits): a bench cannot guess another bench's run."""
PACE_PATTERN = f"^({'|'.join(Pace)})$"


class RunCreate(BaseModel):
    """``POST /api/runs``."""

    model_config = ConfigDict(extra="forbid")

    profile: str | int = Field(description="profile name or id")
    cycle: str | int = Field(description="cycle name or id")
    pace: str = Field(Pace.REALTIME, pattern=PACE_PATTERN)
    bench: str | int | None = Field(
        None, description="bench name or id (default: the only or an idle one)"
    )
    bench_parameters: str | dict[str, Any] | None = Field(
        None, description='built-in bench name, or {"base": NAME, ...fields to replace}'
    )
    controller: str = ControlLaw.SPEED_TRACKING
    initial_speed_kmh: float | None = Field(None, ge=-150, le=150, allow_inf_nan=False)
    criteria: list[Criterion] = Field(default_factory=list)
    terrain: str | dict[str, Any] | None = Field(
        None,
        description="built-in terrain name (default hard), an uploaded terrain's name, or a"
        " terrain JSON object (name, n, k_c_kn_m_n1, k_phi_kn_m_n2, cohesion_kpa,"
        " friction_angle_deg, shear_modulus_k_m)",
    )


def check_controller(name: str, field: str = "controller") -> str:
    if name not in LAWS:
        raise unprocessable(field, f"unknown controller (known: {', '.join(LAWS)})")
    return name


def pick_bench(db: Session, ref: str | int | None, connected: set[int]) -> Bench:
    """The bench named, or the only one, or a connected one with the shortest queue."""
    if ref is not None:
        return by_ref(db, Bench, ref, "bench", field="bench")
    benches = list(db.scalars(select(Bench).order_by(Bench.id)))
    if not benches:
        raise unprocessable("bench", "no bench is registered (start a controller worker)")
    if len(benches) == 1:
        return benches[0]
    online = [b for b in benches if b.id in connected] or benches
    queued = dict(
        db.execute(
            select(Run.bench_id, func.count())
            .where(Run.state.in_(ACTIVE_STATES))
            .group_by(Run.bench_id)
        ).all()
    )
    return min(online, key=lambda b: (queued.get(b.id, 0), b.id))


def new_run(
    db: Session,
    *,
    profile: Profile,
    cycle: Cycle,
    bench: Bench,
    bench_parameters: BenchConfig,
    pace: str,
    controller: str,
    created_by: str,
    initial_speed_kmh: float | None = None,
    criteria: list[dict[str, Any]] | None = None,
    campaign: Campaign | None = None,
    group_id: int | None = None,
    group_name: str | None = None,
    repetition: int | None = None,
    open_loop: str | None = None,
    terrain: RunTerrain | None = None,
    terrain_field: str = "terrain",
    cycle_field: str = "cycle",
) -> Run:
    version = current_profile_version(db, profile)
    vehicle = VehicleProfile.model_validate(version.data)
    check_turns_fit(vehicle, cycle, cycle_field)
    terrain = terrain or RunTerrain(HARD)
    if terrain.soft and cycle.kind == COURSE_KIND:
        raise unprocessable(
            terrain_field,
            f"cycle {cycle.name!r} is a course: it names its terrains row by row"
            " (leave the terrain hard)",
        )
    check_tracks(vehicle, f"terrain {terrain.name!r}" if terrain.soft else None, terrain_field)
    soil = course_soil(cycle)
    check_tracks(vehicle, f"the course's terrain {soil!r}" if soil else None, cycle_field)
    run = Run(
        wire_id="pending",
        state=QUEUED,
        bench_id=bench.id,
        profile_version_id=version.id,
        cycle_id=cycle.id,
        cycle_sha256=cycle.sha256,
        bench_parameters=bench_parameters.model_dump(mode="json"),
        controller=controller,
        pace=pace,
        initial_speed_kmh=initial_speed_kmh,
        open_loop=open_loop,
        seed=bench_parameters.seed,
        terrain=terrain.name,
        terrain_data=terrain.data,
        campaign_id=campaign.id if campaign is not None else None,
        group_id=group_id,
        group_name=group_name,
        repetition=repetition,
        criteria=criteria or [],
        created_by=created_by,
        server_software_version=__version__,
    )
    db.add(run)
    db.flush()
    run.wire_id = f"run{run.id:06d}-{secrets.token_hex(WIRE_ID_BYTES)}"
    return run


def check_turns_fit(profile: VehicleProfile, cycle: Cycle, field: str = "cycle") -> None:
    """A cycle or course that turns (a ``curvature_1_m`` column with a turn in it) needs a
    profile with steering and curvature within 2 / tread: 422 otherwise, before anything is
    queued."""
    if TURN_COLUMNS[-1].encode() not in cycle.csv.split(b"\n", 1)[0]:
        return  # no curvature column: straight
    tread = profile.steering.tread_m if profile.steering else None
    try:
        if cycle.kind == COURSE_KIND:
            check_course_turns(cycle, tread)
        else:
            check_turns(parse_cycle_csv(cycle.name, cycle.csv), tread)
    except InputError as err:
        raise unprocessable(field, f"{err.field}: {err.rule}") from None


def check_course_turns(cycle: Cycle, tread_m: float | None) -> None:
    """:func:`controller.data.cycle.check_turns` for a course: a row that turns needs a
    steering section, and |curvature| <= 2 / tread."""
    names = [t.get("name", "") for t in cycle.terrains or []]
    course = parse_course_csv(cycle.name, cycle.csv, names)
    curvature = course.curvature_1_m
    if curvature is None or not curvature.any():
        return
    if tread_m is None:
        raise InputError(
            cycle.name, "curvature_1_m", "the course turns: the profile needs a steering section"
        )
    limit = 2.0 / tread_m
    bad = abs(curvature) > limit
    if bad.any():
        raise InputError(
            cycle.name,
            "curvature_1_m",
            f"row {int(bad.argmax()) + 2}: |value| must be <= 2 / tread = {limit:.6g} 1/m",
        )


def create_run(db: Session, body: RunCreate, created_by: str, connected: set[int]) -> Run:
    profile = by_ref(db, Profile, body.profile, "profile", field="profile")
    cycle = by_ref(db, Cycle, body.cycle, "cycle", field="cycle")
    bench = pick_bench(db, body.bench, connected)
    config = bench_config(body.bench_parameters, db=db)
    check_controller(body.controller)
    terrain = resolve_terrain(db, body.terrain)
    return new_run(
        db,
        profile=profile,
        cycle=cycle,
        bench=bench,
        bench_parameters=config,
        pace=body.pace,
        controller=body.controller,
        created_by=created_by,
        initial_speed_kmh=body.initial_speed_kmh,
        criteria=[c.model_dump() for c in body.criteria],
        terrain=terrain,
    )


def start_schedule(
    db: Session,
    schedule: Schedule,
    pace: str,
    bench_ref: str | int | None,
    created_by: str,
    connected: set[int],
    only: list[int] | None = None,
) -> tuple[Campaign, list[Run]]:
    """A campaign of the schedule's groups (``only``: their 1-based positions, default all)
    x repetitions, queued in schedule order on one bench."""
    if not schedule.groups:
        raise unprocessable("schedule", "has no groups")
    for i, n in enumerate(only or []):
        if n > len(schedule.groups):
            raise unprocessable(
                f"groups.{i}", f"there is no group {n}: the schedule has {len(schedule.groups)}"
            )
    picked = [(i, g) for i, g in enumerate(schedule.groups) if only is None or i + 1 in only]
    bench = pick_bench(db, bench_ref, connected)
    configs = [
        bench_config(g.bench_parameters, f"groups.{i}.bench_parameters", db) for i, g in picked
    ]
    campaign = Campaign(
        schedule_id=schedule.id,
        schedule_name=schedule.name,
        pace=pace,
        bench_id=bench.id,
        created_by=created_by,
    )
    db.add(campaign)
    db.flush()
    runs = []
    terrains = [resolve_terrain(db, g.terrain, f"groups.{i}.terrain") for i, g in picked]
    for (i, group), config, terrain in zip(picked, configs, terrains, strict=True):
        profile = db.get(Profile, group.profile_id)
        if profile is None or profile.deleted_at is not None:
            raise unprocessable("schedule", f"group {group.name!r}: its profile was deleted")
        for rep in range(1, group.repetitions + 1):
            runs.append(
                new_run(
                    db,
                    profile=profile,
                    cycle=group.cycle,
                    bench=bench,
                    bench_parameters=config,
                    pace=pace,
                    controller=group.controller,
                    created_by=created_by,
                    criteria=group.criteria,
                    campaign=campaign,
                    group_id=group.id,
                    group_name=group.name,
                    repetition=rep,
                    terrain=terrain,
                    terrain_field=f"groups.{i}.terrain",
                    cycle_field=f"groups.{i}.cycle",
                )
            )
    return campaign, runs


# --- public form ---------------------------------------------------------------------


def run_brief(run: Run, phase: str | None = None) -> RunBrief:
    """The run as lists show it (``phase``: the hub's, while it runs)."""
    version = run.profile_version
    completed = run.state == EndStatus.COMPLETED
    results = evaluate(run.criteria, run.summary) if completed else []
    verdict = None
    if run.criteria and run.state in tuple(EndStatus):
        verdict = completed and all(r.passed for r in results)
    criteria: list[CriterionOutcome | CriterionSpec] = (
        [CriterionOutcome(**r.__dict__) for r in results]
        if results
        else [CriterionSpec.model_validate(c) for c in run.criteria]
    )
    mu = (run.summary or {}).get("mu")
    return RunBrief(
        id=run.id,
        wire_id=run.wire_id,
        state=run.state,
        phase=phase or run.state,
        reason=run.reason,
        detail=run.detail,
        bench=run.bench.name if run.bench is not None else None,
        bench_id=run.bench_id,
        profile=version.data.get("name"),
        profile_id=version.profile_id,
        profile_version=version.version,
        cycle=run.cycle.name,
        cycle_id=run.cycle_id,
        cycle_sha256=run.cycle_sha256,
        duration_s=run.cycle.duration_s,
        controller=run.controller,
        pace=run.pace,
        open_loop=run.open_loop,
        seed=run.seed,
        terrain=run_terrain_name(run),
        campaign_id=run.campaign_id,
        schedule=run.campaign.schedule_name if run.campaign is not None else None,
        group=run.group_name,
        repetition=run.repetition,
        created_by=run.created_by,
        created_at=stamp(run.created_at),
        started_at=iso(run.started_at),
        ended_at=iso(run.ended_at),
        samples=run.samples,
        stored_rows=run.stored_rows,
        safe_state=run.safe_state,
        passed=verdict,
        criteria=criteria,
        mu={k: mu[k] for k in ("raw", "filtered") if k in mu} if mu else None,
    )


def run_public(run: Run, phase: str | None = None) -> RunPublic:
    """The run as the API shows it: :func:`run_brief` with its analysis and reproduction."""
    return RunPublic(
        **dict(run_brief(run, phase)),
        summary=run.summary,
        validation=run.validation,
        loop_stats=run.loop_stats,
        reproduction=reproduction(run),
    )


def reproduction(run: Run) -> Reproduction:
    """What reproduces the run: ``ddtv simulate`` can rerun it from these."""
    return Reproduction(
        profile=run.profile_version.data,
        profile_version=run.profile_version.version,
        cycle=run.cycle.name,
        cycle_sha256=run.cycle_sha256,
        bench_parameters=run.bench_parameters,
        controller=run.controller,
        pace=run.pace,
        initial_speed_kmh=run.initial_speed_kmh,
        open_loop=run.open_loop,
        seed=run.seed,
        **start_terrain(run),
        server_software_version=run.server_software_version,
        worker_software_version=run.worker_software_version,
    )


# --- report records ------------------------------------------------------------------


def run_record(sessions: sessionmaker[Session], db: Session, run: Run) -> RunRecord:
    alarms = [
        e.data
        for e in db.scalars(
            select(RunEvent)
            .where(RunEvent.run_id == run.id, RunEvent.kind == "alarm")
            .order_by(RunEvent.id)
        )
    ]
    meta = {
        "run_id": run.id,
        "wire_id": run.wire_id,
        "state": run.state,
        "reason": run.reason,
        "detail": run.detail,
        "bench_name": run.bench.name if run.bench is not None else None,
        "pace": run.pace,
        "controller": run.controller,
        "profile_name": run.profile_version.data.get("name"),
        "profile_version": run.profile_version.version,
        "cycle_name": run.cycle.name,
        "cycle_sha256": run.cycle_sha256,
        "open_loop": run.open_loop,
        "seed": run.seed,
        "terrain": run_terrain_name(run),
        "server_software_version": run.server_software_version,
        "worker_software_version": run.worker_software_version,
        "created_at": iso(run.created_at),
        "started_at": iso(run.started_at),
        "ended_at": iso(run.ended_at),
        "samples": run.samples,
        "stored_rows": run.stored_rows,
        "schedule_name": run.campaign.schedule_name if run.campaign is not None else None,
        "group_name": run.group_name,
        "repetition": run.repetition,
    }
    run_id = run.id
    return RunRecord(
        meta=meta,
        profile=run.profile_version.data,
        bench=run.bench_parameters,
        summary=run.summary or {},
        columns=tuple(run.columns or RUN_FILE_COLUMNS),  # no data stored: no rows to read
        chunks=lambda: iter_rows(sessions, run_id),
        validation=run.validation,
        loop_stats=run.loop_stats,
        alarms=alarms,
        criteria=evaluate(run.criteria, run.summary) if run.criteria else [],
    )


def campaign_record(
    sessions: sessionmaker[Session], db: Session, campaign: Campaign
) -> CampaignRecord:
    runs = db.scalars(select(Run).where(Run.campaign_id == campaign.id).order_by(Run.id)).all()
    meta = {
        "campaign_id": campaign.id,
        "schedule_id": campaign.schedule_id,
        "schedule_name": campaign.schedule_name,
        "pace": campaign.pace,
        "bench_name": runs[0].bench.name if runs and runs[0].bench is not None else None,
        "created_at": iso(campaign.created_at),
        "created_by": campaign.created_by,
    }
    return CampaignRecord(meta=meta, runs=[run_record(sessions, db, r) for r in runs])


# --- post-run validation (Section 6.2) -----------------------------------------------


def compute_validation(sessions: sessionmaker[Session], run_id: int) -> None:
    """Replay the run's measured drive torques through the bench model and store the fit."""
    from server.reports.validation import validate_run

    with sessions() as db:
        run = db.get(Run, run_id)
        if run is None or run.stored_rows < 2 or run.columns is None or run.open_loop:
            return  # an identification experiment replays no drive torque through a model
        profile = VehicleProfile.model_validate(run.profile_version.data)
        bench = BenchConfig.model_validate(run.bench_parameters)
        columns = list(run.columns)
        law = run.controller
    try:
        result = validate_run(profile, bench, lambda: iter_rows(sessions, run_id), columns, law)
        doc: dict[str, Any] = result.as_dict()
    except Exception as err:
        log.exception("run %d: model validation failed", run_id)
        doc = {"status": "failed", "error": str(err)}
    with sessions() as db, db.begin():
        run = db.get(Run, run_id)
        if run is not None:
            run.validation = doc
