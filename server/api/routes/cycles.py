"""Driving cycles and courses: the built-in Table 2 conditions and ``sand-hill``, uploaded
CSVs (the core's rules) and GPS routes (GPX) made courses; the terrains (``terrains``)."""

from __future__ import annotations

import io
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Annotated, Any, BinaryIO, TypeVar

import numpy as np
from fastapi import APIRouter, Query, Request
from fastapi.responses import Response
from pydantic import BaseModel, Field
from sqlalchemy import select
from sqlalchemy.orm import Session
from starlette.concurrency import run_in_threadpool

from controller.data.course import Course as CoreCourse
from controller.data.course import course_csv, is_course, parse_course_csv
from controller.data.cycle import Cycle as CoreCycle
from controller.data.cycle import parse_cycle_stream
from controller.data.errors import InputError
from controller.data.gpx import (
    DEFAULT_SMOOTH_M,
    DEFAULT_V_KMH,
    MIN_SMOOTH_M,
    RoutePoints,
    course_from_route,
    read_gpx,
)
from controller.data.terrain import HARD, terrain_names
from server.api.deps import CtxDep, DbDep, Operator, Viewer
from server.api.routes import terrains
from server.context import AppContext
from server.courses import course_profile_of
from server.db.models import Cycle, Run, ScheduleGroup, utcnow
from server.errors import conflict, from_input_error, not_found, unprocessable
from server.forms import FilePart, form_upload
from server.resolve import by_ref, name_free
from server.schemas.base import file_answer, stamp
from server.schemas.cycles import CourseProfile, CyclePreview, CyclePublic
from server.seed import course_row, cycle_row
from server.terrains import COURSE_KIND, uploaded
from server.uploads import (
    BODY_RESPONSES,
    CYCLE_MAX_ROWS,
    CYCLE_UPLOAD_MAX_BYTES,
    FORM_SLACK_BYTES,
    GPX_UPLOAD_MAX_BYTES,
    cycle_problem,
    end_read_transaction,
    form_openapi,
)

router = APIRouter(prefix="/api", tags=["cycles"])
router.include_router(terrains.router)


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


@contextmanager
def file_errors() -> Iterator[None]:
    """A core :class:`InputError` of the cycle's file as a 422 naming the field ``file``."""
    try:
        yield
    except InputError as err:
        raise from_input_error(err, prefix="file") from None


def parse(name: str, data: bytes | BinaryIO) -> CoreCycle:
    with file_errors():
        return parse_cycle_stream(name, io.BytesIO(data) if isinstance(data, bytes) else data)


@router.get("/cycles")
def list_cycles(_: Viewer, db: DbDep) -> list[CyclePublic]:
    rows = db.scalars(select(Cycle).where(Cycle.deleted_at.is_(None)).order_by(Cycle.id))
    return [cycle_public(c) for c in rows]


class UploadForm(BaseModel):
    """The fields every cycle upload form has, in this order (a form names its file's kind
    by redeclaring ``file`` with its description, which keeps its place)."""

    name: Annotated[
        str, Field(min_length=1, max_length=128, pattern=r"^[A-Za-z0-9][A-Za-z0-9 ._()+-]*$")
    ]
    file: FilePart
    description: Annotated[str, Field(max_length=2000)] = ""


U = TypeVar("U", bound=UploadForm)
R = TypeVar("R", bound=Callable[..., Any])


def upload_route(path: str, form: type[UploadForm], cap_bytes: int) -> Callable[[R], R]:
    """``POST path`` (201) of a form of ``form``'s fields, its body up to ``cap_bytes`` (and
    the form's slack)."""
    return router.post(
        path,
        status_code=201,
        openapi_extra=form_openapi(form),
        responses=BODY_RESPONSES,
        max_body_size=cap_bytes + FORM_SLACK_BYTES,
    )


