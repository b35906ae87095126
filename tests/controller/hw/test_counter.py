"""Alive counters: they wrap at the signal's width and a receiver checks the sequence."""

from __future__ import annotations

import pytest

from controller.hw.codec import decode, encode
from controller.hw.counter import AliveCounter
from controller.hw.dbc import SignalError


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
