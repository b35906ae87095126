"""The bench DBC and its codec: every message against bytes worked out by hand.

Layouts (bench.dbc) are Intel (little-endian): a signal at start bit s occupies bits s, s+1,
... counting bit 0 of byte 0 as the least significant. raw = round(physical / factor); a
negative raw value is its two's complement in the signal's width.
"""

from __future__ import annotations

import itertools
import json
import math
import subprocess
import sys
from importlib import resources

import cantools
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from controller.hw import codec
from controller.hw.codec import (
    BUS_LOAD_WARNING,
    AliveCounter,
    FrameError,
    SignalError,
    bus_load,
    checksum,
    crc8_j1850,
    decode,
    encode,
    frame_bits,
    frame_id,
    load_database,
    signal_scale,
)

# (name, id, signals, expected payload). The arithmetic for each is in the comment above it.
# Checksums (last byte of the 8-byte frames) are CRC-8 SAE J1850 over bytes 0..6; they are
# checked below against an independent bit-by-bit CRC too.
CASES: list[tuple[str, int, dict[str, float | int], bytes]] = [
    # EStopActive 1 -> byte 0 bit 0 = 01; Counter 5 at bit 8 -> byte 1 = 05; CRC 0x14.
    (
        "BenchEStop",
        0x010,
        {"EStopActive": 1, "Counter": 5},
        bytes.fromhex("01 05 00 00 00 00 00 14"),
    ),
    # AliveCounter 0xA5 -> byte 0; RunState 1 (running) at bit 8 -> byte 1 = 01; CRC 0xB6.
    (
        "Heartbeat_Ctrl",
        0x050,
        {"AliveCounter": 0xA5, "RunState": 1},
        bytes.fromhex("A5 01 00 00 00 00 00 B6"),
    ),
    # AliveCounter 255 -> FF; BenchState 4 (fault) -> byte 1 = 04; CRC 0xFA.
    (
        "Heartbeat_Bench",
        0x051,
        {"AliveCounter": 255, "BenchState": 4},
        bytes.fromhex("FF 04 00 00 00 00 00 FA"),
    ),
    # TorqueCmd 1234.56 Nm / 0.01 = 123456 = 0x0001E240 -> 40 E2 01 00 (bytes 0..3);
    # DriveEnable 1 at bit 32 -> byte 4 = 01; Counter 7 at bit 40 -> byte 5 = 07; CRC 0x9C.
    (
        "DynoTorqueCmd_L",
        0x100,
        {"TorqueCmd": 1234.56, "DriveEnable": 1, "Counter": 7},
        bytes.fromhex("40 E2 01 00 01 07 00 9C"),
    ),
    # TorqueCmd -1234.56 -> raw -123456 -> 2^32 - 123456 = 0xFFFE1DC0 (= ~0x0001E240 + 1)
    # -> C0 1D FE FF; DriveEnable 0 -> 00; Counter 15 -> byte 5 = 0F; CRC 0xA8.
    (
        "DynoTorqueCmd_R",
        0x101,
        {"TorqueCmd": -1234.56, "DriveEnable": 0, "Counter": 15},
        bytes.fromhex("C0 1D FE FF 00 0F 00 A8"),
    ),
    # ActualTorque 1000.00 / 0.01 = 100000 = 0x0186A0 -> A0 86 01 (bytes 0..2);
    # ActualSpeed 12.3456 / 0.0001 = 123456 = 0x01E240 -> 40 E2 01 (bytes 3..5);
    # DriveStatus 2 (running) bits 48..50, FaultCode 0 bits 51..55 -> byte 6 = 02;
    # Counter 3 at bit 56 -> byte 7 = 03. No checksum.
    (
        "DriveFeedback_L",
        0x110,
        {
            "ActualTorque": 1000.0,
            "ActualSpeed": 12.3456,
            "DriveStatus": 2,
            "FaultCode": 0,
            "Counter": 3,
        },
        bytes.fromhex("A0 86 01 40 E2 01 02 03"),
    ),
    # ActualTorque -1000.00 -> -100000 -> 2^24 - 100000 = 16677216 = 0xFE7960 -> 60 79 FE;
    # ActualSpeed -12.3456 -> -123456 -> 2^24 - 123456 = 16653760 = 0xFE1DC0 -> C0 1D FE;
    # DriveStatus 3 (fault) | FaultCode 21 << 3 = 3 + 168 = 171 = AB; Counter 15 -> 0F.
    (
        "DriveFeedback_R",
        0x111,
        {
            "ActualTorque": -1000.0,
            "ActualSpeed": -12.3456,
            "DriveStatus": 3,
            "FaultCode": 21,
            "Counter": 15,
        },
        bytes.fromhex("60 79 FE C0 1D FE AB 0F"),
    ),
    # Torque 50000.00 / 0.01 = 5000000 = 0x004C4B40 -> 40 4B 4C 00;
    # Counter 9 bits 32..35 | SensorStatus 0 bits 36..37 -> byte 4 = 09. DLC 5.
    (
        "TorqueSensor_L",
        0x120,
        {"Torque": 50000.0, "Counter": 9, "SensorStatus": 0},
        bytes.fromhex("40 4B 4C 00 09"),
    ),
    # Torque -50000.00 -> -5000000 -> 2^32 - 5000000 = 0xFFB3B4C0 -> C0 B4 B3 FF;
    # Counter 10 = 0x0A | SensorStatus 2 (fault) << 4 = 0x20 -> byte 4 = 2A.
    (
        "TorqueSensor_R",
        0x121,
        {"Torque": -50000.0, "Counter": 10, "SensorStatus": 2},
        bytes.fromhex("C0 B4 B3 FF 2A"),
    ),
    # Speed 100 rad/s / 1e-6 = 100000000 = 0x05F5E100 -> 00 E1 F5 05; Counter 1 -> 01.
    (
        "SpeedSensor_L",
        0x130,
        {"Speed": 100.0, "Counter": 1, "SensorStatus": 0},
        bytes.fromhex("00 E1 F5 05 01"),
    ),
    # Speed -100 -> -100000000 -> 2^32 - 1e8 = 4194967296 = 0xFA0A1F00 -> 00 1F 0A FA;
    # Counter 14 = 0x0E | SensorStatus 2 << 4 = 0x20 -> 2E.
    (
        "SpeedSensor_R",
        0x131,
        {"Speed": -100.0, "Counter": 14, "SensorStatus": 2},
        bytes.fromhex("00 1F 0A FA 2E"),
    ),
    # DemandValue 10.472 / 0.001 = 10472 = 0x000028E8 -> E8 28 00 00; DemandMode 1
    # (speed_rad_s) at bit 32 -> byte 4 = 01; Counter 2 at bit 40 -> byte 5 = 02. DLC 6.
    (
        "DriverDemand_L",
        0x140,
        {"DemandValue": 10.472, "DemandMode": 1, "Counter": 2},
        bytes.fromhex("E8 28 00 00 01 02"),
    ),
    # DemandValue -5000 N m / 0.001 = -5000000 -> 0xFFB3B4C0 -> C0 B4 B3 FF;
    # DemandMode 2 (torque_Nm) -> 02; Counter 15 -> 0F.
    (
        "DriverDemand_R",
        0x141,
        {"DemandValue": -5000.0, "DemandMode": 2, "Counter": 15},
        bytes.fromhex("C0 B4 B3 FF 02 0F"),
    ),
]

