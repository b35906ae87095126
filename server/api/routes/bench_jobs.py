"""Identification and verification jobs on a bench, and the stored bench parameter sets
(issue 12; ``server.jobs``).

``POST /api/benches/{ref}/identify`` and ``POST /api/benches/{ref}/verify`` answer 201 with
the job's id; ``GET /api/jobs/{id}`` is the job (its result once done),
``GET /api/benches/{ref}/verifications`` the bench's verification history with when the
next daily check and full verification are due, ``GET /api/bench-parameters`` the stored
parameter sets (an identification's model among them) with their versions,
``GET /api/jobs/{id}/certificate.pdf`` a completed verification's certificate.
"""

from __future__ import annotations

from datetime import datetime
from typing import Annotated, Any

from fastapi import APIRouter
from fastapi.responses import FileResponse
from pydantic import BaseModel, ConfigDict, Field
from sqlalchemy import select

from controller.control.records import LAWS
from controller.vocabulary import ControlLaw
from server.api.deps import CtxDep, DbDep, Operator, RowId, Viewer
from server.api.routes.reports import written_file
from server.db.models import (
    Bench,
    BenchJob,
    BenchParameterSet,
    BenchParameterVersion,
    JobKind,
    JobState,
)
from server.db.runstore import iso
from server.errors import conflict, not_found, unprocessable
from server.jobs import DAILY_DUE, FULL_DUE
from server.resolve import bench_config, by_ref
from server.schemas.base import file_answer, stamp
from server.schemas.benches import (
    JobPublic,
    JobQueued,
    ParameterSetPublic,
    ParameterVersionPublic,
    Verifications,
)

router = APIRouter(prefix="/api", tags=["bench jobs"])

Parameters = str | dict[str, Any] | None


class IdentifyIn(BaseModel):
    model_config = ConfigDict(extra="forbid")
    bench_parameters: Parameters = Field(
        None, description="the simulated bench's plant (default: combined)"
    )


class VerifyIn(BaseModel):
    model_config = ConfigDict(extra="forbid")
    profile: Annotated[str, Field(min_length=1, max_length=128)]
    bench_parameters: Parameters = Field(
        None, description="plant and model (default: combined; an identified set by name)"
    )
    controller: str = ControlLaw.SPEED_TRACKING
    daily: bool = False


def job_public(job: BenchJob) -> JobPublic:
    return JobPublic(
        id=job.id,
        bench_id=job.bench_id,
        kind=job.kind,
        state=job.state,
        request=job.request,
        passed=job.passed,
        detail=job.detail,
        created_by=job.created_by,
        created_at=stamp(job.created_at),
        started_at=iso(job.started_at),
        ended_at=iso(job.ended_at),
        result=job.result,
    )


def _queue(
    ctx: CtxDep, db: DbDep, bench: Bench, kind: JobKind, request: dict[str, Any], who: str
) -> JobQueued:
    job = BenchJob(bench_id=bench.id, kind=kind, request=request, created_by=who)
    db.add(job)
    db.flush()
    ctx.submit_job(job.id)
    return JobQueued(job_id=job.id, state=job.state)


@router.post("/benches/{ref}/identify", status_code=201)
def identify(ref: str, body: IdentifyIn, user: Operator, ctx: CtxDep, db: DbDep) -> JobQueued:
    """Queue an identification of the bench (``ddtv bench identify`` as a job)."""
    bench = by_ref(db, Bench, ref, "bench")
    bench_config(body.bench_parameters, db=db)  # 422 now, not in the job
    return _queue(ctx, db, bench, JobKind.IDENTIFY, body.model_dump(mode="json"), user.name)


@router.post("/benches/{ref}/verify", status_code=201)
def verify(ref: str, body: VerifyIn, user: Operator, ctx: CtxDep, db: DbDep) -> JobQueued:
    """Queue a verification (``ddtv bench verify``; ``daily``: the daily check only)."""
    bench = by_ref(db, Bench, ref, "bench")
    bench_config(body.bench_parameters, db=db)
    if body.controller not in LAWS:
        raise unprocessable("controller", f"unknown controller (known: {', '.join(LAWS)})")
    from controller.data.builtin import profile_names
    from server.db.models import Profile

    known = db.scalars(select(Profile).where(Profile.name == body.profile)).first()
    if known is None and body.profile not in profile_names():
        raise unprocessable("profile", f"no profile {body.profile!r}")
    return _queue(ctx, db, bench, JobKind.VERIFY, body.model_dump(mode="json"), user.name)


