"""Settings refuse unsafe values, naming the field; ``--secure-cookies`` marks the session
cookie Secure."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest

from controller.cli import build_parser
from controller.data.errors import InputError
from server.cli import _settings
from server.settings import MIN_BENCH_SECRET_CHARS, Settings, settings_from_env
from tests.server.conftest import Api, make_api

PASSWORD = "correct horse"


@pytest.mark.parametrize(
    ("benches", "rule"),
    [
        ("sim-1=" + "x" * 31, "the secret of bench 'sim-1' has 31 characters; it must have 32"),
        ("sim-1", "the secret of bench 'sim-1' has 0 characters"),
        ("sim-1=" + "x" * 201, "has 201 characters; it must have 32 to 200"),
        (f"a={'x' * 40},b={'x' * 40}", "benches 'a' and 'b' have the same secret"),
        (f"rig 1={'x' * 40}", "bench name 'rig 1' must be letters, digits"),
    ],
)
def test_bad_bench_secrets_are_refused_naming_the_field(
    monkeypatch: pytest.MonkeyPatch, benches: str, rule: str
) -> None:
    monkeypatch.setenv("DDTV_BENCHES", benches)
    with pytest.raises(InputError) as refused:
        settings_from_env()
    assert refused.value.field == "bench_tokens"
    assert rule in refused.value.rule


def test_a_bench_secret_of_32_characters_is_enough(monkeypatch: pytest.MonkeyPatch) -> None:
    secret = "s" * MIN_BENCH_SECRET_CHARS
    monkeypatch.setenv("DDTV_BENCHES", f"sim-1={secret}, rig-2={'r' * 64}")
    assert settings_from_env().bench_tokens == {"sim-1": secret, "rig-2": "r" * 64}


def test_secure_cookies_from_the_command_line_or_the_environment(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.delenv("DDTV_SECURE_COOKIES", raising=False)

    def serve_settings(*argv: str) -> Settings:
        args = build_parser().parse_args(["serve", *argv])
        settings: Settings = _settings(args, secure_cookies=args.secure_cookies)
        return settings

    assert serve_settings().secure_cookies is False
    assert serve_settings("--secure-cookies").secure_cookies is True
    monkeypatch.setenv("DDTV_SECURE_COOKIES", "true")
    assert serve_settings().secure_cookies is True


@pytest.fixture
def secure_api(tmp_path: Path) -> Iterator[Api]:
    for api in make_api(Settings(data_dir=tmp_path / "data", secure_cookies=True)):
        body = {"username": "ana", "password": PASSWORD}
        assert api.post("/api/users", role="admin", json=body).status_code == 201
        yield api


def test_the_session_cookie_is_secure_when_asked(secure_api: Api) -> None:
    r = secure_api.client.post("/api/auth/login", json={"username": "ana", "password": PASSWORD})
    assert r.status_code == 200, r.text
    cookie = r.headers["set-cookie"].lower()
    assert cookie.startswith("ddtv_session=")
    for attribute in ("secure", "httponly", "samesite=strict", "path=/"):
        assert attribute in cookie