# name: (id, DLC, GenMsgCycleTime ms; 0 = event-driven)
MESSAGE_TABLE: dict[str, tuple[int, int, int]] = {
    "BenchEStop": (0x010, 8, 0),
    "Heartbeat_Ctrl": (0x050, 8, 10),
    "Heartbeat_Bench": (0x051, 8, 10),
    "DynoTorqueCmd_L": (0x100, 8, 2),
    "DynoTorqueCmd_R": (0x101, 8, 2),
    "DriveFeedback_L": (0x110, 8, 2),
    "DriveFeedback_R": (0x111, 8, 2),
    "TorqueSensor_L": (0x120, 5, 2),
    "TorqueSensor_R": (0x121, 5, 2),
    "SpeedSensor_L": (0x130, 5, 2),
    "SpeedSensor_R": (0x131, 5, 2),
    "DriverDemand_L": (0x140, 6, 2),
    "DriverDemand_R": (0x141, 6, 2),
}

WITH_CHECKSUM = [
    "BenchEStop",
    "Heartbeat_Ctrl",
    "Heartbeat_Bench",
    "DynoTorqueCmd_L",
    "DynoTorqueCmd_R",
]


def _crc8_bitwise(data: bytes) -> int:
    """Independent reference: CRC-8 SAE J1850 one bit at a time."""
    crc = 0xFF
    for byte in data:
        crc ^= byte
        for _ in range(8):
            crc = ((crc << 1) ^ 0x1D) if crc & 0x80 else (crc << 1)
            crc &= 0xFF
    return crc ^ 0xFF


def _cases(names: list[str]) -> list[tuple[str, int, dict[str, float | int], bytes]]:
    return [case for case in CASES if case[0] in names]


# --- the DBC ----------------------------------------------------------------------------


def test_dbc_message_table() -> None:
    db = load_database()
    assert {m.name for m in db.messages} == set(MESSAGE_TABLE)
    for m in db.messages:
        ident, dlc, cycle = MESSAGE_TABLE[m.name]
        assert (m.frame_id, m.length, m.cycle_time or 0) == (ident, dlc, cycle), m.name
        assert not m.is_extended_frame and not m.is_fd
        assert frame_id(m.name) == ident
        assert codec.cycle_time_ms(m.name) == (cycle or None)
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
        ("Heartbeat_Ctrl", "RunState", states),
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
        _, out = decode(0x110, encode("DriveFeedback_L", _feedback(torque=value)))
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


# --- encode / decode --------------------------------------------------------------------


def test_every_message_has_a_case() -> None:
    assert [c[0] for c in CASES] == list(MESSAGE_TABLE)


@pytest.mark.parametrize(("name", "ident", "signals", "expected"), CASES, ids=[c[0] for c in CASES])
def test_encode_literal_bytes(
    name: str, ident: int, signals: dict[str, float | int], expected: bytes
) -> None:
    assert encode(name, signals) == expected
    if name in WITH_CHECKSUM:
        assert expected[7] == _crc8_bitwise(expected[:7])


@pytest.mark.parametrize(("name", "ident", "signals", "expected"), CASES, ids=[c[0] for c in CASES])
def test_decode_literal_bytes(
    name: str, ident: int, signals: dict[str, float | int], expected: bytes
) -> None:
    got_name, values = decode(ident, expected)
    assert got_name == name
    want = dict(signals)
    if name in WITH_CHECKSUM:
        want["Checksum"] = expected[7]
    assert values.keys() == want.keys()
    for key, value in want.items():
        assert values[key] == pytest.approx(value, abs=1e-9), key
    json.dumps(values)  # plain numbers, no NamedSignalValue
    # Round trip: re-encoding the decoded values (Checksum included) gives the same bytes.
    assert encode(name, values) == expected


