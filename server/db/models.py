"""The server's tables (SQLAlchemy 2 typed mappings). Migrations in ``migrations/`` create
them; a test checks that the migrated schema and these models agree."""

from __future__ import annotations

from datetime import UTC, datetime
from enum import StrEnum
from typing import Any

from sqlalchemy import (
    JSON,
    Boolean,
    DateTime,
    Float,
    ForeignKey,
    Index,
    Integer,
    LargeBinary,
    String,
    Text,
    TypeDecorator,
    UniqueConstraint,
)
from sqlalchemy.engine import Dialect
from sqlalchemy.orm import Mapped, mapped_column, relationship

from controller.vocabulary import QUEUED, ControlLaw, EndStatus, Phase
from server.db.base import Base

ROLES = ("viewer", "operator", "admin")
RUN_STATES = (QUEUED, Phase.RUNNING, *EndStatus)
"""A run's ``state``: queued (the server's), running, then how it ended."""
ACTIVE_STATES = (QUEUED, Phase.RUNNING)
TOKEN_KINDS = ("api", "bench", "session", "signin")


def utcnow() -> datetime:
    return datetime.now(UTC)


class UTCDateTime(TypeDecorator[datetime]):
    """A timezone-aware UTC timestamp on both databases (SQLite stores no zone)."""

    impl = DateTime(timezone=True)
    cache_ok = True

    def process_bind_param(self, value: datetime | None, dialect: Dialect) -> datetime | None:
        if value is not None and value.tzinfo is None:
            raise ValueError("naive datetime: use an aware UTC timestamp")
        return value.astimezone(UTC) if value is not None else None

    def process_result_value(self, value: datetime | None, dialect: Dialect) -> datetime | None:
        if value is None:
            return None
        return value.replace(tzinfo=UTC) if value.tzinfo is None else value.astimezone(UTC)


class User(Base):
    __tablename__ = "users"

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    username: Mapped[str] = mapped_column(String(64), unique=True)
    password_hash: Mapped[str | None] = mapped_column(String(255))
    role: Mapped[str] = mapped_column(String(16))
    disabled: Mapped[bool] = mapped_column(Boolean, default=False)
    created_at: Mapped[datetime] = mapped_column(UTCDateTime, default=utcnow)


class Token(Base):
    """API tokens, bench tokens, console sessions and one-time sign-in links; only the
    SHA-256 of the secret is stored."""

    __tablename__ = "tokens"

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    kind: Mapped[str] = mapped_column(String(16))
    token_hash: Mapped[str] = mapped_column(String(64), unique=True)
    role: Mapped[str] = mapped_column(String(16))
    name: Mapped[str] = mapped_column(String(128), default="")
    user_id: Mapped[int | None] = mapped_column(ForeignKey("users.id", ondelete="CASCADE"))
    bench_id: Mapped[int | None] = mapped_column(ForeignKey("benches.id", ondelete="CASCADE"))
    created_at: Mapped[datetime] = mapped_column(UTCDateTime, default=utcnow)
    expires_at: Mapped[datetime | None] = mapped_column(UTCDateTime)
    last_used_at: Mapped[datetime | None] = mapped_column(UTCDateTime)
    revoked: Mapped[bool] = mapped_column(Boolean, default=False)

    user: Mapped[User | None] = relationship()


class Bench(Base):
    """A controller worker the server knows (connected or not)."""

    __tablename__ = "benches"

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    name: Mapped[str] = mapped_column(String(128), unique=True)
    description: Mapped[str] = mapped_column(Text, default="")
    local: Mapped[bool] = mapped_column(Boolean, default=False)
    """Started by the server itself (``ddtv serve --local-bench``)."""
    capabilities: Mapped[dict[str, Any]] = mapped_column(JSON, default=dict)
    software_version: Mapped[str] = mapped_column(String(64), default="")
    last_heartbeat_at: Mapped[datetime | None] = mapped_column(UTCDateTime)
    loop_stats: Mapped[dict[str, Any] | None] = mapped_column(JSON)
    created_at: Mapped[datetime] = mapped_column(UTCDateTime, default=utcnow)


