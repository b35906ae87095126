"""Recorded data from elsewhere, validated against a profile and bench (Section 6.2)."""

from __future__ import annotations

import gc
import json
import sys
from pathlib import Path
from typing import Annotated, Any

import numpy as np
from fastapi import APIRouter, Request
from fastapi.responses import FileResponse
from pydantic import BaseModel, Field
from sqlalchemy import select
from sqlalchemy.orm import Session
from starlette.concurrency import run_in_threadpool

from controller.data.bench import BenchConfig
from controller.data.errors import InputError
from controller.data.profile import VehicleProfile
from controller.data.recorded import Recording, parse_recorded_stream, recording_from_columns
from controller.sim.validation import ModelValidation, validate_model
from server.api.deps import CtxDep, DbDep, Operator, RowId, Viewer
from server.api.routes.reports import validation_curves, written_file
from server.db.models import Profile
from server.db.models import Recording as RecordingRow
from server.db.rundata import decode_chunk, encode_chunk
from server.db.runstore import iso
from server.errors import from_input_error, not_found, unprocessable
from server.forms import FilePart, UploadedFile, form_upload
from server.reports.record import RunRecord
from server.resolve import bench_config, by_ref, current_profile_version
from server.schemas.base import file_answer, stamp
from server.schemas.recordings import RecordingDetail, RecordingPublic
from server.uploads import (
    BODY_RESPONSES,
    FORM_SLACK_BYTES,
    RECORDING_UPLOAD_MAX_BYTES,
    end_read_transaction,
    form_openapi,
)

router = APIRouter(prefix="/api", tags=["validation"])
COLUMNS = ("t_s", "slope_deg", "T_d_l_Nm", "T_d_r_Nm", "omega_act_l_rad_s", "omega_act_r_rad_s")


def _open_mdf(source: str, path: str) -> Any:
    from asammdf import MDF

    problem = None
    # asammdf's MDF4.__del__ raises on an object whose constructor failed (a truncated
    # file): that goes to sys.unraisablehook when the traceback is freed, here, not later
    hook = sys.unraisablehook
    sys.unraisablehook = lambda _u: None
    try:
        try:
            return MDF(path)
        except Exception as err:
            problem = str(err) or type(err).__name__
        gc.collect()
    finally:
        sys.unraisablehook = hook
    raise InputError(source, "(file)", f"not a readable MDF4 file: {problem}")


def read_mf4(source: str, path: Path) -> Recording:
    """A recording from an MDF4 file's channels (the CSV's names)."""
    mdf = _open_mdf(source, str(path))
    try:
        columns: dict[str, np.ndarray] = {}
        for name in mdf.channels_db:
            if name in ("t", "time"):
                continue
            with_sig = mdf.get(name)
            columns[name] = np.asarray(with_sig.samples, dtype=np.float64)
            columns.setdefault("t_s", np.asarray(with_sig.timestamps, dtype=np.float64))
    finally:
        mdf.close()
    return recording_from_columns(source, columns)


def _is_mdf(head: bytes) -> bool:
    return head[:8] in (b"MDF     ", b"UnFinMF ")


def _parse(filename: str, file: UploadedFile) -> Recording:
    try:
        if _is_mdf(file.stream().read(8)):
            return read_mf4(filename, file.path())
        return parse_recorded_stream(filename, file.stream())
    except InputError as err:
        raise from_input_error(err, prefix="file") from None


def _validate(
    profile: VehicleProfile, bench: BenchConfig, rec: Recording, name: str
) -> ModelValidation:
    return validate_model(
        profile,
        bench,
        rec.t_s,
        rec.slope_deg,
        rec.drive_torque_nm,
        rec.omega_rad_s,
        source=name,
        turning=rec.turning,
    )


def recording_public(row: RecordingRow) -> RecordingPublic:
    return RecordingPublic(
        id=row.id,
        name=row.name,
        format=row.source_format,
        profile=row.profile_version.data.get("name") if hasattr(row, "profile_version") else None,
        profile_version_id=row.profile_version_id,
        n_samples=row.n_samples,
        validation=row.validation,
        created_by=row.created_by,
        created_at=stamp(row.created_at),
    )


class RecordingForm(BaseModel):
    """The upload form (multipart): file, profile, bench parameters, name."""

    file: Annotated[
        FilePart,
        Field(
            description="CSV (t_s, slope_deg, T_d_l_Nm, T_d_r_Nm, omega_act_l_rad_s, "
            "omega_act_r_rad_s) or MDF4 with those channels"
        ),
    ]
    profile: Annotated[str, Field(min_length=1, max_length=128)]
    bench_parameters: Annotated[
        str, Field(max_length=100_000, description="built-in bench name or bench JSON")
    ] = "combined"
    name: Annotated[str, Field(max_length=128)] = ""


