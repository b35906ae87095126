"""The bench's frames worked out by hand, shared by the DBC, codec, CRC and bus-load tests.

Layouts (bench.dbc) are Intel (little-endian): a signal at start bit s occupies bits s, s+1,
... counting bit 0 of byte 0 as the least significant. raw = round(physical / factor); a
negative raw value is its two's complement in the signal's width.
"""

from __future__ import annotations

# (name, id, signals, expected payload). The arithmetic for each is in the comment above it.
# Checksums (last byte of the 8-byte frames) are CRC-8 SAE J1850 over bytes 0..6; they are
# checked against an independent bit-by-bit CRC too (:func:`crc8_bitwise`).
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
    # HullSpeed 10 km/h / 0.01 = 1000 = 0x03E8 -> E8 03; SlipL 0.006 -> 6 at bit 16 and
    # SlipR 0.5 -> 500 at bit 26 (10 bits each): 6 | 500 << 10 = 0x7D006 -> 06 D0, then 7 in
    # byte 4's low nibble; Distance 1234.5 m / 0.1 = 12345 = 0x3039 at bit 36: 9 in byte 4's
    # high nibble (97), 03 03; Counter 3 at bit 56 -> 03.
    (
        "VehicleState",
        0x150,
        {"HullSpeed": 10.0, "SlipL": 0.006, "SlipR": 0.5, "Distance": 1234.5, "Counter": 3},
        bytes.fromhex("E8 03 06 D0 97 03 03 03"),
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
    "VehicleState": (0x150, 8, 20),
}

WITH_CHECKSUM = [
    "BenchEStop",
    "Heartbeat_Ctrl",
    "Heartbeat_Bench",
    "DynoTorqueCmd_L",
    "DynoTorqueCmd_R",
]


def crc8_bitwise(data: bytes) -> int:
    """Independent reference: CRC-8 SAE J1850 one bit at a time."""
    crc = 0xFF
    for byte in data:
        crc ^= byte
        for _ in range(8):
            crc = ((crc << 1) ^ 0x1D) if crc & 0x80 else (crc << 1)
            crc &= 0xFF
    return crc ^ 0xFF


def cases(names: list[str]) -> list[tuple[str, int, dict[str, float | int], bytes]]:
    return [case for case in CASES if case[0] in names]


def feedback(torque: float = 0.0, speed: float = 0.0) -> dict[str, float | int]:
    return {
        "ActualTorque": torque,
        "ActualSpeed": speed,
        "DriveStatus": 1,
        "FaultCode": 0,
        "Counter": 0,
    }
