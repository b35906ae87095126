"""Frame lengths and the bench's bus load, worked out by hand."""

from __future__ import annotations

import cantools
import pytest

from controller.hw.busload import BUS_LOAD_WARNING, bus_load, frame_bits
from controller.hw.dbc import load_database
from tests.controller.hw.frames import MESSAGE_TABLE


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
    #   VehicleState                        1 x 135 bits / 20 ms =   6 750 bit/s
    #                                                       total  628 750 bit/s
    bits = {8: 135, 6: 115, 5: 105}
    total = sum(bits[dlc] * 1000 / cycle for _, dlc, cycle in MESSAGE_TABLE.values() if cycle)
    assert total == pytest.approx(628_750)
    assert bus_load(1_000_000) == pytest.approx(0.62875)  # below the 0.70 warning
    assert bus_load(1_000_000) < BUS_LOAD_WARNING
    assert bus_load(500_000) == pytest.approx(1.2575)  # the schedule does not fit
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
