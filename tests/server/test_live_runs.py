"""Runs on a live server with the real controller worker and simulated bench."""

from __future__ import annotations

import io
import itertools
from pathlib import Path
from typing import Any

import httpx
import numpy as np
import pytest

from controller.data.rundata import SIM_COLUMNS
from server.settings import Settings
from tests.server.conftest import (
    LiveServer,
    WorkerThread,
    fast_run,
    free_port,
    upload_cycle,
    wait_for,
    wait_run,
)


def test_fast_run_completes_with_every_sample_stored(
    live: LiveServer, live_bench: WorkerThread
) -> None:
    def post(url: str, **kw: Any) -> httpx.Response:
        return live.http.post(url, headers=live.headers(), **kw)

    upload_cycle(post, "slopes-2s", 2.0)
    r = post("/api/runs", json={"profile": "30t", "cycle": "slopes-2s", "pace": "fast"})
    assert r.status_code == 201, r.text
    run = r.json()
    assert run["state"] in ("queued", "running")
    done = wait_run(live, run["id"], ("completed", "aborted", "failed"))
    assert done["state"] == "completed", done
    # the cycle's 1001 samples, then the ramp to the safe state (recorded too)
    assert done["samples"] >= 1001
    assert done["stored_rows"] == done["samples"]
    assert done["summary"]["mu"]["filtered"]["n_included"] > 0
    assert done["reproduction"]["cycle_sha256"] == done["cycle_sha256"]
    csv = live.http.get(f"/api/runs/{run['id']}/report.csv", headers=live.headers("viewer"))
    assert csv.status_code == 200
    lines = csv.text.splitlines()
    assert lines[0] == ",".join(SIM_COLUMNS)  # the run has the vehicle columns
    table = np.loadtxt(io.StringIO(csv.text), delimiter=",", skiprows=1)
    assert table.shape == (done["samples"], len(SIM_COLUMNS))
    np.testing.assert_allclose(np.diff(table[:, 0]), 0.002, atol=1e-9)
    wait_for(
        lambda: live.http.get(f"/api/runs/{run['id']}", headers=live.headers("viewer")).json()[
            "validation"
        ],
        "validation",
    )


def test_campaign_runs_in_order_passes_and_reports(
    live: LiveServer, live_bench: WorkerThread
) -> None:
    """A two-group schedule (20 t and 30 t on a short cycle) run fast: criteria evaluated,
    run PDF/MDF4 and the campaign PDF/CSV produced from the stored data."""
    from asammdf import MDF
    from pypdf import PdfReader

    hdr = live.headers()
    upload_cycle(lambda u, **kw: live.http.post(u, headers=hdr, **kw), "straight-2s", 2.0)
    crit = [{"metric": "mu.filtered.within_2pct", "op": ">=", "threshold": 0.5}]
    body = {
        "name": "mini Table 2",
        "groups": [
            {"name": "g1 20t", "profile": "20t", "cycle": "straight-2s", "criteria": crit},
            {"name": "g2 30t", "profile": "30t", "cycle": "straight-2s", "criteria": crit},
        ],
    }
    r = live.http.post("/api/schedules", headers=hdr, json=body)
    assert r.status_code == 201, r.text
    started = live.http.post(
        f"/api/schedules/{r.json()['id']}/start", headers=hdr, json={"pace": "fast"}
    )
    assert started.status_code == 201, started.text
    ids = started.json()["run_ids"]
    runs = [wait_run(live, i, ("completed", "aborted", "failed")) for i in ids]
    assert [x["state"] for x in runs] == ["completed", "completed"]
    assert [x["profile"] for x in runs] == ["20t", "30t"]
    assert runs[0]["ended_at"] <= runs[1]["started_at"]  # one bench: one after the other
    assert all(x["passed"] is True for x in runs)
    assert runs[0]["criteria"][0]["value"] >= 0.5
    v = runs[0]["summary"]["eri_kg_m2"]["total"]
    assert v == pytest.approx(1959.29, abs=0.01)

    view = live.headers("viewer")
    pdf = live.http.get(f"/api/runs/{ids[1]}/report.pdf", headers=view)
    assert pdf.status_code == 200 and pdf.content.startswith(b"%PDF")
    text = "".join(page.extract_text() for page in PdfReader(io.BytesIO(pdf.content)).pages)
    assert "2777.25" in text
    mf4 = live.http.get(f"/api/runs/{ids[1]}/data.mf4", headers=view)
    assert mf4.status_code == 200
    path = live.ctx.settings.data_dir / "check.mf4"
    path.write_bytes(mf4.content)
    mdf = MDF(path)
    try:
        speed = mdf.get("omega_act_l_rad_s")
        assert speed.unit == "rad/s"
        assert len(speed.samples) == runs[1]["samples"]
    finally:
        mdf.close()
    camp_pdf = live.http.get(f"/api/schedules/{r.json()['id']}/report.pdf", headers=view)
    assert camp_pdf.content.startswith(b"%PDF")
    camp_csv = live.http.get(f"/api/schedules/{r.json()['id']}/report.csv", headers=view)
    assert len(camp_csv.text.strip().splitlines()) == 3  # header + two runs
    campaign = live.http.get(f"/api/campaigns/{started.json()['campaign_id']}", headers=view).json()
    assert campaign["progress"] == pytest.approx(1.0)
    assert campaign["state"] == "finished"


