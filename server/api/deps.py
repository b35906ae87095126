"""Typed dependencies: the database session, who is asking, and role checks."""

from __future__ import annotations

import asyncio
from collections.abc import Iterator
from typing import TYPE_CHECKING, Annotated

from fastapi import Depends, HTTPException, Path, Request, WebSocket
from sqlalchemy.orm import Session

from server.auth import SESSION_COOKIE, Principal, find_token, principal_for, touch
from server.token_cache import TokenCache

if TYPE_CHECKING:
    from server.context import AppContext


def get_ctx(request: Request) -> AppContext:
    ctx: AppContext = request.app.state.ctx
    return ctx


async def _ctx(request: Request) -> AppContext:
    """``get_ctx`` as a dependency: async, so FastAPI does not send it to the thread pool."""
    return get_ctx(request)


CtxDep = Annotated["AppContext", Depends(_ctx)]
MAX_ID = 2**31 - 1
RowId = Annotated[int, Path(ge=1, le=MAX_ID)]
"""A row id in a path: a positive 32-bit integer (what both databases store)."""


def get_db(request: Request) -> Iterator[Session]:
    """One session per request, committed when the endpoint returns without an error and
    before the response is sent (``scope="function"``), so the next request sees it. An
    endpoint may commit earlier itself (before it tells the hub, say)."""
    ctx = get_ctx(request)
    with ctx.sessions() as session:
        try:
            yield session
            session.commit()
        except BaseException:
            session.rollback()
            raise


DbDep = Annotated[Session, Depends(get_db, scope="function")]


def bearer(header: str | None) -> str | None:
    if not header:
        return None
    scheme, _, value = header.partition(" ")
    return value.strip() if scheme.lower() == "bearer" and value.strip() else None


def credential(authorization: str | None, cookie: str | None) -> tuple[str, tuple[str, ...]]:
    """The secret a request signs in with and the kinds of token it may be: an
    ``Authorization: Bearer`` header (API or session token), else the session cookie."""
    secret = bearer(authorization)
    if secret is not None:
        return secret, ("api", "session")
    return cookie or "", ("session",)


def principal_from(
    db: Session,
    authorization: str | None,
    cookie: str | None,
    cache: TokenCache | None = None,
) -> Principal | None:
    """The user or token behind an ``Authorization: Bearer`` header or a session cookie
    (remembered in ``cache``)."""
    secret, kinds = credential(authorization, cookie)
    if not secret:
        return None
    row = find_token(db, secret, kinds)
    if row is None:
        return None
    touch(db, row)
    if cache is not None:
        cache.remember(secret, row)
    return principal_for(row)


def get_principal(request: Request, db: DbDep) -> Principal:
    found = principal_from(
        db,
        request.headers.get("authorization"),
        request.cookies.get(SESSION_COOKIE),
        get_ctx(request).tokens,
    )
    if found is None:
        raise HTTPException(
            401,
            detail="sign in, or send Authorization: Bearer TOKEN",
            headers={"WWW-Authenticate": "Bearer"},
        )
    return found


def require(role: str) -> object:
    def check(principal: Annotated[Principal, Depends(get_principal)]) -> Principal:
        if not principal.allows(role):
            raise HTTPException(403, detail=f"needs the {role} role (you are {principal.role})")
        return principal

    return Depends(check)


SignedIn = Annotated[Principal, Depends(get_principal)]
Viewer = Annotated[Principal, require("viewer")]
Operator = Annotated[Principal, require("operator")]
Admin = Annotated[Principal, require("admin")]


def websocket_principal(ws: WebSocket, db: Session) -> Principal | None:
    return principal_from(db, ws.headers.get("authorization"), ws.cookies.get(SESSION_COOKIE))


async def estop_principal(request: Request) -> Principal:
    """Who asks for an e-stop, without the shared thread pool or a database write: the
    in-memory token cache, else one read on the e-stop's own thread."""
    ctx = get_ctx(request)
    secret, kinds = credential(
        request.headers.get("authorization"), request.cookies.get(SESSION_COOKIE)
    )
    found = ctx.tokens.lookup(secret, kinds) if secret else None
    if found is None and secret:
        loop = asyncio.get_running_loop()
        found = await loop.run_in_executor(ctx.estop_lookups, _read_principal, ctx, secret, kinds)
    if found is None:
        raise HTTPException(
            401,
            detail="sign in, or send Authorization: Bearer TOKEN",
            headers={"WWW-Authenticate": "Bearer"},
        )
    return found


def _read_principal(ctx: AppContext, secret: str, kinds: tuple[str, ...]) -> Principal | None:
    with ctx.sessions() as db:
        row = find_token(db, secret, kinds)
        if row is None:
            return None
        ctx.tokens.remember(secret, row)
        return principal_for(row)


EStopCaller = Annotated[Principal, Depends(estop_principal)]
