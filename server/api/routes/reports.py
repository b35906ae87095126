"""Run reports: full-rate CSV (streamed), PDF, ASAM MDF4, and the model validation."""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Annotated

from fastapi import APIRouter, HTTPException, Query
from fastapi.responses import FileResponse, StreamingResponse
from starlette.background import BackgroundTask

from controller.data.bench import BenchConfig
from controller.data.profile import VehicleProfile
from controller.sim.validation import ModelValidation
from server.api.deps import CtxDep, DbDep, RowId, Viewer
from server.api.routes.runs import get_run
from server.context import AppContext
from server.reports.record import RunRecord
from server.runs import run_record
from server.schemas.base import file_answer
from server.schemas.runs import RunValidation, ValidationCurves

router = APIRouter(prefix="/api", tags=["reports"])


def temp_path(ctx: AppContext, suffix: str) -> Path:
    folder = ctx.settings.data_dir / "tmp"
    folder.mkdir(parents=True, exist_ok=True)
    fd, name = tempfile.mkstemp(suffix=suffix, dir=folder)
    os.close(fd)
    return Path(name)


def unlink(path: Path) -> None:
    with contextlib.suppress(FileNotFoundError):
        path.unlink()


def written_file(
    ctx: AppContext, filename: str, media_type: str, write: Callable[[Path], None]
) -> FileResponse:
    """``write`` a report into a temporary file of the data dir and send it; the file goes
    once it is sent (or at once if writing fails)."""
    path = temp_path(ctx, Path(filename).suffix)
    try:
        write(path)
    except BaseException:
        unlink(path)
        raise
    return FileResponse(
        path, media_type=media_type, filename=filename, background=BackgroundTask(unlink, path)
    )


def replay(record: RunRecord, law: str) -> ModelValidation:
    """Section 6.2 for a stored run (``validate_run`` with the run's own profile and bench)."""
    from server.reports.validation import validate_run

    return validate_run(
        VehicleProfile.model_validate(record.profile),
        BenchConfig.model_validate(record.bench),
        record.chunks,
        record.columns,
        law,
    )


def _with_data(run_id: RowId, stored_rows: int) -> None:
    if stored_rows == 0:
        raise HTTPException(409, detail=f"run {run_id} has no stored data")


@router.get(
    "/runs/{run_id}/report.csv",
    response_class=StreamingResponse,
    responses=file_answer("text/csv", "Every stored sample (the ddtv simulate --out columns)"),
)
def report_csv(run_id: RowId, _: Viewer, ctx: CtxDep, db: DbDep) -> StreamingResponse:
    """Every stored sample, in the ``ddtv simulate --out`` columns, streamed."""
    from server.reports.csv import run_csv

    run = get_run(db, run_id)
    record = run_record(ctx.sessions, db, run)
    return StreamingResponse(
        run_csv(record),
        media_type="text/csv",
        headers={"Content-Disposition": f'attachment; filename="run-{run_id}.csv"'},
    )


@router.get(
    "/runs/{run_id}/data.mf4",
    response_class=FileResponse,
    responses=file_answer("application/octet-stream", "ASAM MDF 4"),
)
def report_mf4(run_id: RowId, _: Viewer, ctx: CtxDep, db: DbDep) -> FileResponse:
    """ASAM MDF 4: every column as a channel with its unit, time master ``t_s``."""
    from server.reports.mf4 import write_run_mf4

    run = get_run(db, run_id)
    _with_data(run_id, run.stored_rows)
    record = run_record(ctx.sessions, db, run)
    return written_file(
        ctx, f"run-{run_id}.mf4", "application/octet-stream", lambda p: write_run_mf4(record, p)
    )


@router.get(
    "/runs/{run_id}/report.pdf",
    response_class=FileResponse,
    responses=file_answer("application/pdf", "The run report"),
)
def report_pdf(run_id: RowId, _: Viewer, ctx: CtxDep, db: DbDep) -> FileResponse:
    """The run report: summary, ERI, bench, Fig. 11-13 figures, windows, criteria, model
    validation (Figs. 14-15) and the reproduction record."""
    from server.reports.pdf import write_run_pdf

    run = get_run(db, run_id)
    record = run_record(ctx.sessions, db, run)
    validation = None
    if run.stored_rows >= 2:
        with contextlib.suppress(ValueError):
            validation = replay(record, run.controller)
    return written_file(
        ctx, f"run-{run_id}.pdf", "application/pdf", lambda p: write_run_pdf(record, p, validation)
    )


@router.get("/runs/{run_id}/validation")
def run_validation(
    run_id: RowId,
    _: Viewer,
    ctx: CtxDep,
    db: DbDep,
    points: Annotated[int, Query(ge=10, le=100_000)] = 2000,
) -> RunValidation:
    """Section 6.2 for this run: its measured drive torques replayed through the bench
    model; simulated vs measured speed per side (RMSE, max, NRMSE) and the curves."""
    run = get_run(db, run_id)
    _with_data(run_id, run.stored_rows)
    record = run_record(ctx.sessions, db, run)
    result = replay(record, run.controller)
    curves = validation_curves(result, points)
    return RunValidation(run_id=run_id, **result.as_dict(), **dict(curves))


def validation_curves(result: ModelValidation, points: int) -> ValidationCurves:
    n = result.t_s.shape[0]
    step = max(1, n // points)
    return ValidationCurves(
        t_s=result.t_s[::step].tolist(),
        simulated_l_rad_s=result.simulated_rad_s[::step, 0].tolist(),
        simulated_r_rad_s=result.simulated_rad_s[::step, 1].tolist(),
        measured_l_rad_s=result.recorded_rad_s[::step, 0].tolist(),
        measured_r_rad_s=result.recorded_rad_s[::step, 1].tolist(),
    )
