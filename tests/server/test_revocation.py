"""Sockets that outlive their credential are closed within a second: a revoked API token's
browser socket, a revoked bench token's link, a signed-out session's sockets, a disabled
user's; and the e-stop's in-memory token cache forgets them at once. Real server (uvicorn),
real websockets."""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path

import pytest
from websockets.exceptions import ConnectionClosed
from websockets.sync.client import ClientConnection, connect

from tests.server.conftest import LiveServer, WorkerThread, wait_for

CLOSE_WITHIN_S = 1.0


def watch(live: LiveServer, headers: dict[str, str]) -> ClientConnection:
    """A browser's events socket, signed in with ``headers`` (use it in ``with``)."""
    url = live.url.replace("http", "ws") + "/ws/events"
    return connect(url, additional_headers=headers, open_timeout=10)


def closed_within(ws: ClientConnection, act: Callable[[], object]) -> float:
    """Do ``act``, then the time until the server closed ``ws`` (s)."""
    act()
    t0 = time.monotonic()
    with pytest.raises(ConnectionClosed) as gone:
        while time.monotonic() - t0 < 5.0:
            ws.recv(timeout=5.0)
    assert gone.value.rcvd is not None and gone.value.rcvd.code == 1008
    return time.monotonic() - t0


def sign_in(live: LiveServer, username: str) -> dict[str, str]:
    admin = live.headers("admin")
    r = live.http.post(
        "/api/users",
        headers=admin,
        json={"username": username, "password": "a long password 1", "role": "operator"},
    )
    assert r.status_code == 201, r.text
    r = live.http.post(
        "/api/auth/login", json={"username": username, "password": "a long password 1"}
    )
    assert r.status_code == 200, r.text
    cookie = r.cookies.get("ddtv_session")
    assert cookie
    return {"Cookie": f"ddtv_session={cookie}"}


def test_a_revoked_api_token_closes_its_sockets(live: LiveServer) -> None:
    admin = live.headers("admin")
    r = live.http.post("/api/tokens", headers=admin, json={"name": "script", "role": "viewer"})
    assert r.status_code == 201, r.text
    doc = r.json()
    headers = {"Authorization": f"Bearer {doc['token']}"}
    assert live.http.post("/api/estop", headers=headers).status_code == 200  # cached now
    with watch(live, headers) as ws:
        took = closed_within(
            ws, lambda: live.http.delete(f"/api/tokens/{doc['id']}", headers=admin)
        )
    assert took < CLOSE_WITHIN_S
    assert live.http.post("/api/estop", headers=headers).status_code == 401  # forgotten


def test_signing_out_closes_the_session_s_sockets(live: LiveServer) -> None:
    cookie = sign_in(live, "olga")
    with watch(live, cookie) as ws:
        took = closed_within(ws, lambda: live.http.post("/api/auth/logout", headers=cookie))
    assert took < CLOSE_WITHIN_S
    assert live.http.post("/api/estop", headers=cookie).status_code == 401


def test_a_disabled_user_s_sockets_close(live: LiveServer) -> None:
    cookie = sign_in(live, "pete")
    users = live.http.get("/api/users", headers=live.headers("admin")).json()
    pete = next(u for u in users if u["username"] == "pete")

    def disable() -> None:
        r = live.http.patch(
            f"/api/users/{pete['id']}", headers=live.headers("admin"), json={"disabled": True}
        )
        assert r.status_code == 200, r.text

    with watch(live, cookie) as ws:
        assert closed_within(ws, disable) < CLOSE_WITHIN_S
    assert live.http.post("/api/estop", headers=cookie).status_code == 401


def test_a_revoked_bench_token_closes_the_bench_link(live: LiveServer, tmp_path: Path) -> None:
    worker = WorkerThread(live.ws_url, live.bench_token("rig-9"), "rig-9", tmp_path / "runs")
    worker.start()
    try:
        wait_for(lambda: live.ctx.hub.links, "the worker to connect")
        (link,) = live.ctx.hub.links.values()
        tokens = live.http.get("/api/tokens", headers=live.headers("admin")).json()
        (row,) = [t for t in tokens if t["kind"] == "bench" and t["bench_id"] == link.bench_id]
        live.http.delete(f"/api/tokens/{row['id']}", headers=live.headers("admin"))
        t0 = time.monotonic()
        wait_for(lambda: not live.ctx.hub.links, "the link closed", CLOSE_WITHIN_S)
        assert time.monotonic() - t0 < CLOSE_WITHIN_S
        time.sleep(1.0)  # the worker retries with its revoked token: refused
        assert not live.ctx.hub.links
    finally:
        worker.stop()


def test_renewing_a_bench_token_closes_the_bench_link(live: LiveServer, tmp_path: Path) -> None:
    worker = WorkerThread(live.ws_url, live.bench_token("rig-8"), "rig-8", tmp_path / "runs")
    worker.start()
    try:
        wait_for(lambda: live.ctx.hub.links, "the worker to connect")
        r = live.http.post("/api/benches/rig-8/token", headers=live.headers("admin"))
        assert r.status_code == 201, r.text
        t0 = time.monotonic()
        wait_for(lambda: not live.ctx.hub.links, "the link closed", CLOSE_WITHIN_S)
        assert time.monotonic() - t0 < CLOSE_WITHIN_S
    finally:
        worker.stop()
