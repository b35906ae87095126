"""The REST API in process, on SQLite and on PostgreSQL: schedules, runs and their queue,
bench lists; bad requests name the field."""

from __future__ import annotations

from typing import Any

import pytest

from tests.server.conftest import Api
from tests.server.resources import register_bench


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