async def upload(
    db: Session,
    ctx: AppContext,
    request: Request,
    form: type[U],
    cap_bytes: int,
    what: str,
    make_row: Callable[[Session, U], Cycle],
) -> CyclePublic:
    """The body read as a form of ``form`` under ``cap_bytes`` (``what``: the upload, in a
    413's detail), its files in the data dir's ``tmp``; then, in a worker thread, the name
    checked free, the row made by ``make_row`` (checked, parsed: 422s naming the field) and
    stored."""
    await end_read_transaction(db)
    tmp = ctx.settings.data_dir / "tmp"
    async with form_upload(request, form, cap_bytes, what, tmp) as data:
        return await run_in_threadpool(_store, db, data, make_row)


def _store(db: Session, form: U, make_row: Callable[[Session, U], Cycle]) -> CyclePublic:
    name_free(db, Cycle, form.name, "cycle")
    row = make_row(db, form)
    db.add(row)
    db.flush()
    return cycle_public(row)


def check_file(stream: BinaryIO, what: str = "") -> None:
    """A cycle CSV the runs cannot take (``cycle_problem``) is a 422 naming ``file``."""
    problem = cycle_problem(stream)
    if problem is not None:
        raise unprocessable("file", what + problem)


class CycleForm(UploadForm):
    """The upload form (multipart): name, file, description."""

    file: Annotated[
        FilePart,
        Field(
            description="cycle CSV: t_s, slope_deg, v_target_kmh [, curvature_1_m] "
            "(or t_s, slope_deg, T_d_l_Nm, T_d_r_Nm); or a course CSV: s_m, slope_deg, "
            "v_target_kmh [, curvature_1_m] [, terrain]"
        ),
    ]


@upload_route("/cycles", CycleForm, CYCLE_UPLOAD_MAX_BYTES)
async def upload_cycle(_: Operator, db: DbDep, ctx: CtxDep, request: Request) -> CyclePublic:
    """A cycle CSV as a form (``CycleForm``); the role is checked before the body is read,
    which may be up to ``CYCLE_UPLOAD_MAX_BYTES`` and ``CYCLE_MAX_ROWS`` rows."""
    return await upload(
        db, ctx, request, CycleForm, CYCLE_UPLOAD_MAX_BYTES, "cycle upload", _cycle_row
    )


def _cycle_row(db: Session, form: CycleForm) -> Cycle:
    """Checked and parsed in a worker thread: a CSV whose first column is ``s_m`` is a
    course (its terrains: built-in or uploaded ones), any other a time cycle."""
    check_file(form.file.stream())
    if is_course(form.file.stream().readline(4096).decode("utf-8", errors="replace")):
        data = form.file.stream().read()
        available = uploaded(db)
        course = parse_course(form.name, data, available)
        row = course_row(form.name, data, course, available, builtin=False)
        row.description = form.description
        return row
    cycle = parse(form.name, form.file.stream())
    data = form.file.stream().read()
    return cycle_row(form.name, data, cycle, builtin=False, description=form.description)


def parse_course(name: str, data: bytes, terrains: dict[str, Any]) -> CoreCourse:
    with file_errors():
        return parse_course_csv(name, data, terrains)


class GpxForm(UploadForm):
    """The GPX upload form (multipart): name, file, description and the conversion's options
    (``ddtv course from-gpx``'s)."""

    file: Annotated[FilePart, Field(description="GPS route (GPX 1.0 or 1.1): tracks, else routes")]
    smooth_m: Annotated[
        float,
        Field(
            ge=MIN_SMOOTH_M,
            le=100_000,
            allow_inf_nan=False,
            description="window of the elevation's (and speed's) smoothing, m",
        ),
    ] = DEFAULT_SMOOTH_M
    v_kmh: Annotated[
        float | None,
        Field(
            gt=0,
            le=150,
            allow_inf_nan=False,
            description=f"constant target speed, km/h (default {DEFAULT_V_KMH:g})",
        ),
    ] = None
    speed_from_time: Annotated[
        bool, Field(description="target speed from the points' timestamps (not with v_kmh)")
    ] = False
    terrain: Annotated[
        str, Field(min_length=1, max_length=64, description="terrain of every row")
    ] = HARD


