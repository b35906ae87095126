"""Sign-in, sessions, users and API tokens."""

from __future__ import annotations

import threading
from datetime import UTC, datetime, timedelta
from typing import Annotated

from fastapi import APIRouter, HTTPException, Query, Request, Response
from fastapi.responses import HTMLResponse, RedirectResponse
from pydantic import BaseModel, ConfigDict, Field
from sqlalchemy import select

from controller.vocabulary import Pace, Phase, Reason, RunStateCode
from server.api.deps import (
    Admin,
    CtxDep,
    DbDep,
    RowId,
    SignedIn,
    Viewer,
    get_ctx,
    principal_from,
)
from server.auth import SESSION_COOKIE, check_password, find_token, hash_password, new_token
from server.db.models import ACTIVE_STATES, ROLES, RUN_STATES, Token, User
from server.db.runstore import iso
from server.errors import conflict, not_found
from server.schemas.auth import (
    Health,
    Meta,
    NewToken,
    SignedInAs,
    SignedOut,
    TokenPublic,
    UserPublic,
    WhoAmI,
)
from server.schemas.base import stamp
from server.throttle import (
    BUSY_RETRY_AFTER_S,
    HashSlotsBusyError,
    SigninLockedError,
    SigninThrottle,
)

router = APIRouter(tags=["auth"])

Role = Annotated[str, Field(pattern="^(viewer|operator|admin)$")]
Username = Annotated[str, Field(min_length=1, max_length=64, pattern=r"^[A-Za-z0-9._@-]+$")]
Password = Annotated[str, Field(min_length=8, max_length=200)]


class Login(BaseModel):
    model_config = ConfigDict(extra="forbid")
    username: Annotated[str, Field(min_length=1, max_length=64)]
    password: Annotated[str, Field(min_length=1, max_length=200)]


class UserCreate(BaseModel):
    model_config = ConfigDict(extra="forbid")
    username: Username
    password: Password
    role: Role = "viewer"


class UserUpdate(BaseModel):
    model_config = ConfigDict(extra="forbid")
    password: Password | None = None
    role: Role | None = None
    disabled: bool | None = None


class PasswordChange(BaseModel):
    model_config = ConfigDict(extra="forbid")
    password: Password


class TokenCreate(BaseModel):
    model_config = ConfigDict(extra="forbid")
    role: Role = "viewer"
    name: Annotated[str, Field(max_length=128)] = ""


def user_public(user: User) -> UserPublic:
    return UserPublic(
        id=user.id,
        username=user.username,
        role=user.role,
        disabled=user.disabled,
        has_password=user.password_hash is not None,
        created_at=stamp(user.created_at),
    )


def _set_session(ctx: CtxDep, db: DbDep, response: Response, user: User) -> None:
    hours = ctx.settings.session_hours
    secret, _ = new_token(
        db, "session", user.role, user_id=user.id, lifetime=timedelta(hours=hours)
    )
    response.set_cookie(
        SESSION_COOKIE,
        secret,
        max_age=int(hours * 3600),
        httponly=True,
        samesite="strict",
        secure=ctx.settings.secure_cookies,
        path="/",
    )


@router.get("/api/health")
async def health() -> Health:
    """Always ``{"status": "ok"}`` while the server runs; no sign-in needed. On the event
    loop itself: how fast it answers is how free the loop is."""
    return Health(status="ok")


@router.get("/api/meta")
def meta(_: Viewer, db: DbDep) -> Meta:
    """What forms offer: bench parameter sets (their JSON; the built-ins, then the stored
    ones such as identified models), controller laws,
    acceptance-criteria metrics and operators, paces, roles, the server's version; and the
    run vocabulary the console shows: run states (those of an active run too), phases, end
    reasons and the run-state codes of run files and series (``controller.vocabulary``)."""
    from controller import __version__
    from controller.control.records import LAWS
    from controller.data.builtin import bench_names, load_bench
    from server.criteria import KNOWN_METRICS
    from server.db.models import BenchParameterSet
    from server.resolve import stored_bench

    sets = {n: load_bench(n).model_dump(mode="json") for n in bench_names()}
    for row in db.scalars(select(BenchParameterSet).order_by(BenchParameterSet.id)):
        stored = stored_bench(db, row.name)
        if stored is not None:
            sets[row.name] = stored.model_dump(mode="json")
    return Meta(
        software_version=__version__,
        bench_parameters=sets,
        default_bench_parameters="combined",
        controllers=list(LAWS),
        metrics=list(KNOWN_METRICS),
        criteria_ops=[">=", "<=", ">", "<"],
        paces=[str(p) for p in Pace],
        roles=list(ROLES),
        run_states=[str(s) for s in RUN_STATES],
        active_run_states=[str(s) for s in ACTIVE_STATES],
        phases=[str(p) for p in Phase],
        reasons=[str(r) for r in Reason],
        run_state_codes={code.name.lower(): int(code) for code in RunStateCode},
    )


