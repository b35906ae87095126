"""Studies run by the server (``POST /api/studies``, ``GET /api/studies/{id}``)."""

from __future__ import annotations

from typing import Literal

from server.schemas.base import Answer, Number

StudyState = Literal["running", "finished", "failed", "interrupted"]


class StudyPublic(Answer):
    """A study and how far it is: ``done`` of ``n_variants`` variants have their row."""

    id: str
    name: str
    state: StudyState
    """running; finished (results.parquet written); failed (``detail`` says why);
    interrupted (the server stopped while it ran: post it again to run the rest)."""
    n_variants: int
    done: int
    completed: int
    """Variants that ran to the end of the cycle (finished studies; 0 before)."""
    unstable: int
    errors: int
    scheduler: str
    """Where it runs: a scheduler's address, or the server's local cluster."""
    started: str | None
    finished: str | None
    wall_s: Number | None
    detail: str | None
