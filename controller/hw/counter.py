"""Alive counters: a message's ``Counter`` / ``AliveCounter`` goes up by one per frame and
wraps at the signal's width, so a receiver sees a lost, repeated or stale frame."""

from __future__ import annotations

from controller.hw.dbc import message_layout

__all__ = ["AliveCounter"]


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
        """A counter as wide as ``signal`` of ``message`` in the DBC (:class:`SignalError`
        for an unknown message or signal)."""
        return cls(message_layout(message).signal(signal).length, start)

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