class Profile(Base):
    """A vehicle profile: a name and its versions (runs point at the version they used)."""

    __tablename__ = "profiles"

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    name: Mapped[str] = mapped_column(String(128), unique=True)
    current_version: Mapped[int] = mapped_column(Integer, default=1)
    builtin: Mapped[bool] = mapped_column(Boolean, default=False)
    created_at: Mapped[datetime] = mapped_column(UTCDateTime, default=utcnow)
    updated_at: Mapped[datetime] = mapped_column(UTCDateTime, default=utcnow)
    deleted_at: Mapped[datetime | None] = mapped_column(UTCDateTime)

    versions: Mapped[list[ProfileVersion]] = relationship(
        back_populates="profile", order_by="ProfileVersion.version"
    )


class ProfileVersion(Base):
    __tablename__ = "profile_versions"
    __table_args__ = (UniqueConstraint("profile_id", "version", name="uq_profile_versions"),)

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    profile_id: Mapped[int] = mapped_column(ForeignKey("profiles.id", ondelete="CASCADE"))
    version: Mapped[int] = mapped_column(Integer)
    data: Mapped[dict[str, Any]] = mapped_column(JSON)
    """The profile JSON (``controller.data.profile.VehicleProfile``), name included."""
    eri: Mapped[dict[str, float]] = mapped_column(JSON)
    """Its ERI breakdown (``ddtv eri --json`` keys), kg m^2."""
    created_at: Mapped[datetime] = mapped_column(UTCDateTime, default=utcnow)

    profile: Mapped[Profile] = relationship(back_populates="versions")


class Cycle(Base):
    """A driving cycle: built-in (Table 2's conditions) or uploaded CSV, kept as uploaded."""

    __tablename__ = "cycles"

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    name: Mapped[str] = mapped_column(String(128), unique=True)
    description: Mapped[str] = mapped_column(Text, default="")
    builtin: Mapped[bool] = mapped_column(Boolean, default=False)
    csv: Mapped[bytes] = mapped_column(LargeBinary, deferred=True)
    """The CSV as uploaded (deferred: a run list must not load every cycle's samples)."""
    sha256: Mapped[str] = mapped_column(String(64))
    kind: Mapped[str] = mapped_column(String(16))
    """``target`` (target speed), ``replay`` (drive torques) or ``course`` (by distance:
    ``controller.data.course``)."""
    n_samples: Mapped[int] = mapped_column(Integer)
    """Samples of a time cycle; rows of a course."""
    duration_s: Mapped[float] = mapped_column(Float)
    """A time cycle's duration; a course's nominal duration (at its target speed)."""
    terrains: Mapped[list[dict[str, Any]] | None] = mapped_column(JSON)
    """A course's uploaded terrains its ``terrain`` column names (terrain JSON objects, as
    they were when the course was stored); None for a time cycle."""
    created_at: Mapped[datetime] = mapped_column(UTCDateTime, default=utcnow)
    deleted_at: Mapped[datetime | None] = mapped_column(UTCDateTime)


class Terrain(Base):
    """A terrain an operator uploaded (the public terrain JSON, ``controller.data.terrain``):
    runs, schedule groups and courses name it."""

    __tablename__ = "terrains"

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    name: Mapped[str] = mapped_column(String(64), unique=True)
    description: Mapped[str] = mapped_column(Text, default="")
    data: Mapped[dict[str, Any]] = mapped_column(JSON)
    """The terrain JSON, name included."""
    created_by: Mapped[str] = mapped_column(String(128), default="")
    created_at: Mapped[datetime] = mapped_column(UTCDateTime, default=utcnow)


