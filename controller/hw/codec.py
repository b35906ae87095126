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

**Compiled layouts.** cantools parses the DBC and stays its single reading; at load every
message is compiled once into a :class:`MessageLayout` (per signal: start bit, length, byte
order, signedness, scale, offset, DBC range, whether it is the ``Checksum``), and frames are
packed and unpacked from it with integer bit arithmetic on the frame as one little-endian
integer, not through cantools per frame. The rounding and range checks are cantools' own
(``raw = round((value - offset) / scale)``, Python's half-to-even ``round``; the range with
cantools' tolerance of 1e-6 counts), so the bytes are cantools' bytes; a DBC the compiled
path cannot represent exactly (big-endian, float or multiplexed signals, ...) is refused at
load rather than encoded differently (:func:`compile_layouts`).

- :func:`encode` / :func:`decode` take and give ``{signal: value}`` dicts by message name.
- The control loop's and the simulated bench's hot path is positional and dict-free:
  :func:`encoder` (``encoder("DynoTorqueCmd_L", "TorqueCmd", "DriveEnable", "Counter")
  .encode(1234.56, 1, 7)``) and :func:`decoder` / :func:`decoder_for`
  (``decoder("TorqueSensor_L", "Torque", "Counter").decode(data) -> (torque_nm, counter)``),
  with the same checks and errors.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from functools import cache
from importlib import resources

import cantools
from cantools.database.can import Database, Message, Signal

__all__ = [
    "BUS_LOAD_WARNING",
    "CHECKSUM_BYTE",
    "CHECKSUM_SIGNAL",
    "AliveCounter",
    "Decoder",
    "Encoder",
    "FrameError",
    "MessageLayout",
    "SignalError",
    "SignalLayout",
    "bus_load",
    "checksum",
    "compile_layouts",
    "crc8_j1850",
    "cycle_time_ms",
    "decode",
    "decoder",
    "decoder_for",
    "encode",
    "encoder",
    "frame_bits",
    "frame_id",
    "load_database",
    "message_layout",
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
def _bench() -> tuple[Database, dict[str, MessageLayout], dict[int, MessageLayout]]:
    text = resources.files("controller.hw").joinpath("bench.dbc").read_text(encoding="utf-8")
    db = cantools.database.load_string(text, database_format="dbc", strict=True)
    if not isinstance(db, Database):  # pragma: no cover - a DBC always gives a CAN database
        raise TypeError("bench.dbc did not load as a CAN database")
    _check_layout(db)
    by_name = compile_layouts(db)
    return db, by_name, {layout.frame_id: layout for layout in by_name.values()}


def load_database() -> Database:
    """The bench DBC (package data ``controller.hw/bench.dbc``), parsed once and checked.

    Loading also compiles every message's :class:`MessageLayout` (:func:`compile_layouts`):
    a DBC the compiled codec cannot represent exactly is refused here, with a ValueError.
    """
    return _bench()[0]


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


def _layout(name: str) -> MessageLayout:
    try:
        return _bench()[1][name]
    except KeyError:
        raise SignalError(f"unknown CAN message {name!r}") from None


def _layout_by_id(frame_id: int) -> MessageLayout:
    if not 0 <= frame_id <= 0x7FF:
        raise FrameError(f"unknown CAN id 0x{frame_id:X} (not a standard id)")
    try:
        return _bench()[2][frame_id]
    except KeyError:
        raise FrameError(f"unknown CAN id 0x{frame_id:03X}") from None


def frame_id(name: str) -> int:
    """The 11-bit id of message ``name``."""
    return _layout(name).frame_id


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


def crc8_j1850(data: bytes | bytearray) -> int:
    """CRC-8 SAE J1850: poly 0x1D, init 0xFF, final XOR 0xFF (``b"123456789"`` -> 0x4B)."""
    crc = _CRC8_INIT
    table = _CRC8_TABLE
    for byte in data:
        crc = table[crc ^ byte]
    return crc ^ _CRC8_XOR_OUT


def checksum(message_name: str, data_without_checksum: bytes) -> int:
    """The ``Checksum`` of ``message_name`` for the payload bytes 0..6.

    ``data_without_checksum`` is those 7 bytes; a whole 8-byte frame is accepted too and its
    byte 7 (the checksum itself) ignored.
    """
    if not _layout(message_name).has_checksum:
        raise SignalError(f"{message_name} has no {CHECKSUM_SIGNAL} signal")
    covered = bytes(data_without_checksum)
    if len(covered) == _CHECKSUM_FRAME_LENGTH:
        covered = covered[:CHECKSUM_BYTE]
    if len(covered) != CHECKSUM_BYTE:
        raise ValueError(
            f"{message_name}: checksum covers {CHECKSUM_BYTE} bytes, got {len(covered)}"
        )
    return crc8_j1850(covered)


# --- compiled layouts -------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class SignalLayout:
    """One signal as the compiled codec packs it, taken from the cantools signal at load.

    The frame is read as one little-endian integer (byte 0 the least significant; Intel
    byte order): the signal's raw value is ``length`` bits from bit ``start`` of it, two's
    complement when ``is_signed``. Physical value (in ``unit``) = raw * scale + offset;
    raw = round((physical - offset) / scale) with Python's ``round`` (half to even), as
    cantools' ``scaling=True`` conversion does it. Encoding accepts ``minimum`` .. ``maximum``
    with cantools' tolerance of 1e-6 counts (``low`` .. ``high``).
    """

    name: str
    start: int
    length: int
    byte_order: str
    is_signed: bool
    scale: float
    offset: float
    minimum: float
    maximum: float
    is_float: bool
    is_checksum: bool
    unit: str

    @property
    def unscaled(self) -> bool:
        """Scale 1, offset 0, integer raw value: the physical value must be an integer."""
        return self.scale == 1 and self.offset == 0 and not self.is_float

    @property
    def mask(self) -> int:
        return (1 << self.length) - 1

    @property
    def raw_range(self) -> tuple[int, int]:
        """The raw values the signal's bits hold."""
        if self.is_signed:
            return -(1 << (self.length - 1)), (1 << (self.length - 1)) - 1
        return 0, self.mask

    @property
    def low(self) -> float:
        """The least value encoded: ``minimum`` less cantools' tolerance of 1e-6 counts."""
        return self.minimum - abs(self.scale) * 1e-6

    @property
    def high(self) -> float:
        """The greatest value encoded: ``maximum`` plus cantools' tolerance of 1e-6 counts."""
        return self.maximum + abs(self.scale) * 1e-6

    def to_raw(self, value: float) -> int:
        """The raw value of physical ``value`` (checked by the caller), as cantools rounds."""
        if self.unscaled:
            return round(value)
        return round((value - self.offset) / self.scale)

    def to_physical(self, raw: int) -> SignalValue:
        """The physical value of ``raw``: an ``int`` for an unscaled signal, as cantools."""
        if self.unscaled:
            return raw
        return raw * self.scale + self.offset


@dataclass(frozen=True, slots=True)
class MessageLayout:
    """A message as the compiled codec packs it: its signals in DBC order."""

    name: str
    frame_id: int
    length: int
    signals: tuple[SignalLayout, ...]

    @property
    def has_checksum(self) -> bool:
        return any(signal.is_checksum for signal in self.signals)

    @property
    def fields(self) -> tuple[str, ...]:
        """The signals the sender gives, in DBC order: all but ``Checksum``."""
        return tuple(s.name for s in self.signals if not s.is_checksum)

    def signal(self, name: str) -> SignalLayout:
        for signal in self.signals:
            if signal.name == name:
                return signal
        raise SignalError(f"{self.name}: unknown signal {name!r}")


def _is_integer(value: float) -> bool:
    return isinstance(value, int) or float(value).is_integer()


def _compile_signal(message: Message, signal: Signal) -> SignalLayout:
    where = f"{message.name}.{signal.name}"
    conversion = signal.conversion
    scale, offset = conversion.scale, conversion.offset
    if signal.byte_order != "little_endian":
        raise ValueError(f"{where}: big-endian signals are not supported by the compiled codec")
    if conversion.is_float or signal.is_float:
        raise ValueError(f"{where}: float signals are not supported by the compiled codec")
    if signal.is_multiplexer or signal.multiplexer_ids is not None:
        raise ValueError(f"{where}: multiplexed signals are not supported by the compiled codec")
    if not 1 <= signal.length <= 64 or signal.start + signal.length > 8 * message.length:
        raise ValueError(f"{where}: {signal.start}|{signal.length} is not within the frame")
    if not (scale == 1 and offset == 0) and _is_integer(scale) and _is_integer(offset):
        # cantools' LinearIntegerConversion: a rounding of its own, not mirrored here
        raise ValueError(f"{where}: integer scale/offset other than (1,0) is not supported")
    if not math.isfinite(scale) or scale == 0 or not math.isfinite(offset):
        raise ValueError(f"{where}: scale {scale!r}, offset {offset!r}")
    if signal.minimum is None or signal.maximum is None:
        raise ValueError(f"{where}: needs a minimum and a maximum (strict range checks)")
    layout = SignalLayout(
        name=signal.name,
        start=signal.start,
        length=signal.length,
        byte_order=signal.byte_order,
        is_signed=signal.is_signed,
        scale=scale,
        offset=offset,
        minimum=signal.minimum,
        maximum=signal.maximum,
        is_float=bool(signal.is_float),
        is_checksum=signal.name == CHECKSUM_SIGNAL,
        unit=signal.unit or "",
    )
    # the DBC range must fit the bits: then a value within it never overflows (where
    # cantools raises), and a range check is all encoding needs
    raw_min, raw_max = layout.raw_range
    if layout.unscaled:
        ends = [math.ceil(layout.low), math.floor(layout.high)]
    else:
        ends = [layout.to_raw(layout.low), layout.to_raw(layout.high)]
    if not raw_min <= min(ends) <= max(ends) <= raw_max:
        raise ValueError(
            f"{where}: DBC range [{signal.minimum}|{signal.maximum}] does not fit "
            f"{signal.length} {'signed' if signal.is_signed else 'unsigned'} bits"
        )
    # cantools skips the range check for a value in the value table: harmless only if
    # the table lies within the range
    for raw in conversion.choices or {}:
        if not layout.low <= layout.to_physical(int(raw)) <= layout.high:
            raise ValueError(f"{where}: value table entry {raw} outside the DBC range")
    return layout


def compile_layouts(db: Database) -> dict[str, MessageLayout]:
    """The :class:`MessageLayout` of every message of ``db``, by name.

    Raises ValueError for what the compiled codec cannot represent exactly as cantools
    encodes and decodes it: big-endian, float or multiplexed signals, container messages,
    integer scale/offset other than (1, 0), a signal without a DBC range or with a range
    its bits cannot hold, or a value table entry outside the range.
    """
    layouts: dict[str, MessageLayout] = {}
    for message in db.messages:
        if message.is_container or message.is_multiplexed():
            raise ValueError(f"{message.name}: container or multiplexed message")
        layouts[message.name] = MessageLayout(
            name=message.name,
            frame_id=int(message.frame_id),
            length=int(message.length),
            signals=tuple(_compile_signal(message, signal) for signal in message.signals),
        )
    return layouts


def message_layout(name: str) -> MessageLayout:
    """The compiled layout of message ``name`` (:class:`SignalError` if there is none)."""
    return _layout(name)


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
    layout = _layout(message)
    return Encoder(layout, fields or layout.fields)


@cache
def decoder(message: str, *fields: str) -> Decoder:
    """The compiled :class:`Decoder` of ``message`` returning ``fields``, in that order.

    ``fields`` is any of the message's signals (``Checksum`` too); without any, all but
    ``Checksum`` in DBC order. Raises :class:`SignalError` for an unknown message or signal.
    """
    layout = _layout(message)
    return Decoder(layout, fields or layout.fields)


def decoder_for(frame_id: int, *fields: str) -> Decoder:
    """:func:`decoder` of the message with id ``frame_id``.

    Raises :class:`FrameError` for an id not in the DBC (as :func:`decode` does).
    """
    return decoder(_layout_by_id(frame_id).name, *fields)


@cache
def _signal_names(message: str) -> frozenset[str]:
    return frozenset(signal.name for signal in _layout(message).signals)


@cache
def _full_decoder(frame_id: int) -> Decoder:
    layout = _layout_by_id(frame_id)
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