@router.post(
    "/recordings",
    status_code=201,
    openapi_extra=form_openapi(RecordingForm),
    responses=BODY_RESPONSES,
    max_body_size=RECORDING_UPLOAD_MAX_BYTES + FORM_SLACK_BYTES,
)
async def upload_recording(
    who: Operator, db: DbDep, ctx: CtxDep, request: Request
) -> RecordingPublic:
    """Recorded data as a form (``RecordingForm``), replayed through the bench model; the
    role is checked before the body is read, which may be up to
    ``RECORDING_UPLOAD_MAX_BYTES``."""
    await end_read_transaction(db)
    tmp = ctx.settings.data_dir / "tmp"
    cap = RECORDING_UPLOAD_MAX_BYTES
    async with form_upload(request, RecordingForm, cap, "recording upload", tmp) as form:
        return await run_in_threadpool(_store_recording, db, who.name, form)


def _store_recording(db: Session, who: str, form: RecordingForm) -> RecordingPublic:
    """Parsed, replayed and stored in a worker thread."""
    prof = by_ref(db, Profile, form.profile, "profile", field="profile")
    params: str | dict[str, Any] = form.bench_parameters
    if form.bench_parameters.lstrip().startswith("{"):
        try:
            params = json.loads(form.bench_parameters)
        except json.JSONDecodeError as err:
            raise unprocessable("bench_parameters", f"not valid JSON: {err}") from None
    bench = bench_config(params)
    label = form.name or form.file.filename or "recording"
    rec = _parse(form.file.filename or label, form.file)
    version = current_profile_version(db, prof)
    result = _validate(VehicleProfile.model_validate(version.data), bench, rec, label)
    block = np.column_stack([rec.t_s, rec.slope_deg, rec.drive_torque_nm, rec.omega_rad_s])
    row = RecordingRow(
        name=label,
        source_format="mf4" if form.file.stream().read(3) == b"MDF" else "csv",
        profile_version_id=version.id,
        bench_parameters=bench.model_dump(mode="json"),
        n_samples=int(block.shape[0]),
        data=encode_chunk(block),
        validation=result.as_dict(),
        created_by=who,
    )
    db.add(row)
    db.flush()
    db.refresh(row)
    return recording_public(row)


@router.get("/recordings")
def list_recordings(_: Viewer, db: DbDep) -> list[RecordingPublic]:
    return [
        recording_public(r)
        for r in db.scalars(select(RecordingRow).order_by(RecordingRow.id.desc()))
    ]


def _load(db: DbDep, recording_id: int) -> tuple[RecordingRow, ModelValidation]:
    row = db.get(RecordingRow, recording_id)
    if row is None:
        raise not_found("recording", recording_id)
    block = decode_chunk(row.data)
    rec = Recording(block[:, 0], block[:, 1], block[:, 2:4], block[:, 4:6])
    profile = VehicleProfile.model_validate(row.profile_version.data)
    return row, _validate(profile, BenchConfig.model_validate(row.bench_parameters), rec, row.name)


@router.get("/recordings/{recording_id}")
def read_recording(
    recording_id: RowId, _: Viewer, db: DbDep, points: int = 2000
) -> RecordingDetail:
    row, result = _load(db, recording_id)
    curves = validation_curves(result, max(10, min(points, 100_000)))
    return RecordingDetail(**dict(recording_public(row)), **dict(curves))


@router.get(
    "/recordings/{recording_id}/report.pdf",
    response_class=FileResponse,
    responses=file_answer("application/pdf", "The recording's model validation report"),
)
def recording_pdf(recording_id: RowId, _: Viewer, ctx: CtxDep, db: DbDep) -> FileResponse:
    from server.reports.pdf import write_run_pdf

    row, result = _load(db, recording_id)
    record = RunRecord(
        meta={
            "run_id": f"recording {row.id}",
            "state": "recording",
            "reason": None,
            "detail": row.name,
            "profile_name": row.profile_version.data.get("name"),
            "profile_version": row.profile_version.version,
            "created_at": iso(row.created_at),
            "samples": row.n_samples,
        },
        profile=row.profile_version.data,
        bench=row.bench_parameters,
        summary={},
        columns=COLUMNS,
        chunks=lambda: iter(()),
        validation=row.validation,
    )
    return written_file(
        ctx,
        f"recording-{row.id}.pdf",
        "application/pdf",
        lambda p: write_run_pdf(record, p, result),
    )
