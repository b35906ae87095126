"""Pure encode/decode of the bench's CAN messages (no bus, no clock).

The messages are ``bench.dbc``'s, loaded and compiled once by :mod:`controller.hw.dbc`.
This module packs and unpacks them and adds what a DBC cannot say:

- **Checksum.** Messages with a ``Checksum`` signal carry a CRC-8 SAE J1850 over bytes 0..6
  of the 8-byte frame in byte 7 (:mod:`controller.hw.crc`). :func:`encode` fills it in,
  :func:`decode` rejects a frame whose checksum does not match.
- **Strict encoding.** :func:`encode` checks every value against the DBC minimum and maximum,
  requires every signal (except ``Checksum``) and rejects unknown ones, non-finite values and
  non-integers for unscaled integer signals: a command that does not fit is an error, never a
  silently clipped frame.

Decoded values are plain ``int`` / ``float`` (value tables are not applied), so a decoded
frame is JSON-serialisable as it is.

Frames are packed and unpacked from the compiled layouts (:class:`~controller.hw.dbc.MessageLayout`)
with integer bit arithmetic on the frame as one little-endian integer, not through cantools
per frame. The rounding and range checks are cantools' own (``raw = round((value - offset) /
scale)``, Python's half-to-even ``round``; the range with cantools' tolerance of 1e-6 counts),
so the bytes are cantools' bytes.

- :func:`encode` / :func:`decode` take and give ``{signal: value}`` dicts by message name.
- The control loop's and the simulated bench's hot path is positional and dict-free:
  :func:`encoder` (``encoder("DynoTorqueCmd_L", "TorqueCmd", "DriveEnable", "Counter")
  .encode(1234.56, 1, 7)``) and :func:`decoder` / :func:`decoder_for`
  (``decoder("TorqueSensor_L", "Torque", "Counter").decode(data) -> (torque_nm, counter)``),
  with the same checks and errors.

DBC loading and layouts are :mod:`~controller.hw.dbc`, the CRC :mod:`~controller.hw.crc`, the
alive counters :mod:`~controller.hw.counter`, bus load :mod:`~controller.hw.busload`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from functools import cache

from controller.hw.crc import CHECKSUM_BYTE, CHECKSUM_FRAME_LENGTH, CHECKSUM_SIGNAL, crc8_j1850
from controller.hw.dbc import (
    FrameError,
    MessageLayout,
    SignalError,
    SignalLayout,
    SignalValue,
    message_layout,
    message_layout_for,
)

__all__ = [
    "Decoder",
    "Encoder",
    "checksum",
    "decode",
    "decoder",
    "decoder_for",
    "encode",
    "encoder",
]


def checksum(message_name: str, data_without_checksum: bytes) -> int:
    """The ``Checksum`` of ``message_name`` for the payload bytes 0..6.

    ``data_without_checksum`` is those 7 bytes; a whole 8-byte frame is accepted too and its
    byte 7 (the checksum itself) ignored.
    """
    if not message_layout(message_name).has_checksum:
        raise SignalError(f"{message_name} has no {CHECKSUM_SIGNAL} signal")
    covered = bytes(data_without_checksum)
    if len(covered) == CHECKSUM_FRAME_LENGTH:
        covered = covered[:CHECKSUM_BYTE]
    if len(covered) != CHECKSUM_BYTE:
        raise ValueError(
            f"{message_name}: checksum covers {CHECKSUM_BYTE} bytes, got {len(covered)}"
        )
    return crc8_j1850(covered)


def _value_error(message: str, signal: SignalLayout, value: object) -> SignalError | None:
    """Why ``value`` cannot be encoded as ``signal`` of ``message``; None if it can."""
    where = f"{message}.{signal.name}"
    if isinstance(value, bool):
        value = int(value)
    if not isinstance(value, int | float):
        return SignalError(f"{where}: not a number: {value!r}")
    if isinstance(value, float) and not math.isfinite(value):
        return SignalError(f"{where}: not finite: {value!r}")
    if signal.unscaled and value != int(value):
        return SignalError(f"{where}: must be an integer, got {value!r}")
    if not signal.low <= value <= signal.high:
        unit = f" {signal.unit}" if signal.unit else ""
        return SignalError(
            f"{where}: {value!r}{unit} outside the DBC range "
            f"{signal.minimum}..{signal.maximum}{unit}"
        )
    return None


class Encoder:
    """Message ``message`` compiled for values given positionally, in ``fields`` order.

    ``fields`` are all the message's signals but ``Checksum`` (computed), in the order the
    caller passes them, so a reordered DBC never swaps values. Values are physical, in the

    DBC's units, and checked as strictly as :func:`encode` checks them: :meth:`encode`
    raises :class:`SignalError` naming the field for a non-number, a non-finite value, a
    non-integer for an unscaled integer signal or a value outside the DBC range.

    Built by :func:`encoder` (cached). The bytes equal cantools' ``message.encode(...,
    scaling=True, strict=True)`` with the CRC in byte 7.
    """

    __slots__ = ("_checksum", "_params", "_signals", "fields", "frame_id", "length", "message")

    def __init__(self, layout: MessageLayout, fields: tuple[str, ...]) -> None:
        wanted = layout.fields
        unknown = sorted(set(fields) - set(wanted))
        if unknown:
            raise SignalError(f"{layout.name}: unknown signal(s) {', '.join(unknown)}")
        missing = [name for name in wanted if name not in fields]
        if missing:
            raise SignalError(f"{layout.name}: missing signal(s) {', '.join(missing)}")
        if len(fields) != len(wanted):
            raise SignalError(f"{layout.name}: a signal given twice in {', '.join(fields)}")
        self.message = layout.name
        self.frame_id = layout.frame_id
        self.length = layout.length
        self.fields = fields
        self._signals = tuple(layout.signal(name) for name in fields)
        self._checksum = layout.has_checksum
        # per field: start bit, mask, least and greatest value accepted, offset, and scale
        # (None for an unscaled signal: its raw value is the value, an integer)
        self._params: tuple[tuple[int, int, float, float, float, float | None], ...] = tuple(
            (s.start, s.mask, s.low, s.high, s.offset, None if s.unscaled else s.scale)
            for s in self._signals
        )

    def __repr__(self) -> str:
        return f"Encoder({self.message!r}, {', '.join(map(repr, self.fields))})"

    def encode(self, *values: SignalValue) -> bytes:
        """The payload for ``values`` (physical, DBC units) in :attr:`fields` order."""
        if len(values) != len(self._params):
            raise SignalError(
                f"{self.message}: {len(values)} values for {len(self._params)} fields"
                f" ({', '.join(self.fields)})"
            )
        word = 0
        for value, (start, mask, low, high, offset, scale) in zip(
            values,
            self._params,
            strict=False,  # lengths checked above
        ):
            cls = value.__class__
            if not (
                (cls is float or cls is int or isinstance(value, _NUMBER)) and low <= value <= high
            ):
                raise self._error(values)  # not a number, not finite or outside the range
            if scale is None:
                raw = int(value)
                if raw != value:
                    raise self._error(values)  # not an integer
            else:
                raw = round((value - offset) / scale)  # cantools' rounding (half to even)
            word |= (raw & mask) << start
        if self._checksum:
            covered = word.to_bytes(CHECKSUM_BYTE, "little")
            return covered + _BYTE[crc8_j1850(covered)]
        return word.to_bytes(self.length, "little")

    def _error(self, values: tuple[SignalValue, ...]) -> SignalError:
        for signal, value in zip(self._signals, values, strict=True):
            error = _value_error(self.message, signal, value)
            if error is not None:
                return error
        return SignalError(f"{self.message}: cannot encode {values!r}")  # pragma: no cover


class Decoder:
    """Message ``message`` compiled to decode the signals ``fields`` of a received payload.

    :meth:`decode` checks the DLC and, where the message has one, the checksum (raising
    :class:`FrameError` as :func:`decode` does) and returns the physical values (DBC units)
    in ``fields`` order: ``int`` for unscaled signals, ``float`` for scaled ones, equal to
    cantools' ``message.decode(..., decode_choices=False, scaling=True)``. It does not look
    at the frame's id: the caller dispatched on it (:attr:`frame_id`).

    Built by :func:`decoder` / :func:`decoder_for` (cached).
    """

    __slots__ = ("_checksum", "_params", "fields", "frame_id", "length", "message")

    def __init__(self, layout: MessageLayout, fields: tuple[str, ...]) -> None:
        if len(set(fields)) != len(fields):
            raise SignalError(f"{layout.name}: a signal asked for twice in {', '.join(fields)}")
        signals = tuple(layout.signal(name) for name in fields)
        self.message = layout.name
        self.frame_id = layout.frame_id
        self.length = layout.length
        self.fields = fields
        self._checksum = layout.has_checksum
        # per field: start bit, mask, sign bit (0: unsigned), and the scale and offset of a
        # scaled signal (None: an unscaled one, decoded as the raw int, as cantools does)
        self._params: tuple[tuple[int, int, int, float | None, float], ...] = tuple(
            (
                s.start,
                s.mask,
                1 << (s.length - 1) if s.is_signed else 0,
                None if s.unscaled else s.scale,
                s.offset,
            )
            for s in signals
        )

    def __repr__(self) -> str:
        return f"Decoder({self.message!r}, {', '.join(map(repr, self.fields))})"

    def decode(self, data: bytes | bytearray) -> tuple[SignalValue, ...]:
        """The values of :attr:`fields` in ``data`` (``bytes`` or ``bytearray``)."""
        if len(data) != self.length:
            raise FrameError(
                f"{self.message} (0x{self.frame_id:03X}): DLC {len(data)}, expected {self.length}"
            )
        if self._checksum:
            crc = crc8_j1850(data[:CHECKSUM_BYTE])
            if data[CHECKSUM_BYTE] != crc:
                raise FrameError(
                    f"{self.message} (0x{self.frame_id:03X}): bad checksum "
                    f"0x{data[CHECKSUM_BYTE]:02X}, expected 0x{crc:02X}"
                )
        word = int.from_bytes(data, "little")
        values: list[SignalValue] = []
        for start, mask, sign, scale, offset in self._params:
            raw = ((word >> start) & mask ^ sign) - sign  # two's complement if signed
            values.append(raw if scale is None else raw * scale + offset)
        return tuple(values)


_NUMBER = (int, float)
_BYTE = tuple(bytes((n,)) for n in range(256))


@cache
def encoder(message: str, *fields: str) -> Encoder:
    """The compiled :class:`Encoder` of ``message`` taking values in ``fields`` order.

    ``fields`` must name every signal but ``Checksum`` once; without any, the DBC order.
    Raises :class:`SignalError` for an unknown message or signal or a missing one.
    """
    layout = message_layout(message)
    return Encoder(layout, fields or layout.fields)


@cache
def decoder(message: str, *fields: str) -> Decoder:
    """The compiled :class:`Decoder` of ``message`` returning ``fields``, in that order.

    ``fields`` is any of the message's signals (``Checksum`` too); without any, all but
    ``Checksum`` in DBC order. Raises :class:`SignalError` for an unknown message or signal.
    """
    layout = message_layout(message)
    return Decoder(layout, fields or layout.fields)


def decoder_for(frame_id: int, *fields: str) -> Decoder:
    """:func:`decoder` of the message with id ``frame_id``.

    Raises :class:`FrameError` for an id not in the DBC (as :func:`decode` does).
    """
    return decoder(message_layout_for(frame_id).name, *fields)


@cache
def _signal_names(message: str) -> frozenset[str]:
    return frozenset(signal.name for signal in message_layout(message).signals)


@cache
def _full_decoder(frame_id: int) -> Decoder:
    layout = message_layout_for(frame_id)
    return Decoder(layout, tuple(signal.name for signal in layout.signals))


# --- encode / decode by name ------------------------------------------------------------


def encode(name: str, signals: Mapping[str, SignalValue]) -> bytes:
    """The payload of message ``name`` with ``signals`` (physical values, DBC units).

    Every signal is required except ``Checksum``, which is computed; if it is given anyway
    (a decoded frame re-encoded) it must equal the computed one. Raises :class:`SignalError`
    for an unknown message or signal, a missing signal, a non-finite value, a non-integer for
    an unscaled integer signal, or a value outside the DBC range.

    The hot path's positional form is :func:`encoder` (the same checks, no dict).
    """
    compiled = encoder(name)
    known = _signal_names(name)
    if not known.issuperset(signals):
        unknown = sorted(set(signals) - known)
        raise SignalError(f"{name}: unknown signal(s) {', '.join(unknown)}")
    values: list[SignalValue] = []
    for field in compiled.fields:
        if field not in signals:
            raise SignalError(f"{name}: missing signal {field}")
        values.append(signals[field])
    data = compiled.encode(*values)
    given = signals.get(CHECKSUM_SIGNAL)
    if given is not None and given != data[CHECKSUM_BYTE]:
        raise SignalError(f"{name}: Checksum {given!r} given, computed {data[CHECKSUM_BYTE]}")
    return data


def decode(frame_id: int, data: bytes | bytearray) -> tuple[str, dict[str, SignalValue]]:
    """``(message name, {signal: physical value})`` of a received frame, ``Checksum`` included.

    Raises :class:`FrameError` for an id not in the DBC, a length other than the message's
    DLC, or a checksum that does not match bytes 0..6.

    The hot path's positional form is :func:`decoder` / :func:`decoder_for` (no dict).
    """
    compiled = _full_decoder(frame_id)
    return compiled.message, dict(zip(compiled.fields, compiled.decode(data), strict=True))
