"""Runs: their public form (``server.runs.run_public``), events, stored series and model
validation."""

from __future__ import annotations

from pydantic import Field

from server.schemas.base import Answer, Document, Measure, MeasuredSamples, Number, Rows


class CriterionSpec(Answer):
    """An acceptance criterion as it was asked for."""

    metric: str
    op: str
    threshold: Number
    label: str


class CriterionOutcome(Answer):
    """An acceptance criterion evaluated on a completed run."""

    metric: str
    op: str
    threshold: Number
    value: Number | None
    """None where the run's summary has no such value (which fails it)."""
    passed: bool
    label: str


class RunBrief(Answer):
    """A run as lists show it (``GET /api/runs``, a campaign's runs)."""

    id: int
    wire_id: str
    state: str
    phase: str
    reason: str | None
    detail: str
    bench: str | None
    bench_id: int | None
    profile: str | None
    profile_id: int
    profile_version: int
    cycle: str
    cycle_id: int
    cycle_sha256: str
    duration_s: Number
    controller: str
    pace: str
    open_loop: str | None
    seed: int
    terrain: str
    """The terrain's name: built-in (``hard`` for a run from before terrains) or uploaded."""
    campaign_id: int | None
    schedule: str | None
    group: str | None
    repetition: int | None
    created_by: str
    created_at: str
    started_at: str | None
    ended_at: str | None
    samples: int
    stored_rows: int
    safe_state: bool | None
    passed: bool | None
    criteria: list[CriterionOutcome | CriterionSpec]
    """Evaluated once the run completed, else as asked for."""
    mu: Document | None
    """The summary's ``mu.raw`` and ``mu.filtered`` statistics (the worker's summary: a
    document, taken as it came)."""


class Reproduction(Answer):
    """What reproduces the run (``ddtv simulate`` can rerun it from these)."""

    profile: Document
    profile_version: int
    cycle: str
    cycle_sha256: str
    bench_parameters: Document
    controller: str
    pace: str
    initial_speed_kmh: Number | None
    open_loop: str | None
    seed: int
    terrain: str | Document | None
    """As the run's ``start`` gave it: None (hard), a built-in name, or the uploaded
    terrain's JSON (``ddtv simulate --terrain`` takes it as a file)."""
    course_terrains: list[Document]
    """The uploaded terrains the course names (terrain JSON objects)."""
    server_software_version: str
    worker_software_version: str


class RunPublic(RunBrief):
    """A run with its analysis and reproduction record."""

    summary: Document | None
    validation: Document | None
    loop_stats: Document | None
    reproduction: Reproduction


class RunEventPublic(Answer):
    id: int
    kind: str
    at: str
    k: int | None
    data: Document


class RunSeries(Answer):
    run_id: int
    columns: list[str]
    step: int
    total_rows: int
    rows: Rows


class SpeedFit(Answer):
    """Simulated against measured bench speed of one side."""

    rmse_rad_s: Measure
    max_abs_rad_s: Measure
    nrmse: Measure
    rmse_kmh: Measure
    max_abs_kmh: Measure


class ValidationCurves(Answer):
    """Simulated and measured bench speeds per side (rad/s), decimated for a plot."""

    t_s: MeasuredSamples
    simulated_l_rad_s: MeasuredSamples
    simulated_r_rad_s: MeasuredSamples
    measured_l_rad_s: MeasuredSamples
    measured_r_rad_s: MeasuredSamples


class RunValidation(ValidationCurves):
    """Section 6.2 for a run, with its curves."""

    run_id: int
    status: str
    left: SpeedFit
    right: SpeedFit
    held_samples: int = Field(
        0,
        description="sample periods the run has no row for (deadlines its loop skipped): "
        "the replay held the last recorded inputs through them and compared only "
        "recorded samples",
    )