def test_unscaled_signals_decode_as_int() -> None:
    _, values = decode(0x111, bytes.fromhex("60 79 FE C0 1D FE AB 0F"))
    assert type(values["DriveStatus"]) is int and type(values["FaultCode"]) is int
    assert type(values["ActualTorque"]) is float


@pytest.mark.parametrize(
    ("name", "signal", "values"),
    [
        ("DynoTorqueCmd_L", "TorqueCmd", [-40000.0, -0.01, 0.0, 0.01, 39999.99, 40000.0, -17.3]),
        ("DriveFeedback_R", "ActualSpeed", [-838.8608, -1e-4, 0.0, 838.8607, 1.2345]),
        ("TorqueSensor_R", "Torque", [-100000.0, -50000.0, 49999.99, 100000.0]),
        ("SpeedSensor_L", "Speed", [-2147.483648, -1e-6, 2147.483647, 3.141593]),
        ("DriverDemand_L", "DemandValue", [-2147483.648, -0.001, 2147483.647]),
    ],
)
def test_round_trip_across_the_range(name: str, signal: str, values: list[float]) -> None:
    base = next(c for c in CASES if c[0] == name)
    scale = signal_scale(name, signal)
    for value in values:
        data = encode(name, {**base[2], signal: value})
        _, out = decode(base[1], data)
        assert out[signal] == pytest.approx(value, abs=scale / 2)


def test_quantisation_rounds_to_nearest_count() -> None:
    # 1234.5649 N m -> 123456.49 counts -> 123456; 1234.5651 -> 123456.51 -> 123457.
    cmd = {"DriveEnable": 1, "Counter": 0}
    low = encode("DynoTorqueCmd_L", {"TorqueCmd": 1234.5649, **cmd})
    high = encode("DynoTorqueCmd_L", {"TorqueCmd": 1234.5651, **cmd})
    assert int.from_bytes(low[:4], "little", signed=True) == 123456
    assert int.from_bytes(high[:4], "little", signed=True) == 123457


def test_negative_values_are_twos_complement() -> None:
    data = encode("DynoTorqueCmd_L", {"TorqueCmd": -0.01, "DriveEnable": 1, "Counter": 0})
    assert data[:4] == bytes.fromhex("FF FF FF FF")  # raw -1
    data = encode("DynoTorqueCmd_L", {"TorqueCmd": -40000.0, "DriveEnable": 1, "Counter": 0})
    # -4000000 -> 2^32 - 4000000 = 4290967296 = 0xFFC2F700
    assert data[:4] == bytes.fromhex("00 F7 C2 FF")
    data = encode("DriveFeedback_L", _feedback(torque=-0.01, speed=-0.0001))
    assert data[:6] == bytes.fromhex("FF FF FF FF FF FF")  # two 24-bit -1


def _feedback(torque: float = 0.0, speed: float = 0.0) -> dict[str, float | int]:
    return {
        "ActualTorque": torque,
        "ActualSpeed": speed,
        "DriveStatus": 1,
        "FaultCode": 0,
        "Counter": 0,
    }


@pytest.mark.parametrize(
    ("name", "signals"),
    [
        ("DynoTorqueCmd_L", {"TorqueCmd": 40000.01, "DriveEnable": 1, "Counter": 0}),
        ("DynoTorqueCmd_R", {"TorqueCmd": -40000.01, "DriveEnable": 1, "Counter": 0}),
        ("DynoTorqueCmd_L", {"TorqueCmd": 1e9, "DriveEnable": 1, "Counter": 0}),
        ("DynoTorqueCmd_L", {"TorqueCmd": 0.0, "DriveEnable": 2, "Counter": 0}),
        ("DynoTorqueCmd_L", {"TorqueCmd": 0.0, "DriveEnable": 1, "Counter": 16}),
        ("DynoTorqueCmd_L", {"TorqueCmd": 0.0, "DriveEnable": 1, "Counter": -1}),
        ("DynoTorqueCmd_L", {"TorqueCmd": math.nan, "DriveEnable": 1, "Counter": 0}),
        ("DynoTorqueCmd_L", {"TorqueCmd": math.inf, "DriveEnable": 1, "Counter": 0}),
        ("DynoTorqueCmd_L", {"TorqueCmd": 0.0, "DriveEnable": 1, "Counter": 1.5}),
        ("DynoTorqueCmd_L", {"TorqueCmd": 0.0, "DriveEnable": 1}),  # missing
        ("DynoTorqueCmd_L", {"TorqueCmd": 0.0, "DriveEnable": 1, "Counter": 0, "Typo": 1}),
        ("DynoTorqueCmd_L", {"TorqueCmd": 0.0, "DriveEnable": 1, "Counter": 0, "Checksum": 0}),
        ("Heartbeat_Ctrl", {"AliveCounter": 256, "RunState": 0}),
        ("Heartbeat_Ctrl", {"AliveCounter": 0, "RunState": 5}),
        ("DriveFeedback_L", _feedback(torque=83886.08)),
        ("DriveFeedback_L", {**_feedback(), "FaultCode": 32}),
        ("TorqueSensor_L", {"Torque": 100000.01, "Counter": 0, "SensorStatus": 0}),
        ("TorqueSensor_L", {"Torque": 0.0, "Counter": 0, "SensorStatus": 3}),
        ("DriverDemand_L", {"DemandValue": 0.0, "DemandMode": 3, "Counter": 0}),
        ("NoSuchMessage", {}),
    ],
)
def test_encode_rejects(name: str, signals: dict[str, float | int]) -> None:
    with pytest.raises(SignalError):
        encode(name, signals)


