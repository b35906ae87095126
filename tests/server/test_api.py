"""The REST API in process, on SQLite and on PostgreSQL: the seeded data, profiles and
cycles, bad input."""

from __future__ import annotations

import copy

import pytest

from controller.data.builtin import load_profile
from controller.data.profile import PHYSICAL_ROAD_LOAD
from controller.physics.eri import eri_breakdown
from tests.server.conftest import Api, cycle_csv, upload_cycle
from tests.server.resources import profile_doc, register_bench, turn_csv

# --- fixed points ------------------------------------------------------------------------


def test_health_needs_no_sign_in(api: Api) -> None:
    r = api.client.get("/api/health")
    assert r.status_code == 200
    assert r.json() == {"status": "ok"}


def test_seeded_profiles_carry_the_core_eri_breakdown(api: Api) -> None:
    profiles = {p["name"]: p for p in api.get("/api/profiles").json()}
    assert set(profiles) >= {"20t", "30t"}
    for name in ("20t", "30t"):
        expected = eri_breakdown(load_profile(name)).as_dict()
        assert profiles[name]["eri"] == pytest.approx(expected)
        assert isinstance(profiles[name]["id"], int)
    assert profiles["30t"]["eri"]["total"] == pytest.approx(2777.2539, abs=1e-3)


def test_table2_schedule_is_seeded_with_its_three_groups(api: Api) -> None:
    schedules = api.get("/api/schedules").json()
    table2 = next(s for s in schedules if s["name"] == "Table 2 (paper)")
    assert [(g["profile"], g["cycle"]) for g in table2["groups"]] == [
        ("20t", "straight"),
        ("30t", "straight"),
        ("30t", "slopes"),
    ]
    crit = table2["groups"][0]["criteria"][0]
    assert (crit["metric"], crit["op"], crit["threshold"]) == (
        "mu.filtered.within_2pct",
        ">=",
        0.99,
    )


def test_the_steering_schedule_is_seeded_with_per_side_criteria(api: Api) -> None:
    steering = next(s for s in api.get("/api/schedules").json() if s["name"] == "Steering")
    assert [(g["profile"], g["cycle"]) for g in steering["groups"]] == [
        ("20t", "turns"),
        ("30t", "turns"),
        ("20t", "pivot"),
    ]
    assert {g["bench_parameters"] for g in steering["groups"]} == {"combined"}
    turns = [(c["metric"], c["op"], c["threshold"]) for c in steering["groups"][0]["criteria"]]
    assert turns == [
        ("mu.per_side.left.filtered.within_2pct", ">=", 0.99),
        ("mu.per_side.right.filtered.within_2pct", ">=", 0.99),
    ]
    meta = api.get("/api/meta").json()
    assert "mu.per_side.right.filtered.within_2pct" in meta["metrics"]
    assert "steering.peak_outer_torque_nm" in meta["metrics"]


def test_cycles_seeded_and_previewed(api: Api) -> None:
    names = {c["name"]: c for c in api.get("/api/cycles").json()}
    assert names["straight"]["n_samples"] == 50001
    assert names["straight"]["duration_s"] == pytest.approx(100.0)
    prev = api.get(f"/api/cycles/{names['slopes']['id']}/preview", params={"points": 500}).json()
    assert 500 <= len(prev["t_s"]) <= 501
    assert max(prev["slope_deg"]) == pytest.approx(20.0)
    assert len(prev["v_target_kmh"]) == len(prev["t_s"])


# --- profiles ----------------------------------------------------------------------------


def test_profile_create_update_keeps_versions(api: Api) -> None:
    r = api.post("/api/profiles", json=profile_doc("25t", mass_kg=25000))
    assert r.status_code == 201, r.text
    created = r.json()
    assert created["version"] == 1
    assert created["eri"] == pytest.approx(
        eri_breakdown(load_profile("20t").model_copy(update={"mass_kg": 25000})).as_dict()
    )
    r = api.put(f"/api/profiles/{created['id']}", json=profile_doc("25t", mass_kg=26000))
    assert r.status_code == 200
    assert r.json()["version"] == 2
    versions = api.get(f"/api/profiles/{created['id']}/versions").json()
    assert [v["data"]["mass_kg"] for v in versions] == [25000, 26000]
    assert api.get("/api/profiles/25t").json()["data"]["mass_kg"] == 26000


