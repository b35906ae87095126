"""The bench DBC: its messages, nodes, units and value tables; its compiled layouts, and
what the compiled codec refuses to compile; cantools' command line on it."""

from __future__ import annotations

import subprocess
import sys
from importlib import resources

import cantools
import pytest

from controller.hw.codec import decode, encode
from controller.hw.dbc import (
    FrameError,
    SignalError,
    compile_layouts,
    cycle_time_ms,
    frame_id,
    load_database,
    message_layout,
    signal_scale,
)
from tests.controller.hw.frames import CASES, MESSAGE_TABLE, WITH_CHECKSUM, feedback


def test_dbc_message_table() -> None:
    db = load_database()
    assert {m.name for m in db.messages} == set(MESSAGE_TABLE)
    for m in db.messages:
        ident, dlc, cycle = MESSAGE_TABLE[m.name]
        assert (m.frame_id, m.length, m.cycle_time or 0) == (ident, dlc, cycle), m.name
        assert not m.is_extended_frame and not m.is_fd
        assert frame_id(m.name) == ident
        assert cycle_time_ms(m.name) == (cycle or None)
        for s in m.signals:
            assert s.byte_order == "little_endian", (m.name, s.name)
            assert s.start + s.length <= 8 * m.length, (m.name, s.name)
    assert load_database() is db  # cached


def test_dbc_nodes_units_and_value_tables() -> None:
    db = load_database()
    assert [n.name for n in db.nodes] == [
        "Controller",
        "DriveL",
        "DriveR",
        "TorqueSensorL",
        "TorqueSensorR",
        "SpeedSensorL",
        "SpeedSensorR",
        "VehicleDrive",
    ]
    units = {
        ("DynoTorqueCmd_L", "TorqueCmd"): "Nm",
        ("DriveFeedback_R", "ActualTorque"): "Nm",
        ("DriveFeedback_R", "ActualSpeed"): "rad/s",
        ("TorqueSensor_L", "Torque"): "Nm",
        ("SpeedSensor_R", "Speed"): "rad/s",
    }
    for (msg, sig), unit in units.items():
        assert db.get_message_by_name(msg).get_signal_by_name(sig).unit == unit
    states = {0: "idle", 1: "running", 2: "stopping", 3: "estop", 4: "fault"}
    for msg, sig, table in [
        ("Heartbeat_Ctrl", "RunState", {**states, 5: "spin_up"}),  # the controller's own
        ("Heartbeat_Bench", "BenchState", states),
        (
            "DriveFeedback_L",
            "DriveStatus",
            {0: "off", 1: "ready", 2: "running", 3: "fault", 4: "watchdog"},
        ),
        ("SpeedSensor_L", "SensorStatus", {0: "ok", 1: "overrange", 2: "fault"}),
        ("DriverDemand_R", "DemandMode", {0: "zero", 1: "speed_rad_s", 2: "torque_Nm"}),
    ]:
        choices = db.get_message_by_name(msg).get_signal_by_name(sig).choices
        assert choices is not None
        assert {int(k): str(v) for k, v in choices.items()} == table


def test_24_bit_feedback_covers_the_drive_range() -> None:
    # 2^23 * 0.01 = 83886.08 N m > 40000 N m; 2^23 * 1e-4 = 838.86 rad/s.
    assert 2**23 * signal_scale("DriveFeedback_L", "ActualTorque") > 40000
    assert 2**23 * signal_scale("DriveFeedback_L", "ActualSpeed") == pytest.approx(838.8608)
    for value in (40000.0, -40000.0):
        _, out = decode(0x110, encode("DriveFeedback_L", feedback(torque=value)))
        assert out["ActualTorque"] == pytest.approx(value)


def test_signal_scale() -> None:
    assert signal_scale("DynoTorqueCmd_L", "TorqueCmd") == 0.01
    assert signal_scale("DriveFeedback_L", "ActualSpeed") == 0.0001
    assert signal_scale("SpeedSensor_R", "Speed") == 1e-6
    assert signal_scale("DriverDemand_L", "DemandValue") == 0.001
    assert signal_scale("TorqueSensor_L", "Counter") == 1.0
    with pytest.raises(SignalError):
        signal_scale("TorqueSensor_L", "Nope")
    with pytest.raises(SignalError):
        signal_scale("Nope", "Torque")


def test_signal_error_is_a_value_error() -> None:
    assert issubclass(SignalError, ValueError)
    assert issubclass(FrameError, ValueError)