_throttle_made = threading.Lock()


def signin_throttle(request: Request) -> SigninThrottle:
    """The app's sign-in throttle, made from its settings at its first sign-in (one per
    app: each test's app counts its own failures)."""
    state = request.app.state
    with _throttle_made:
        throttle: SigninThrottle | None = getattr(state, "signin_throttle", None)
        if throttle is None:
            throttle = SigninThrottle(get_ctx(request).settings.signin_limits)
            state.signin_throttle = throttle
    return throttle


def _locked(exc: SigninLockedError) -> HTTPException:
    at = datetime.now(UTC) + timedelta(seconds=exc.retry_after_s)
    return HTTPException(
        429,
        detail=f"too many failed sign-ins for this {exc.scope}: try again in "
        f"{exc.retry_after_s} s (after {at:%Y-%m-%dT%H:%M:%SZ})",
        headers={"Retry-After": str(exc.retry_after_s)},
    )


@router.post("/api/auth/login")
def login(body: Login, request: Request, ctx: CtxDep, db: DbDep, response: Response) -> UserPublic:
    """Check the password and set the session cookie (HttpOnly, SameSite=Strict).

    Failed sign-ins are throttled per user name and per client address
    (``server.throttle``): 429 with ``Retry-After`` (seconds) while either is locked. With
    too many passwords being checked at once: 503 with ``Retry-After``. An unknown user
    name costs the same password check as a known one."""
    throttle = signin_throttle(request)
    address = request.client.host if request.client is not None else "unknown"
    try:
        throttle.check(body.username, address)
        with throttle.hashing():
            user = db.scalars(select(User).where(User.username == body.username)).first()
            matches = check_password(user.password_hash if user else None, body.password)
    except SigninLockedError as exc:
        raise _locked(exc) from None
    except HashSlotsBusyError:
        raise HTTPException(
            503,
            detail=f"too many sign-ins at once: try again in {BUSY_RETRY_AFTER_S} s",
            headers={"Retry-After": str(BUSY_RETRY_AFTER_S)},
        ) from None
    if user is None or user.disabled or not matches:
        throttle.failed(body.username, address)
        raise HTTPException(401, detail="wrong username or password")
    throttle.succeeded(body.username)
    _set_session(ctx, db, response, user)
    return user_public(user)


SPENT_LINK_PAGE = """<!doctype html>
<html lang="en"><head><meta charset="utf-8"><title>Sign-in link not valid - DDTV Bench</title>
<meta name="viewport" content="width=device-width, initial-scale=1">
<style>body{font:16px/1.5 system-ui,sans-serif;max-width:40rem;margin:4rem auto;padding:0 1rem;
color:#1b1f24}a{color:#1a56a6}a:focus{outline:3px solid #ffbf47}</style></head>
<body><main><h1>This sign-in link is not valid</h1>
<p>A first-start sign-in link works once, and only until it expires: this one was used
already, has expired, or is mistyped.</p>
<p><a href="/signin-form">Sign in with your username and password</a>, or ask an admin for
an account (<code>ddtv token create --role admin</code> on the server makes an API token).</p>
</main></body></html>
"""


@router.get(
    "/signin",
    include_in_schema=False,
    response_class=HTMLResponse,
    responses={
        303: {"description": "Signed in: to the console"},
        401: {"description": "The link is spent or unknown (a page that says so)"},
    },
)
def signin_link(
    ctx: CtxDep, db: DbDep, token: Annotated[str, Query(max_length=200)] = ""
) -> Response:
    """The one-time sign-in link printed at first start: becomes a session, then it is spent.
    A spent or unknown link answers 401 with a page that says so (it is opened in a browser)
    and points to the sign-in form."""
    row = find_token(db, token, ("signin",))
    if row is None or row.user is None:
        return HTMLResponse(SPENT_LINK_PAGE, status_code=401)
    row.revoked = True
    response = RedirectResponse("/", status_code=303)
    _set_session(ctx, db, response, row.user)
    return response


