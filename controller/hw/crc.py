"""The bench's frame checksum: CRC-8 SAE J1850 over bytes 0..6 of an 8-byte frame, in byte 7.

Messages with a ``Checksum`` signal (``BenchEStop``, the heartbeats and the dynamometer
torque commands) carry it. CRC-8 SAE J1850: polynomial 0x1D, initial value 0xFF, final XOR
0xFF, no reflection; check value 0x4B for ``b"123456789"``. Bytes only: which message has a
checksum is the DBC's (:mod:`controller.hw.dbc`), filling and checking it the codec's.
"""

from __future__ import annotations

__all__ = ["CHECKSUM_BYTE", "CHECKSUM_FRAME_LENGTH", "CHECKSUM_SIGNAL", "crc8_j1850"]

#: Name of the checksum signal; where present it is byte 7 of an 8-byte frame.
CHECKSUM_SIGNAL = "Checksum"
#: Index of the checksum byte; the CRC covers bytes ``0 .. CHECKSUM_BYTE - 1``.
CHECKSUM_BYTE = 7
#: Length (bytes) of a frame with a checksum.
CHECKSUM_FRAME_LENGTH = CHECKSUM_BYTE + 1

_CRC8_POLY = 0x1D
_CRC8_INIT = 0xFF
_CRC8_XOR_OUT = 0xFF


def _crc8_table() -> tuple[int, ...]:
    table = []
    for byte in range(256):
        crc = byte
        for _ in range(8):
            crc = ((crc << 1) ^ _CRC8_POLY) & 0xFF if crc & 0x80 else (crc << 1) & 0xFF
        table.append(crc)
    return tuple(table)


_CRC8_TABLE = _crc8_table()


def crc8_j1850(data: bytes | bytearray) -> int:
    """CRC-8 SAE J1850: poly 0x1D, init 0xFF, final XOR 0xFF (``b"123456789"`` -> 0x4B)."""
    crc = _CRC8_INIT
    table = _CRC8_TABLE
    for byte in data:
        crc = table[crc ^ byte]
    return crc ^ _CRC8_XOR_OUT