class Schedule(Base):
    __tablename__ = "schedules"

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    name: Mapped[str] = mapped_column(String(128), unique=True)
    description: Mapped[str] = mapped_column(Text, default="")
    created_at: Mapped[datetime] = mapped_column(UTCDateTime, default=utcnow)
    updated_at: Mapped[datetime] = mapped_column(UTCDateTime, default=utcnow)
    deleted_at: Mapped[datetime | None] = mapped_column(UTCDateTime)

    groups: Mapped[list[ScheduleGroup]] = relationship(
        back_populates="schedule", order_by="ScheduleGroup.position", cascade="all, delete-orphan"
    )


class ScheduleGroup(Base):
    """One test group: profile x cycle x bench parameters x repetitions, with criteria."""

    __tablename__ = "schedule_groups"

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    schedule_id: Mapped[int] = mapped_column(ForeignKey("schedules.id", ondelete="CASCADE"))
    position: Mapped[int] = mapped_column(Integer)
    name: Mapped[str] = mapped_column(String(128))
    profile_id: Mapped[int] = mapped_column(ForeignKey("profiles.id"))
    cycle_id: Mapped[int] = mapped_column(ForeignKey("cycles.id"))
    bench_parameters: Mapped[Any] = mapped_column(JSON)
    controller: Mapped[str] = mapped_column(String(32), default=ControlLaw.SPEED_TRACKING.value)
    repetitions: Mapped[int] = mapped_column(Integer, default=1)
    criteria: Mapped[list[dict[str, Any]]] = mapped_column(JSON, default=list)
    terrain: Mapped[str | None] = mapped_column(String(64))
    """A built-in terrain name or an uploaded terrain's; None: ``hard``."""

    schedule: Mapped[Schedule] = relationship(back_populates="groups")
    profile: Mapped[Profile] = relationship()
    cycle: Mapped[Cycle] = relationship()


class Campaign(Base):
    """A schedule started once: its runs carry ``campaign_id``."""

    __tablename__ = "campaigns"

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    schedule_id: Mapped[int] = mapped_column(ForeignKey("schedules.id"))
    schedule_name: Mapped[str] = mapped_column(String(128))
    pace: Mapped[str] = mapped_column(String(16))
    bench_id: Mapped[int | None] = mapped_column(ForeignKey("benches.id", ondelete="SET NULL"))
    created_by: Mapped[str] = mapped_column(String(128), default="")
    created_at: Mapped[datetime] = mapped_column(UTCDateTime, default=utcnow)