def test_run_keeps_the_profile_version_it_used(api: Api) -> None:
    register_bench(api)
    api.post("/api/profiles", json=profile_doc("25t", mass_kg=25000))
    run = api.post("/api/runs", json={"profile": "25t", "cycle": "straight"}).json()
    api.put("/api/profiles/25t", json=profile_doc("25t", mass_kg=27000))
    got = api.get(f"/api/runs/{run['id']}").json()
    assert got["profile_version"] == 1
    assert got["reproduction"]["profile"]["mass_kg"] == 25000
    assert got["reproduction"]["profile"]["drive_wheel_radius_m"] > 0  # the console's km/h


def test_bad_profile_is_422_naming_the_field_and_changes_nothing(api: Api) -> None:
    before = api.get("/api/profiles").json()
    bad = profile_doc("bad")
    bad["track"] = copy.deepcopy(bad["track"])
    bad["track"]["front_kg"] = -3
    r = api.post("/api/profiles", json=bad)
    assert r.status_code == 422
    assert r.json()["detail"][0]["loc"] == ["body", "track", "front_kg"]
    r = api.post("/api/profiles", json=profile_doc("bad", approach_angle_deg=95))
    assert r.status_code == 422
    first = r.json()["detail"][0]
    assert first["loc"] == ["body", "approach_angle_deg"]
    assert "between 0 and 90" in first["msg"]
    r = api.put("/api/profiles/20t", json=profile_doc("20t", mass_kg=100))  # < both tracks
    assert r.status_code == 422
    steering = dict(profile_doc()["steering"], lateral_resistance_max=1.6)
    r = api.post("/api/profiles", json=profile_doc("bad", steering=steering))
    assert r.status_code == 422
    first = r.json()["detail"][0]
    assert first["loc"] == ["body", "steering", "lateral_resistance_max"]
    assert "less than or equal to 1.5" in first["msg"]
    assert api.get("/api/profiles").json() == before


def test_a_profile_may_give_its_road_load_as_coastdown_coefficients_alone(api: Api) -> None:
    """Without the physical road-load fields the coefficients are required, and the 422
    names the first missing field; with them the profile is stored without those fields."""
    before = api.get("/api/profiles").json()
    alone = profile_doc("coast-only")
    for name in PHYSICAL_ROAD_LOAD:
        del alone[name]
    r = api.post("/api/profiles", json=alone)
    assert r.status_code == 422
    msg = r.json()["detail"][0]["msg"]
    assert "frontal_area_m2: required unless road_load gives the coastdown coefficients" in msg
    assert api.get("/api/profiles").json() == before
    alone["road_load"] = {"a_n": 9810.0, "b_n_s_m": 0.0, "c_n_s2_m2": 2.9524}
    r = api.post("/api/profiles", json=alone)
    assert r.status_code == 201, r.text
    data = api.get("/api/profiles/coast-only").json()["data"]
    assert data["road_load"]["a_n"] == 9810.0 and data["frontal_area_m2"] is None


def test_profile_name_clash_and_delete_rules(api: Api) -> None:
    r = api.post("/api/profiles", json=profile_doc("20t"))
    assert r.status_code == 422
    assert r.json()["detail"][0]["loc"] == ["body", "name"]
    assert api.delete("/api/profiles/20t").status_code == 409  # used by Table 2
    api.post("/api/profiles", json=profile_doc("tmp"))
    assert api.delete("/api/profiles/tmp").status_code == 204
    assert api.get("/api/profiles/tmp").status_code == 404
    assert api.post("/api/profiles", json=profile_doc("tmp")).status_code == 201


def test_references_by_name_or_id(api: Api) -> None:
    """A path reference is an id when it is ASCII digits, else a name: digits of other
    scripts are names (found by schemathesis: "¹" made int() fail, a 500)."""
    cycle = api.get("/api/cycles/straight").json()
    assert api.get(f"/api/cycles/{cycle['id']}").json()["name"] == "straight"
    for ref in ("¹", "٣", "²³", "999999999999"):
        for path in (f"/api/cycles/{ref}", f"/api/cycles/{ref}/cycle.csv", f"/api/profiles/{ref}"):
            r = api.get(path)
            assert r.status_code == 404, (path, r.text)
            assert ref in r.json()["detail"]


