"""The REST API in process, on SQLite and on PostgreSQL: resources, roles, bad input."""

from __future__ import annotations

import copy
from typing import Any

import pytest

from controller.data.builtin import load_profile
from controller.data.profile import PHYSICAL_ROAD_LOAD
from controller.physics.eri import eri_breakdown
from tests.server.conftest import Api, cycle_csv, upload_cycle


def profile_doc(name: str = "25t", **changes: Any) -> dict[str, Any]:
    doc = load_profile("20t").model_dump(mode="json")
    doc.update(name=name, **changes)
    return doc


def register_bench(api: Api, name: str = "b1") -> dict[str, Any]:
    r = api.post("/api/benches", role="admin", json={"name": name})
    assert r.status_code == 201, r.text
    doc: dict[str, Any] = r.json()
    return doc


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


# --- roles -------------------------------------------------------------------------------


def test_no_credentials_is_401_and_bad_token_is_401(api: Api) -> None:
    assert api.client.get("/api/profiles").status_code == 401
    r = api.client.get("/api/profiles", headers={"Authorization": "Bearer nope"})
    assert r.status_code == 401


def test_viewer_reads_but_cannot_start_edit_or_administer(api: Api) -> None:
    register_bench(api)
    assert api.get("/api/runs", role="viewer").status_code == 200
    r = api.post("/api/runs", role="viewer", json={"profile": "20t", "cycle": "straight"})
    assert r.status_code == 403
    assert api.post("/api/profiles", role="viewer", json=profile_doc()).status_code == 403
    assert api.get("/api/users", role="operator").status_code == 403
    assert api.post("/api/benches", role="operator", json={"name": "x"}).status_code == 403
    assert api.get("/api/runs", role="viewer").json() == []


def test_estop_is_allowed_to_a_viewer(api: Api) -> None:
    r = api.post("/api/estop", role="viewer")
    assert r.status_code == 200
    assert r.json()["cancelled_runs"] == []
    assert r.json()["benches"] == [] and r.json()["all_confirmed"] is True
    anonymous = api.client.post("/api/estop")
    assert anonymous.status_code == 401
    wrong = api.client.post("/api/estop", headers={"Authorization": "Bearer ddtv_api_nope"})
    assert wrong.status_code == 401


def test_bench_token_is_not_an_api_token(api: Api) -> None:
    token = register_bench(api)["token"]
    r = api.client.get("/api/runs", headers={"Authorization": f"Bearer {token}"})
    assert r.status_code == 401


def test_password_sign_in_sets_an_httponly_samesite_cookie(api: Api) -> None:
    r = api.post(
        "/api/users",
        role="admin",
        json={"username": "ana", "password": "correct horse", "role": "operator"},
    )
    assert r.status_code == 201
    bad = api.client.post("/api/auth/login", json={"username": "ana", "password": "wrong pass"})
    assert bad.status_code == 401
    ok = api.client.post("/api/auth/login", json={"username": "ana", "password": "correct horse"})
    assert ok.status_code == 200
    cookie = ok.headers["set-cookie"].lower()
    assert "httponly" in cookie and "samesite=strict" in cookie
    me = api.client.get("/api/auth/me").json()
    assert (me["name"], me["role"], me["kind"]) == ("ana", "operator", "session")
    api.client.post("/api/auth/logout")
    api.client.cookies.clear()
    assert api.client.get("/api/auth/me").status_code == 401


def test_first_admin_link_signs_in_once(api: Api) -> None:
    secret = api.ctx.signin_secret
    assert secret is not None
    r = api.client.get("/signin", params={"token": secret}, follow_redirects=False)
    assert r.status_code == 303
    assert api.client.get("/api/auth/me").json()["role"] == "admin"
    api.client.cookies.clear()
    again = api.client.get("/signin", params={"token": secret}, follow_redirects=False)
    assert again.status_code == 401
    assert again.headers["content-type"].startswith("text/html")
    assert "This sign-in link is not valid" in again.text and "/signin-form" in again.text
    assert api.client.get("/api/auth/me").status_code == 401


def test_every_api_endpoint_accepts_a_bearer_token(api: Api) -> None:
    """No endpoint answers 401 to an admin's bearer token (GETs with no path parameters)."""
    paths = api.client.get("/openapi.json").json()["paths"]
    checked = 0
    for path, ops in paths.items():
        if "{" in path or "get" not in ops or not path.startswith("/api"):
            continue
        r = api.get(path, role="admin")
        assert r.status_code != 401, path
        checked += 1
    assert checked >= 8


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


