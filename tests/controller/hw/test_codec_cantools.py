"""The compiled path against cantools.

The compiled encoders/decoders must give cantools' bytes and values exactly, for every
message and across each signal's whole range: the reference here is cantools itself
(``message.encode(..., scaling=True, strict=True)`` / ``message.decode``) with the CRC
computed independently (:func:`~tests.controller.hw.frames.crc8_bitwise`).
"""

from __future__ import annotations

import itertools
import math

import cantools
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from controller.hw import codec
from controller.hw.codec import decode, encode
from controller.hw.dbc import SignalError, load_database
from tests.controller.hw.frames import MESSAGE_TABLE, WITH_CHECKSUM, crc8_bitwise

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
        data[7] = crc8_bitwise(bytes(data[:7]))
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
        payload[7] = crc8_bitwise(bytes(payload[:7]))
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
