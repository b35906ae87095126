"""Driving cycles: the built-in Table 2 conditions and uploaded CSVs (the core's rules)."""

from __future__ import annotations

from typing import Annotated, Any

import numpy as np
from fastapi import APIRouter, File, Form, Query, UploadFile
from fastapi.responses import Response
from sqlalchemy import select

from controller.data.cycle import Cycle as CoreCycle
from controller.data.cycle import parse_cycle_csv
from controller.data.errors import InputError
from server.api.deps import DbDep, Operator, Viewer
from server.db.models import Cycle, Run, ScheduleGroup, utcnow
from server.db.runstore import iso
from server.errors import conflict, from_input_error, unprocessable
from server.resolve import by_ref, name_free
from server.seed import cycle_row

router = APIRouter(prefix="/api", tags=["cycles"])
MAX_UPLOAD_BYTES = 256 * 2**20
CycleName = Annotated[
    str, Form(min_length=1, max_length=128, pattern=r"^[A-Za-z0-9][A-Za-z0-9 ._()+-]*$")
]


def cycle_public(c: Cycle) -> dict[str, Any]:
    return {
        "id": c.id,
        "name": c.name,
        "description": c.description,
        "builtin": c.builtin,
        "kind": c.kind,
        "sha256": c.sha256,
        "n_samples": c.n_samples,
        "duration_s": c.duration_s,
        "created_at": iso(c.created_at),
    }


def parse(name: str, data: bytes) -> CoreCycle:
    try:
        return parse_cycle_csv(name, data)
    except InputError as err:
        raise from_input_error(err, prefix="file") from None


@router.get("/cycles")
def list_cycles(_: Viewer, db: DbDep) -> list[dict[str, Any]]:
    rows = db.scalars(select(Cycle).where(Cycle.deleted_at.is_(None)).order_by(Cycle.id))
    return [cycle_public(c) for c in rows]


@router.post("/cycles", status_code=201)
async def upload_cycle(
    _: Operator,
    db: DbDep,
    name: CycleName,
    file: Annotated[
        UploadFile,
        File(
            description="cycle CSV: t_s, slope_deg, v_target_kmh [, curvature_1_m] "
            "(or t_s, slope_deg, T_d_l_Nm, T_d_r_Nm)"
        ),
    ],
    description: Annotated[str, Form(max_length=2000)] = "",
) -> dict[str, Any]:
    data = await file.read(MAX_UPLOAD_BYTES + 1)
    if len(data) > MAX_UPLOAD_BYTES:
        raise unprocessable("file", f"larger than {MAX_UPLOAD_BYTES // 2**20} MiB", "body")
    name_free(db, Cycle, name, "cycle")
    cycle = parse(name, data)
    row = cycle_row(name, data, cycle, builtin=False, description=description)
    db.add(row)
    db.flush()
    return cycle_public(row)


@router.get("/cycles/{ref}")
def read_cycle(ref: str, _: Viewer, db: DbDep) -> dict[str, Any]:
    return cycle_public(by_ref(db, Cycle, ref, "cycle"))


@router.get("/cycles/{ref}/preview")
def preview_cycle(
    ref: str, _: Viewer, db: DbDep, points: Annotated[int, Query(ge=2, le=20000)] = 1000
) -> dict[str, Any]:
    """The cycle decimated to about ``points`` samples: time, target speed (or drive
    torques), slope and, where the cycle has it, the path curvature, for a plot."""
    row = by_ref(db, Cycle, ref, "cycle")
    cycle = parse(row.name, row.csv)
    step = max(1, cycle.n_samples // points)
    idx = np.arange(0, cycle.n_samples, step)
    doc: dict[str, Any] = {
        "id": row.id,
        "name": row.name,
        "kind": cycle.kind,
        "t_s": cycle.t_s[idx].tolist(),
        "slope_deg": cycle.slope_deg[idx].tolist(),
    }
    if cycle.v_target_kmh is not None:
        doc["v_target_kmh"] = cycle.v_target_kmh[idx].tolist()
    if cycle.curvature_1_m is not None:
        doc["curvature_1_m"] = cycle.curvature_1_m[idx].tolist()
    if cycle.drive_torque_nm is not None:
        doc["T_d_l_Nm"] = cycle.drive_torque_nm[idx, 0].tolist()
        doc["T_d_r_Nm"] = cycle.drive_torque_nm[idx, 1].tolist()
    return doc


@router.get("/cycles/{ref}/cycle.csv")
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