def test_recorded_data_upload_gets_the_model_validation(
    live: LiveServer, live_bench: WorkerThread
) -> None:
    """A run's own CSV export is a valid recording: replaying its drive torques through the
    same bench model reproduces its speeds closely; a recording with a bad column is 422."""
    hdr = live.headers()
    run = done = fast_run(live, "slopes-1s", 1.0, "30t", bench_parameters="paper")
    assert done["state"] == "completed"
    full = live.http.get(f"/api/runs/{run['id']}/report.csv", headers=hdr).content
    # the test part only: after the cycle the bench ramps to its safe state, which the
    # emulation model does not describe
    csv = b"\n".join(full.split(b"\n")[: 1 + 501]) + b"\n"
    r = live.http.post(
        "/api/recordings",
        headers=hdr,
        data={"profile": "30t", "bench_parameters": "paper", "name": "export"},
        files={"file": ("run.csv", csv, "text/csv")},
    )
    assert r.status_code == 201, r.text
    fit: dict[str, Any] = r.json()["validation"]
    assert fit["left"]["rmse_kmh"] < 0.05 and fit["right"]["rmse_kmh"] < 0.05
    bad = csv.replace(b"slope_deg", b"slope", 1)
    r = live.http.post(
        "/api/recordings",
        headers=hdr,
        data={"profile": "30t"},
        files={"file": ("bad.csv", bad, "text/csv")},
    )
    assert r.status_code == 422
    assert r.json()["detail"][0]["loc"] == ["body", "file", "slope_deg"]
    assert len(live.http.get("/api/recordings", headers=hdr).json()) == 1
    # the run's own Section 6.2 check replays its running part only (not the ramp to safe)
    stored = wait_for(
        lambda: live.http.get(f"/api/runs/{run['id']}", headers=hdr).json()["validation"],
        "the run's model validation",
    )
    assert stored["left"]["rmse_kmh"] < 0.05 and stored["right"]["rmse_kmh"] < 0.05
    curves = live.http.get(f"/api/runs/{run['id']}/validation", headers=hdr).json()
    assert len(curves["t_s"]) == len(curves["measured_l_rad_s"]) > 100


@pytest.mark.parametrize("database_url", ["postgresql"], indirect=True)
def test_fast_run_stores_every_sample_on_postgresql(settings: Settings, tmp_path: Path) -> None:
    """The same path (hub, chunk store, acks, analysis) against PostgreSQL."""
    server = LiveServer(settings.model_copy(update={"port": free_port()})).start()
    worker = WorkerThread(
        server.ws_url, server.bench_token("pg-bench"), "pg-bench", tmp_path / "runs"
    )
    worker.start()
    try:
        wait_for(lambda: server.ctx.hub.links, "the worker to connect")
        hdr = server.headers()
        run = done = fast_run(server, "slopes-1s", 1.0)
        assert done["state"] == "completed"
        assert done["stored_rows"] == done["samples"] > 500
        rows = server.http.get(
            f"/api/runs/{run['id']}/series",
            headers=hdr,
            params={"columns": "t_s", "points": 100_000},
        ).json()
        ts = [r[0] for r in rows["rows"]]
        assert len(ts) == done["samples"]
        assert ts == sorted(ts) and len(set(ts)) == len(ts)
    finally:
        worker.stop()
        server.stop()


def test_recorded_mdf4_upload_is_read_by_channel_name(
    live: LiveServer, live_bench: WorkerThread
) -> None:
    """The run's own data.mf4 is a valid recording (channels by the CSV's names)."""
    hdr = live.headers()
    run = fast_run(live, "straight-1s", 1.0)
    assert run["state"] == "completed"
    mf4 = live.http.get(f"/api/runs/{run['id']}/data.mf4", headers=hdr).content
    r = live.http.post(
        "/api/recordings",
        headers=hdr,
        data={"profile": "20t", "bench_parameters": "combined"},
        files={"file": ("run.mf4", mf4, "application/octet-stream")},
    )
    assert r.status_code == 201, r.text
    doc = r.json()
    assert doc["format"] == "mf4"
    assert doc["n_samples"] == wait_run(live, run["id"], ("completed",))["samples"]
    assert doc["validation"]["left"]["rmse_kmh"] >= 0
    broken = live.http.post(
        "/api/recordings",
        headers=hdr,
        data={"profile": "20t"},
        files={"file": ("bad.mf4", mf4[:2000], "application/octet-stream")},
    )
    assert broken.status_code == 422
    assert broken.json()["detail"][0]["loc"][:2] == ["body", "file"]