def test_eri_endpoint_computes_without_saving(api: Api) -> None:
    count = len(api.get("/api/profiles").json())
    r = api.post("/api/eri", role="viewer", json=profile_doc("preview"))
    assert r.json()["total"] == pytest.approx(eri_breakdown(load_profile("20t")).total)
    # the 2 x 2 steering inertia adds up to the straight-line ERI per side (physics.md §16.1)
    assert r.json()["steering_own"] + r.json()["steering_cross"] == pytest.approx(r.json()["side"])
    straight = api.post("/api/eri", role="viewer", json=profile_doc("straight", steering=None))
    assert "steering_own" not in straight.json()
    assert straight.json()["total"] == pytest.approx(r.json()["total"])
    assert len(api.get("/api/profiles").json()) == count


def test_a_profile_whose_inertia_overflows_is_refused_everywhere(api: Api) -> None:
    """Finite but huge values (a fuzzer's 1e308 kg) give an infinite yaw inertia: a 422
    naming what came out infinite, on preview, create and update alike; nothing stored."""
    huge = profile_doc("huge", mass_kg=1e308, tracks=None)
    count = len(api.get("/api/profiles").json())
    for send, path in (
        (api.post, "/api/eri"),
        (api.post, "/api/profiles"),
        (api.put, "/api/profiles/20t"),
    ):
        r = send(path, json=huge)
        assert r.status_code == 422, (path, r.text)
        (error,) = r.json()["detail"]
        assert error["loc"] == ["body", "profile"] and "infinite yaw_inertia" in error["msg"]
    assert len(api.get("/api/profiles").json()) == count
    kept = api.get("/api/profiles/20t").json()
    assert kept["version"] == 1 and kept["data"]["mass_kg"] == load_profile("20t").mass_kg


# --- cycles ------------------------------------------------------------------------------


def test_cycle_upload_validates_with_the_core_rules(api: Api) -> None:
    doc = upload_cycle(api.post, "short", 2.0)
    assert doc["n_samples"] == 1001
    assert doc["kind"] == "target"
    before = api.get("/api/cycles").json()
    bad = b"t_s,slope_deg,v_target_kmh\n0,0,0\n0.002,0,1\n0.005,0,2\n"
    r = api.post("/api/cycles", data={"name": "bad"}, files={"file": ("bad.csv", bad)})
    assert r.status_code == 422
    detail = r.json()["detail"][0]
    assert detail["loc"][:3] == ["body", "file", "t_s"]
    assert "row" in detail["msg"] or "sample" in detail["msg"]
    r = api.post("/api/cycles", data={"name": "bad"}, files={"file": ("x.csv", b"a,b\n1,2\n")})
    assert r.status_code == 422
    r = api.post("/api/cycles", data={"name": "short"}, files={"file": ("s.csv", cycle_csv(1))})
    assert r.status_code == 422
    assert r.json()["detail"][0]["loc"] == ["body", "name"]
    assert api.get("/api/cycles").json() == before
    download = api.get(f"/api/cycles/{doc['id']}/cycle.csv")
    assert download.content == cycle_csv(2.0)


def test_a_turning_cycle_uploads_previews_and_checks_its_run(api: Api) -> None:
    register_bench(api)
    for name, radius in (("turn", 15.0), ("too-tight", 1.0)):
        r = api.post(
            "/api/cycles", data={"name": name}, files={"file": ("t.csv", turn_csv(2.0, radius))}
        )
        assert r.status_code == 201, r.text
    preview = api.get("/api/cycles/turn/preview", params={"points": 10}).json()
    assert preview["curvature_1_m"][0] == pytest.approx(1 / 15)
    assert api.post("/api/runs", json={"profile": "20t", "cycle": "turn"}).status_code == 201
    api.post("/api/profiles", json=profile_doc("straight-only", steering=None))
    for body, loc, rule in (
        ({"profile": "straight-only", "cycle": "turn"}, "cycle", "needs a steering section"),
        ({"profile": "20t", "cycle": "too-tight"}, "cycle", "2 / tread = 0.784314 1/m"),
    ):
        r = api.post("/api/runs", json=body)
        assert r.status_code == 422, body
        first = r.json()["detail"][0]
        assert first["loc"][-1] == loc and rule in first["msg"], first
    assert len(api.get("/api/runs").json()) == 1
    # IMD emulates turns too (per side, with the cross-coupling)
    imd = api.post("/api/runs", json={"profile": "20t", "cycle": "turn", "controller": "imd"})
    assert imd.status_code == 201, imd.text
