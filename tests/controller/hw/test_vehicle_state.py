"""``VehicleState`` on a real python-can bus: the controller's backend sends it on a
``ddtv_unix`` bus, another bus on the same channel receives it, cantools decodes it."""

from __future__ import annotations

from pathlib import Path
from typing import cast

import can
import pytest

from controller.hw.can_backend import CanBackend
from controller.hw.dbc import load_database
from controller.hw.unixbus import INTERFACE


def test_vehicle_state_crosses_a_python_can_bus(tmp_path: Path) -> None:
    listener = can.Bus(interface=INTERFACE, channel=str(tmp_path))
    backend = CanBackend(interface=INTERFACE, channel=str(tmp_path))
    backend.bus = backend._make_bus()
    try:
        backend.send_vehicle_state(9.87, (0.0061, 0.75), 1234.56)
        backend.send_vehicle_state(-400.0, (1.7, -0.1), -3.0)  # clamped to the ranges
        message = load_database().get_message_by_name("VehicleState")
        got = []
        for _ in range(2):
            msg = listener.recv(5.0)
            assert msg is not None and msg.arbitration_id == message.frame_id == 0x150
            assert msg.dlc == 8 and not msg.is_extended_id
            got.append(cast(dict[str, float], message.decode(bytes(msg.data))))
    finally:
        backend.bus.shutdown()
        listener.shutdown()
    assert got[0]["HullSpeed"] == pytest.approx(9.87)
    assert got[0]["SlipL"] == pytest.approx(0.006) and got[0]["SlipR"] == pytest.approx(0.75)
    assert got[0]["Distance"] == pytest.approx(1234.6)
    assert (got[0]["Counter"], got[1]["Counter"]) == (1, 2)
    assert got[1]["HullSpeed"] == pytest.approx(-327.68)
    assert got[1]["SlipL"] == pytest.approx(1.023)
    assert (got[1]["SlipR"], got[1]["Distance"]) == (0.0, 0.0)


def test_vehicle_state_goes_in_the_ticks_batch(tmp_path: Path) -> None:
    """The loop's every-10th-tick ``VehicleState`` travels in its tick's batch, after the
    commands, the demand and the heartbeat (one send, not two)."""
    listener = can.Bus(interface=INTERFACE, channel=str(tmp_path))
    backend = CanBackend(interface=INTERFACE, channel=str(tmp_path))
    backend.bus = backend._make_bus()
    try:
        vehicle = (12.3, 0.02, 0.5, 7.0)
        backend.send_tick(10, (5.0, -5.0), True, (0, 0), (0.0, 0.0), 1, False, vehicle)
        ids = []
        for _ in range(6):
            msg = listener.recv(5.0)
            assert msg is not None
            ids.append(msg.arbitration_id)
            if msg.arbitration_id == 0x150:
                decoded = (
                    load_database().get_message_by_name("VehicleState").decode(bytes(msg.data))
                )
                state = cast(dict[str, float], decoded)
        assert listener.recv(0.05) is None
    finally:
        backend.bus.shutdown()
        listener.shutdown()
    assert ids[-1] == 0x150 and len(ids) == 6
    assert state["HullSpeed"] == pytest.approx(12.3) and state["SlipR"] == pytest.approx(0.5)
    assert state["Distance"] == pytest.approx(7.0) and state["SlipL"] == pytest.approx(0.02)