class Run(Base):
    """One test on one bench, with everything needed to reproduce it."""

    __tablename__ = "runs"
    __table_args__ = (Index("ix_runs_bench_state", "bench_id", "state"),)

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    wire_id: Mapped[str] = mapped_column(String(128), unique=True)
    """The run's id on the worker (its run directory's name)."""
    state: Mapped[str] = mapped_column(String(16), default=QUEUED, index=True)
    reason: Mapped[str | None] = mapped_column(String(16))
    detail: Mapped[str] = mapped_column(Text, default="")
    bench_id: Mapped[int | None] = mapped_column(ForeignKey("benches.id", ondelete="SET NULL"))
    profile_version_id: Mapped[int] = mapped_column(ForeignKey("profile_versions.id"))
    cycle_id: Mapped[int] = mapped_column(ForeignKey("cycles.id"))
    cycle_sha256: Mapped[str] = mapped_column(String(64))
    bench_parameters: Mapped[dict[str, Any]] = mapped_column(JSON)
    """The bench JSON the run used (resolved: every field)."""
    controller: Mapped[str] = mapped_column(String(32))
    pace: Mapped[str] = mapped_column(String(16))
    initial_speed_kmh: Mapped[float | None] = mapped_column(Float)
    open_loop: Mapped[str | None] = mapped_column(String(32))
    """An identification experiment's name: the run is that experiment (its dynamometer
    torque schedule open loop, protocol ``start.open_loop``); None: a run of the control law."""
    seed: Mapped[int] = mapped_column(Integer, default=0)
    terrain: Mapped[str | None] = mapped_column(String(64))
    """The terrain's name (a built-in or an uploaded one); None: a run from before terrains
    (``hard``)."""
    terrain_data: Mapped[dict[str, Any] | None] = mapped_column(JSON)
    """An uploaded terrain's JSON as the run used it (protocol ``start.terrain``); None for
    a built-in."""
    campaign_id: Mapped[int | None] = mapped_column(
        ForeignKey("campaigns.id", ondelete="SET NULL"), index=True
    )
    group_id: Mapped[int | None] = mapped_column(
        ForeignKey("schedule_groups.id", ondelete="SET NULL")
    )
    group_name: Mapped[str | None] = mapped_column(String(128))
    repetition: Mapped[int | None] = mapped_column(Integer)
    criteria: Mapped[list[dict[str, Any]]] = mapped_column(JSON, default=list)
    created_by: Mapped[str] = mapped_column(String(128), default="")
    created_at: Mapped[datetime] = mapped_column(UTCDateTime, default=utcnow)
    started_at: Mapped[datetime | None] = mapped_column(UTCDateTime)
    ended_at: Mapped[datetime | None] = mapped_column(UTCDateTime)
    samples: Mapped[int] = mapped_column(Integer, default=0)
    """Samples the worker reported at the end (``run_end.samples``)."""
    stored_seq: Mapped[int] = mapped_column(Integer, default=-1)
    """Telemetry stored: every seq 0..stored_seq."""
    stored_rows: Mapped[int] = mapped_column(Integer, default=0)
    columns: Mapped[list[str] | None] = mapped_column(JSON)
    end_received: Mapped[bool] = mapped_column(Boolean, default=False)
    safe_state: Mapped[bool | None] = mapped_column(Boolean)
    summary: Mapped[dict[str, Any] | None] = mapped_column(JSON)
    validation: Mapped[dict[str, Any] | None] = mapped_column(JSON)
    loop_stats: Mapped[dict[str, Any] | None] = mapped_column(JSON)
    server_software_version: Mapped[str] = mapped_column(String(64), default="")
    worker_software_version: Mapped[str] = mapped_column(String(64), default="")

    bench: Mapped[Bench | None] = relationship()
    profile_version: Mapped[ProfileVersion] = relationship()
    cycle: Mapped[Cycle] = relationship()
    campaign: Mapped[Campaign | None] = relationship()


class RunChunk(Base):
    """Full-rate telemetry of a run: consecutive rows, column-wise compressed
    (``server.db.rundata``)."""

    __tablename__ = "run_chunks"
    __table_args__ = (
        UniqueConstraint("run_id", "seq_first", name="uq_run_chunks_seq"),
        Index("ix_run_chunks_run_k", "run_id", "k_first"),
    )

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    run_id: Mapped[int] = mapped_column(ForeignKey("runs.id", ondelete="CASCADE"))
    seq_first: Mapped[int] = mapped_column(Integer)
    seq_last: Mapped[int] = mapped_column(Integer)
    k_first: Mapped[int] = mapped_column(Integer)
    n_rows: Mapped[int] = mapped_column(Integer)
    data: Mapped[bytes] = mapped_column(LargeBinary)


class RunEvent(Base):
    """What happened during a run: state changes, alarms and its end, in arrival order."""

    __tablename__ = "run_events"

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    run_id: Mapped[int] = mapped_column(ForeignKey("runs.id", ondelete="CASCADE"), index=True)
    kind: Mapped[str] = mapped_column(String(16))
    at: Mapped[datetime] = mapped_column(UTCDateTime, default=utcnow)
    k: Mapped[int | None] = mapped_column(Integer)
    data: Mapped[dict[str, Any]] = mapped_column(JSON)


