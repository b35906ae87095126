"""Sign-in throttling: exponential backoff per user name and per address, 429 with
Retry-After, recovery after the window, the hash cap, and one argon2 verification for an
unknown user name as for a known one."""

from __future__ import annotations

import contextlib
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from argon2 import PasswordHasher

from server.settings import Settings
from server.throttle import (
    HashSlotsBusyError,
    SigninLimits,
    SigninLockedError,
    SigninThrottle,
)
from tests.server.conftest import Api, make_api

PASSWORD = "correct horse"


class Clock:
    """Monotonic seconds that move only when the test says."""

    def __init__(self) -> None:
        self.now_s = 1000.0

    def __call__(self) -> float:
        return self.now_s


def locked_for(throttle: SigninThrottle, user: str = "ana", address: str = "10.0.0.1") -> int:
    """The Retry-After of a sign-in now, 0 if it may go ahead."""
    try:
        throttle.check(user, address)
    except SigninLockedError as exc:
        return exc.retry_after_s
    return 0


# --- the throttle itself, on a clock of the test's ------------------------------------


def test_lockout_doubles_per_failure_up_to_the_cap() -> None:
    clock = Clock()
    limits = SigninLimits(user_failures_before_lockout=3, lockout_base_s=1.0, lockout_max_s=8.0)
    throttle = SigninThrottle(limits, clock)
    lockouts = []
    for _ in range(7):
        throttle.failed("ana", "10.0.0.1")
        lockouts.append(locked_for(throttle))
        clock.now_s += 100.0  # past any lockout: the next failure is a fresh attempt
    assert lockouts == [0, 0, 1, 2, 4, 8, 8]


def test_a_lockout_ends_after_its_window() -> None:
    clock = Clock()
    throttle = SigninThrottle(
        SigninLimits(user_failures_before_lockout=1, lockout_base_s=4.0), clock
    )
    throttle.failed("ana", "10.0.0.1")
    assert locked_for(throttle) == 4
    clock.now_s += 3.5
    assert locked_for(throttle) == 1  # whole seconds, rounded up
    clock.now_s += 0.5
    assert locked_for(throttle) == 0
    assert locked_for(throttle, user="bob", address="10.0.0.2") == 0  # others never were


def test_success_clears_the_user_name_but_not_the_address() -> None:
    clock = Clock()
    limits = SigninLimits(user_failures_before_lockout=2, address_failures_before_lockout=3)
    throttle = SigninThrottle(limits, clock)
    throttle.failed("ana", "10.0.0.1")
    throttle.succeeded("ana")
    throttle.failed("ana", "10.0.0.1")
    assert locked_for(throttle) == 0  # one failure since the success, not two
    throttle.failed("bob", "10.0.0.1")  # the address's third
    with pytest.raises(SigninLockedError) as locked:
        throttle.check("carl", "10.0.0.1")
    assert locked.value.scope == "address"


def test_user_names_are_counted_case_folded() -> None:
    throttle = SigninThrottle(SigninLimits(user_failures_before_lockout=2), Clock())
    throttle.failed("Ana", "10.0.0.1")
    throttle.failed("ANA", "10.0.0.2")
    assert locked_for(throttle, user="ana", address="10.0.0.3") > 0


def test_counts_are_forgotten_after_the_memory_window() -> None:
    clock = Clock()
    limits = SigninLimits(user_failures_before_lockout=2, failure_memory_s=60.0)
    throttle = SigninThrottle(limits, clock)
    throttle.failed("ana", "10.0.0.1")
    clock.now_s += 61.0
    throttle.failed("ana", "10.0.0.1")
    assert locked_for(throttle) == 0  # the first failure was forgotten


def test_tracked_keys_are_bounded() -> None:
    limits = SigninLimits(user_failures_before_lockout=1, max_tracked_keys=10)
    throttle = SigninThrottle(limits, Clock())
    throttle.failed("first", "10.0.0.1")
    for i in range(20):
        throttle.failed(f"user{i}", f"10.1.0.{i}")
    assert len(throttle._counts) <= 10
    assert locked_for(throttle, user="first", address="10.9.9.9") == 0  # oldest dropped
    assert locked_for(throttle, user="user19", address="10.9.9.9") > 0


