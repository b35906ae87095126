"""CRC-8 SAE J1850 against its check value, published vectors and a bitwise reference."""

from __future__ import annotations

import pytest

from controller.hw.crc import crc8_j1850
from tests.controller.hw.frames import crc8_bitwise


def test_crc8_check_value() -> None:
    assert crc8_j1850(b"123456789") == 0x4B
    assert crc8_bitwise(b"123456789") == 0x4B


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
    assert crc8_bitwise(bytes.fromhex(data)) == crc


def test_crc8_matches_bitwise_reference() -> None:
    for n in range(256):
        data = bytes([n, (n * 7) & 0xFF, 0x5A, n ^ 0xFF])
        assert crc8_j1850(data) == crc8_bitwise(data)
