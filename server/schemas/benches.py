"""Benches, their identification and verification jobs, and the stored bench parameter
sets."""

from __future__ import annotations

from server.schemas.base import Answer, Document


class BenchPublic(Answer):
    id: int
    name: str
    description: str
    local: bool
    state: str
    """idle, running, fault or offline."""
    connected: bool
    current_run: int | None
    queued_runs: list[int]
    capabilities: Document
    software_version: str
    last_heartbeat_at: str | None
    loop_stats: Document | None
    refused_messages: int
    """Its messages the hub refused since the server started."""
    pending_estops: int
    """E-stop orders it has not confirmed."""


class BenchWithToken(BenchPublic):
    token: str
    """The bench's token for ``ddtv controller``, shown this once."""


class BenchToken(Answer):
    id: int
    name: str
    token: str


class JobQueued(Answer):
    job_id: int
    state: str


class JobPublic(Answer):
    id: int
    bench_id: int
    kind: str
    """identify or verify."""
    state: str
    request: Document
    passed: bool | None
    detail: str
    created_by: str
    created_at: str
    started_at: str | None
    ended_at: str | None
    result: Document | None
    """``ddtv bench identify --json`` or ``ddtv bench verify --json``, once done."""


class Verifications(Answer):
    bench: str
    daily_due_at: str | None
    full_due_at: str | None
    verifications: list[JobPublic]
    """Newest first."""
    identifications: list[JobPublic]
    """The last five, newest first."""


class ParameterVersionPublic(Answer):
    version: int
    source: str
    created_at: str
    data: Document


class ParameterSetPublic(Answer):
    id: int
    name: str
    current_version: int
    versions: list[ParameterVersionPublic]
    """Oldest first."""
