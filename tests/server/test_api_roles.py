"""The REST API in process, on SQLite and on PostgreSQL: roles, tokens and signing in."""

from __future__ import annotations

from tests.server.conftest import Api
from tests.server.resources import profile_doc, register_bench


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