def test_hash_slots_are_capped() -> None:
    throttle = SigninThrottle(SigninLimits(max_concurrent_hashes=2, hash_wait_s=0.0))
    with contextlib.ExitStack() as held:
        for _ in range(2):
            held.enter_context(throttle.hashing())
        with pytest.raises(HashSlotsBusyError):
            held.enter_context(throttle.hashing())
    with throttle.hashing():  # released again
        pass


# --- POST /api/auth/login ---------------------------------------------------------------

WINDOW_S = 0.3


@pytest.fixture
def short_api(tmp_path: Path) -> Iterator[Api]:
    """The app with short lockouts (2 free failures, then 0.3 s) and one user ``ana``."""
    limits = SigninLimits(
        user_failures_before_lockout=2,
        address_failures_before_lockout=5,
        lockout_base_s=WINDOW_S,
        hash_wait_s=0.05,
        max_concurrent_hashes=1,
    )
    for api in make_api(Settings(data_dir=tmp_path / "data", signin_limits=limits)):
        body = {"username": "ana", "password": PASSWORD, "role": "operator"}
        assert api.post("/api/users", role="admin", json=body).status_code == 201
        yield api


def login(api: Api, password: str, username: str = "ana") -> Any:
    return api.client.post("/api/auth/login", json={"username": username, "password": password})


def test_failures_then_429_with_retry_after_then_recovery(short_api: Api) -> None:
    assert login(short_api, "wrong one").status_code == 401
    assert login(short_api, "wrong two").status_code == 401
    locked = login(short_api, PASSWORD)  # right, but locked: refused unchecked
    assert locked.status_code == 429, locked.text
    assert locked.headers["Retry-After"] == "1"
    assert "try again in 1 s" in locked.json()["detail"]
    assert "user name" in locked.json()["detail"]
    time.sleep(WINDOW_S + 0.05)
    ok = login(short_api, PASSWORD)
    assert ok.status_code == 200, ok.text
    assert "ddtv_session" in ok.cookies
    # the success cleared the count: two free failures again
    assert login(short_api, "wrong three").status_code == 401
    assert login(short_api, "wrong four").status_code == 401
    assert login(short_api, PASSWORD).status_code == 429


def test_one_address_trying_many_user_names_is_locked(short_api: Api) -> None:
    for i in range(5):
        assert login(short_api, "guess", username=f"user{i}").status_code == 401
    locked = login(short_api, PASSWORD)  # ana has no failures of her own
    assert locked.status_code == 429
    assert "address" in locked.json()["detail"]
    assert int(locked.headers["Retry-After"]) >= 1


def test_sign_in_over_the_hash_cap_is_503_with_retry_after(short_api: Api) -> None:
    assert login(short_api, PASSWORD).status_code == 200  # makes the app's throttle
    throttle: SigninThrottle = short_api.client.app.state.signin_throttle  # type: ignore[attr-defined]
    with throttle.hashing():  # the one slot taken, as by a sign-in in progress
        busy = login(short_api, PASSWORD)
    assert busy.status_code == 503, busy.text
    assert busy.headers["Retry-After"] == "1"
    assert "try again in 1 s" in busy.json()["detail"]
    assert login(short_api, PASSWORD).status_code == 200


@pytest.fixture
def verifications(monkeypatch: pytest.MonkeyPatch) -> list[str]:
    """The hashes argon2 verifies against, as the real verification runs."""
    seen: list[str] = []
    real = PasswordHasher.verify

    def counted(self: PasswordHasher, hash: str | bytes, password: str | bytes) -> bool:
        seen.append(hash if isinstance(hash, str) else hash.decode())
        return real(self, hash, password)

    monkeypatch.setattr(PasswordHasher, "verify", counted)
    return seen


def test_unknown_user_names_cost_one_verification_as_known_ones_do(
    short_api: Api, verifications: list[str]
) -> None:
    assert login(short_api, "wrong", username="nobody").status_code == 401
    assert login(short_api, "wrong").status_code == 401
    assert len(verifications) == 2
    unknown, known = verifications
    assert unknown != known
    assert unknown.startswith("$argon2id$") and known.startswith("$argon2id$")


def test_a_user_without_a_password_costs_one_verification(
    short_api: Api, verifications: list[str]
) -> None:
    # the first admin has no password until they set one
    assert login(short_api, "anything", username="admin").status_code == 401
    assert len(verifications) == 1
