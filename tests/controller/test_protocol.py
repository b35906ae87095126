"""The worker <-> server protocol: every message survives encode/decode, bad input names
its field, and the rows helpers keep the run file's values."""

from __future__ import annotations

import io
import json
import math
from typing import get_args

import numpy as np
import pytest

from controller import protocol as p
from controller.data.builtin import load_bench, load_profile
from controller.data.rundata import RUN_FILE_COLUMNS
from controller.vocabulary import EndStatus, Pace, Phase, Reason

COLUMNS = list(RUN_FILE_COLUMNS)


def _examples() -> list[p.Message]:
    profile = load_profile("30t").model_dump()
    bench = load_bench("paper").model_dump()
    return [
        p.Hello(
            bench="bench-1",
            capabilities={"backend": "sim", "paces": ["realtime", "fast"], "bus_load": 0.4},
            software_version="0.1.0",
        ),
        p.Hello(bench="bench-1", software_version="0.1.0", active_run_id="run-7"),
        p.RunState(run_id="run-7", state="running"),
        p.RunState(run_id="run-7", state="aborted", reason="lost link", detail="gone", k=812),
        *(p.RunState(run_id="r", state=s) for s in ("queued", "stopping", "estop", "failed")),
        p.Telemetry(
            run_id="run-7",
            seq=0,
            first_k=0,
            columns=COLUMNS,
            rows=[[0.5 * i if i % 3 else None for i in range(len(COLUMNS))]] * 3,
        ),
        p.Alarm(
            run_id="run-7",
            k=100,
            t_s=0.2,
            quantity="tracking_error_rad_s",
            level="warn",
            value=0.61,
            threshold=0.5,
        ),
        p.LoopStatsMsg(run_id="run-7", stats={"ticks": 500, "compute_p99_us": 51.2, "x": None}),
        p.RunEnd(
            run_id="run-7",
            status="completed",
            detail="cycle complete",
            samples=2349,
            safe_state=True,
            batches=48,
            summary={"mu": {"raw": {"rms_pct": 0.01, "max": None}}, "status": "completed"},
        ),
        p.RunEnd(run_id="run-8", status="aborted", reason="e-stop", safe_state=False),
        p.Heartbeat(time=1_765_000_000.25),
        p.EStopAck(order_id="a" * 32, run_id="run-7", outcome="estop", time=1_765_000_000.5),
        p.EStopAck(order_id="b" * 32, outcome="idle", time=1_765_000_000.5),
        p.Start(
            run_id="run-7",
            profile=profile,
            bench=bench,
            cycle=p.CycleSpec(builtin="slopes"),
            controller="imd",
            pace=Pace.FAST,
            initial_speed_kmh=12.0,
        ),
        p.Start(
            run_id="run-8",
            profile=profile,
            bench=bench,
            cycle=p.CycleSpec(csv="t_s,slope_deg,v_target_kmh\n0,0,0\n0.002,0,0\n", name="mine"),
        ),
        p.Stop(run_id="run-7"),
        p.Stop(run_id="run-7", reason="limit", detail="server limit"),
        p.EStop(),
        p.EStop(run_id="run-7", detail="big red button"),
        p.EStop(order_id="0123456789abcdef0123456789abcdef"),
        p.Refused(message="run_end", run_id="run-9", rule="run-9 is not this bench's run"),
        p.Ack(run_id="run-7", seq=-1),
        p.Ack(run_id="run-7", seq=47, ended=True),
        p.Ping(),
    ]


def test_every_message_type_has_an_example() -> None:
    types = {type(m) for m in _examples()}
    assert types == set(p.WORKER_MESSAGES) | set(p.SERVER_MESSAGES)


@pytest.mark.parametrize("msg", _examples(), ids=lambda m: m.type)
def test_round_trip(msg: p.Message) -> None:
    text = p.encode(msg)
    assert "\n" not in text
    doc = json.loads(text)
    assert doc["type"] == msg.type
    back = p.decode(text)
    assert back == msg and type(back) is type(msg)
    assert p.encode(back) == text
    if isinstance(msg, p.WORKER_MESSAGES):
        assert p.decode_from_worker(text) == msg
        with pytest.raises(p.ProtocolError) as err:
            p.decode_from_server(text)
    else:
        assert p.decode_from_server(text) == msg
        with pytest.raises(p.ProtocolError) as err:
            p.decode_from_worker(text)
    assert err.value.field == "type"