@router.post("/api/auth/logout", status_code=204)
def logout(who: SignedIn, ctx: CtxDep, db: DbDep, response: Response) -> None:
    """Sign out: the session ends, and every websocket it opened closes."""
    if who.kind == "session" and who.token_id is not None:
        row = db.get(Token, who.token_id)
        if row is not None:
            row.revoked = True
        db.commit()
        ctx.drop_credentials(token_ids=[who.token_id])
    response.delete_cookie(
        SESSION_COOKIE,
        path="/",
        secure=ctx.settings.secure_cookies,
        httponly=True,
        samesite="strict",
    )


@router.get("/api/auth/session")
def session(request: Request, db: DbDep) -> SignedOut | SignedInAs:
    """Who is signed in, if anyone (200 either way: a page asks this before it signs in)."""
    who = principal_from(
        db, request.headers.get("authorization"), request.cookies.get(SESSION_COOKIE)
    )
    if who is None:
        return SignedOut(signed_in=False)
    return SignedInAs(signed_in=True, name=who.name, role=who.role, kind=who.kind)


@router.get("/api/auth/me")
def me(who: SignedIn) -> WhoAmI:
    return WhoAmI(name=who.name, role=who.role, kind=who.kind, user_id=who.user_id)


@router.post("/api/auth/password", status_code=204)
def change_password(body: PasswordChange, who: SignedIn, db: DbDep) -> None:
    if who.user_id is None:
        raise HTTPException(403, detail="only a user has a password")
    user = db.get(User, who.user_id)
    assert user is not None
    user.password_hash = hash_password(body.password)


@router.get("/api/users")
def list_users(_: Admin, db: DbDep) -> list[UserPublic]:
    return [user_public(u) for u in db.scalars(select(User).order_by(User.id))]


@router.post("/api/users", status_code=201)
def create_user(body: UserCreate, _: Admin, db: DbDep) -> UserPublic:
    if db.scalars(select(User).where(User.username == body.username)).first() is not None:
        raise conflict(f"user {body.username!r} exists")
    user = User(username=body.username, role=body.role, password_hash=hash_password(body.password))
    db.add(user)
    db.flush()
    return user_public(user)


@router.patch("/api/users/{user_id}")
def update_user(user_id: RowId, body: UserUpdate, who: Admin, ctx: CtxDep, db: DbDep) -> UserPublic:
    """Change a user; one disabled or given another role is signed out of every open
    websocket (a page signs in again with what it may now do)."""
    user = db.get(User, user_id)
    if user is None:
        raise not_found("user", user_id)
    if user.id == who.user_id and (body.role not in (None, "admin") or body.disabled):
        raise conflict("you cannot demote or disable yourself")
    if body.password is not None:
        user.password_hash = hash_password(body.password)
    if body.role is not None:
        user.role = body.role
    if body.disabled is not None:
        user.disabled = body.disabled
    db.commit()
    if body.disabled or body.role is not None:
        ctx.drop_credentials(user_ids=[user.id])
    return user_public(user)


@router.get("/api/tokens")
def list_tokens(_: Admin, db: DbDep) -> list[TokenPublic]:
    rows = db.scalars(
        select(Token).where(Token.kind.in_(("api", "bench")), Token.revoked.is_(False))
    )
    return [
        TokenPublic(
            id=t.id,
            kind=t.kind,
            role=t.role,
            name=t.name,
            bench_id=t.bench_id,
            created_at=stamp(t.created_at),
            last_used_at=iso(t.last_used_at),
        )
        for t in rows
    ]


@router.post("/api/tokens", status_code=201)
def create_token(body: TokenCreate, who: Admin, db: DbDep) -> NewToken:
    """A new API token (shown once) with its own role."""
    secret, row = new_token(db, "api", body.role, name=body.name or f"created by {who.name}")
    return NewToken(id=row.id, token=secret, role=row.role, name=row.name)


@router.delete("/api/tokens/{token_id}", status_code=204)
def revoke_token(token_id: RowId, _: Admin, ctx: CtxDep, db: DbDep) -> None:
    """Revoke a token: the websockets opened with it (a bench's link, a script's) close."""
    row = db.get(Token, token_id)
    if row is None or row.kind not in ("api", "bench"):
        raise not_found("token", token_id)
    row.revoked = True
    db.commit()
    ctx.drop_credentials(token_ids=[token_id])


assert ROLES == ("viewer", "operator", "admin")
