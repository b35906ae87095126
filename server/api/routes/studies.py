"""Studies: many batch simulations of one base run on the server's cluster (docs/studies.md,
"On the server"); the body of ``POST /api/studies`` is the study file's JSON."""

from __future__ import annotations

import io
from typing import Annotated, Any

from fastapi import APIRouter, Body, HTTPException, Path
from fastapi.responses import FileResponse, Response

from controller.data.errors import InputError
from controller.studies import store
from controller.studies.model import study_from_document
from server.api.deps import CtxDep, Operator, Viewer
from server.errors import not_found
from server.schemas.base import file_answer
from server.schemas.studies import StudyPublic
from server.studies import ID_PATTERN, studies_of

router = APIRouter(prefix="/api", tags=["studies"])

StudyId = Annotated[str, Path(pattern=ID_PATTERN)]


@router.post("/studies", status_code=202)
def post_study(body: Annotated[dict[str, Any], Body()], _: Operator, ctx: CtxDep) -> StudyPublic:
    """Check the study (every variant: a bad entry is a 422 naming it, nothing runs) and
    start it; poll ``GET /api/studies/{id}`` for its progress."""
    studies = studies_of(ctx.settings.data_dir)
    try:
        study_id = studies.submit(study_from_document("body", body))
    except InputError as err:  # the entry named whole: "vary[1] (bench.delays...)"
        detail = [{"loc": ["body", err.field], "msg": err.rule, "type": "value_error"}]
        raise HTTPException(422, detail=detail) from None
    answer = studies.public(study_id)
    assert answer is not None
    return answer


@router.get("/studies")
def list_studies(_: Viewer, ctx: CtxDep) -> list[StudyPublic]:
    """Every study of the server, oldest id first."""
    studies = studies_of(ctx.settings.data_dir)
    return [a for a in (studies.public(i) for i in studies.ids()) if a is not None]


@router.get("/studies/{study_id}")
def get_study(study_id: StudyId, _: Viewer, ctx: CtxDep) -> StudyPublic:
    """The study and its progress (variants done of all)."""
    answer = studies_of(ctx.settings.data_dir).public(study_id)
    if answer is None:
        raise not_found("study", study_id)
    return answer


def _results(ctx: Any, study_id: str) -> Any:
    out = studies_of(ctx.settings.data_dir).directory(study_id)
    if out is None:
        raise not_found("study", study_id)
    if not (out / store.RESULTS).is_file():
        raise not_found("results of study (not finished)", study_id)
    return out / store.RESULTS


@router.get(
    "/studies/{study_id}/results.parquet",
    response_class=FileResponse,
    responses=file_answer("application/octet-stream", "results.parquet: one row a variant"),
)
def results_parquet(study_id: StudyId, _: Viewer, ctx: CtxDep) -> FileResponse:
    """The study's results table (docs/studies.md, "Results")."""
    return FileResponse(
        _results(ctx, study_id),
        media_type="application/octet-stream",
        filename=f"study-{study_id}.parquet",
    )


@router.get(
    "/studies/{study_id}/results.csv",
    response_class=Response,
    responses=file_answer("text/csv", "The results table as CSV: one row a variant"),
)
def results_csv(study_id: StudyId, _: Viewer, ctx: CtxDep) -> Response:
    """The study's results table as CSV (a header row of the dotted column names)."""
    import pyarrow.csv as pacsv  # type: ignore[import-untyped]
    import pyarrow.parquet as pq  # type: ignore[import-untyped]

    buf = io.BytesIO()
    pacsv.write_csv(pq.read_table(_results(ctx, study_id)), buf)
    return Response(
        buf.getvalue(),
        media_type="text/csv",
        headers={"Content-Disposition": f'attachment; filename="study-{study_id}.csv"'},
    )