@upload_route("/cycles/gpx", GpxForm, GPX_UPLOAD_MAX_BYTES)
async def upload_gpx(_: Operator, db: DbDep, ctx: CtxDep, request: Request) -> CyclePublic:
    """A GPS route as a form (``GpxForm``), made a course as ``ddtv course from-gpx`` makes
    it and stored as one (its CSV is the course's; the GPX is not kept). The body may be up
    to ``GPX_UPLOAD_MAX_BYTES``."""
    return await upload(db, ctx, request, GpxForm, GPX_UPLOAD_MAX_BYTES, "GPX upload", _gpx_row)


EARTH_RADIUS_M = 6_371_008.8
"""The mean earth radius, for the route's length before its conversion."""


def check_route_length(points: RoutePoints) -> None:
    """A course has a row a metre: a route longer than ``CYCLE_MAX_ROWS`` metres (on a sphere,
    1 % spare) is refused before it is converted, so that no conversion holds more."""
    lat = np.radians(points.latitude_deg)
    lon = np.radians(points.longitude_deg)
    a = (
        np.sin(np.diff(lat) / 2) ** 2
        + np.cos(lat[:-1]) * np.cos(lat[1:]) * np.sin(np.diff(lon) / 2) ** 2
    )
    length_m = float(np.nansum(2 * EARTH_RADIUS_M * np.arcsin(np.sqrt(np.clip(a, 0, 1)))))
    if length_m > 1.01 * CYCLE_MAX_ROWS:
        raise InputError(
            "route",
            "(route)",
            f"{length_m / 1000:.0f} km long: at most {CYCLE_MAX_ROWS // 1000} km"
            f" (a course has a row a metre, at most {CYCLE_MAX_ROWS} rows)",
        )


def _gpx_row(db: Session, form: GpxForm) -> Cycle:
    """Converted and checked in a worker thread."""
    if form.speed_from_time and form.v_kmh is not None:
        raise unprocessable("v_kmh", "give a constant speed or speed_from_time, not both")
    available = uploaded(db)
    if form.terrain not in terrain_names() and form.terrain not in available:
        known = ", ".join([*terrain_names(), *available])
        raise unprocessable("terrain", f"unknown terrain {form.terrain!r} (known: {known})")
    v_kmh = None if form.speed_from_time else (form.v_kmh or DEFAULT_V_KMH)
    source = form.file.filename or form.name
    try:
        with file_errors():
            points = read_gpx(source, form.file.stream().read())
            check_route_length(points)
            course = course_from_route(
                form.name, points, form.smooth_m, v_kmh, form.terrain, set(available)
            )
    except ValueError as err:  # a route the conversion cannot take (values out of range)
        raise unprocessable("file", f"the route cannot be made a course: {err}") from None
    data = course_csv(course)
    check_file(io.BytesIO(data), "the course made of it: ")
    row = course_row(form.name, data, course, available, builtin=False)
    row.description = form.description or f"from GPX {source}: {points.n_points} points"
    return row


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
    if row.kind == COURSE_KIND:
        raise conflict(f"{row.name!r} is a course: its profile is GET /api/cycles/{ref}/course")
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


@router.get("/cycles/{ref}/course")
def course_profile(
    ref: str, _: Viewer, db: DbDep, points: Annotated[int, Query(ge=2, le=20000)] = 2000
) -> CourseProfile:
    """A course against distance, for a plot: elevation (the grade integrated along s, 0 at
    the start), grade (deg and %), target speed and each row's terrain, decimated to about
    ``points`` rows; and the terrain sections (every row, not decimated)."""
    row = by_ref(db, Cycle, ref, "cycle")
    if row.kind != COURSE_KIND:
        raise not_found("course", ref)
    course = parse_course(row.name, row.csv, {t["name"]: t for t in row.terrains or []})
    return course_profile_of(row.id, row.name, course, points)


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