def test_signal_error_is_a_value_error() -> None:
    assert issubclass(SignalError, ValueError)
    assert issubclass(FrameError, ValueError)


def test_decode_rejects_unknown_id() -> None:
    for ident in (0x000, 0x102, 0x7FF, 0x800, 0x18FF0000, -1):
        with pytest.raises(FrameError, match="unknown CAN id"):
            decode(ident, bytes(8))


@pytest.mark.parametrize(("name", "ident", "signals", "expected"), CASES, ids=[c[0] for c in CASES])
def test_decode_rejects_wrong_dlc(
    name: str, ident: int, signals: dict[str, float | int], expected: bytes
) -> None:
    for data in (expected[:-1], expected + b"\x00", b""):
        with pytest.raises(FrameError, match="DLC"):
            decode(ident, data)


@pytest.mark.parametrize(
    ("name", "ident", "signals", "expected"),
    _cases(WITH_CHECKSUM),
    ids=WITH_CHECKSUM,
)
def test_decode_rejects_bad_checksum(
    name: str, ident: int, signals: dict[str, float | int], expected: bytes
) -> None:
    bad_crc = expected[:7] + bytes([expected[7] ^ 0x01])
    with pytest.raises(FrameError, match="checksum"):
        decode(ident, bad_crc)
    for i in range(7):  # any single-bit error in the covered bytes is caught
        for bit in range(8):
            corrupted = bytearray(expected)
            corrupted[i] ^= 1 << bit
            with pytest.raises(FrameError, match="checksum"):
                decode(ident, bytes(corrupted))


# --- checksum ---------------------------------------------------------------------------


def test_crc8_check_value() -> None:
    assert crc8_j1850(b"123456789") == 0x4B
    assert _crc8_bitwise(b"123456789") == 0x4B


@pytest.mark.parametrize(
    ("data", "crc"),
    [  # the SAE J1850 CRC-8 test vectors of the AUTOSAR CRC library specification
        ("00 00 00 00", 0x59),
        ("F2 01 83", 0x37),
        ("0F AA 00 55", 0x79),
        ("00 FF 55 11", 0xB8),
        ("33 22 55 AA BB CC DD EE FF", 0xCB),
        ("92 6B 55", 0x8C),
        ("FF FF FF FF", 0x74),
    ],
)
def test_crc8_vectors(data: str, crc: int) -> None:
    assert crc8_j1850(bytes.fromhex(data)) == crc
    assert _crc8_bitwise(bytes.fromhex(data)) == crc


def test_crc8_matches_bitwise_reference() -> None:
    for n in range(256):
        data = bytes([n, (n * 7) & 0xFF, 0x5A, n ^ 0xFF])
        assert crc8_j1850(data) == _crc8_bitwise(data)


def test_checksum_function() -> None:
    frame = bytes.fromhex("40 E2 01 00 01 07 00 9C")
    assert checksum("DynoTorqueCmd_L", frame[:7]) == 0x9C
    assert checksum("DynoTorqueCmd_L", frame) == 0x9C  # byte 7 ignored
    assert checksum("DynoTorqueCmd_L", frame[:7] + b"\x00") == 0x9C
    with pytest.raises(SignalError):
        checksum("DriveFeedback_L", frame[:7])  # no Checksum signal
    with pytest.raises(ValueError):
        checksum("DynoTorqueCmd_L", frame[:6])


# --- counters ---------------------------------------------------------------------------


def test_alive_counter_wraps_4_bits() -> None:
    counter = AliveCounter(4)
    values = [counter.next() for _ in range(18)]
    assert values == [*range(16), 0, 1]  # 15 -> 0
    assert AliveCounter.check(15, 0, 4)
    assert AliveCounter.check(3, 4, 4)
    assert not AliveCounter.check(15, 16, 4)
    assert not AliveCounter.check(3, 3, 4)  # repeated
    assert not AliveCounter.check(3, 5, 4)  # one lost
    assert not AliveCounter.check(16, 1, 4)  # out of range


def test_alive_counter_wraps_8_bits() -> None:
    counter = AliveCounter.for_signal("Heartbeat_Ctrl", "AliveCounter", start=254)
    assert counter.width == 8
    assert [counter.next() for _ in range(4)] == [254, 255, 0, 1]  # 255 -> 0
    assert AliveCounter.check(255, 0, 8)
    assert not AliveCounter.check(255, 256, 8)
    assert not AliveCounter.check(254, 0, 8)


def test_alive_counter_widths_from_dbc() -> None:
    assert AliveCounter.for_signal("DynoTorqueCmd_L", "Counter").width == 4
    assert AliveCounter.for_signal("Heartbeat_Bench", "AliveCounter").width == 8
    with pytest.raises(ValueError):
        AliveCounter(4, start=16)
    with pytest.raises(ValueError):
        AliveCounter(0)
    with pytest.raises(SignalError):
        AliveCounter.for_signal("Heartbeat_Ctrl", "Counter")


def test_counter_values_encode_through_the_whole_cycle() -> None:
    counter = AliveCounter.for_signal("DynoTorqueCmd_L", "Counter")
    prev = None
    for _ in range(40):
        data = encode(
            "DynoTorqueCmd_L", {"TorqueCmd": 1.0, "DriveEnable": 1, "Counter": counter.next()}
        )
        value = int(decode(0x100, data)[1]["Counter"])
        if prev is not None:
            assert AliveCounter.check(prev, value, 4)
        prev = value


# --- bus load ---------------------------------------------------------------------------


