"""The codec: every message against bytes worked out by hand (tests/controller/hw/frames.py),
its strict checks and errors, and the compiled encoder/decoder API."""

from __future__ import annotations

import json
import math

import pytest

from controller.hw import codec
from controller.hw.codec import checksum, decode, encode
from controller.hw.dbc import FrameError, SignalError, signal_scale
from tests.controller.hw.frames import (
    CASES,
    MESSAGE_TABLE,
    WITH_CHECKSUM,
    cases,
    crc8_bitwise,
    feedback,
)


def test_every_message_has_a_case() -> None:
    assert [c[0] for c in CASES] == list(MESSAGE_TABLE)


@pytest.mark.parametrize(("name", "ident", "signals", "expected"), CASES, ids=[c[0] for c in CASES])
def test_encode_literal_bytes(
    name: str, ident: int, signals: dict[str, float | int], expected: bytes
) -> None:
    assert encode(name, signals) == expected
    if name in WITH_CHECKSUM:
        assert expected[7] == crc8_bitwise(expected[:7])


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
    data = encode("DriveFeedback_L", feedback(torque=-0.01, speed=-0.0001))
    assert data[:6] == bytes.fromhex("FF FF FF FF FF FF")  # two 24-bit -1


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
        ("Heartbeat_Ctrl", {"AliveCounter": 0, "RunState": 6}),
        ("DriveFeedback_L", feedback(torque=83886.08)),
        ("DriveFeedback_L", {**feedback(), "FaultCode": 32}),
        ("TorqueSensor_L", {"Torque": 100000.01, "Counter": 0, "SensorStatus": 0}),
        ("TorqueSensor_L", {"Torque": 0.0, "Counter": 0, "SensorStatus": 3}),
        ("DriverDemand_L", {"DemandValue": 0.0, "DemandMode": 3, "Counter": 0}),
        ("NoSuchMessage", {}),
    ],
)
def test_encode_rejects(name: str, signals: dict[str, float | int]) -> None:
    with pytest.raises(SignalError):
        encode(name, signals)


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
    cases(WITH_CHECKSUM),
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


def test_checksum_function() -> None:
    frame = bytes.fromhex("40 E2 01 00 01 07 00 9C")
    assert checksum("DynoTorqueCmd_L", frame[:7]) == 0x9C
    assert checksum("DynoTorqueCmd_L", frame) == 0x9C  # byte 7 ignored
    assert checksum("DynoTorqueCmd_L", frame[:7] + b"\x00") == 0x9C
    with pytest.raises(SignalError):
        checksum("DriveFeedback_L", frame[:7])  # no Checksum signal
    with pytest.raises(ValueError):
        checksum("DynoTorqueCmd_L", frame[:6])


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
    ("DriveFeedback_L", {**feedback(), "FaultCode": -1},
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
    crc = crc8_bitwise(encode("DynoTorqueCmd_L", cmd)[:7])
    assert crc == 0x85
    with pytest.raises(SignalError, match=f"DynoTorqueCmd_L: Checksum 0 given, computed {crc}"):
        encode("DynoTorqueCmd_L", {**cmd, "Checksum": 0})
    assert encode("DynoTorqueCmd_L", {**cmd, "Checksum": crc})[7] == crc
    with pytest.raises(SignalError, match=r"DriveFeedback_L: unknown signal.* Checksum"):
        encode("DriveFeedback_L", {**feedback(), "Checksum": 0})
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
