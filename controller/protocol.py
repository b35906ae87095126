"""The worker <-> server protocol: every message of the controller worker's websocket.

One JSON object per websocket text message, told apart by its ``type`` field
(a pydantic discriminated union). :func:`encode` turns a message into text, :func:`decode`
(or :func:`decode_from_worker` / :func:`decode_from_server`, which accept one direction
only) turns text into a message and raises :class:`ProtocolError` naming the field for
anything else. Unknown fields are errors, so both ends notice a version skew.

Connection and authentication
    The worker connects to the server's websocket URL with the bench's token in the HTTP
    upgrade request: ``Authorization: Bearer <token>`` (a header, never a message field, so
    it is checked before any message is read and never lands in a message log). The server
    rejects a bad token with HTTP 401/403 during the handshake; the worker retries with
    backoff. Per-message compression is off (telemetry is numbers the server stores as
    they come). The first message on every connection is the worker's ``hello``; a server
    that cannot speak ``protocol_version`` closes the connection (code 1002 or 1008,
    with the reason).

Messages, worker -> server

    ============  ==============================================================================
    hello         protocol_version, bench (the worker's name), capabilities (the backend's
                  ``BenchBackend.capabilities()``), software_version, active_run_id (the run
                  going on, else one whose ``run_end`` this connection has not carried yet)
    run_state     run_id, state (queued, running, stopping, estop, completed, aborted,
                  failed), reason (engine vocabulary, see :data:`REASONS`), detail, k (sample)
    telemetry     run_id, seq (0, 1, 2, ... per run), first_k (index in ``run.csv`` of the
                  batch's first row = its sample index k), columns (the run file's columns),
                  rows (values, NaN as null)
    alarm         run_id, k, t_s, quantity, level (warn, stop, estop), value, threshold
    loop_stats    run_id, stats (``LoopStats.snapshot()``), about once a second while running
    run_end       run_id, status (completed, aborted, failed), reason, detail, samples,
                  safe_state, batches (telemetry batches of the run: seqs 0..batches-1),
                  summary (the run's analysis, ``summary.json``)
    heartbeat     time (worker's Unix time), active_run_id (as in ``hello``); about once a
                  second and in answer to ``ping``
    estop_ack     order_id (the ``estop``'s), run_id (the run it e-stopped, or null),
                  outcome (``estop``: the run's loop is in its e-stop, the drives told to brake;
                  ``at rest``: the run was already bringing its shafts to rest or there;
                  ``ended``: the run ended as the order came; ``idle``: no run was going on),
                  time (worker's Unix time); protocol version 4
    ============  ==============================================================================

Messages, server -> worker

    ============  ==============================================================================
    start         run_id, profile (profile JSON), bench (bench JSON), cycle ({"builtin": name}
                  or {"csv": text, "name": optional}), controller, pace (realtime, lockstep, fast),
                  initial_speed_kmh (null: the cycle's first target speed), open_loop (null,
                  or an identification experiment's name: the run is that experiment, its
                  dynamometer torque schedule commanded open loop; protocol version 2),
                  terrain (null = hard, a built-in name or a terrain JSON object),
                  course_terrains (terrain JSON objects a course's terrain column names)
    stop          run_id, reason (default operator), detail: controlled stop
    estop         run_id (null: whatever runs), reason (default e-stop), detail, order_id
                  (version 4: the worker answers with ``estop_ack``; a version-3 worker is
                  sent the message without it and cannot confirm)
    ack           run_id, seq: the highest seq such that the server has stored 0..seq (-1:
                  none yet), ended: the server has stored the run's ``run_end``
    ping          (nothing): the worker answers with ``heartbeat``
    refused       message (the type refused), run_id, rule: the server did not take a
                  message (a run of another bench, an ended run, an unknown run, a bad
                  message); nothing was changed (version 4)
    ============  ==============================================================================

Safety orders
    An ``estop`` is an order the server keeps per bench until the bench confirms it with
    ``estop_ack``; on every connection the server sends the bench's pending orders before
    anything else. A worker that receives one e-stops its run (or, idle, answers ``idle``).

Delivery
    Telemetry batches carry consecutive seqs per run. The worker keeps every batch until an
    ``ack`` covers it and re-sends the unacknowledged ones after a reconnect, with the same
    seq and the same values (rounded to the 9 significant digits of ``run.csv``, which is the
    worker's authoritative record and where batches that no longer fit in memory are re-read
    from). The server stores each seq once and ignores repeats. ``run_state``, ``alarm`` and
    ``run_end`` that could not be sent wait for the next connection; ``run_end`` follows the
    run's last batch and is re-sent on every new connection until an ``ack`` with
    ``ended: true`` arrives, so the server answers each ``run_end`` with such an ``ack``;
    a run whose batches and end are all acknowledged is forgotten by the worker (its files
    stay).

Runs
    One at a time. A ``start`` is answered with ``run_state`` running once the run's engine
    exists; if its profile, bench or cycle is bad, with ``run_state`` failed and ``run_end``
    failed (detail: ``<where>: <field>: <rule>``). A ``start`` while another run is going
    gets ``run_state`` failed with detail "bench busy" (and no ``run_end``: that run never
    existed), as does one whose run directory already exists on the worker; a ``start`` for
    a run the worker already has is ignored. ``stop``/``estop`` hand their reason and detail
    to the engine (controlled stop / emergency stop). ``queued`` is the server's state; the
    worker never sends it. The worker accepts messages up to 256 MiB (a 1 h cycle CSV).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Annotated, Any, Literal, TypeVar

import numpy as np
import numpy.typing as npt
from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    TypeAdapter,
    ValidationError,
    ValidationInfo,
    field_validator,
    model_validator,
)

from controller import vocabulary
from controller.control.records import LAWS
from controller.data.errors import first_problem
from controller.data.terrain import Terrain, terrain_names
from controller.procedures.experiments import OPEN_LOOP_EXPERIMENTS
from controller.vocabulary import ControlLaw, Pace

PROTOCOL_VERSION = 4
"""2: ``start`` has ``open_loop`` (an identification experiment run on the bench); 3: it may
name a verification check's experiment (``response``, ``parasitic``), which a worker of
version 2 refuses; 4: ``estop`` carries an ``order_id`` the worker confirms with
``estop_ack``, and the server answers a message it does not take with ``refused``."""
ACCEPTED_PROTOCOL_VERSIONS = (3, 4)
"""Worker versions the server serves (a version-3 worker gets its e-stops without an
``order_id`` and cannot confirm them)."""
CONFIRMING_VERSION = 4
"""The first worker version that confirms e-stops and understands ``refused``."""
BENCH_SOCKET_PATH = "/ws/bench"
"""Where on the server a worker connects (its websocket endpoint)."""

REASONS = tuple(vocabulary.Reason)
"""Why a run stopped early (the engine's ``ABORT_REASONS``)."""

# Reason, RunStateName and EndStatus spell the vocabulary's values as strings, which the worker
# builds its messages from; mypy takes no enum member for a string literal, so a member goes
# in as its ``.value``. tests/controller/test_protocol.py checks they are the vocabulary's.
Reason = Literal["operator", "e-stop", "limit", "fault", "lost link"]
RunStateName = Literal["queued", "running", "stopping", "estop", "completed", "aborted", "failed"]
EndStatus = Literal["completed", "aborted", "failed"]
AlarmLevel = Literal["warn", "stop", "estop"]

RunId = Annotated[str, Field(pattern=r"^[A-Za-z0-9][A-Za-z0-9._-]{0,127}$")]
"""A run's id, also its directory name on the worker: letters, digits, ``.``, ``_``, ``-``."""
MAX_ABS_VALUE = 1e15
"""Largest magnitude of a number in a message: far beyond any physical quantity of a run
(and any time in s or ns), small enough for every computation on it to stay finite."""
MAX_SAMPLE = 2**40
"""Largest sample index, seq or count (at 500 Hz: about 70 years)."""
MAX_TEXT = 4000
"""Longest detail or reason text (characters)."""
MAX_ROWS = 10_000
"""Most rows in one telemetry batch (the worker sends 25)."""
MAX_COLUMNS = 256
"""Most columns in one telemetry batch (the run file has 23)."""
Finite = Annotated[float, Field(allow_inf_nan=False, ge=-MAX_ABS_VALUE, le=MAX_ABS_VALUE)]
Sample = Annotated[int, Field(ge=0, le=MAX_SAMPLE)]
Count = Annotated[int, Field(ge=0, le=MAX_SAMPLE)]
Text = Annotated[str, Field(max_length=MAX_TEXT)]
Name = Annotated[str, Field(min_length=1, max_length=128)]
OrderId = Annotated[str, Field(pattern=r"^[A-Za-z0-9_-]{16,64}$")]
"""An e-stop order's id (the server's, random)."""
Value = Finite | None
Stat = Annotated[int, Field(ge=-MAX_SAMPLE, le=MAX_SAMPLE)] | Finite | None
"""A loop statistic: a count, or a figure in us."""
EStopOutcome = Literal["estop", "at rest", "ended", "idle"]
M = TypeVar("M")


class ProtocolError(ValueError):
    """A message that is not one of the protocol's. ``field``: where (``telemetry.seq``,
    ``type``, ``(document)``); ``rule``: what is wrong."""

    def __init__(self, field: str, rule: str) -> None:
        self.field = field
        self.rule = rule
        super().__init__(f"{field}: {rule}")


class _Message(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, strict=True)


# --- worker -> server ------------------------------------------------------------------


class Hello(_Message):
    type: Literal["hello"] = "hello"
    protocol_version: int = PROTOCOL_VERSION
    bench: Name
    capabilities: dict[str, Any] = Field(default_factory=dict)
    software_version: Name
    active_run_id: RunId | None = None


class RunState(_Message):
    type: Literal["run_state"] = "run_state"
    run_id: RunId
    state: RunStateName
    reason: Reason | None = None
    detail: Text = ""
    k: Sample = 0


class Telemetry(_Message):
    type: Literal["telemetry"] = "telemetry"
    run_id: RunId
    seq: Count
    first_k: Sample
    columns: Annotated[list[Name], Field(min_length=1, max_length=MAX_COLUMNS)]
    rows: Annotated[list[list[Value]], Field(min_length=1, max_length=MAX_ROWS)]

    @field_validator("rows")
    @classmethod
    def _rows_match_columns(cls, rows: list[list[Value]], info: ValidationInfo) -> Any:
        columns = info.data.get("columns")
        if columns is not None:
            for i, row in enumerate(rows):
                if len(row) != len(columns):
                    raise ValueError(
                        f"row {i} has {len(row)} values, the columns name {len(columns)}"
                    )
        return rows


class Alarm(_Message):
    type: Literal["alarm"] = "alarm"
    run_id: RunId
    k: Sample
    t_s: Finite
    quantity: Name
    level: AlarmLevel
    value: Finite
    threshold: Finite


class LoopStatsMsg(_Message):
    type: Literal["loop_stats"] = "loop_stats"
    run_id: RunId
    stats: Annotated[dict[Name, Stat], Field(max_length=MAX_COLUMNS)]


class RunEnd(_Message):
    type: Literal["run_end"] = "run_end"
    run_id: RunId
    status: EndStatus
    reason: Reason | None = None
    detail: Text = ""
    samples: Count = 0
    safe_state: bool
    batches: Count = 0
    summary: dict[str, Any] = Field(default_factory=dict)


class Heartbeat(_Message):
    type: Literal["heartbeat"] = "heartbeat"
    time: Finite
    active_run_id: RunId | None = None


class EStopAck(_Message):
    """The worker's confirmation of an e-stop order (version 4)."""

    type: Literal["estop_ack"] = "estop_ack"
    order_id: OrderId
    run_id: RunId | None = None
    outcome: EStopOutcome
    time: Finite
    """The worker's Unix time when it confirmed (s)."""


# --- server -> worker ------------------------------------------------------------------


class CycleSpec(_Message):
    """Which cycle to run: a built-in one by name, or the text of a cycle CSV."""

    builtin: Annotated[str, Field(min_length=1)] | None = None
    csv: Annotated[str, Field(min_length=1)] | None = None
    name: Annotated[str, Field(min_length=1, max_length=128)] | None = None
    """For ``csv``: the cycle's name in the run's records (default ``run <run_id>``)."""

    @model_validator(mode="after")
    def _exactly_one(self) -> CycleSpec:
        if (self.builtin is None) == (self.csv is None):
            raise ValueError('exactly one of "builtin" and "csv" is required')
        if self.builtin is not None and self.name is not None:
            raise ValueError('"name" goes with "csv" only')
        return self


class Start(_Message):
    type: Literal["start"] = "start"
    run_id: RunId
    profile: dict[str, Any]
    bench: dict[str, Any]
    cycle: CycleSpec
    controller: str = ControlLaw.SPEED_TRACKING
    pace: Annotated[Pace, Field(strict=False)] = Pace.REALTIME
    initial_speed_kmh: Annotated[float, Field(ge=-150, le=150, allow_inf_nan=False)] | None = None
    open_loop: str | None = None
    """An open-loop experiment's name (an identification experiment, or a verification
    check's): the run commands its dynamometer torque schedule open loop (the cycle is the
    experiment's), not the control law's."""
    terrain: str | dict[str, Any] | None = None
    """The terrain (docs/physics.md §18): None = ``hard``; a built-in name, or a terrain JSON
    object in the public terrain format (``controller.data.terrain``)."""
    course_terrains: list[dict[str, Any]] = Field(default_factory=list)
    """Terrain JSON objects a course's ``terrain`` column names by name (file terrains)."""

    @field_validator("open_loop")
    @classmethod
    def _known_experiment(cls, value: str | None) -> str | None:
        names = [e.name for e in OPEN_LOOP_EXPERIMENTS]
        if value is not None and value not in names:
            raise ValueError(f"unknown experiment (known: {', '.join(names)})")
        return value

    @field_validator("terrain")
    @classmethod
    def _known_terrain(cls, value: str | dict[str, Any] | None) -> str | dict[str, Any] | None:
        if isinstance(value, str):
            if value not in terrain_names():
                raise ValueError(f"unknown terrain (built-in: {', '.join(terrain_names())})")
        elif isinstance(value, dict):
            _check_terrain(value)
        return value

    @field_validator("course_terrains")
    @classmethod
    def _valid_course_terrains(cls, value: list[dict[str, Any]]) -> list[dict[str, Any]]:
        names: set[str] = set()
        for i, doc in enumerate(value):
            name = _check_terrain(doc, f"{i}.")
            if name in names:
                raise ValueError(f"{i}.name: {name!r} given twice")
            names.add(name)
        return value

    @field_validator("controller")
    @classmethod
    def _known_controller(cls, value: str) -> str:
        if value not in LAWS:
            raise ValueError(f"unknown controller (known: {', '.join(LAWS)})")
        return value


def _check_terrain(doc: dict[str, Any], where: str = "") -> str:
    """Validate a terrain JSON object (``controller.data.terrain.Terrain``; a built-in's name
    is refused); its name. A problem is a ``ValueError`` naming the terrain's field."""
    try:
        terrain = Terrain.model_validate(doc)
    except ValidationError as err:
        field, rule = first_problem(err, "(document)")
        name, sep, rest = rule.partition(": ")
        if sep and name.isidentifier() and field == "(document)":
            field, rule = name, rest
        raise ValueError(f"{where}{field}: {rule}") from None
    if terrain.name in terrain_names():
        raise ValueError(f"{where}name: {terrain.name!r} is a built-in terrain: give it its own")
    return terrain.name


class Stop(_Message):
    type: Literal["stop"] = "stop"
    run_id: RunId
    reason: Reason = vocabulary.Reason.OPERATOR.value
    detail: Text = "operator stop"


class EStop(_Message):
    type: Literal["estop"] = "estop"
    run_id: RunId | None = None
    reason: Reason = vocabulary.Reason.ESTOP.value
    detail: Text = "emergency stop"
    order_id: OrderId | None = None
    """Version 4: the order the worker confirms (``estop_ack``); left out for version 3."""


class Ack(_Message):
    type: Literal["ack"] = "ack"
    run_id: RunId
    seq: Annotated[int, Field(ge=-1)]
    ended: bool = False
    """The server has stored the run's ``run_end`` (the worker may forget the run)."""


class Ping(_Message):
    type: Literal["ping"] = "ping"


class Refused(_Message):
    """A worker message the server did not take (version 4); nothing was changed."""

    type: Literal["refused"] = "refused"
    message: Name
    """The refused message's type."""
    run_id: RunId | None = None
    rule: Text


WorkerMessage = Hello | RunState | Telemetry | Alarm | LoopStatsMsg | RunEnd | Heartbeat | EStopAck
ServerMessage = Start | Stop | EStop | Ack | Ping | Refused
Message = WorkerMessage | ServerMessage

WORKER_MESSAGES: tuple[type[_Message], ...] = (
    Hello,
    RunState,
    Telemetry,
    Alarm,
    LoopStatsMsg,
    RunEnd,
    Heartbeat,
    EStopAck,
)
SERVER_MESSAGES: tuple[type[_Message], ...] = (Start, Stop, EStop, Ack, Ping, Refused)

_ANY: TypeAdapter[Message] = TypeAdapter(Annotated[Message, Field(discriminator="type")])
_FROM_WORKER: TypeAdapter[WorkerMessage] = TypeAdapter(
    Annotated[WorkerMessage, Field(discriminator="type")]
)
_FROM_SERVER: TypeAdapter[ServerMessage] = TypeAdapter(
    Annotated[ServerMessage, Field(discriminator="type")]
)


def encode(msg: Message, version: int = PROTOCOL_VERSION) -> str:
    """The message as one line of JSON (NaN and infinity as null), as a peer speaking
    protocol ``version`` reads it (for version 3 an ``estop`` has no ``order_id``)."""
    if version < CONFIRMING_VERSION and isinstance(msg, EStop):
        return msg.model_dump_json(exclude={"order_id"})
    return msg.model_dump_json()


def decode(text: str | bytes) -> Message:
    """Any protocol message from its JSON text; :class:`ProtocolError` otherwise."""
    return _validate(_ANY, text)


def decode_from_worker(text: str | bytes) -> WorkerMessage:
    """A worker -> server message (what the server reads)."""
    return _validate(_FROM_WORKER, text)


def decode_from_server(text: str | bytes) -> ServerMessage:
    """A server -> worker message (what the worker reads)."""
    return _validate(_FROM_SERVER, text)


def _validate(adapter: TypeAdapter[M], text: str | bytes) -> M:
    try:
        return adapter.validate_json(text)
    except ValidationError as err:
        raise _protocol_error(err) from None


def _protocol_error(err: ValidationError) -> ProtocolError:
    first = err.errors(include_url=False)[0]
    kind = first["type"]
    loc = [str(p) for p in first["loc"]]
    if kind == "json_invalid":
        return ProtocolError("(document)", f"not valid JSON: {first['msg']}")
    if kind in ("dict_type", "model_attributes_type") and not loc:
        return ProtocolError("(document)", "must be a JSON object")
    if kind == "union_tag_not_found":
        return ProtocolError("type", "required field is missing")
    if kind == "union_tag_invalid":
        tag_ctx = first.get("ctx") or {}
        return ProtocolError(
            "type",
            f"unknown message type {tag_ctx.get('tag', '')!r} here"
            f" (expected one of {tag_ctx.get('expected_tags', '')})",
        )
    return ProtocolError(*first_problem(err, "(message)"))


# --- rows ------------------------------------------------------------------------------


def rows_to_json(block: npt.ArrayLike, digits: int = 9) -> list[list[float | None]]:
    """Rows of numbers for a ``telemetry`` message: ``digits`` significant digits (those of
    ``run.csv``, so a value reads the same from memory as re-read from the file), NaN and
    infinity as None."""
    array = np.asarray(block, dtype=np.float64)
    if array.ndim != 2:
        raise ValueError(f"rows must be a 2-D array, got {array.ndim}-D")
    fmt = f".{digits}g"
    return [
        [float(format(v, fmt)) if math.isfinite(v) else None for v in row] for row in array.tolist()
    ]


def rows_to_array(rows: Sequence[Sequence[float | None]]) -> npt.NDArray[np.float64]:
    """A ``telemetry`` message's rows as a float array, None as NaN."""
    if not rows:
        return np.empty((0, 0), dtype=np.float64)
    return np.array(
        [[math.nan if v is None else v for v in row] for row in rows], dtype=np.float64
    ).reshape(len(rows), -1)
