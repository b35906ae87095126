"""Recorded data from elsewhere, validated against a profile and bench (Section 6.2)."""

from __future__ import annotations

import gc
import json
import sys
import tempfile
from typing import Annotated, Any

import numpy as np
from fastapi import APIRouter, File, Form, UploadFile
from fastapi.responses import FileResponse
from sqlalchemy import select

from controller.data.bench import BenchConfig
from controller.data.errors import InputError
from controller.data.profile import VehicleProfile
from controller.data.recorded import Recording, parse_recorded, recording_from_columns
from controller.sim.validation import ModelValidation, validate_model
from server.api.deps import CtxDep, DbDep, Operator, RowId, Viewer
from server.api.routes.reports import validation_curves, written_file
from server.db.models import Profile
from server.db.models import Recording as RecordingRow
from server.db.rundata import decode_chunk, encode_chunk
from server.db.runstore import iso
from server.errors import from_input_error, not_found, unprocessable
from server.reports.record import RunRecord
from server.resolve import bench_config, by_ref, current_profile_version

router = APIRouter(prefix="/api", tags=["validation"])
MAX_UPLOAD_BYTES = 512 * 2**20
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


def read_mf4(source: str, data: bytes) -> Recording:
    """A recording from an MDF4 file's channels (the CSV's names)."""
    with tempfile.NamedTemporaryFile(suffix=".mf4") as f:
        f.write(data)
        f.flush()
        mdf = _open_mdf(source, f.name)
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


def _parse(name: str, filename: str, data: bytes) -> Recording:
    try:
        if data[:8] in (b"MDF     ", b"UnFinMF "):
            return read_mf4(filename, data)
        return parse_recorded(filename, data)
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


def recording_public(row: RecordingRow) -> dict[str, Any]:
    return {
        "id": row.id,
        "name": row.name,
        "format": row.source_format,
        "profile": row.profile_version.data.get("name")
        if hasattr(row, "profile_version")
        else None,
        "profile_version_id": row.profile_version_id,
        "n_samples": row.n_samples,
        "validation": row.validation,
        "created_by": row.created_by,
        "created_at": iso(row.created_at),
    }


@router.post("/recordings", status_code=201)
async def upload_recording(
    who: Operator,
    db: DbDep,
    file: Annotated[
        UploadFile,
        File(
            description="CSV (t_s, slope_deg, T_d_l_Nm, T_d_r_Nm, omega_act_l_rad_s, "
            "omega_act_r_rad_s) or MDF4 with those channels"
        ),
    ],
    profile: Annotated[str, Form(min_length=1, max_length=128)],
    bench_parameters: Annotated[
        str, Form(max_length=100_000, description="built-in bench name or bench JSON")
    ] = "combined",
    name: Annotated[str, Form(max_length=128)] = "",
) -> dict[str, Any]:
    data = await file.read(MAX_UPLOAD_BYTES + 1)
    if len(data) > MAX_UPLOAD_BYTES:
        raise unprocessable("file", f"larger than {MAX_UPLOAD_BYTES // 2**20} MiB")
    prof = by_ref(db, Profile, profile, "profile", field="profile")
    params: str | dict[str, Any] = bench_parameters
    if bench_parameters.lstrip().startswith("{"):
        try:
            params = json.loads(bench_parameters)
        except json.JSONDecodeError as err:
            raise unprocessable("bench_parameters", f"not valid JSON: {err}") from None
    bench = bench_config(params)
    label = name or file.filename or "recording"
    rec = _parse(label, file.filename or label, data)
    version = current_profile_version(db, prof)
    result = _validate(VehicleProfile.model_validate(version.data), bench, rec, label)
    block = np.column_stack([rec.t_s, rec.slope_deg, rec.drive_torque_nm, rec.omega_rad_s])
    row = RecordingRow(
        name=label,
        source_format="mf4" if data[:3] == b"MDF" else "csv",
        profile_version_id=version.id,
        bench_parameters=bench.model_dump(mode="json"),
        n_samples=int(block.shape[0]),
        data=encode_chunk(block),
        validation=result.as_dict(),
        created_by=who.name,
    )
    db.add(row)
    db.flush()
    db.refresh(row)
    return recording_public(row)


@router.get("/recordings")
def list_recordings(_: Viewer, db: DbDep) -> list[dict[str, Any]]:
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
def read_recording(recording_id: RowId, _: Viewer, db: DbDep, points: int = 2000) -> dict[str, Any]:
    row, result = _load(db, recording_id)
    return {**recording_public(row), **validation_curves(result, max(10, min(points, 100_000)))}


@router.get("/recordings/{recording_id}/report.pdf")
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
