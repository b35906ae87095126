"""The loop's alarms: a limit crossed (:class:`~controller.rt.limits.Violation`) is one
alarm, told once per quantity and level while it lasts."""

from __future__ import annotations

from typing import Any

from controller.rt.limits import Violation

__all__ = ["ALARM_MEMORY", "Alarms"]

ALARM_MEMORY = 20
"""An alarm repeats only when none of the last 20 alarms had its quantity and level."""


class Alarms:
    """The run's alarms so far (:attr:`raised`, oldest first)."""

    def __init__(self) -> None:
        self.raised: list[dict[str, Any]] = []

    def of(self, v: Violation, sample: int, t_s: float) -> dict[str, Any] | None:
        """The alarm of ``v`` at the cycle's ``sample`` (negative in the spin-up), whose row
        has time ``t_s`` (s), kept in :attr:`raised`; None when one of its quantity and
        level is recent."""
        key = (v.quantity, v.level)
        if any((a["quantity"], a["level"]) == key for a in self.raised[-ALARM_MEMORY:]):
            return None
        alarm = {
            "k": max(sample, 0),
            "t_s": t_s,
            "quantity": v.quantity,
            "level": v.level,
            "value": v.value,
            "threshold": v.threshold,
        }
        self.raised.append(alarm)
        return alarm