def test_series_of_a_time_range_is_stepped_by_the_rows_in_it(
    live: LiveServer, live_bench: WorkerThread
) -> None:
    """What the live page fills its window from when the server has no history: a time
    range of a long run comes back at the resolution asked for, not the run's."""
    hdr = live.headers()
    run = done = fast_run(live, "slopes-4s", 4.0)
    assert done["state"] == "completed" and done["stored_rows"] > 2000

    def series(**params: Any) -> dict[str, Any]:
        r = live.http.get(f"/api/runs/{run['id']}/series", headers=hdr, params=params)
        assert r.status_code == 200, r.text
        doc: dict[str, Any] = r.json()
        return doc

    full = series(columns="t_s,mu_pct", points=100_000)["rows"]
    in_range = [row for row in full if 1.0 <= row[0] <= 2.0]
    assert len(in_range) == 501  # 1 s at 500 Hz, both ends included
    # enough points asked for: exactly the stored rows of the range
    assert series(columns="t_s,mu_pct", points=1000, t_from=1.0, t_to=2.0)["rows"] == in_range
    # 100 points: every 6th row of the range (about 503 rows with the edges' margin; the
    # step of the whole run would be 21 or more)
    doc = series(columns="t_s", points=100, t_from=1.0, t_to=2.0)
    ts = [row[0] for row in doc["rows"]]
    assert doc["step"] == 6
    assert 80 <= len(ts) <= 100
    assert all(1.0 <= t <= 2.0 for t in ts)
    assert all(abs(b - a - 0.012) < 1e-9 for a, b in itertools.pairwise(ts))
    # the whole run: at most the points asked for
    assert 90 <= len(series(columns="t_s", points=100)["rows"]) <= 100
    # an open-ended range: from 3 s to the end
    tail = series(columns="t_s", points=100_000, t_from=3.0)["rows"]
    assert [row[0] for row in tail] == [row[0] for row in full if row[0] >= 3.0]


def test_a_run_on_snow_reaches_the_worker_and_holds_the_closed_form_slip(
    live: LiveServer, live_bench: WorkerThread
) -> None:
    """The terrain goes to the worker in ``start``: 20 t on snow at 10 deg and 10 km/h,
    steady, against TERRAIN.md section 4's worked example (slip 2.489 %, T_d 7,615.3 N m per
    side; the hull at the target speed, the sprocket faster)."""
    hdr = live.headers()
    steady = "\n".join(f"{0.002 * k:.3f},10.0,10.0" for k in range(10_001))
    r = live.http.post(
        "/api/cycles",
        headers=hdr,
        data={"name": "snow-10deg"},
        files={"file": ("snow.csv", f"t_s,slope_deg,v_target_kmh\n{steady}\n", "text/csv")},
    )
    assert r.status_code == 201, r.text
    body = {"profile": "20t", "cycle": "snow-10deg", "pace": "fast", "terrain": "snow"}
    r = live.http.post("/api/runs", headers=hdr, json={**body, "initial_speed_kmh": 10.0})
    assert r.status_code == 201, r.text
    done = wait_run(live, r.json()["id"], ("completed", "aborted", "failed"))
    assert done["state"] == "completed", done
    assert done["terrain"] == "snow"
    csv = live.http.get(f"/api/runs/{done['id']}/report.csv", headers=live.headers("viewer"))
    names = csv.text.splitlines()[0].split(",")
    table = np.loadtxt(io.StringIO(csv.text), delimiter=",", skiprows=1)
    col = {n: table[:, i] for i, n in enumerate(names)}
    late = (col["t_s"] > 15.0) & (col["t_s"] <= 20.0)
    assert np.all(col["terrain"][late] == 5)  # snow's code
    for side in ("l", "r"):
        assert abs(100 * np.mean(col[f"slip_{side}"][late]) - 2.489) < 0.05
        assert np.mean(col[f"T_d_{side}_Nm"][late]) == pytest.approx(7615.3, rel=0.01)
    assert np.mean(col["v_vehicle_kmh"][late]) == pytest.approx(10.0, abs=0.05)
    assert done["summary"]["terrain"]["snow"]["samples"] > 0


def test_the_builtin_course_runs_by_distance_to_its_end(
    live: LiveServer, live_bench: WorkerThread
) -> None:
    """``sand-hill`` goes to the worker as its CSV (the worker reads a course so): the run
    ends ``completed`` at the course's last distance, over each of its terrains."""
    body = {"profile": "20t", "cycle": "sand-hill", "pace": "fast"}
    r = live.http.post("/api/runs", headers=live.headers(), json=body)
    assert r.status_code == 201, r.text
    done = wait_run(live, r.json()["id"], ("completed", "aborted", "failed"), timeout=300)
    assert done["state"] == "completed", done
    csv = live.http.get(f"/api/runs/{done['id']}/report.csv", headers=live.headers("viewer"))
    names = csv.text.splitlines()[0].split(",")
    table = np.loadtxt(io.StringIO(csv.text), delimiter=",", skiprows=1)
    s_m, terrain = table[:, names.index("s_m")], table[:, names.index("terrain")]
    assert np.nanmax(s_m) == pytest.approx(1500.0, abs=5.0)  # then the ramp to rest: NaN
    assert {0.0, 1.0, 5.0} <= set(np.unique(terrain))  # hard, dry-sand, snow