def test_frame_bits_by_hand() -> None:
    # Standard frame: 44 fixed bits (SOF 1 + id 11 + RTR 1 + IDE 1 + r0 1 + DLC 4 + CRC 15
    # + CRC delimiter 1 + ACK 2 + EOF 7), 8 per data byte, worst-case stuffing
    # floor((34 + 8 DLC - 1) / 4), and 3 bits interframe space.
    # DLC 8: 44 + 64 + floor(97 / 4) = 44 + 64 + 24 = 132 bits, + 3 IFS = 135.
    assert frame_bits(8) == 132 + 3 == 135
    # DLC 6: 44 + 48 + floor(81 / 4) = 44 + 48 + 20 = 112, + 3 = 115.
    assert frame_bits(6) == 115
    # DLC 5: 44 + 40 + floor(73 / 4) = 44 + 40 + 18 = 102, + 3 = 105.
    assert frame_bits(5) == 105
    # DLC 0: 44 + 0 + floor(33 / 4) = 8 -> 52, + 3 = 55.
    assert frame_bits(0) == 55
    # Extended: 64 fixed, 54 stuffable: 64 + 64 + floor(117 / 4) = 29 -> 157, + 3 = 160.
    assert frame_bits(8, extended=True) == 160
    for dlc in (-1, 9, 64):
        with pytest.raises(ValueError):
            frame_bits(dlc)


def test_bus_load_by_hand() -> None:
    # Cyclic messages (BenchEStop is event-driven, cycle 0, left out):
    #   Heartbeat_Ctrl, Heartbeat_Bench     2 x 135 bits / 10 ms =  27 000 bit/s
    #   DynoTorqueCmd_L/R                   2 x 135 bits /  2 ms = 135 000 bit/s
    #   DriveFeedback_L/R                   2 x 135 bits /  2 ms = 135 000 bit/s
    #   TorqueSensor_L/R                    2 x 105 bits /  2 ms = 105 000 bit/s
    #   SpeedSensor_L/R                     2 x 105 bits /  2 ms = 105 000 bit/s
    #   DriverDemand_L/R                    2 x 115 bits /  2 ms = 115 000 bit/s
    #                                                       total  622 000 bit/s
    bits = {8: 135, 6: 115, 5: 105}
    total = sum(bits[dlc] * 1000 / cycle for _, dlc, cycle in MESSAGE_TABLE.values() if cycle)
    assert total == pytest.approx(622_000)
    assert bus_load(1_000_000) == pytest.approx(0.622)  # below the 0.70 warning
    assert bus_load(1_000_000) < BUS_LOAD_WARNING
    assert bus_load(500_000) == pytest.approx(1.244)  # the schedule does not fit
    assert bus_load(500_000) > 1.0
    assert bus_load(1_000_000, load_database()) == bus_load(1_000_000)
    with pytest.raises(ValueError):
        bus_load(0)


def test_bus_load_of_another_database() -> None:
    db = cantools.database.load_string(
        'VERSION ""\nNS_ :\nBS_:\nBU_: A\n'
        'BO_ 1 M1: 8 A\n SG_ S : 0|8@1+ (1,0) [0|255] "" A\n'
        'BO_ 2 M2: 2 A\n SG_ S : 0|8@1+ (1,0) [0|255] "" A\n'
        'BA_DEF_ BO_ "GenMsgCycleTime" INT 0 10000;\nBA_DEF_DEF_ "GenMsgCycleTime" 0;\n'
        'BA_ "GenMsgCycleTime" BO_ 1 100;\n',
        database_format="dbc",
    )
    assert isinstance(db, cantools.database.can.Database)
    # Only M1 is cyclic: 135 bits / 0.1 s = 1350 bit/s.
    assert bus_load(125_000, db) == pytest.approx(1350 / 125_000)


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


# --- the compiled path against cantools -------------------------------------------------
#
# The compiled encoders/decoders must give cantools' bytes and values exactly, for every
# message and across each signal's whole range: the reference here is cantools itself
# (``message.encode(..., scaling=True, strict=True)`` / ``message.decode``) with the CRC
# computed independently (``_crc8_bitwise``).

FAST_SETTINGS = settings(max_examples=100, deadline=None, derandomize=True)


def _db_message(name: str) -> cantools.database.can.Message:
    return load_database().get_message_by_name(name)


def _fields(name: str) -> list[cantools.database.can.Signal]:
    return [s for s in _db_message(name).signals if s.name != "Checksum"]


def _unscaled(signal: cantools.database.can.Signal) -> bool:
    return signal.scale == 1 and signal.offset == 0


def _raw_bounds(signal: cantools.database.can.Signal) -> tuple[int, int]:
    """The raw values within the DBC range (the bench's ranges lie on the raw grid)."""
    assert signal.minimum is not None and signal.maximum is not None
    lo = round((signal.minimum - signal.offset) / signal.scale)
    hi = round((signal.maximum - signal.offset) / signal.scale)
    return lo, hi


def _physical(signal: cantools.database.can.Signal, raw: int) -> float | int:
    return raw if _unscaled(signal) else raw * signal.scale + signal.offset


def _reference_bytes(name: str, values: dict[str, float | int]) -> bytes:
    """cantools' strict, scaled encoding, with the CRC worked out bit by bit."""
    message = _db_message(name)
    checksummed = name in WITH_CHECKSUM
    data = bytearray(
        message.encode(
            {**values, "Checksum": 0} if checksummed else values,
            scaling=True,
            padding=False,
            strict=True,
        )
    )
    if checksummed:
        data[7] = _crc8_bitwise(bytes(data[:7]))
    return bytes(data)


