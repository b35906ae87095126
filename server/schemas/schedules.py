"""Schedules and their campaigns."""

from __future__ import annotations

from typing import Literal

from server.schemas.base import Answer, Document, Number
from server.schemas.runs import CriterionSpec, RunBrief


class ScheduleGroupPublic(Answer):
    id: int
    position: int
    name: str
    profile: str
    profile_id: int
    cycle: str
    cycle_id: int
    duration_s: Number
    bench_parameters: str | Document
    controller: str
    repetitions: int
    criteria: list[CriterionSpec]
    terrain: str
    """Built-in terrain name (``hard`` by default) or an uploaded terrain's."""


class SchedulePublic(Answer):
    id: int
    name: str
    description: str
    groups: list[ScheduleGroupPublic]
    created_at: str
    updated_at: str


class CampaignStarted(Answer):
    campaign_id: int
    run_ids: list[int]
    state: Literal["queued"]


class CampaignPublic(Answer):
    id: int
    schedule_id: int
    schedule: str
    pace: str
    created_at: str
    created_by: str
    state: str
    """running or finished."""
    progress: Number
    """Cycle time done over the total, 0 to 1."""
    cycle_time_total_s: Number
    cycle_time_done_s: Number
    ended_at: str | None
    runs: list[RunBrief]
