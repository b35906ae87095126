"""Off-road on the server: terrains (built-in and uploaded), a run's and a schedule group's
terrain and the 422s that guard them, courses (CSV and GPX uploads, the built-in sand-hill,
the profile against distance), and what a run's ``start`` carries."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest
from sqlalchemy import select

from controller.data.rundata import RUN_COLUMNS, RUN_FILE_COLUMNS, SIM_COLUMNS
from controller.data.terrain import list_terrains
from controller.protocol import CycleSpec, Start
from server.db.base import transaction
from server.db.models import Cycle, Run
from server.db.runstore import store_chunk
from server.terrains import cycle_spec, start_terrain
from tests.server.conftest import Api
from tests.server.reports.builders import LEGACY_COLUMNS
from tests.server.resources import profile_doc, register_bench
from tests.server.test_response_models import COURSE_CSV, SOIL, gpx_route

LONG_ROUTE = (
    b'<gpx><trk><trkseg><trkpt lat="0" lon="0"><ele>0</ele></trkpt>'
    b'<trkpt lat="0" lon="30"><ele>0</ele></trkpt></trkseg></trk></gpx>'
)
HUGE_ELEVATION = (
    b'<gpx><trk><trkseg><trkpt lat="1" lon="1"><ele>1e308</ele></trkpt>'
    b'<trkpt lat="1.001" lon="1"><ele>-1e308</ele></trkpt></trkseg></trk></gpx>'
)


def _detail(r: Any) -> dict[str, Any]:
    assert r.status_code == 422, r.text
    first: dict[str, Any] = r.json()["detail"][0]
    return first


def _runs(api: Api) -> list[dict[str, Any]]:
    runs: list[dict[str, Any]] = api.get("/api/runs").json()
    return runs


def test_terrains_list_the_builtins_with_their_parameters(api: Api) -> None:
    listed = api.get("/api/terrains").json()
    assert [t["name"] for t in listed] == [t["name"] for t in list_terrains()]
    by_name = {t["name"]: t for t in listed}
    assert by_name["hard"]["soft"] is False and by_name["hard"]["n"] is None
    sand = by_name["dry-sand"]
    assert (sand["code"], sand["n"], sand["friction_angle_deg"]) == (1, 1.1, 28.0)
    assert sand["builtin"] is True and sand["created_at"] is None


def test_a_terrain_uploads_lists_and_is_deleted(api: Api) -> None:
    r = api.post("/api/terrains", json={**SOIL, "description": "ours"})
    assert r.status_code == 201, r.text
    doc = r.json()
    assert doc["builtin"] is False and doc["code"] is None and doc["n"] == 1.1
    assert api.get("/api/terrains").json()[-1]["name"] == "my-sand"
    assert api.get("/api/terrains/my-sand").json() == doc
    assert api.get("/api/terrains/snow").json()["code"] == 5
    assert api.delete("/api/terrains/my-sand").status_code == 204
    assert api.get("/api/terrains/my-sand").status_code == 404
    assert api.delete("/api/terrains/snow").status_code == 409


@pytest.mark.parametrize(
    ("change", "field"),
    [
        ({"n": 0}, "n"),
        ({"friction_angle_deg": 75}, "friction_angle_deg"),
        ({"shear_modulus_k_m": None}, "shear_modulus_k_m"),
        ({"bulk": 1}, "bulk"),
        ({"name": "dry-sand"}, "name"),
    ],
)
def test_a_bad_terrain_upload_is_422_naming_the_field(
    api: Api, change: dict[str, Any], field: str
) -> None:
    detail = _detail(api.post("/api/terrains", json={**SOIL, **change}))
    assert detail["loc"][:2] == ["body", field]
    assert [t["name"] for t in api.get("/api/terrains").json()] == [
        t["name"] for t in list_terrains()
    ]


def test_a_run_takes_a_builtin_an_uploaded_or_an_inline_terrain(api: Api) -> None:
    register_bench(api)
    assert api.post("/api/terrains", json=SOIL).status_code == 201
    body = {"profile": "20t", "cycle": "straight"}
    sand = api.post("/api/runs", json={**body, "terrain": "dry-sand"}).json()
    assert sand["terrain"] == "dry-sand"
    assert sand["reproduction"]["terrain"] == "dry-sand"
    ours = api.post("/api/runs", json={**body, "terrain": "my-sand"}).json()
    assert ours["terrain"] == "my-sand" and ours["reproduction"]["terrain"] == SOIL
    inline = {**SOIL, "name": "inline-clay", "cohesion_kpa": 20.0}
    inlined = api.post("/api/runs", json={**body, "terrain": inline}).json()
    assert inlined["terrain"] == "inline-clay"
    assert inlined["reproduction"]["terrain"]["cohesion_kpa"] == 20.0
    hard = api.post("/api/runs", json=body).json()
    assert hard["terrain"] == "hard" and hard["reproduction"]["terrain"] is None
    assert hard["reproduction"]["course_terrains"] == []
    # the terrain goes into the run's start message as the protocol takes it
    with transaction(api.ctx.sessions) as db:
        for run_id, expected in (
            (sand["id"], "dry-sand"),
            (ours["id"], SOIL),
            (hard["id"], None),
        ):
            run = db.get(Run, run_id)
            assert run is not None
            fields = start_terrain(run)
            assert fields["terrain"] == expected
            msg = Start(
                run_id=run.wire_id,
                profile=run.profile_version.data,
                bench=run.bench_parameters,
                cycle=CycleSpec(builtin="straight"),
                **fields,
            )
            assert msg.terrain == expected


@pytest.mark.parametrize(
    ("terrain", "field"),
    [
        ("quicksand", ["body", "terrain"]),
        ({**SOIL, "n": -1}, ["body", "terrain", "n"]),
        ({**SOIL, "name": "snow"}, ["body", "terrain", "name"]),
        ({**SOIL, "extra": 1}, ["body", "terrain", "extra"]),
        (5, ["body", "terrain"]),
    ],
)
def test_a_bad_run_terrain_is_422_naming_it_and_queues_nothing(
    api: Api, terrain: Any, field: list[Any]
) -> None:
    register_bench(api)
    r = api.post("/api/runs", json={"profile": "20t", "cycle": "straight", "terrain": terrain})
    detail = _detail(r)
    assert detail["loc"][: len(field)] == field, detail
    assert _runs(api) == []


def test_a_soft_terrain_needs_the_profile_tracks(api: Api) -> None:
    register_bench(api)
    doc = profile_doc("no-tracks", tracks=None)
    assert api.post("/api/profiles", json=doc).status_code == 201
    body = {"profile": "no-tracks", "cycle": "straight"}
    detail = _detail(api.post("/api/runs", json={**body, "terrain": "snow"}))
    assert detail["loc"] == ["body", "terrain"]
    assert "tracks" in detail["msg"] and "no-tracks" in detail["msg"]
    assert api.post("/api/runs", json={**body, "terrain": "hard"}).status_code == 201
    # a course with soft rows needs them too (its field: the cycle)
    detail = _detail(api.post("/api/runs", json={"profile": "no-tracks", "cycle": "sand-hill"}))
    assert detail["loc"] == ["body", "cycle"] and "tracks" in detail["msg"]
    assert len(_runs(api)) == 1


def test_schedule_groups_store_check_and_run_their_terrain(api: Api) -> None:
    register_bench(api)
    assert api.post("/api/terrains", json=SOIL).status_code == 201
    group = {"name": "g", "profile": "20t", "cycle": "straight"}
    body = {"name": "soil", "groups": [group, {**group, "name": "s", "terrain": "my-sand"}]}
    r = api.post("/api/schedules", json=body)
    assert r.status_code == 201, r.text
    assert [g["terrain"] for g in r.json()["groups"]] == ["hard", "my-sand"]
    assert api.delete("/api/terrains/my-sand").status_code == 409
    started = api.post("/api/schedules/soil/start", json={"pace": "fast"}).json()
    terrains = [api.get(f"/api/runs/{i}").json()["terrain"] for i in started["run_ids"]]
    assert terrains == ["hard", "my-sand"]
    bad = {**body, "name": "bad", "groups": [{**group, "terrain": "mud"}]}
    assert _detail(api.post("/api/schedules", json=bad))["loc"] == ["body", "groups", 0, "terrain"]
    assert api.post("/api/profiles", json=profile_doc("bare", tracks=None)).status_code == 201
    soft = {**group, "profile": "bare", "terrain": "snow"}
    detail = _detail(api.post("/api/schedules", json={**body, "name": "bad", "groups": [soft]}))
    assert detail["loc"] == ["body", "groups", 0, "terrain"] and "tracks" in detail["msg"]
    assert [s["name"] for s in api.get("/api/schedules").json()].count("bad") == 0


def test_the_builtin_course_is_listed_and_profiled(api: Api) -> None:
    cycles = {c["name"]: c for c in api.get("/api/cycles").json()}
    hill = cycles["sand-hill"]
    assert hill["kind"] == "course" and hill["builtin"] is True
    profile = api.get("/api/cycles/sand-hill/course").json()
    assert profile["length_m"] == 1500.0 and profile["rows"] == hill["n_samples"]
    assert profile["nominal_duration_s"] == pytest.approx(hill["duration_s"])
    assert [s["terrain"] for s in profile["sections"]] == [
        "hard",
        "dry-sand",
        "snow",
        "hard",
    ]
    assert profile["sections"][0]["s_from_m"] == 0.0
    assert profile["sections"][-1]["s_to_m"] == 1500.0
    # 12 % from 640 m to 860 m, ramped over 40 m on each side: 220 m + 40 m at 12 %
    rise = profile["elevation_m"][-1]
    assert rise == pytest.approx((220 + 40) * math.sin(math.atan(0.12)), rel=1e-9)
    assert max(profile["grade_pct"]) == pytest.approx(12.0, rel=1e-9)
    assert profile["curvature_1_m"] is None
    assert api.get("/api/cycles/straight/course").status_code == 404
    assert api.get("/api/cycles/sand-hill/preview").status_code == 409


def test_a_course_csv_uploads_with_an_uploaded_terrain(api: Api) -> None:
    files = {"file": ("c.csv", COURSE_CSV)}
    r = api.post("/api/cycles", data={"name": "c"}, files=files)
    detail = _detail(r)  # my-sand is not uploaded yet
    assert detail["loc"][:3] == ["body", "file", "terrain"] and "my-sand" in detail["msg"]
    assert api.post("/api/terrains", json=SOIL).status_code == 201
    r = api.post("/api/cycles", data={"name": "c"}, files=files)
    assert r.status_code == 201, r.text
    doc = r.json()
    assert (doc["kind"], doc["n_samples"]) == ("course", 3)
    assert doc["duration_s"] == pytest.approx(100 / (10 / 3.6))
    profile = api.get("/api/cycles/c/course").json()
    assert profile["terrain"] == ["hard", "my-sand", "hard"]
    assert profile["curvature_1_m"] == [0.0, 0.0, 0.0]
    # the course keeps its terrain: a run on it sends the terrain's JSON
    register_bench(api)
    run = api.post("/api/runs", json={"profile": "20t", "cycle": "c"}).json()
    assert run["reproduction"]["course_terrains"] == [SOIL]
    assert api.get("/api/cycles/c/cycle.csv").content == COURSE_CSV
    bad = b"s_m,slope_deg,v_target_kmh\n0,0,10\n0,0,10\n"
    detail = _detail(api.post("/api/cycles", data={"name": "b"}, files={"file": ("b.csv", bad)}))
    assert detail["loc"][:3] == ["body", "file", "s_m"]


def test_a_gpx_route_becomes_a_course(api: Api) -> None:
    files = {"file": ("route.gpx", gpx_route(200))}
    form = {"name": "route", "smooth_m": "40", "v_kmh": "15", "terrain": "snow"}
    r = api.post("/api/cycles/gpx", data=form, files=files)
    assert r.status_code == 201, r.text
    doc = r.json()
    assert doc["kind"] == "course" and "200 points" in doc["description"]
    profile = api.get("/api/cycles/route/course").json()
    step = 5e-5 * math.pi / 180 * 6_366_000  # about 5.56 m a point
    assert profile["length_m"] == pytest.approx(199 * step, rel=0.01)
    assert profile["sections"] == [
        {"s_from_m": 0.0, "s_to_m": profile["length_m"], "terrain": "snow"}
    ]
    grade = 100 * 0.1 / step
    assert profile["grade_pct"][len(profile["grade_pct"]) // 2] == pytest.approx(grade, rel=0.02)
    assert set(profile["v_target_kmh"]) == {15.0}
    assert api.get("/api/cycles/route/cycle.csv").text.startswith("s_m,slope_deg,v_target_kmh")


@pytest.mark.parametrize(
    ("form", "data", "field"),
    [
        ({"smooth_m": "1"}, None, "smooth_m"),
        ({"v_kmh": "500"}, None, "v_kmh"),
        ({"v_kmh": "10", "speed_from_time": "true"}, None, "v_kmh"),
        ({"terrain": "mud"}, None, "terrain"),
        ({"speed_from_time": "true"}, None, "file"),  # the points have no times
        ({}, b"<kml></kml>", "file"),
        ({}, b"not xml", "file"),
        ({}, LONG_ROUTE, "file"),  # 3300 km: more rows than a course may have
        ({}, HUGE_ELEVATION, "file"),
    ],
)
def test_a_bad_gpx_upload_is_422_and_stores_nothing(
    api: Api, form: dict[str, str], data: bytes | None, field: str
) -> None:
    before = api.get("/api/cycles").json()
    files = {"file": ("r.gpx", data if data is not None else gpx_route())}
    detail = _detail(api.post("/api/cycles/gpx", data={"name": "r", **form}, files=files))
    assert detail["loc"][:2] == ["body", field], detail
    assert api.get("/api/cycles").json() == before


def test_stored_runs_keep_a_terrain_of_their_own(api: Api) -> None:
    """A run from before terrains (no ``terrain`` stored) reads as hard."""
    register_bench(api)
    run = api.post("/api/runs", json={"profile": "20t", "cycle": "straight"}).json()
    with transaction(api.ctx.sessions) as db:
        row = db.scalars(select(Run).where(Run.id == run["id"])).one()
        row.terrain = None
    again = api.get(f"/api/runs/{run['id']}").json()
    assert again["terrain"] == "hard" and again["reproduction"]["terrain"] is None


def _stored_run(api: Api, columns: tuple[str, ...], n: int = 1500) -> int:
    """A completed run on the sand with ``n`` rows of ``columns`` stored as the hub stores
    telemetry (slip rising to 0.2 where the run has the column)."""
    run = api.post("/api/runs", json={"profile": "20t", "cycle": "straight"}).json()
    rows = np.zeros((n, len(columns)))
    at = {name: i for i, name in enumerate(columns)}
    rows[:, at["t_s"]] = np.arange(n) / 500.0
    rows[:, at["k"]] = np.arange(n)
    rows[:, at["omega_act_l_rad_s"]] = rows[:, at["omega_ref_rad_s"]] = 9.0
    rows[:, at["mu_pct"]] = np.nan
    if "slip_l" in at:
        rows[:, at["slip_l"]] = np.linspace(0, 0.2, n)
        rows[:, at["v_vehicle_kmh"]] = 8.0
    with transaction(api.ctx.sessions) as db:
        store_chunk(db, run["id"], 0, 0, 0, rows[: n // 2], list(columns))
        store_chunk(db, run["id"], 1, 1, n // 2, rows[n // 2 :], list(columns))
        row = db.get(Run, run["id"])
        assert row is not None
        row.state, row.samples, row.terrain = "completed", n, "dry-sand"
        row.summary = {"duration_s": n / 500.0}
        if "slip_l" in at:
            row.summary |= {"terrain": {"dry-sand": {"samples": n}}, "traction_limited_s": 0.5}
    run_id: int = run["id"]
    return run_id


@pytest.mark.parametrize("columns", [LEGACY_COLUMNS, RUN_FILE_COLUMNS], ids=["34", "41"])
def test_a_stored_run_reads_by_its_own_columns(api: Api, columns: tuple[str, ...]) -> None:
    register_bench(api)
    run_id = _stored_run(api, columns)
    csv = api.get(f"/api/runs/{run_id}/report.csv")
    assert csv.status_code == 200
    lines = csv.text.splitlines()
    assert lines[0] == ",".join(SIM_COLUMNS if len(columns) == 41 else RUN_COLUMNS)
    assert len(lines) == 1 + 1500
    last = lines[-1].split(",")
    if len(columns) == 41:
        assert float(last[SIM_COLUMNS.index("slip_l")]) == pytest.approx(0.2)
    assert api.get(f"/api/runs/{run_id}/data.mf4").status_code == 200
    pdf = api.get(f"/api/runs/{run_id}/report.pdf")
    assert pdf.status_code == 200 and pdf.content.startswith(b"%PDF")
    wanted = "t_s,v_vehicle_kmh,slip_l,slip_r" if len(columns) == 41 else "t_s,mu_pct"
    series = api.get(f"/api/runs/{run_id}/series", params={"columns": wanted, "points": 10})
    assert series.status_code == 200 and series.json()["columns"] == wanted.split(",")
    if len(columns) == 34:  # the vehicle columns are not the run's: named in the 422
        r = api.get(f"/api/runs/{run_id}/series", params={"columns": "t_s,slip_l"})
        assert "slip_l" in _detail(r)["msg"]


def test_a_course_names_its_own_terrains_and_goes_as_csv(api: Api) -> None:
    register_bench(api)
    body = {"profile": "20t", "cycle": "sand-hill"}
    detail = _detail(api.post("/api/runs", json={**body, "terrain": "snow"}))
    assert detail["loc"] == ["body", "terrain"] and "course" in detail["msg"]
    run = api.post("/api/runs", json={**body, "terrain": "hard"}).json()
    assert run["terrain"] == "hard" and run["duration_s"] > 0
    with transaction(api.ctx.sessions) as db:
        row = db.get(Run, run["id"])
        assert row is not None
        spec = cycle_spec(row.cycle)  # the worker reads a course from its CSV
        assert spec.builtin is None and spec.name == "sand-hill"
        assert spec.csv is not None and spec.csv.startswith("s_m,")
        straight = db.scalars(select(Cycle).where(Cycle.name == "straight")).one()
        assert cycle_spec(straight).builtin == "straight"
