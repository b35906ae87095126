"""The Origin check: a write or websocket from another origin, not carrying a bearer token,
is refused (403; a websocket closed with 1008 before it is accepted); same-origin requests,
requests without Origin and bearer-token requests pass."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest
from fastapi.testclient import TestClient
from starlette.websockets import WebSocketDisconnect
from websockets.exceptions import InvalidStatus
from websockets.sync.client import connect
from websockets.typing import Origin as WsOrigin

from server.origin import parse_origin
from server.settings import Settings
from tests.server.conftest import Api, LiveServer, make_api

PASSWORD = "correct horse"
EVIL = "http://evil.example"
OWN = "http://testserver"  # TestClient's Host
PUBLIC = "https://bench.lab.example"


@pytest.fixture
def browser(tmp_path: Path) -> Iterator[Api]:
    """The app (``public_url`` set, as behind a TLS proxy) and a client signed in as the
    operator ``ana`` by the session cookie."""
    for api in make_api(Settings(data_dir=tmp_path / "data", public_url=PUBLIC)):
        body = {"username": "ana", "password": PASSWORD, "role": "operator"}
        assert api.post("/api/users", role="admin", json=body).status_code == 201
        r = api.client.post("/api/auth/login", json={"username": "ana", "password": PASSWORD})
        assert r.status_code == 200, r.text
        yield api


def signed_in(client: TestClient) -> bool:
    return bool(client.get("/api/auth/session").json()["signed_in"])


@pytest.mark.parametrize(
    "origin",
    [EVIL, "null", "http://testserver:8080", "https://testserver", "http://bench.lab.example"],
)
def test_a_cookie_write_from_another_origin_is_refused(browser: Api, origin: str) -> None:
    r = browser.client.post("/api/auth/logout", headers={"Origin": origin})
    assert r.status_code == 403, r.text
    detail = r.json()["detail"]
    assert detail.startswith("Origin check:") and "not this server's origin" in detail
    assert signed_in(browser.client)  # the logout did not happen


@pytest.mark.parametrize("method", ["PUT", "PATCH", "DELETE"])
def test_every_write_method_is_checked(browser: Api, method: str) -> None:
    r = browser.client.request(method, "/api/profiles/20t", headers={"Origin": EVIL}, json={})
    assert r.status_code == 403, r.text
    assert r.json()["detail"].startswith("Origin check:")


@pytest.mark.parametrize("origin", [OWN, PUBLIC, "HTTPS://Bench.Lab.Example:443"])
def test_the_servers_own_origins_pass(browser: Api, origin: str) -> None:
    r = browser.client.post(
        "/api/cycles",
        headers={"Origin": origin},
        data={"name": "x"},
        files={"file": ("x.csv", b"nonsense", "text/csv")},
    )
    assert r.status_code == 422, r.text  # past the check, to the cycle rules


def test_without_origin_and_reads_pass(browser: Api) -> None:
    assert browser.client.get("/api/benches", headers={"Origin": EVIL}).status_code == 200
    assert browser.client.post("/api/auth/logout").status_code == 204


def test_a_bearer_token_passes_from_any_origin(browser: Api) -> None:
    browser.client.cookies.clear()
    headers = {**browser.as_("admin"), "Origin": EVIL}
    r = browser.client.post("/api/tokens", headers=headers, json={"name": "script"})
    assert r.status_code == 201, r.text


def test_sign_in_from_another_origin_is_refused(browser: Api) -> None:
    browser.client.cookies.clear()
    body = {"username": "ana", "password": PASSWORD}
    r = browser.client.post("/api/auth/login", headers={"Origin": EVIL}, json=body)
    assert r.status_code == 403
    assert not signed_in(browser.client)


def test_a_websocket_from_another_origin_is_closed_1008(browser: Api) -> None:
    with (
        pytest.raises(WebSocketDisconnect) as closed,
        browser.client.websocket_connect("/ws/events", headers={"Origin": EVIL}),
    ):
        pass
    assert closed.value.code == 1008
    assert "Origin check" in closed.value.reason


@pytest.mark.parametrize("headers", [{"Origin": OWN}, {"Origin": PUBLIC}, {}])
def test_a_websocket_of_the_servers_own_origin_is_served(
    browser: Api, headers: dict[str, str]
) -> None:
    with browser.client.websocket_connect("/ws/events", headers=headers) as ws:
        ws.send_text("{}")  # accepted: the events socket is open to the signed-in user


def test_a_websocket_with_a_bearer_token_passes_from_any_origin(browser: Api) -> None:
    browser.client.cookies.clear()
    headers = {**browser.as_("viewer"), "Origin": EVIL}
    with browser.client.websocket_connect("/ws/events", headers=headers) as ws:
        ws.send_text("{}")


def test_uvicorn_refuses_the_handshake(live: LiveServer) -> None:
    """Over a real socket: the refused handshake is an HTTP 403."""
    url = f"ws://127.0.0.1:{live.port}/ws/events"
    with pytest.raises(InvalidStatus) as refused:
        connect(url, origin=WsOrigin(EVIL), open_timeout=10)
    assert refused.value.response.status_code == 403
    own = f"http://127.0.0.1:{live.port}"
    with connect(
        url, origin=WsOrigin(own), additional_headers=live.headers("viewer"), open_timeout=10
    ):
        pass


def test_parse_origin() -> None:
    assert parse_origin("http://Host:80") == ("http", "host", 80)
    assert parse_origin("https://[::1]") == ("https", "::1", 443)
    for bad in ("null", "file://", "http://host:99999", "ftp://host", ""):
        assert parse_origin(bad) is None, bad