def _reference_values(name: str, data: bytes) -> dict[str, object]:
    decoded = _db_message(name).decode(data, decode_choices=False, scaling=True)
    assert isinstance(decoded, dict)
    return dict(decoded)


def _physical_strategy(signal: cantools.database.can.Signal) -> st.SearchStrategy[float | int]:
    """Raw integers over the signal's whole range (extremes included) as physical values;
    for a scaled signal also half-steps between counts and any float within the range."""
    lo, hi = _raw_bounds(signal)
    raws = st.one_of(st.sampled_from([lo, hi, 0 if lo <= 0 <= hi else lo]), st.integers(lo, hi))
    exact = raws.map(lambda raw: _physical(signal, raw))
    if _unscaled(signal):
        return exact
    scale, offset = signal.scale, signal.offset
    assert signal.minimum is not None and signal.maximum is not None
    low, high = signal.minimum, signal.maximum
    steps = st.tuples(
        st.integers(lo, hi), st.sampled_from([0.5, -0.5, 0.4999999, 0.5000001, -0.4999999])
    ).map(lambda rf: (rf[0] + rf[1]) * scale + offset)
    anywhere = st.floats(min_value=low, max_value=high, allow_nan=False, allow_infinity=False)
    return st.one_of(exact, steps.filter(lambda v: low <= v <= high), anywhere)


@pytest.mark.parametrize("name", list(MESSAGE_TABLE))
@FAST_SETTINGS
@given(data=st.data())
def test_compiled_encoder_equals_cantools(name: str, data: st.DataObject) -> None:
    fields = _fields(name)
    values = {s.name: data.draw(_physical_strategy(s), label=s.name) for s in fields}
    expected = _reference_bytes(name, values)
    compiled = codec.encoder(name)
    assert compiled.fields == tuple(s.name for s in fields)
    assert compiled.encode(*values.values()) == expected
    assert encode(name, values) == expected
    backwards = codec.encoder(name, *reversed(compiled.fields))
    assert backwards.encode(*reversed(values.values())) == expected


@pytest.mark.parametrize("name", list(MESSAGE_TABLE))
@FAST_SETTINGS
@given(data=st.data())
def test_compiled_decoder_equals_cantools(name: str, data: st.DataObject) -> None:
    ident, dlc, _ = MESSAGE_TABLE[name]
    payload = bytearray(data.draw(st.binary(min_size=dlc, max_size=dlc), label="payload"))
    if name in WITH_CHECKSUM:
        payload[7] = _crc8_bitwise(bytes(payload[:7]))
    expected = _reference_values(name, bytes(payload))
    got_name, values = decode(ident, bytes(payload))
    assert got_name == name
    assert values == expected
    assert [type(v) for v in values.values()] == [type(v) for v in expected.values()]
    fields = tuple(s.name for s in _fields(name))
    for compiled in (codec.decoder(name), codec.decoder_for(ident)):
        got = compiled.decode(payload)  # a bytearray, as python-can's Message.data
        assert got == tuple(expected[f] for f in fields)
        assert [type(v) for v in got] == [type(expected[f]) for f in fields]
    backwards = codec.decoder(name, *reversed(fields))
    assert backwards.decode(bytes(payload)) == tuple(expected[f] for f in reversed(fields))


@pytest.mark.parametrize("name", list(MESSAGE_TABLE))
def test_compiled_extremes_and_counters_equal_cantools(name: str) -> None:
    """Every combination of each signal's least and greatest raw value, and each counter
    through its whole cycle, against cantools."""
    fields = _fields(name)
    compiled = codec.encoder(name)
    for ends in itertools.product(*(_raw_bounds(s) for s in fields)):
        values = {s.name: _physical(s, raw) for s, raw in zip(fields, ends, strict=True)}
        expected = _reference_bytes(name, values)
        assert compiled.encode(*values.values()) == expected, values
        assert codec.decoder(name).decode(expected) == tuple(
            _reference_values(name, expected)[s.name] for s in fields
        )
    base = {s.name: _physical(s, _raw_bounds(s)[0]) for s in fields}
    for s in fields:
        if "Counter" in s.name:
            for value in range(1 << s.length):
                values = {**base, s.name: value}
                assert compiled.encode(*values.values()) == _reference_bytes(name, values)


@pytest.mark.parametrize(
    ("name", "signal"),
    [
        ("DynoTorqueCmd_L", "TorqueCmd"),
        ("DriveFeedback_R", "ActualSpeed"),
        ("SpeedSensor_L", "Speed"),
        ("DriverDemand_R", "DemandValue"),
        ("Heartbeat_Ctrl", "RunState"),
    ],
)
def test_compiled_range_edges_equal_cantools(name: str, signal: str) -> None:
    """cantools accepts up to 1e-6 counts beyond the DBC range; so does the compiled path,
    with the same bytes; one step further both refuse. (An unscaled signal takes integers
    only: there the step beyond is one count.)"""
    fields = _fields(name)
    base = {s.name: _physical(s, _raw_bounds(s)[0]) for s in fields}
    sig = _db_message(name).get_signal_by_name(signal)
    assert sig.minimum is not None and sig.maximum is not None
    tolerance = abs(sig.scale) * 1e-6
    inside = [sig.minimum, sig.maximum]
    outside = [sig.maximum + 1, sig.minimum - 1]
    if not _unscaled(sig):
        inside += [sig.maximum + 0.5 * tolerance, sig.minimum - 0.5 * tolerance]
        outside = [
            math.nextafter(sig.maximum + tolerance, math.inf),
            math.nextafter(sig.minimum - tolerance, -math.inf),
            sig.maximum + 2 * tolerance,
        ]
    for value in inside:
        values = {**base, signal: value}
        assert encode(name, values) == _reference_bytes(name, values)
    for value in outside:
        values = {**base, signal: value}
        with pytest.raises(cantools.database.EncodeError):
            _reference_bytes(name, values)
        with pytest.raises(SignalError, match=f"{name}.{signal}: .* outside the DBC range"):
            codec.encoder(name).encode(*values.values())


