"""Who is behind a token, in memory: the e-stop path's sign-in check.

The e-stop must not wait for a database or a thread pool, so it looks its caller up here.
The cache is filled at start with every live session and API token, and again by every
request that signed in through the database (:func:`server.api.deps.get_principal`); an
entry is dropped when its token is revoked, its user signs out or is disabled or changed
(the routes that do so call :meth:`TokenCache.forget_token` / :meth:`forget_user`), and
when it is older than ``TTL_S`` (then the next ordinary request puts it back).
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass
from datetime import datetime

from sqlalchemy import or_, select
from sqlalchemy.orm import Session, sessionmaker

from server.auth import Principal, principal_for, token_digest
from server.db.models import Token, User, utcnow

TTL_S = 300.0
"""Longest time an entry is believed without a database look (s)."""
MAX_ENTRIES = 10_000
"""Entries kept at most (the oldest go first)."""


@dataclass(frozen=True)
class _Entry:
    principal: Principal
    kind: str
    expires_at: datetime | None
    cached_at: float


class TokenCache:
    """Token digest -> who it is (thread-safe: requests fill it from the thread pool)."""

    def __init__(self, ttl_s: float = TTL_S) -> None:
        self.ttl_s = ttl_s
        self._entries: dict[str, _Entry] = {}
        self._lock = threading.Lock()

    def __len__(self) -> int:
        return len(self._entries)

    def remember(self, secret: str, row: Token) -> None:
        """``row`` is the live token of ``secret`` (just checked against the database)."""
        self._put(token_digest(secret), row)

    def _put(self, digest: str, row: Token) -> None:
        entry = _Entry(principal_for(row), row.kind, row.expires_at, time.monotonic())
        with self._lock:
            self._entries.pop(digest, None)
            self._entries[digest] = entry
            while len(self._entries) > MAX_ENTRIES:
                self._entries.pop(next(iter(self._entries)))

    def lookup(self, secret: str, kinds: tuple[str, ...]) -> Principal | None:
        """Who ``secret`` is, from memory only; None when unknown, of another kind,
        expired or too old to believe."""
        if not secret or len(secret) > 200:
            return None
        digest = token_digest(secret)
        with self._lock:
            entry = self._entries.get(digest)
            if entry is None:
                return None
            stale = time.monotonic() - entry.cached_at > self.ttl_s
            expired = entry.expires_at is not None and entry.expires_at <= utcnow()
            if stale or expired:
                del self._entries[digest]
                return None
        return entry.principal if entry.kind in kinds else None

    def forget_token(self, token_id: int) -> None:
        with self._lock:
            for digest, entry in list(self._entries.items()):
                if entry.principal.token_id == token_id:
                    del self._entries[digest]

    def forget_user(self, user_id: int) -> None:
        with self._lock:
            for digest, entry in list(self._entries.items()):
                if entry.principal.user_id == user_id:
                    del self._entries[digest]

    def load(self, sessions: sessionmaker[Session]) -> int:
        """Fill the cache with every live session and API token (a server start): how many."""
        now = utcnow()
        with sessions() as db:
            rows = db.scalars(
                select(Token)
                .outerjoin(User, Token.user_id == User.id)
                .where(
                    Token.kind.in_(("session", "api")),
                    Token.revoked.is_(False),
                    or_(Token.expires_at.is_(None), Token.expires_at > now),
                    or_(Token.user_id.is_(None), User.disabled.is_(False)),
                )
            ).all()
            for row in rows:
                self._put(row.token_hash, row)
        return len(rows)
