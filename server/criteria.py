"""Acceptance criteria: a number from a run's summary compared with a threshold.

A criterion is ``{"metric": "mu.filtered.within_2pct", "op": ">=", "threshold": 0.99}``:
the metric is a dotted path into the run's analysis summary (``ddtv simulate --json``);
shares (``within_2pct``) are fractions 0..1. ``windows.max_abs_error_pct`` is the largest
|error| of the Table 3 style windows.
"""

from __future__ import annotations

import math
from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, field_validator

from server.reports.record import CriterionResult

_MU = ("within_2pct", "within_5pct", "mean_pct", "rms_pct", "max_abs_pct")
KNOWN_METRICS: tuple[str, ...] = (
    *(f"mu.{kind}.{m}" for kind in ("raw", "filtered") for m in _MU),
    *(
        f"mu.per_side.{side}.{kind}.{m}"
        for side in ("left", "right")
        for kind in ("raw", "filtered")
        for m in _MU
    ),
    *(
        f"tracking.{side}.{m}"
        for side in ("left", "right")
        for m in ("rms_kmh", "max_abs_kmh", "lag_ms")
    ),
    "windows.max_abs_error_pct",
    *(f"energy_kwh.{m}" for m in ("drive_l_kwh", "drive_r_kwh", "regen_l_kwh", "regen_r_kwh")),
    *(
        f"steering.{m}"
        for m in (
            "mean_yaw_rate_rad_s",
            "mean_turning_radius_m",
            "peak_outer_torque_nm",
            "peak_inner_torque_nm",
        )
    ),
    "duration_s",
)
Op = Literal[">=", "<=", ">", "<"]


class Criterion(BaseModel):
    model_config = ConfigDict(extra="forbid")

    metric: str
    op: Op = ">="
    threshold: Annotated[float, Field(allow_inf_nan=False)]
    label: Annotated[str, Field(max_length=200)] = ""

    @field_validator("metric")
    @classmethod
    def _known(cls, value: str) -> str:
        if value not in KNOWN_METRICS:
            raise ValueError(f"unknown metric (known: {', '.join(KNOWN_METRICS)})")
        return value


TABLE2_CRITERIA = [
    Criterion(
        metric="mu.filtered.within_2pct",
        op=">=",
        threshold=0.99,
        label="filtered mu within +-2 % for at least 99 % of samples",
    )
]


def per_side_criteria(metric: str, threshold: float, label: str) -> list[Criterion]:
    """``mu.per_side.{left,right}.<metric>`` >= ``threshold``, one criterion per side."""
    return [
        Criterion(
            metric=f"mu.per_side.{side}.{metric}",
            op=">=",
            threshold=threshold,
            label=f"{side}: {label}",
        )
        for side in ("left", "right")
    ]


TURNS_CRITERIA = per_side_criteria(
    "filtered.within_2pct", 0.99, "filtered mu within +-2 % for at least 99 % of samples"
)
"""The skid-steering figure for the ``turns`` cycle on the ``combined`` bench, per side."""
PIVOT_CRITERIA = per_side_criteria(
    "filtered.within_5pct", 0.98, "filtered mu within +-5 % for at least 98 % of samples"
)
"""A pivot turn from standstill on the ``combined`` bench: the inner track stands, where the
bench's Coulomb friction (unknown to the controller without an identified model) flips with
its creep; docs/physics.md §16.7 gives the figures."""


def metric_value(summary: dict[str, Any] | None, metric: str) -> float | None:
    if not summary:
        return None
    if metric == "windows.max_abs_error_pct":
        errors = [
            abs(w["error_pct"])
            for w in summary.get("windows", [])
            if w.get("error_pct") is not None
        ]
        return max(errors) if errors else None
    node: Any = summary
    for part in metric.split("."):
        if not isinstance(node, dict) or part not in node:
            return None
        node = node[part]
    if isinstance(node, bool) or not isinstance(node, int | float):
        return None
    value = float(node)
    return value if math.isfinite(value) else None


def evaluate(
    criteria: list[dict[str, Any]], summary: dict[str, Any] | None
) -> list[CriterionResult]:
    """Each criterion against the summary; a missing value fails."""
    out = []
    for doc in criteria:
        c = Criterion.model_validate(doc)
        value = metric_value(summary, c.metric)
        passed = (
            value is not None
            and {
                ">=": value >= c.threshold,
                "<=": value <= c.threshold,
                ">": value > c.threshold,
                "<": value < c.threshold,
            }[c.op]
        )
        out.append(CriterionResult(c.metric, c.op, c.threshold, value, passed, c.label))
    return out