# --- schedules and runs ------------------------------------------------------------------


def test_schedule_validation_names_the_group_field(api: Api) -> None:
    body: dict[str, Any] = {
        "name": "mine",
        "groups": [
            {"name": "g1", "profile": "20t", "cycle": "straight"},
            {"name": "g2", "profile": "nope", "cycle": "straight"},
        ],
    }
    r = api.post("/api/schedules", json=body)
    assert r.status_code == 422
    assert r.json()["detail"][0]["loc"] == ["body", "groups", 1, "profile"]
    body["groups"][1] = {
        "name": "g2",
        "profile": "30t",
        "cycle": "slopes",
        "bench_parameters": {"base": "paper", "gains": {"bandwidth_rad_s": -1}},
    }
    r = api.post("/api/schedules", json=body)
    assert r.status_code == 422
    assert r.json()["detail"][0]["loc"] == [
        "body",
        "groups",
        1,
        "bench_parameters",
        "gains",
        "bandwidth_rad_s",
    ]
    body["groups"][1]["bench_parameters"] = "paper"
    body["groups"][1]["criteria"] = [{"metric": "mu.bogus", "threshold": 1}]
    r = api.post("/api/schedules", json=body)
    assert r.status_code == 422
    assert "unknown metric" in r.json()["detail"][0]["msg"]
    assert [s["name"] for s in api.get("/api/schedules").json()] == ["Table 2 (paper)", "Steering"]


def test_starting_table2_queues_its_groups_in_order(api: Api) -> None:
    register_bench(api)
    table2 = api.get("/api/schedules").json()[0]
    r = api.post(f"/api/schedules/{table2['id']}/start", json={"pace": "fast"})
    assert r.status_code == 201, r.text
    ids = r.json()["run_ids"]
    assert len(ids) == 3
    runs = [api.get(f"/api/runs/{i}").json() for i in ids]
    assert [(x["profile"], x["cycle"], x["state"]) for x in runs] == [
        ("20t", "straight", "queued"),
        ("30t", "straight", "queued"),
        ("30t", "slopes", "queued"),
    ]
    assert runs[0]["reproduction"]["bench_parameters"]["name"] == "combined"
    assert runs[0]["group"].startswith("Group 1")
    campaign = api.get(f"/api/campaigns/{r.json()['campaign_id']}").json()
    assert campaign["progress"] == 0.0
    assert campaign["cycle_time_total_s"] == pytest.approx(300.0)
    listed = api.get("/api/runs", params={"schedule": "Table 2 (paper)", "state": "queued"}).json()
    assert sorted(x["id"] for x in listed) == sorted(ids)


def test_starting_some_groups_of_a_schedule(api: Api) -> None:
    register_bench(api)
    table2 = api.get("/api/schedules").json()[0]
    url = f"/api/schedules/{table2['id']}/start"
    # order is the schedule's, whatever order they are named in
    r = api.post(url, json={"pace": "fast", "groups": [3, 1]})
    assert r.status_code == 201, r.text
    runs = [api.get(f"/api/runs/{i}").json() for i in r.json()["run_ids"]]
    assert [(x["group"][:7], x["profile"], x["cycle"]) for x in runs] == [
        ("Group 1", "20t", "straight"),
        ("Group 3", "30t", "slopes"),
    ]
    campaign = api.get(f"/api/campaigns/{r.json()['campaign_id']}").json()
    assert campaign["cycle_time_total_s"] == pytest.approx(200.0)
    # bad selections name the field and the rule, and queue nothing
    queued = len(api.get("/api/runs", params={"state": "queued"}).json())
    for groups, loc, rule in (
        ([4], ["body", "groups", 0], "there is no group 4: the schedule has 3"),
        ([1, 1], ["body", "groups"], "at most once"),
        ([0], ["body", "groups", 0], "greater than or equal to 1"),
        ([], ["body", "groups"], "at least 1 item"),
    ):
        r = api.post(url, json={"pace": "fast", "groups": groups})
        assert r.status_code == 422, (groups, r.text)
        detail = r.json()["detail"][0]
        assert detail["loc"] == loc, (groups, detail)
        assert rule in detail["msg"], (groups, detail)
    assert len(api.get("/api/runs", params={"state": "queued"}).json()) == queued


