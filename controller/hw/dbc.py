"""The bench's DBC as the codec reads it: loaded once, checked, compiled into layouts.

``bench.dbc`` beside this module is the single definition of every message: ids, layouts,
scales, units, value tables and cycle times (``GenMsgCycleTime``, ms; 0 = event-driven).
cantools parses it and stays its single reading; at load every message is compiled once into
a :class:`MessageLayout` (per signal: start bit, length, byte order, signedness, scale,
offset, DBC range, whether it is the ``Checksum``), from which :mod:`controller.hw.codec`
packs and unpacks frames with integer arithmetic. A DBC the compiled path cannot represent
exactly as cantools encodes it (big-endian, float or multiplexed signals, ...) is refused at
load rather than encoded differently (:func:`compile_layouts`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cache
from importlib import resources

import cantools
from cantools.database.can import Database, Message, Signal

from controller.hw.crc import CHECKSUM_BYTE, CHECKSUM_FRAME_LENGTH, CHECKSUM_SIGNAL

__all__ = [
    "FrameError",
    "MessageLayout",
    "SignalError",
    "SignalLayout",
    "SignalValue",
    "compile_layouts",
    "cycle_time_ms",
    "frame_id",
    "load_database",
    "message_layout",
    "message_layout_for",
    "signal_scale",
]

SignalValue = float | int
"""A signal's physical value: ``int`` for an unscaled signal, ``float`` for a scaled one."""


class FrameError(ValueError):
    """A received frame that cannot be trusted: unknown id, wrong DLC or bad checksum."""


class SignalError(ValueError):
    """Values that cannot be encoded: unknown message or signal, missing or out of range."""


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
                message.length != CHECKSUM_FRAME_LENGTH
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


def message_layout(name: str) -> MessageLayout:
    """The compiled layout of message ``name`` (:class:`SignalError` if there is none)."""
    try:
        return _bench()[1][name]
    except KeyError:
        raise SignalError(f"unknown CAN message {name!r}") from None


def message_layout_for(frame_id: int) -> MessageLayout:
    """The compiled layout of the message with id ``frame_id`` (:class:`FrameError` for an
    id not in the DBC: a received frame that cannot be trusted)."""
    if not 0 <= frame_id <= 0x7FF:
        raise FrameError(f"unknown CAN id 0x{frame_id:X} (not a standard id)")
    try:
        return _bench()[2][frame_id]
    except KeyError:
        raise FrameError(f"unknown CAN id 0x{frame_id:03X}") from None


def frame_id(name: str) -> int:
    """The 11-bit id of message ``name``."""
    return message_layout(name).frame_id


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


def can_resolution() -> tuple[float, float, float, float]:
    """The CAN signals' steps as a simulated bench models them: (torque sensor N m, speed
    sensor rad/s, dynamometer command N m, drive demand)."""
    return (
        signal_scale("TorqueSensor_L", "Torque"),
        signal_scale("SpeedSensor_L", "Speed"),
        signal_scale("DynoTorqueCmd_L", "TorqueCmd"),
        signal_scale("DriverDemand_L", "DemandValue"),
    )