def test_start_open_loop_names_a_known_experiment() -> None:
    spec = p.CycleSpec(builtin="straight")
    start = p.Start(run_id="r", profile={}, bench={}, cycle=spec, open_loop="coastdown")
    assert p.decode_from_server(p.encode(start)) == start
    assert p.Start(run_id="r", profile={}, bench={}, cycle=spec).open_loop is None
    text = p.encode(start).replace('"coastdown"', '"spin it fast"')
    with pytest.raises(p.ProtocolError) as err:
        p.decode_from_server(text)
    assert err.value.field == "start.open_loop" and "torque steps" in str(err.value)
    assert "parasitic" in str(err.value)  # the verification checks' experiments too (3)
    for name in ("response", "parasitic"):
        assert p.Start(run_id="r", profile={}, bench={}, cycle=spec, open_loop=name).open_loop


def test_defaults_and_version() -> None:
    hello = p.Hello(bench="b", software_version="0.1.0")
    # 2: start.open_loop (identification experiments as runs on a bench);
    # 3: open_loop may name a verification check's experiment (a v2 worker refuses those);
    # 4: estop.order_id, estop_ack, refused
    assert p.PROTOCOL_VERSION == 4 and hello.protocol_version == 4
    assert p.ACCEPTED_PROTOCOL_VERSIONS == (3, 4)
    assert p.Stop(run_id="r").reason == "operator"
    assert p.EStop().reason == "e-stop" and p.EStop().run_id is None
    assert p.Start(
        run_id="r", profile={}, bench={}, cycle=p.CycleSpec(builtin="straight")
    ).pace == ("realtime")
    assert set(p.REASONS) == {"operator", "e-stop", "limit", "fault", "lost link"}


def test_the_message_fields_spell_the_vocabulary() -> None:
    assert get_args(p.Reason) == tuple(Reason) == p.REASONS
    assert get_args(p.EndStatus) == tuple(EndStatus)
    phases = (Phase.RUNNING, Phase.STOPPING, Phase.ESTOP)
    assert get_args(p.RunStateName) == ("queued", *phases, *EndStatus)


def test_engine_reasons_are_the_protocol_reasons() -> None:
    from controller.rt.engine import ABORT_REASONS

    assert tuple(p.REASONS) == tuple(ABORT_REASONS)


def _telemetry(**change: object) -> str:
    doc: dict[str, object] = {
        "type": "telemetry",
        "run_id": "r1",
        "seq": 3,
        "first_k": 150,
        "columns": ["t_s", "mu_pct"],
        "rows": [[0.3, None], [0.302, 1.5]],
    }
    doc.update(change)
    return json.dumps(doc)


@pytest.mark.parametrize(
    ("text", "field", "rule"),
    [
        ("not json", "(document)", "not valid JSON"),
        ("[1, 2]", "(document)", "must be a JSON object"),
        ("{}", "type", "required field is missing"),
        ('{"type": "hullo"}', "type", "unknown message type 'hullo'"),
        ('{"type": 5}', "type", "unknown message type"),
        (_telemetry(seq=-1), "telemetry.seq", "greater than or equal to 0"),
        (_telemetry(seq=1.5), "telemetry.seq", "integer"),
        (_telemetry(seq="3"), "telemetry.seq", "integer"),
        (_telemetry(rows=[[0.3, None], [0.302]]), "telemetry.rows", "row 1 has 1 values"),
        (_telemetry(rows=[[0.3, "1.5"]]), "telemetry.rows.0.1", "number"),
        (_telemetry(rows=[]), "telemetry.rows", "at least 1"),
        (_telemetry(first_k=None), "telemetry.first_k", "integer"),
        (_telemetry(extra=1), "telemetry.extra", "unknown field"),
        (_telemetry(run_id="../etc"), "telemetry.run_id", "pattern"),
        (_telemetry(run_id=""), "telemetry.run_id", "pattern"),
        ('{"type": "ack", "seq": 3}', "ack.run_id", "required field is missing"),
        ('{"type": "ack", "run_id": "r", "seq": -2}', "ack.seq", "greater than or equal to -1"),
        ('{"type": "stop", "run_id": "r", "reason": "bored"}', "stop.reason", "Input should be"),
        (
            '{"type": "run_state", "run_id": "r", "state": "sleeping"}',
            "run_state.state",
            "Input should be",
        ),
        (
            '{"type": "start", "run_id": "r", "profile": {}, "bench": {}, "cycle": {}}',
            "start.cycle",
            'exactly one of "builtin" and "csv"',
        ),
        (
            '{"type": "start", "run_id": "r", "profile": {}, "bench": {},'
            ' "cycle": {"builtin": "slopes", "csv": "t_s"}}',
            "start.cycle",
            "exactly one",
        ),
        (
            '{"type": "start", "run_id": "r", "profile": {}, "bench": {},'
            ' "cycle": {"builtin": "slopes"}, "controller": "pid"}',
            "start.controller",
            "unknown controller",
        ),
        (
            '{"type": "start", "run_id": "r", "profile": {}, "bench": {},'
            ' "cycle": {"builtin": "slopes"}, "pace": "slow"}',
            "start.pace",
            "Input should be",
        ),
        (
            '{"type": "start", "run_id": "r", "profile": [], "bench": {},'
            ' "cycle": {"builtin": "slopes"}}',
            "start.profile",
            "an object",
        ),
        (
            '{"type": "alarm", "run_id": "r", "k": 1, "t_s": 0.002, "quantity": "q",'
            ' "level": "warn", "value": NaN, "threshold": 1}',
            "alarm.value",
            "finite",
        ),
        ('{"type": "heartbeat"}', "heartbeat.time", "required field is missing"),
    ],
)
def test_bad_input_names_the_field(text: str, field: str, rule: str) -> None:
    with pytest.raises(p.ProtocolError) as err:
        p.decode(text)
    assert isinstance(err.value, ValueError)
    assert err.value.field == field
    assert rule in err.value.rule
    assert str(err.value) == f"{field}: {err.value.rule}"