def test_compiled_rounding_is_half_to_even_as_cantools() -> None:
    # 0.005 N m / 0.01 = 0.5 counts -> 0; 0.015 / 0.01 = 1.5 -> 2; 0.025 / 0.01 = 2.5 -> 2
    # (as Python's round: cantools' scaling=True conversion is round((value - offset) / scale)).
    compiled = codec.encoder("DynoTorqueCmd_L", "TorqueCmd", "DriveEnable", "Counter")
    for value in (0.005, 0.015, 0.025, -0.005, -0.015, 1234.565, -1234.565):
        data = compiled.encode(value, 1, 0)
        assert int.from_bytes(data[:4], "little", signed=True) == round(value / 0.01)
        assert data == _reference_bytes(
            "DynoTorqueCmd_L", {"TorqueCmd": value, "DriveEnable": 1, "Counter": 0}
        )


# --- the compiled API -------------------------------------------------------------------


def test_layouts_are_the_dbc() -> None:
    for message in load_database().messages:
        layout = codec.message_layout(message.name)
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
        codec.message_layout("Nope")


def test_encoder_and_decoder_api() -> None:
    cmd = codec.encoder("DynoTorqueCmd_L", "TorqueCmd", "DriveEnable", "Counter")
    assert cmd is codec.encoder("DynoTorqueCmd_L", "TorqueCmd", "DriveEnable", "Counter")
    assert (cmd.message, cmd.frame_id, cmd.length) == ("DynoTorqueCmd_L", 0x100, 8)
    assert cmd.encode(1234.56, 1, 7) == bytes.fromhex("40 E2 01 00 01 07 00 9C")
    assert cmd.encode(1234.56, True, 7) == bytes.fromhex("40 E2 01 00 01 07 00 9C")
    assert cmd.encode(1234.56, 1.0, 7.0) == bytes.fromhex("40 E2 01 00 01 07 00 9C")
    swapped = codec.encoder("DynoTorqueCmd_L", "Counter", "TorqueCmd", "DriveEnable")
    assert swapped.encode(7, 1234.56, 1) == bytes.fromhex("40 E2 01 00 01 07 00 9C")
    assert "DynoTorqueCmd_L" in repr(cmd) and "TorqueCmd" in repr(cmd)

    sensor = codec.decoder("TorqueSensor_R", "Counter", "Torque")
    assert (sensor.message, sensor.frame_id, sensor.length) == ("TorqueSensor_R", 0x121, 5)
    counter, torque = sensor.decode(bytes.fromhex("C0 B4 B3 FF 2A"))
    assert counter == 10
    assert torque == pytest.approx(-50000.0, abs=1e-9)
    assert type(counter) is int and type(torque) is float
    assert codec.decoder_for(0x121, "Counter", "Torque") is sensor
    assert codec.decoder("BenchEStop", "Checksum").decode(CASES[0][3]) == (0x14,)
    assert "TorqueSensor_R" in repr(sensor)


@pytest.mark.parametrize(
    ("fields", "match"),
    [
        (("TorqueCmd", "DriveEnable"), "missing signal.* Counter"),
        (("TorqueCmd", "DriveEnable", "Counter", "Typo"), "unknown signal.* Typo"),
        (("TorqueCmd", "DriveEnable", "Counter", "Checksum"), "unknown signal.* Checksum"),
        (("TorqueCmd", "DriveEnable", "Counter", "Counter"), "twice"),
    ],
)
def test_encoder_fields_are_checked(fields: tuple[str, ...], match: str) -> None:
    with pytest.raises(SignalError, match=match):
        codec.encoder("DynoTorqueCmd_L", *fields)


def test_decoder_fields_and_ids_are_checked() -> None:
    with pytest.raises(SignalError, match="unknown signal 'Typo'"):
        codec.decoder("TorqueSensor_L", "Torque", "Typo")
    with pytest.raises(SignalError, match="twice"):
        codec.decoder("TorqueSensor_L", "Torque", "Torque")
    with pytest.raises(SignalError, match="unknown CAN message"):
        codec.decoder("Nope")
    with pytest.raises(SignalError, match="unknown CAN message"):
        codec.encoder("Nope")
    for ident in (0x102, 0x800, -1):
        with pytest.raises(FrameError, match="unknown CAN id"):
            codec.decoder_for(ident)


def test_decoder_rejects_dlc_and_checksum() -> None:
    cmd = codec.decoder("DynoTorqueCmd_L")
    good = bytes.fromhex("40 E2 01 00 01 07 00 9C")
    with pytest.raises(FrameError, match=r"DynoTorqueCmd_L \(0x100\): DLC 7, expected 8"):
        cmd.decode(good[:7])
    with pytest.raises(FrameError, match=r"DynoTorqueCmd_L \(0x100\): bad checksum 0x9D"):
        cmd.decode(good[:7] + b"\x9d")
    with pytest.raises(FrameError, match="DLC 6, expected 5"):
        codec.decoder("SpeedSensor_L").decode(bytes(6))


