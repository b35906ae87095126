"""Users, roles and secrets: argon2 password hashes, random tokens stored as SHA-256.

Roles, each including the one before: ``viewer`` (read), ``operator`` (run, stop,
e-stop, edit profiles, cycles and schedules), ``admin`` (users, benches, tokens). E-stop
is allowed to every signed-in user. Kinds of token: ``api`` (``Authorization: Bearer``
for scripts, carries a role), ``bench`` (a controller worker's, carries the bench),
``session`` (the console's HttpOnly cookie), ``signin`` (a one-time link that becomes a
session).
"""

from __future__ import annotations

import functools
import hashlib
import secrets
import threading
from dataclasses import dataclass
from datetime import datetime, timedelta

from argon2 import PasswordHasher
from argon2.exceptions import InvalidHashError, VerificationError
from sqlalchemy import select, update
from sqlalchemy.orm import Session

from server.db.models import ROLES, Token, User, utcnow

SESSION_COOKIE = "ddtv_session"
_hasher = PasswordHasher()


@dataclass(frozen=True)
class Principal:
    """Who is asking: a user (console or their token), an API token, or a bench."""

    name: str
    role: str
    kind: str  # "session", "api", "bench"
    user_id: int | None = None
    bench_id: int | None = None
    token_id: int | None = None

    def allows(self, role: str) -> bool:
        return role_rank(self.role) >= role_rank(role)


def role_rank(role: str) -> int:
    """0 viewer, 1 operator, 2 admin; -1 for anything else (a bench token)."""
    return ROLES.index(role) if role in ROLES else -1


def hash_password(password: str) -> str:
    return _hasher.hash(password)


def verify_password(password_hash: str | None, password: str) -> bool:
    if not password_hash:
        return False
    try:
        return _hasher.verify(password_hash, password)
    except (VerificationError, InvalidHashError):
        return False


@functools.cache
def _dummy_hash() -> str:
    # a password nobody knows, hashed with the hasher's own parameters
    return _hasher.hash(secrets.token_urlsafe(16))


def check_password(password_hash: str | None, password: str) -> bool:
    """Whether ``password`` is the one of ``password_hash``. Without a hash (an unknown user
    name, a user who has no password yet) it is verified against a dummy hash all the same,
    so a sign-in costs one argon2 verification whether or not the user name exists."""
    dummy = _dummy_hash()  # made at the first sign-in, whoever it is for
    return verify_password(password_hash or dummy, password) and bool(password_hash)


def token_digest(secret: str) -> str:
    return hashlib.sha256(secret.encode("utf-8")).hexdigest()


def new_token(
    db: Session,
    kind: str,
    role: str,
    *,
    name: str = "",
    user_id: int | None = None,
    bench_id: int | None = None,
    lifetime: timedelta | None = None,
) -> tuple[str, Token]:
    """A new secret and its row (the secret itself is never stored)."""
    prefix = {"api": "ddtv_api_", "bench": "ddtv_bench_", "session": "", "signin": ""}[kind]
    secret = prefix + secrets.token_urlsafe(32)
    row = Token(
        kind=kind,
        token_hash=token_digest(secret),
        role=role,
        name=name,
        user_id=user_id,
        bench_id=bench_id,
        expires_at=utcnow() + lifetime if lifetime is not None else None,
    )
    db.add(row)
    db.flush()
    return secret, row


def find_token(db: Session, secret: str, kinds: tuple[str, ...]) -> Token | None:
    """The live token with this secret (not revoked, not expired, of one of ``kinds``)."""
    if not secret or len(secret) > 200:
        return None
    row = db.scalars(select(Token).where(Token.token_hash == token_digest(secret))).first()
    if row is None or row.revoked or row.kind not in kinds:
        return None
    if row.expires_at is not None and row.expires_at <= utcnow():
        return None
    if row.user is not None and row.user.disabled:
        return None
    return row


def principal_for(row: Token) -> Principal:
    if row.kind == "bench":
        return Principal(f"bench:{row.bench_id}", "bench", "bench", bench_id=row.bench_id)
    if row.user is not None:
        kind = "session" if row.kind == "session" else "api"
        return Principal(
            row.user.username, row.user.role, kind, user_id=row.user_id, token_id=row.id
        )
    return Principal(row.name or f"token {row.id}", row.role, "api", token_id=row.id)


_TOUCH_EVERY = timedelta(minutes=1)
_touched: dict[int, datetime] = {}
_touch_lock = threading.Lock()


def touch(db: Session, row: Token, now: datetime | None = None) -> None:
    """Note the token's use, at most once a minute per token, in a short transaction of its
    own: the request's session stays read-only, so 50 concurrent requests on SQLite never
    queue for its one writer while they hold pooled connections."""
    now = now or utcnow()
    with _touch_lock:
        last = _touched.get(row.id) or row.last_used_at
        if last is not None and now - last < _TOUCH_EVERY:
            return
        _touched[row.id] = now
    try:
        with Session(db.get_bind()) as own, own.begin():
            own.execute(update(Token).where(Token.id == row.id).values(last_used_at=now))
    except Exception:  # bookkeeping only: never fail a request over it
        with _touch_lock:
            _touched.pop(row.id, None)


def ensure_first_admin(db: Session, signin_lifetime: timedelta) -> str | None:
    """With no users yet: create ``admin`` (no password until they set one) and return a
    one-time sign-in secret; otherwise None."""
    if db.scalars(select(User.id).limit(1)).first() is not None:
        return None
    admin = User(username="admin", role="admin", password_hash=None)
    db.add(admin)
    db.flush()
    secret, _ = new_token(db, "signin", "admin", user_id=admin.id, lifetime=signin_lifetime)
    return secret
