"""Sign-in throttling: exponential backoff per user name and per client address after
failed sign-ins, and a cap on the password hashes computed at once.

The counts live in memory: the server is one process, and a restart forgetting them costs
an attacker a restart of the server. After ``*_FAILURES_BEFORE_LOCKOUT`` failures, failure
number n locks the user name (or address) for ``LOCKOUT_BASE_S * 2 ** (n - before)``
seconds, at most ``LOCKOUT_MAX_S``; a sign-in while locked is refused without checking the
password (and does not count). A successful sign-in clears the user name's count, not the
address's (an attacker with one account of their own would otherwise clear it at will).
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Annotated

from pydantic import BaseModel, ConfigDict, Field

USER_FAILURES_BEFORE_LOCKOUT = 5
"""Failed sign-ins of one user name before the first lockout (the fifth locks it)."""
ADDRESS_FAILURES_BEFORE_LOCKOUT = 20
"""Failed sign-ins from one client address before its first lockout: more than a user
name's, as a lab's users may share one address (NAT, a proxy)."""
LOCKOUT_BASE_S = 1.0
"""The first lockout; each further failure doubles it."""
LOCKOUT_MAX_S = 900.0
"""The longest lockout (15 min): about 100 guesses a day at a user name, at most."""
FAILURE_MEMORY_S = 3600.0
"""A user name or address without a failure for this long starts again from zero."""
MAX_CONCURRENT_HASHES = 4
"""Password checks running at once (argon2 with its defaults: 64 MiB and about 0.1 s of a
core each), so a burst of sign-ins cannot exhaust the server's memory or its thread pool."""
HASH_WAIT_S = 2.0
"""How long a sign-in waits for a free hash slot before it is answered 503."""
BUSY_RETRY_AFTER_S = 1
"""The ``Retry-After`` of a sign-in that found every hash slot taken."""
MAX_TRACKED_KEYS = 100_000
"""User names and addresses counted at most; beyond, the oldest counts are dropped."""


class SigninLimits(BaseModel):
    """The limits above as one value (``Settings.signin_limits``); tests shorten them."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    user_failures_before_lockout: Annotated[int, Field(ge=1)] = USER_FAILURES_BEFORE_LOCKOUT
    address_failures_before_lockout: Annotated[int, Field(ge=1)] = ADDRESS_FAILURES_BEFORE_LOCKOUT
    lockout_base_s: Annotated[float, Field(gt=0)] = LOCKOUT_BASE_S
    lockout_max_s: Annotated[float, Field(gt=0)] = LOCKOUT_MAX_S
    failure_memory_s: Annotated[float, Field(gt=0)] = FAILURE_MEMORY_S
    max_concurrent_hashes: Annotated[int, Field(ge=1)] = MAX_CONCURRENT_HASHES
    hash_wait_s: Annotated[float, Field(ge=0)] = HASH_WAIT_S
    max_tracked_keys: Annotated[int, Field(ge=2)] = MAX_TRACKED_KEYS


class SigninLockedError(Exception):
    """A sign-in refused for ``retry_after_s`` (whole seconds, at least 1); ``scope`` is
    what is locked: ``"user name"`` or ``"address"``."""

    def __init__(self, scope: str, retry_after_s: int) -> None:
        self.scope = scope
        self.retry_after_s = retry_after_s
        super().__init__(f"{scope} locked for {retry_after_s} s")


class HashSlotsBusyError(Exception):
    """Every password-hash slot stayed taken for ``hash_wait_s``."""


@dataclass
class _Count:
    failures: int
    last_failure_s: float
    locked_until_s: float


class SigninThrottle:
    """The failure counts of one server and its hash slots; thread-safe (sign-in is a sync
    endpoint, run in the thread pool). ``clock``: monotonic seconds."""

    def __init__(
        self, limits: SigninLimits | None = None, clock: Callable[[], float] = time.monotonic
    ) -> None:
        self.limits = limits or SigninLimits()
        self._clock = clock
        self._lock = threading.Lock()
        self._counts: dict[str, _Count] = {}
        self._hashes = threading.BoundedSemaphore(self.limits.max_concurrent_hashes)

    def check(self, username: str, address: str) -> None:
        """Raise :class:`SigninLockedError` if the user name or the address is locked now."""
        now = self._clock()
        with self._lock:
            for scope, key in (("user name", _user_key(username)), ("address", _addr(address))):
                count = self._live(key, now)
                if count is not None and count.locked_until_s > now:
                    raise SigninLockedError(scope, max(1, math.ceil(count.locked_until_s - now)))

    def failed(self, username: str, address: str) -> None:
        """Count a failed sign-in of ``username`` from ``address``."""
        now = self._clock()
        limits = self.limits
        with self._lock:
            self._count(_user_key(username), limits.user_failures_before_lockout, now)
            self._count(_addr(address), limits.address_failures_before_lockout, now)
            self._bound()

    def succeeded(self, username: str) -> None:
        with self._lock:
            self._counts.pop(_user_key(username), None)

    @contextmanager
    def hashing(self) -> Iterator[None]:
        """Hold one of the hash slots; :class:`HashSlotsBusyError` if none frees within
        ``hash_wait_s``."""
        if not self._hashes.acquire(timeout=self.limits.hash_wait_s):
            raise HashSlotsBusyError
        try:
            yield
        finally:
            self._hashes.release()

    def _live(self, key: str, now: float) -> _Count | None:
        count = self._counts.get(key)
        if count is not None and now - count.last_failure_s > self.limits.failure_memory_s:
            del self._counts[key]
            return None
        return count

    def _count(self, key: str, before_lockout: int, now: float) -> None:
        count = self._live(key, now) or _Count(0, now, 0.0)
        self._counts.pop(key, None)  # re-inserted last: the dict's order is oldest first
        count.failures += 1
        count.last_failure_s = now
        beyond = count.failures - before_lockout
        if beyond >= 0:
            lockout_s = self.limits.lockout_base_s * 2.0 ** min(beyond, 64)
            count.locked_until_s = now + min(lockout_s, self.limits.lockout_max_s)
        self._counts[key] = count

    def _bound(self) -> None:
        excess = len(self._counts) - self.limits.max_tracked_keys
        for key in list(self._counts)[: max(excess, 0)]:
            del self._counts[key]


def _user_key(username: str) -> str:
    # case folded: "Admin" and "admin" share a count (no way round it by changing case)
    return "user:" + username.casefold()


def _addr(address: str) -> str:
    return "addr:" + address