def test_run_request_errors_name_the_field(api: Api) -> None:
    register_bench(api)
    cases = [
        ({"profile": "nope", "cycle": "straight"}, ["body", "profile"]),
        ({"profile": "20t", "cycle": "nope"}, ["body", "cycle"]),
        ({"profile": "20t", "cycle": "straight", "pace": "slow"}, ["body", "pace"]),
        ({"profile": "20t", "cycle": "straight", "controller": "pid"}, ["body", "controller"]),
        ({"profile": "20t", "cycle": "straight", "bench": "nope"}, ["body", "bench"]),
        (
            {"profile": "20t", "cycle": "straight", "bench_parameters": "nope"},
            ["body", "bench_parameters"],
        ),
        ({"profile": "20t", "cycle": "straight", "extra": 1}, ["body", "extra"]),
    ]
    for body, loc in cases:
        r = api.post("/api/runs", json=body)
        assert r.status_code == 422, body
        assert r.json()["detail"][0]["loc"] == loc, body
    assert api.get("/api/runs").json() == []


def test_stop_of_a_queued_run_and_estop_cancel_the_queue(api: Api) -> None:
    register_bench(api)
    a = api.post("/api/runs", json={"profile": "20t", "cycle": "straight"}).json()
    b = api.post("/api/runs", json={"profile": "30t", "cycle": "straight"}).json()
    r = api.post(f"/api/runs/{a['id']}/stop")
    assert r.status_code == 202
    assert (r.json()["state"], r.json()["reason"]) == ("aborted", "operator")
    assert api.post(f"/api/runs/{a['id']}/stop").status_code == 409
    r = api.post("/api/estop", role="viewer")
    assert r.json()["cancelled_runs"] == [b["id"]]
    # registered, never connected since the start, nothing under way: nothing to stop there
    assert r.json()["benches"] == []
    got = api.get(f"/api/runs/{b['id']}").json()
    assert (got["state"], got["reason"]) == ("aborted", "e-stop")
    assert api.get("/api/runs", params={"state": "aborted"}).json()[0]["id"] == b["id"]


def test_bench_list_shows_offline_bench_with_its_queue(api: Api) -> None:
    bench = register_bench(api, "rig-2")
    run = api.post(
        "/api/runs", json={"profile": "20t", "cycle": "straight", "bench": "rig-2"}
    ).json()
    benches = api.get("/api/benches").json()
    assert benches[0]["name"] == "rig-2"
    assert benches[0]["state"] == "offline"
    assert benches[0]["queued_runs"] == [run["id"]]
    assert "token" not in benches[0]
    renewed = api.post(f"/api/benches/{bench['id']}/token", role="admin").json()["token"]
    assert renewed != bench["token"]


def test_session_probe_and_meta(api: Api) -> None:
    assert api.client.get("/api/auth/session").json() == {"signed_in": False}
    probe = api.client.get("/api/auth/session", headers=api.as_("operator")).json()
    assert probe["signed_in"] is True and probe["role"] == "operator"
    meta = api.get("/api/meta").json()
    assert set(meta["bench_parameters"]) == {"paper", "combined"}
    assert "speed-tracking" in meta["controllers"] and "imd" in meta["controllers"]
    assert "mu.filtered.within_2pct" in meta["metrics"]
    # the run vocabulary the console shows (README, run states; the DBC's RunState table)
    assert meta["run_states"] == ["queued", "running", "completed", "aborted", "failed"]
    assert meta["active_run_states"] == ["queued", "running"]
    assert meta["reasons"] == ["operator", "e-stop", "limit", "fault", "lost link"]
    assert meta["run_state_codes"] == {
        "idle": 0,
        "running": 1,
        "stopping": 2,
        "estop": 3,
        "fault": 4,
        "spin_up": 5,
    }
    assert api.client.get("/api/meta").status_code == 401


def turn_csv(seconds: float, radius_m: float) -> bytes:
    """A left turn of ``radius_m`` at 10 km/h (cycle CSV with curvature)."""
    n = round(seconds * 500) + 1
    lines = ["t_s,slope_deg,v_target_kmh,curvature_1_m"]
    lines += [f"{k * 0.002:.3f},0,10,{1 / radius_m:.9g}" for k in range(n)]
    return ("\n".join(lines) + "\n").encode()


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
