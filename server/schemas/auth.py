"""The server's own answers (health, meta), users, sessions and API tokens."""

from __future__ import annotations

from typing import Literal

from server.schemas.base import Answer, Document


class Health(Answer):
    status: Literal["ok"]


class Meta(Answer):
    """What the forms offer, and the run vocabulary (``controller.vocabulary``)."""

    software_version: str
    bench_parameters: dict[str, Document]
    """Each bench parameter set's JSON by name: the built-ins, then the stored ones."""
    default_bench_parameters: str
    controllers: list[str]
    metrics: list[str]
    criteria_ops: list[str]
    paces: list[str]
    roles: list[str]
    run_states: list[str]
    active_run_states: list[str]
    phases: list[str]
    reasons: list[str]
    run_state_codes: dict[str, int]


class UserPublic(Answer):
    id: int
    username: str
    role: str
    disabled: bool
    has_password: bool
    created_at: str


class SignedOut(Answer):
    signed_in: Literal[False]


class SignedInAs(Answer):
    signed_in: Literal[True]
    name: str
    role: str
    kind: str
    """``session`` (the console), ``api`` (a token)."""


class WhoAmI(Answer):
    name: str
    role: str
    kind: str
    user_id: int | None


class TokenPublic(Answer):
    id: int
    kind: str
    """``api`` or ``bench``."""
    role: str
    name: str
    bench_id: int | None
    created_at: str
    last_used_at: str | None


class NewToken(Answer):
    """A token as it is made: its secret is shown this once."""

    id: int
    token: str
    role: str
    name: str