def test_encode_writes_nan_as_null() -> None:
    end = p.RunEnd(run_id="r", status="completed", safe_state=True, summary={"x": math.nan})
    assert json.loads(p.encode(end))["summary"] == {"x": None}


def test_rows_helpers_keep_the_run_file_digits() -> None:
    block = np.array([[1 / 3, math.nan, 2.0e-7 / 3, math.inf], [123456.789012345, 0.0, -1, 2]])
    rows = p.rows_to_json(block)
    assert rows == [
        [0.333333333, None, 6.66666667e-08, None],
        [123456.789, 0.0, -1.0, 2.0],
    ]
    # the same numbers as the recorder's run file text read back
    text = io.StringIO()
    np.savetxt(text, block, fmt="%.9g", delimiter=",")
    from_file = np.loadtxt(text.getvalue().splitlines(), delimiter=",")
    back = p.rows_to_array(rows)
    finite = np.isfinite(block)
    np.testing.assert_array_equal(back[finite], from_file[finite])
    assert np.isnan(back[~finite]).all()
    with pytest.raises(ValueError, match="2-D"):
        p.rows_to_json(np.zeros(3))
    assert p.rows_to_array([]).shape == (0, 0)


def test_an_estop_for_a_version_3_worker_has_no_order_id() -> None:
    order = p.EStop(detail="big red button", order_id="0123456789abcdef0123456789abcdef")
    v3 = json.loads(p.encode(order, version=3))
    assert "order_id" not in v3 and v3["detail"] == "big red button"
    assert json.loads(p.encode(order))["order_id"] == order.order_id
    # what a version-3 worker's decoder (extra fields forbidden) would take
    assert p.decode_from_server(p.encode(order, version=3)) == p.EStop(detail="big red button")


@pytest.mark.parametrize(
    ("doc", "field"),
    [
        ({"t_s": 1e308}, "telemetry.rows.0.0"),
        ({"t_s": -1e16}, "telemetry.rows.0.0"),
        ({"seq": 2**41}, "telemetry.seq"),
        ({"rows": [[0.0]] * (p.MAX_ROWS + 1)}, "telemetry.rows"),
        ({"columns": ["x" * 129]}, "telemetry.columns.0"),
    ],
    ids=["huge t", "huge negative t", "huge seq", "too many rows", "long column name"],
)
def test_every_field_of_telemetry_has_a_bound(doc: dict[str, object], field: str) -> None:
    msg = {"type": "telemetry", "run_id": "r", "seq": 0, "first_k": 0, "columns": ["t_s"]}
    msg["rows"] = [[doc.pop("t_s")]] if "t_s" in doc else [[0.0]]
    msg.update(doc)
    with pytest.raises(p.ProtocolError) as err:
        p.decode_from_worker(json.dumps(msg))
    assert err.value.field.startswith(field), err.value


def test_texts_and_ids_have_bounds() -> None:
    end = {"type": "run_end", "run_id": "r", "status": "failed", "safe_state": True}
    with pytest.raises(p.ProtocolError) as err:
        p.decode_from_worker(json.dumps({**end, "detail": "x" * (p.MAX_TEXT + 1)}))
    assert err.value.field == "run_end.detail"
    ack = {"type": "estop_ack", "order_id": "short", "outcome": "idle", "time": 1.0}
    with pytest.raises(p.ProtocolError) as err:
        p.decode_from_worker(json.dumps(ack))
    assert err.value.field == "estop_ack.order_id"
