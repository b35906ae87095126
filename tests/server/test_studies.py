"""``/api/studies``: a study posted by an operator runs on the server's cluster setting (a
local cluster of N-1 workers here), its progress and results downloadable as CSV and
Parquet; a bad entry is a 422 naming it, a viewer may not post."""

from __future__ import annotations

import csv
import io
import time
from collections.abc import Iterator
from typing import Any

import pyarrow.parquet as pq  # type: ignore[import-untyped]
import pytest
from fastapi.testclient import TestClient

from server.api.routes import studies
from server.context import AppContext
from server.main import create_app
from server.settings import Settings
from tests.server.conftest import Api, token_for

STUDY: dict[str, Any] = {
    "name": "server-small",
    "base": {"profile": "20t", "cycle": "pivot", "bench": "paper"},
    "vary": [{"path": "profile.mass_kg", "values": [18000, 20000]}],
}


@pytest.fixture
def studies_api(sqlite_settings: Settings, monkeypatch: pytest.MonkeyPatch) -> Iterator[Api]:
    """The app with the studies router (until ``server.main`` registers it)."""
    monkeypatch.delenv("DDTV_STUDY_SCHEDULER", raising=False)
    app = create_app(sqlite_settings)
    if not any(getattr(r, "path", "") == "/api/studies" for r in app.routes):
        app.include_router(studies.router)
    with TestClient(app) as client:
        ctx: AppContext = app.state.ctx
        tokens = {role: token_for(ctx, role) for role in ("viewer", "operator")}
        yield Api(client, ctx, tokens)


def test_post_progress_and_downloads(studies_api: Api) -> None:
    api = studies_api
    assert api.post("/api/studies", json=STUDY, role="viewer").status_code == 403
    answer = api.post("/api/studies", json=STUDY)
    assert answer.status_code == 202, answer.text
    study = answer.json()
    assert study["n_variants"] == 2 and study["state"] == "running"
    deadline = time.monotonic() + 240
    while study["state"] == "running" and time.monotonic() < deadline:
        time.sleep(0.5)
        study = api.get(f"/api/studies/{study['id']}").json()
    assert study["state"] == "finished", study
    assert (study["done"], study["completed"]) == (2, 2)
    assert [s["id"] for s in api.get("/api/studies").json()] == [study["id"]]
    parquet = api.get(f"/api/studies/{study['id']}/results.parquet")
    table = pq.read_table(io.BytesIO(parquet.content))
    assert table.column("profile.mass_kg").to_pylist() == [18000, 20000]
    rows = list(
        csv.DictReader(io.StringIO(api.get(f"/api/studies/{study['id']}/results.csv").text))
    )
    assert [r["profile.mass_kg"] for r in rows] == ["18000", "20000"]
    assert float(rows[0]["mu.filtered.rms_pct"]) == table.column("mu.filtered.rms_pct")[0].as_py()


def test_bad_entry_is_a_422_naming_it(studies_api: Api) -> None:
    bad = {**STUDY, "vary": [{"path": "profile.mass_kg", "values": [-1]}]}
    answer = studies_api.post("/api/studies", json=bad)
    assert answer.status_code == 422
    (problem,) = answer.json()["detail"]
    assert problem["loc"] == ["body", "vary[0] (profile.mass_kg)"]
    assert "value -1" in problem["msg"]
    assert studies_api.get("/api/studies").json() == []
    assert studies_api.get("/api/studies/0123456789ab").status_code == 404
