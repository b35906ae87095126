"""Driving cycles: the built-in Table 2 conditions and uploaded CSVs (the core's rules)."""

from __future__ import annotations

import io
from typing import Annotated, BinaryIO

import numpy as np
from fastapi import APIRouter, Query, Request
from fastapi.responses import Response
from pydantic import BaseModel, Field
from sqlalchemy import select
from sqlalchemy.orm import Session
from starlette.concurrency import run_in_threadpool

from controller.data.cycle import Cycle as CoreCycle
from controller.data.cycle import parse_cycle_stream
from controller.data.errors import InputError
from server.api.deps import CtxDep, DbDep, Operator, Viewer
from server.db.models import Cycle, Run, ScheduleGroup, utcnow
from server.errors import conflict, from_input_error, unprocessable
from server.forms import FilePart, form_upload
from server.resolve import by_ref, name_free
from server.schemas.base import file_answer, stamp
from server.schemas.cycles import CyclePreview, CyclePublic
from server.seed import cycle_row
from server.uploads import (
    BODY_RESPONSES,
    CYCLE_UPLOAD_MAX_BYTES,
    FORM_SLACK_BYTES,
    cycle_problem,
    end_read_transaction,
    form_openapi,
)

router = APIRouter(prefix="/api", tags=["cycles"])


def cycle_public(c: Cycle) -> CyclePublic:
    return CyclePublic(
        id=c.id,
        name=c.name,
        description=c.description,
        builtin=c.builtin,
        kind=c.kind,
        sha256=c.sha256,
        n_samples=c.n_samples,
        duration_s=c.duration_s,
        created_at=stamp(c.created_at),
    )


def parse(name: str, data: bytes | BinaryIO) -> CoreCycle:
    try:
        return parse_cycle_stream(name, io.BytesIO(data) if isinstance(data, bytes) else data)
    except InputError as err:
        raise from_input_error(err, prefix="file") from None


@router.get("/cycles")
def list_cycles(_: Viewer, db: DbDep) -> list[CyclePublic]:
    rows = db.scalars(select(Cycle).where(Cycle.deleted_at.is_(None)).order_by(Cycle.id))
    return [cycle_public(c) for c in rows]


class CycleForm(BaseModel):
    """The upload form (multipart): name, file, description."""

    name: Annotated[
        str, Field(min_length=1, max_length=128, pattern=r"^[A-Za-z0-9][A-Za-z0-9 ._()+-]*$")
    ]
    file: Annotated[
        FilePart,
        Field(
            description="cycle CSV: t_s, slope_deg, v_target_kmh [, curvature_1_m] "
            "(or t_s, slope_deg, T_d_l_Nm, T_d_r_Nm)"
        ),
    ]
    description: Annotated[str, Field(max_length=2000)] = ""


@router.post(
    "/cycles",
    status_code=201,
    openapi_extra=form_openapi(CycleForm),
    responses=BODY_RESPONSES,
    max_body_size=CYCLE_UPLOAD_MAX_BYTES + FORM_SLACK_BYTES,
)
async def upload_cycle(_: Operator, db: DbDep, ctx: CtxDep, request: Request) -> CyclePublic:
    """A cycle CSV as a form (``CycleForm``); the role is checked before the body is read,
    which may be up to ``CYCLE_UPLOAD_MAX_BYTES`` and ``CYCLE_MAX_ROWS`` rows."""
    await end_read_transaction(db)
    tmp = ctx.settings.data_dir / "tmp"
    async with form_upload(request, CycleForm, CYCLE_UPLOAD_MAX_BYTES, "cycle upload", tmp) as form:
        return await run_in_threadpool(_store_cycle, db, form)


def _store_cycle(db: Session, form: CycleForm) -> CyclePublic:
    """Checked, parsed and stored in a worker thread."""
    name_free(db, Cycle, form.name, "cycle")
    problem = cycle_problem(form.file.stream())
    if problem is not None:
        raise unprocessable("file", problem)
    cycle = parse(form.name, form.file.stream())
    data = form.file.stream().read()
    row = cycle_row(form.name, data, cycle, builtin=False, description=form.description)
    db.add(row)
    db.flush()
    return cycle_public(row)


@router.get("/cycles/{ref}")
def read_cycle(ref: str, _: Viewer, db: DbDep) -> CyclePublic:
    return cycle_public(by_ref(db, Cycle, ref, "cycle"))


@router.get("/cycles/{ref}/preview")
def preview_cycle(
    ref: str, _: Viewer, db: DbDep, points: Annotated[int, Query(ge=2, le=20000)] = 1000
) -> CyclePreview:
    """The cycle decimated to about ``points`` samples: time, target speed (or drive
    torques), slope and, where the cycle has it, the path curvature, for a plot."""
    row = by_ref(db, Cycle, ref, "cycle")
    cycle = parse(row.name, row.csv)
    step = max(1, cycle.n_samples // points)
    idx = np.arange(0, cycle.n_samples, step)
    speed, curvature, torque = cycle.v_target_kmh, cycle.curvature_1_m, cycle.drive_torque_nm
    return CyclePreview(
        id=row.id,
        name=row.name,
        kind=cycle.kind,
        t_s=cycle.t_s[idx].tolist(),
        slope_deg=cycle.slope_deg[idx].tolist(),
        v_target_kmh=speed[idx].tolist() if speed is not None else None,
        curvature_1_m=curvature[idx].tolist() if curvature is not None else None,
        T_d_l_Nm=torque[idx, 0].tolist() if torque is not None else None,
        T_d_r_Nm=torque[idx, 1].tolist() if torque is not None else None,
    )


@router.get(
    "/cycles/{ref}/cycle.csv",
    response_class=Response,
    responses=file_answer("text/csv", "The cycle CSV as it was uploaded"),
)
def download_cycle(ref: str, _: Viewer, db: DbDep) -> Response:
    row = by_ref(db, Cycle, ref, "cycle")
    return Response(
        row.csv,
        media_type="text/csv",
        headers={"Content-Disposition": f'attachment; filename="{row.name}.csv"'},
    )


@router.delete("/cycles/{ref}", status_code=204)
def delete_cycle(ref: str, _: Operator, db: DbDep) -> None:
    row = by_ref(db, Cycle, ref, "cycle")
    if row.builtin:
        raise conflict("built-in cycles cannot be deleted")
    used = db.scalars(select(ScheduleGroup).where(ScheduleGroup.cycle_id == row.id)).first()
    if used is not None:
        raise conflict(f"schedule {used.schedule.name!r} uses cycle {row.name!r}")
    row.deleted_at = utcnow()
    if db.scalars(select(Run.id).where(Run.cycle_id == row.id)).first() is None:
        db.delete(row)
    else:
        row.name = f"{row.name}~deleted-{row.id}"
