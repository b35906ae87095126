"""Pure encode/decode of the bench's CAN messages (no bus, no clock).

``bench.dbc`` beside this module is the single definition of every message: ids, layouts,
scales, units, value tables and cycle times (``GenMsgCycleTime``, ms; 0 = event-driven).
This module loads it once and adds what a DBC cannot say:

- **Checksum.** Messages with a ``Checksum`` signal (``BenchEStop``, the heartbeats and the
  dynamometer torque commands) carry a CRC-8 SAE J1850 (polynomial 0x1D, initial value 0xFF,
  final XOR 0xFF, no reflection; check value 0x4B for ``b"123456789"``) over bytes 0..6 of the
  8-byte frame in byte 7. :func:`encode` fills it in, :func:`decode` rejects a frame whose
  checksum does not match.
- **Counters.** ``Counter`` / ``AliveCounter`` go up by one per frame and wrap at the signal's
  width (:class:`AliveCounter`).
- **Strict encoding.** :func:`encode` checks every value against the DBC minimum and maximum,
  requires every signal (except ``Checksum``) and rejects unknown ones, non-finite values and
  non-integers for unscaled integer signals: a command that does not fit is an error, never a
  silently clipped frame.
- **Bus load.** :func:`bus_load` is the worst-case load of all cyclic messages with
  worst-case bit stuffing (:func:`frame_bits`).

Decoded values are plain ``int`` / ``float`` (value tables are not applied), so a decoded
frame is JSON-serialisable as it is.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from functools import cache
from importlib import resources
from typing import cast

import cantools
from cantools.database.can import Database, Message

__all__ = [
    "BUS_LOAD_WARNING",
    "CHECKSUM_BYTE",
    "CHECKSUM_SIGNAL",
    "AliveCounter",
    "FrameError",
    "SignalError",
    "bus_load",
    "checksum",
    "crc8_j1850",
    "cycle_time_ms",
    "decode",
    "encode",
    "frame_bits",
    "frame_id",
    "load_database",
    "signal_scale",
]

SignalValue = float | int

#: Bus load (fraction of the bit rate) above which the bench warns.
BUS_LOAD_WARNING = 0.70
#: Name of the checksum signal; where present it is byte 7 of an 8-byte frame.
CHECKSUM_SIGNAL = "Checksum"
#: Index of the checksum byte; the CRC covers bytes ``0 .. CHECKSUM_BYTE - 1``.
CHECKSUM_BYTE = 7
_CHECKSUM_FRAME_LENGTH = CHECKSUM_BYTE + 1

_CRC8_POLY = 0x1D
_CRC8_INIT = 0xFF
_CRC8_XOR_OUT = 0xFF


class FrameError(ValueError):
    """A received frame that cannot be trusted: unknown id, wrong DLC or bad checksum."""


class SignalError(ValueError):
    """Values that cannot be encoded: unknown message or signal, missing or out of range."""


# --- database ---------------------------------------------------------------------------


@cache
def load_database() -> Database:
    """The bench DBC (package data ``controller.hw/bench.dbc``), parsed once and checked."""
    text = resources.files("controller.hw").joinpath("bench.dbc").read_text(encoding="utf-8")
    db = cantools.database.load_string(text, database_format="dbc", strict=True)
    if not isinstance(db, Database):  # pragma: no cover - a DBC always gives a CAN database
        raise TypeError("bench.dbc did not load as a CAN database")
    _check_layout(db)
    return db


def _check_layout(db: Database) -> None:
    """What the codec relies on: standard ids, classic frames, checksum in byte 7."""
    for message in db.messages:
        if message.is_extended_frame or message.frame_id > 0x7FF:
            raise ValueError(f"bench.dbc: {message.name}: not a standard 11-bit id")
        if message.is_fd or not 0 <= message.length <= 8:
            raise ValueError(f"bench.dbc: {message.name}: not a classic CAN frame of <= 8 bytes")
        names = [signal.name for signal in message.signals]
        if CHECKSUM_SIGNAL in names:
            signal = message.get_signal_by_name(CHECKSUM_SIGNAL)
            if (
                message.length != _CHECKSUM_FRAME_LENGTH
                or signal.start != 8 * CHECKSUM_BYTE
                or signal.length != 8
                or signal.byte_order != "little_endian"
            ):
                raise ValueError(f"bench.dbc: {message.name}: Checksum must be 56|8 in 8 bytes")


def _message(name: str) -> Message:
    try:
        return load_database().get_message_by_name(name)
    except KeyError:
        raise SignalError(f"unknown CAN message {name!r}") from None


def _has_checksum(message: Message) -> bool:
    return any(signal.name == CHECKSUM_SIGNAL for signal in message.signals)


def frame_id(name: str) -> int:
    """The 11-bit id of message ``name``."""
    return int(_message(name).frame_id)


def cycle_time_ms(name: str) -> int | None:
    """``GenMsgCycleTime`` of message ``name`` in ms; ``None`` for an event-driven message."""
    cycle = _message(name).cycle_time
    return int(cycle) if cycle else None


def signal_scale(message: str, signal: str) -> float:
    """The DBC factor of ``signal`` in ``message`` (physical value per raw count)."""
    try:
        sig = _message(message).get_signal_by_name(signal)
    except KeyError:
        raise SignalError(f"{message}: unknown signal {signal!r}") from None
    return float(sig.scale)


# --- checksum ---------------------------------------------------------------------------


def _crc8_table() -> tuple[int, ...]:
    table = []
    for byte in range(256):
        crc = byte
        for _ in range(8):
            crc = ((crc << 1) ^ _CRC8_POLY) & 0xFF if crc & 0x80 else (crc << 1) & 0xFF
        table.append(crc)
    return tuple(table)


_CRC8_TABLE = _crc8_table()


def crc8_j1850(data: bytes) -> int:
    """CRC-8 SAE J1850: poly 0x1D, init 0xFF, final XOR 0xFF (``b"123456789"`` -> 0x4B)."""
    crc = _CRC8_INIT
    for byte in data:
        crc = _CRC8_TABLE[crc ^ byte]
    return crc ^ _CRC8_XOR_OUT


def checksum(message_name: str, data_without_checksum: bytes) -> int:
    """The ``Checksum`` of ``message_name`` for the payload bytes 0..6.

    ``data_without_checksum`` is those 7 bytes; a whole 8-byte frame is accepted too and its
    byte 7 (the checksum itself) ignored.
    """
    message = _message(message_name)
    if not _has_checksum(message):
        raise SignalError(f"{message_name} has no {CHECKSUM_SIGNAL} signal")
    covered = bytes(data_without_checksum)
    if len(covered) == _CHECKSUM_FRAME_LENGTH:
        covered = covered[:CHECKSUM_BYTE]
    if len(covered) != CHECKSUM_BYTE:
        raise ValueError(
            f"{message_name}: checksum covers {CHECKSUM_BYTE} bytes, got {len(covered)}"
        )
    return crc8_j1850(covered)


# --- encode / decode --------------------------------------------------------------------


def encode(name: str, signals: Mapping[str, SignalValue]) -> bytes:
    """The payload of message ``name`` with ``signals`` (physical values, DBC units).

    Every signal is required except ``Checksum``, which is computed; if it is given anyway
    (a decoded frame re-encoded) it must equal the computed one. Raises :class:`SignalError`
    for an unknown message or signal, a missing signal, a non-finite value, a non-integer for
    an unscaled integer signal, or a value outside the DBC range.
    """
    message = _message(name)
    known = {signal.name for signal in message.signals}
    unknown = sorted(set(signals) - known)
    if unknown:
        raise SignalError(f"{name}: unknown signal(s) {', '.join(unknown)}")
    has_checksum = _has_checksum(message)
    values: dict[str, SignalValue] = {}
    for signal in message.signals:
        if signal.name == CHECKSUM_SIGNAL and has_checksum:
            values[signal.name] = 0
            continue
        if signal.name not in signals:
            raise SignalError(f"{name}: missing signal {signal.name}")
        value = signals[signal.name]
        if isinstance(value, bool):
            value = int(value)
        if not isinstance(value, int | float):
            raise SignalError(f"{name}.{signal.name}: not a number: {value!r}")
        if not math.isfinite(value):
            raise SignalError(f"{name}.{signal.name}: not finite: {value!r}")
        unscaled = signal.scale == 1 and signal.offset == 0 and not signal.is_float
        if unscaled and value != int(value):
            raise SignalError(f"{name}.{signal.name}: must be an integer, got {value!r}")
        values[signal.name] = value
    try:
        data = bytes(message.encode(values, scaling=True, padding=False, strict=True))
    except (cantools.database.EncodeError, KeyError, ValueError, OverflowError) as err:
        raise SignalError(f"{name}: {err}") from None
    if has_checksum:
        crc = crc8_j1850(data[:CHECKSUM_BYTE])
        given = signals.get(CHECKSUM_SIGNAL)
        if given is not None and given != crc:
            raise SignalError(f"{name}: Checksum {given!r} given, computed {crc}")
        data = data[:CHECKSUM_BYTE] + bytes([crc])
    return data


def decode(frame_id: int, data: bytes) -> tuple[str, dict[str, SignalValue]]:
    """``(message name, {signal: physical value})`` of a received frame.

    Raises :class:`FrameError` for an id not in the DBC, a length other than the message's
    DLC, or a checksum that does not match bytes 0..6.
    """
    payload = bytes(data)
    if not 0 <= frame_id <= 0x7FF:
        raise FrameError(f"unknown CAN id 0x{frame_id:X} (not a standard id)")
    try:
        message = load_database().get_message_by_frame_id(frame_id)
    except KeyError:
        raise FrameError(f"unknown CAN id 0x{frame_id:03X}") from None
    if len(payload) != message.length:
        raise FrameError(
            f"{message.name} (0x{frame_id:03X}): DLC {len(payload)}, expected {message.length}"
        )
    if _has_checksum(message):
        crc = crc8_j1850(payload[:CHECKSUM_BYTE])
        if payload[CHECKSUM_BYTE] != crc:
            raise FrameError(
                f"{message.name} (0x{frame_id:03X}): bad checksum "
                f"0x{payload[CHECKSUM_BYTE]:02X}, expected 0x{crc:02X}"
            )
    try:
        decoded = message.decode(payload, decode_choices=False, scaling=True)
    except cantools.database.DecodeError as err:  # pragma: no cover - length checked above
        raise FrameError(f"{message.name} (0x{frame_id:03X}): {err}") from None
    result: dict[str, SignalValue] = {}
    for key, value in cast("Mapping[str, object]", decoded).items():
        if not isinstance(value, int | float):  # pragma: no cover - decode_choices=False
            raise FrameError(f"{message.name}.{key}: undecodable value {value!r}")
        result[key] = value
    return message.name, result


# --- counters ---------------------------------------------------------------------------


class AliveCounter:
    """A ``Counter`` / ``AliveCounter`` source: 0, 1, ..., 2^width - 1, 0, ..."""

    def __init__(self, width: int, start: int = 0) -> None:
        if not 1 <= width <= 32:
            raise ValueError(f"counter width must be 1..32 bits, got {width}")
        if not 0 <= start < (1 << width):
            raise ValueError(f"counter start {start} does not fit in {width} bits")
        self.width = width
        self._value = start

    @classmethod
    def for_signal(cls, message: str, signal: str, start: int = 0) -> AliveCounter:
        """A counter as wide as ``signal`` of ``message`` in the DBC."""
        try:
            sig = _message(message).get_signal_by_name(signal)
        except KeyError:
            raise SignalError(f"{message}: unknown signal {signal!r}") from None
        return cls(int(sig.length), start)

    @property
    def modulus(self) -> int:
        return 1 << self.width

    def next(self) -> int:
        """The value for the next frame (the first call returns ``start``)."""
        value = self._value
        self._value = (value + 1) % self.modulus
        return value

    @staticmethod
    def check(prev: int, new: int, width: int) -> bool:
        """Whether ``new`` follows ``prev``: ``new == prev + 1 (mod 2^width)``, both in range."""
        modulus = 1 << width
        if not (0 <= prev < modulus and 0 <= new < modulus):
            return False
        return new == (prev + 1) % modulus


# --- bus load ---------------------------------------------------------------------------


def frame_bits(dlc: int, extended: bool = False) -> int:
    """Worst-case length in bits of a classic CAN data frame, interframe space included.

    Standard (11-bit id): 44 fixed bits (SOF 1, id 11, RTR 1, IDE 1, r0 1, DLC 4, CRC 15,
    CRC delimiter 1, ACK 2, EOF 7) + 8 DLC data bits + worst-case stuff bits
    floor((34 + 8 DLC - 1) / 4) over the 34 stuffable header/CRC bits and the data, + 3 bits
    interframe space. Extended (29-bit id): 64 fixed and 54 stuffable bits.
    8 bytes: 64 + 44 + floor(97 / 4) = 132, + 3 = 135 (extended: 160).
    """
    if not 0 <= dlc <= 8:
        raise ValueError(f"classic CAN DLC is 0..8, got {dlc}")
    fixed, stuffable = (64, 54) if extended else (44, 34)
    return 8 * dlc + fixed + (stuffable + 8 * dlc - 1) // 4 + 3


def bus_load(bitrate_bps: int, db: Database | None = None) -> float:
    """Worst-case bus load of all cyclic messages at their ``GenMsgCycleTime``.

    Sum of frame_bits / cycle time over messages with a cycle time (event-driven messages,
    cycle 0, are left out), divided by ``bitrate_bps``. A fraction of the bit rate: above
    :data:`BUS_LOAD_WARNING` warn, above 1 the schedule does not fit on the bus.
    """
    if bitrate_bps <= 0:
        raise ValueError(f"bit rate must be positive, got {bitrate_bps}")
    database = load_database() if db is None else db
    bits_per_s = 0.0
    for message in database.messages:
        cycle = message.cycle_time
        if not cycle:
            continue
        bits = frame_bits(int(message.length), bool(message.is_extended_frame))
        bits_per_s += bits * 1000.0 / float(cycle)
    return bits_per_s / bitrate_bps