@router.get("/jobs/{job_id}")
def read_job(job_id: RowId, _: Viewer, db: DbDep) -> JobPublic:
    job = db.get(BenchJob, job_id)
    if job is None:
        raise not_found("job", str(job_id))
    return job_public(job)


@router.get(
    "/jobs/{job_id}/certificate.pdf",
    response_class=FileResponse,
    responses=file_answer("application/pdf", "The verification certificate"),
)
def certificate_pdf(job_id: RowId, _: Viewer, ctx: CtxDep, db: DbDep) -> FileResponse:
    """The certificate of a completed verification (PDF): its checks against their
    tolerances, the verdict, and the bench and software it was made with; 409 for any other
    job."""
    from controller import __version__
    from server.reports.pdf_certificate import Certificate, write_certificate_pdf

    job = db.get(BenchJob, job_id)
    if job is None:
        raise not_found("job", str(job_id))
    if job.kind != JobKind.VERIFY or job.state != JobState.COMPLETED or not job.result:
        raise conflict(
            f"job {job_id} is {'an' if job.kind == JobKind.IDENTIFY else 'a'} {job.kind} job"
            f" ({job.state}): only a completed verification has a certificate"
        )
    bench = db.get(Bench, job.bench_id)
    assert bench is not None
    result, request = job.result, job.request
    cert = Certificate(
        job_id=job.id,
        bench=bench.name,
        passed=job.passed,
        checks=list(result.get("checks") or []),
        bench_parameters=str(result.get("bench_parameters") or ""),
        model_source=str(result.get("model_source") or ""),
        software_version=__version__,
        profile=str(request.get("profile") or ""),
        controller=str(request.get("controller") or ControlLaw.SPEED_TRACKING),
        daily=bool(request.get("daily")),
        created_by=job.created_by,
        created_at=iso(job.created_at),
        started_at=iso(job.started_at),
        ended_at=iso(job.ended_at),
        runs=[int(i) for i in result.get("runs") or []],
        stopped=str(result.get("stopped") or ""),
    )
    return written_file(
        ctx,
        f"verification-{bench.name}-{job.id}.pdf",
        "application/pdf",
        lambda p: write_certificate_pdf(cert, p),
    )


def _due(last: datetime | None, interval: Any) -> str | None:
    return iso(last + interval) if last is not None else None


@router.get("/benches/{ref}/verifications")
def verifications(ref: str, _: Viewer, db: DbDep) -> Verifications:
    """The bench's verifications, newest first, and when the next ones are due (a daily check
    a day after the last passed one, a full verification 30 days after)."""
    bench = by_ref(db, Bench, ref, "bench")
    jobs = db.scalars(
        select(BenchJob)
        .where(BenchJob.bench_id == bench.id, BenchJob.kind == JobKind.VERIFY)
        .order_by(BenchJob.id.desc())
    ).all()
    passed = [(j.ended_at, j) for j in jobs if j.passed and j.ended_at is not None]
    last_daily = max((at for at, _ in passed), default=None)
    last_full = max((at for at, j in passed if not j.request.get("daily")), default=None)
    identifications = db.scalars(
        select(BenchJob)
        .where(BenchJob.bench_id == bench.id, BenchJob.kind == JobKind.IDENTIFY)
        .order_by(BenchJob.id.desc())
        .limit(5)
    ).all()
    return Verifications(
        bench=bench.name,
        daily_due_at=_due(last_daily, DAILY_DUE),
        full_due_at=_due(last_full, FULL_DUE),
        verifications=[job_public(j) for j in jobs],
        identifications=[job_public(j) for j in identifications],
    )


@router.get("/bench-parameters")
def list_parameter_sets(_: Viewer, db: DbDep) -> list[ParameterSetPublic]:
    """The stored bench parameter sets and their versions (newest last)."""
    out = []
    for row in db.scalars(select(BenchParameterSet).order_by(BenchParameterSet.id)):
        versions = db.scalars(
            select(BenchParameterVersion)
            .where(BenchParameterVersion.set_id == row.id)
            .order_by(BenchParameterVersion.version)
        ).all()
        out.append(
            ParameterSetPublic(
                id=row.id,
                name=row.name,
                current_version=row.current_version,
                versions=[
                    ParameterVersionPublic(
                        version=v.version,
                        source=v.source,
                        created_at=stamp(v.created_at),
                        data=v.data,
                    )
                    for v in versions
                ],
            )
        )
    return out