# name, signals, the error's text: every case of the contract names its message and field
NAMED_ERRORS: list[tuple[str, dict[str, object], str]] = [
    ("DynoTorqueCmd_L", {"TorqueCmd": 40000.01, "DriveEnable": 1, "Counter": 0},
     r"DynoTorqueCmd_L\.TorqueCmd: 40000\.01 Nm outside the DBC range -40000\.\.40000 Nm"),
    ("DynoTorqueCmd_R", {"TorqueCmd": -1e9, "DriveEnable": 1, "Counter": 0},
     r"DynoTorqueCmd_R\.TorqueCmd: .* outside the DBC range"),
    ("DynoTorqueCmd_L", {"TorqueCmd": math.nan, "DriveEnable": 1, "Counter": 0},
     r"DynoTorqueCmd_L\.TorqueCmd: not finite: nan"),
    ("DynoTorqueCmd_L", {"TorqueCmd": -math.inf, "DriveEnable": 1, "Counter": 0},
     r"DynoTorqueCmd_L\.TorqueCmd: not finite: -inf"),
    ("DynoTorqueCmd_L", {"TorqueCmd": "1.0", "DriveEnable": 1, "Counter": 0},
     r"DynoTorqueCmd_L\.TorqueCmd: not a number: '1\.0'"),
    ("DynoTorqueCmd_L", {"TorqueCmd": None, "DriveEnable": 1, "Counter": 0},
     r"DynoTorqueCmd_L\.TorqueCmd: not a number: None"),
    ("DynoTorqueCmd_L", {"TorqueCmd": 0.0, "DriveEnable": 1, "Counter": 1.5},
     r"DynoTorqueCmd_L\.Counter: must be an integer, got 1\.5"),
    ("DynoTorqueCmd_L", {"TorqueCmd": 0.0, "DriveEnable": 2, "Counter": 0},
     r"DynoTorqueCmd_L\.DriveEnable: 2 outside the DBC range 0\.\.1"),
    ("Heartbeat_Ctrl", {"AliveCounter": 256, "RunState": 0},
     r"Heartbeat_Ctrl\.AliveCounter: 256 outside"),
    ("DriveFeedback_L", {**_feedback(), "FaultCode": -1},
     r"DriveFeedback_L\.FaultCode: -1 outside"),
    ("DriverDemand_L", {"DemandValue": 0.0, "DemandMode": 3, "Counter": 0},
     r"DriverDemand_L\.DemandMode: 3 outside"),
]  # fmt: skip


@pytest.mark.parametrize(("name", "signals", "match"), NAMED_ERRORS)
def test_errors_name_the_field(name: str, signals: dict[str, object], match: str) -> None:
    with pytest.raises(SignalError, match=match):
        encode(name, signals)  # type: ignore[arg-type]
    with pytest.raises(SignalError, match=match):
        codec.encoder(name, *signals).encode(*signals.values())  # type: ignore[arg-type]


def test_errors_of_the_dict_form_name_the_field() -> None:
    cmd = {"TorqueCmd": 0.0, "DriveEnable": 1, "Counter": 0}
    with pytest.raises(SignalError, match="DynoTorqueCmd_L: missing signal Counter"):
        encode("DynoTorqueCmd_L", {"TorqueCmd": 0.0, "DriveEnable": 1})
    with pytest.raises(SignalError, match=r"DynoTorqueCmd_L: unknown signal.* Typo"):
        encode("DynoTorqueCmd_L", {**cmd, "Typo": 1})
    crc = _crc8_bitwise(encode("DynoTorqueCmd_L", cmd)[:7])
    assert crc == 0x85
    with pytest.raises(SignalError, match=f"DynoTorqueCmd_L: Checksum 0 given, computed {crc}"):
        encode("DynoTorqueCmd_L", {**cmd, "Checksum": 0})
    assert encode("DynoTorqueCmd_L", {**cmd, "Checksum": crc})[7] == crc
    with pytest.raises(SignalError, match=r"DriveFeedback_L: unknown signal.* Checksum"):
        encode("DriveFeedback_L", {**_feedback(), "Checksum": 0})
    with pytest.raises(SignalError, match="unknown CAN message 'Nope'"):
        encode("Nope", {})
    with pytest.raises(SignalError, match=r"2 values for 3 fields \(TorqueCmd, DriveEnable"):
        codec.encoder("DynoTorqueCmd_L").encode(0.0, 1)


def test_decode_errors_name_the_message() -> None:
    with pytest.raises(FrameError, match=r"unknown CAN id 0x800 \(not a standard id\)"):
        decode(0x800, bytes(8))
    with pytest.raises(FrameError, match="unknown CAN id 0x102"):
        decode(0x102, bytes(8))
    with pytest.raises(FrameError, match=r"TorqueSensor_L \(0x120\): DLC 4, expected 5"):
        decode(0x120, bytes(4))
    with pytest.raises(FrameError, match=r"Heartbeat_Ctrl \(0x050\): bad checksum 0x00"):
        decode(0x050, bytes(8))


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
        codec.compile_layouts(_one_message_db(signals, extra))


def test_compile_accepts_an_offset_and_a_fitting_range() -> None:
    db = _one_message_db(' SG_ T : 4|12@1- (0.25,-10.5) [-522.5|500] "degC" A')
    (layout,) = codec.compile_layouts(db).values()
    (signal,) = layout.signals
    assert (signal.start, signal.length, signal.is_signed) == (4, 12, True)
    assert (signal.scale, signal.offset, signal.unit) == (0.25, -10.5, "degC")
    assert signal.raw_range == (-2048, 2047)
    assert signal.to_raw(1.0) == round((1.0 + 10.5) / 0.25)
    assert signal.to_physical(-2048) == -2048 * 0.25 - 10.5
