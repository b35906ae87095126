"""Limit checking: every limited quantity against its thresholds, the worst reaction wins."""

from __future__ import annotations

from dataclasses import dataclass

from controller.data.bench import Limits, Threshold

LEVELS = ("warn", "stop", "estop")
"""Reactions in increasing severity: warning, controlled stop, emergency stop."""


@dataclass(frozen=True)
class Violation:
    quantity: str  # the Limits field, e.g. "shaft_speed_rad_s"
    level: str  # "warn", "stop" or "estop"
    value: float
    threshold: float

    def message(self) -> str:
        return f"{self.quantity} {self.value:.6g} beyond its {self.level} limit {self.threshold:g}"


def _worst(quantity: str, value: float, threshold: Threshold) -> Violation | None:
    for level in reversed(LEVELS):
        limit = getattr(threshold, level)
        if limit is not None and value > limit:
            return Violation(quantity, level, value, limit)
    return None


def check_limits(limits: Limits, values: dict[str, float]) -> list[Violation]:
    """Violations of ``values`` (absolute values by ``Limits`` field), worst level each."""
    found = []
    for quantity, value in values.items():
        violation = _worst(quantity, abs(value), getattr(limits, quantity))
        if violation is not None:
            found.append(violation)
    return found


def worst_level(violations: list[Violation]) -> str | None:
    if not violations:
        return None
    return max((v.level for v in violations), key=LEVELS.index)