def test_layouts_are_the_dbc() -> None:
    for message in load_database().messages:
        layout = message_layout(message.name)
        assert (layout.name, layout.frame_id, layout.length) == (
            message.name,
            message.frame_id,
            message.length,
        )
        assert layout.has_checksum == (message.name in WITH_CHECKSUM)
        for compiled, signal in zip(layout.signals, message.signals, strict=True):
            assert compiled.name == signal.name
            assert (compiled.start, compiled.length, compiled.byte_order) == (
                signal.start,
                signal.length,
                signal.byte_order,
            )
            assert (compiled.is_signed, compiled.is_float) == (signal.is_signed, signal.is_float)
            assert (compiled.scale, compiled.offset) == (signal.scale, signal.offset)
            assert (compiled.minimum, compiled.maximum) == (signal.minimum, signal.maximum)
            assert compiled.is_checksum == (signal.name == "Checksum")
            assert compiled.unit == (signal.unit or "")
    with pytest.raises(SignalError, match="unknown CAN message"):
        message_layout("Nope")


# --- the cantools command line ----------------------------------------------------------


def _cantools(*args: str, stdin: str = "") -> str:
    with resources.as_file(resources.files("controller.hw") / "bench.dbc") as dbc:
        proc = subprocess.run(
            [sys.executable, "-m", "cantools", *args, str(dbc)],
            input=stdin,
            capture_output=True,
            text=True,
            check=True,
            timeout=60,
        )
    return proc.stdout


def test_cantools_decode_command_line() -> None:
    lines = "".join(
        f"  vcan0  {ident:03X}   [{len(data)}]  {data.hex(' ').upper()}\n"
        for _, ident, _, data in CASES
    )
    out = _cantools("decode", "--single-line", stdin=lines).splitlines()
    assert len(out) == len(CASES)
    for line, (name, _, _, _) in zip(out, CASES, strict=True):
        assert f":: {name}(" in line, line
    assert "TorqueCmd: 1234.56 Nm" in out[3]
    assert "TorqueCmd: -1234.56 Nm" in out[4]
    assert "DriveStatus: fault" in out[6] and "FaultCode: 21" in out[6]
    assert "SensorStatus: fault" in out[8]
    assert "DemandMode: torque_Nm" in out[12]


def test_cantools_dump_command_line() -> None:
    out = _cantools("dump")
    assert "Cycle time:     2 ms" in out
    assert "Cycle time:     10 ms" in out
    for name in MESSAGE_TABLE:
        assert f"Name:           {name}" in out


# --- what the compiled path refuses -----------------------------------------------------


def _one_message_db(signals: str, extra: str = "") -> cantools.database.can.Database:
    db = cantools.database.load_string(
        f'VERSION ""\nNS_ :\nBS_:\nBU_: A\nBO_ 1 M: 8 A\n{signals}\n{extra}',
        database_format="dbc",
    )
    assert isinstance(db, cantools.database.can.Database)
    return db


@pytest.mark.parametrize(
    ("signals", "extra", "match"),
    [
        (' SG_ S : 7|8@0+ (1,0) [0|255] "" A', "", "M.S: big-endian"),
        (' SG_ F : 0|32@1- (1,0) [-1|1] "" A', "SIG_VALTYPE_ 1 F : 1;", "M.F: float"),
        (
            ' SG_ Mux M : 0|8@1+ (1,0) [0|3] "" A\n SG_ S m0 : 8|8@1+ (1,0) [0|255] "" A',
            "",
            "multiplexed",
        ),
        (' SG_ S : 0|8@1+ (2,0) [0|500] "" A', "", "M.S: integer scale/offset"),
        (' SG_ S : 0|8@1+ (1,-40) [-40|215] "" A', "", "M.S: integer scale/offset"),
        (' SG_ S : 0|8@1+ (1,0) [0|0] "" A', "", "M.S: needs a minimum and a maximum"),
        (' SG_ S : 0|8@1+ (1,0) [0|256] "" A', "", "M.S: DBC range .* does not fit 8 unsigned"),
        (' SG_ S : 0|8@1- (0.5,0) [-64|64] "" A', "", "does not fit 8 signed"),
        (' SG_ S : 0|8@1+ (1,0) [0|5] "" A', 'VAL_ 1 S 0 "a" 9 "b" ;', "value table entry 9"),
    ],
)
def test_compile_refuses_what_it_cannot_mirror(signals: str, extra: str, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        compile_layouts(_one_message_db(signals, extra))


def test_compile_accepts_an_offset_and_a_fitting_range() -> None:
    db = _one_message_db(' SG_ T : 4|12@1- (0.25,-10.5) [-522.5|500] "degC" A')
    (layout,) = compile_layouts(db).values()
    (signal,) = layout.signals
    assert (signal.start, signal.length, signal.is_signed) == (4, 12, True)
    assert (signal.scale, signal.offset, signal.unit) == (0.25, -10.5, "degC")
    assert signal.raw_range == (-2048, 2047)
    assert signal.to_raw(1.0) == round((1.0 + 10.5) / 0.25)
    assert signal.to_physical(-2048) == -2048 * 0.25 - 10.5