class Recording(Base):
    """Recorded data from elsewhere, uploaded for the model validation of Section 6.2."""

    __tablename__ = "recordings"

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    name: Mapped[str] = mapped_column(String(128))
    source_format: Mapped[str] = mapped_column(String(8))
    profile_version_id: Mapped[int] = mapped_column(ForeignKey("profile_versions.id"))
    bench_parameters: Mapped[dict[str, Any]] = mapped_column(JSON)
    n_samples: Mapped[int] = mapped_column(Integer)
    data: Mapped[bytes] = mapped_column(LargeBinary, deferred=True)
    """Columns t_s, slope_deg, T_d_l_Nm, T_d_r_Nm, omega_act_l_rad_s, omega_act_r_rad_s."""
    validation: Mapped[dict[str, Any]] = mapped_column(JSON)
    created_by: Mapped[str] = mapped_column(String(128), default="")
    created_at: Mapped[datetime] = mapped_column(UTCDateTime, default=utcnow)

    profile_version: Mapped[ProfileVersion] = relationship()


class JobKind(StrEnum):
    """What a bench job does."""

    IDENTIFY = "identify"
    VERIFY = "verify"


class JobState(StrEnum):
    """Where a bench job is: queued, running, then how it ended."""

    QUEUED = "queued"
    RUNNING = "running"
    COMPLETED = "completed"
    FAILED = "failed"


class BenchParameterSet(Base):
    """A stored bench parameter set (a bench JSON), versioned like profiles: an identified
    model is saved as one. Runs name it in ``bench_parameters``."""

    __tablename__ = "bench_parameter_sets"

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    name: Mapped[str] = mapped_column(String(128), unique=True)
    current_version: Mapped[int] = mapped_column(Integer, default=1)
    created_at: Mapped[datetime] = mapped_column(UTCDateTime, default=utcnow)
    updated_at: Mapped[datetime] = mapped_column(UTCDateTime, default=utcnow)

    versions: Mapped[list[BenchParameterVersion]] = relationship(
        back_populates="parameter_set", order_by="BenchParameterVersion.version"
    )


class BenchParameterVersion(Base):
    __tablename__ = "bench_parameter_versions"
    __table_args__ = (UniqueConstraint("set_id", "version", name="uq_bench_parameter_versions"),)

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    set_id: Mapped[int] = mapped_column(ForeignKey("bench_parameter_sets.id", ondelete="CASCADE"))
    version: Mapped[int] = mapped_column(Integer)
    data: Mapped[dict[str, Any]] = mapped_column(JSON)
    """The bench JSON (``controller.data.bench.BenchConfig``), its ``model`` section included."""
    source: Mapped[str] = mapped_column(Text, default="")
    created_at: Mapped[datetime] = mapped_column(UTCDateTime, default=utcnow)

    parameter_set: Mapped[BenchParameterSet] = relationship(back_populates="versions")


class BenchJob(Base):
    """An identification or verification on a bench: queued, run, its result stored."""

    __tablename__ = "bench_jobs"
    __table_args__ = (Index("ix_bench_jobs_bench_kind", "bench_id", "kind"),)

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    bench_id: Mapped[int] = mapped_column(ForeignKey("benches.id", ondelete="CASCADE"))
    kind: Mapped[str] = mapped_column(String(16))
    state: Mapped[str] = mapped_column(String(16), default=JobState.QUEUED)
    request: Mapped[dict[str, Any]] = mapped_column(JSON, default=dict)
    """What was asked: bench parameters, profile, controller, daily."""
    result: Mapped[dict[str, Any] | None] = mapped_column(JSON)
    passed: Mapped[bool | None] = mapped_column(Boolean)
    detail: Mapped[str] = mapped_column(Text, default="")
    created_by: Mapped[str] = mapped_column(String(128), default="")
    created_at: Mapped[datetime] = mapped_column(UTCDateTime, default=utcnow)
    started_at: Mapped[datetime | None] = mapped_column(UTCDateTime)
    ended_at: Mapped[datetime | None] = mapped_column(UTCDateTime)
