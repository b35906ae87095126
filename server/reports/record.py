"""What a report is made of: one frozen record per run, one per campaign.

The server builds these from its database (``server.db``); the writers in this package
(CSV, MDF4, PDF) only read them, so every writer is tested on records built from a batch
simulation, with no database in sight.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt

from controller.vocabulary import EndStatus

FloatArray = npt.NDArray[np.float64]
ChunkSource = Callable[[], Iterator[FloatArray]]
"""Called once per pass: yields the run's rows in sample order, in blocks of shape
``(n, len(columns))`` (float64, NaN where a value is undefined). Each call starts again
from the first row, so a writer may make several passes; no pass holds the whole run."""


@dataclass(frozen=True)
class CriterionResult:
    """One acceptance criterion evaluated on a run, e.g. ``mu.filtered.within_2pct >= 0.99``.

    ``metric`` is a dotted path into the run's summary; ``value`` is None when the run has
    no such value (a failed run), which fails the criterion."""

    metric: str
    op: str  # ">=", "<=", ">", "<"
    threshold: float
    value: float | None
    passed: bool
    label: str = ""


@dataclass(frozen=True)
class RunRecord:
    """Everything about one run that a report shows.

    ``meta`` is the reproduction record (all JSON values): ``run_id``, ``state``,
    ``reason``, ``detail``, ``bench_name``, ``pace``, ``controller``, ``profile_name``,
    ``profile_version``, ``cycle_name``, ``cycle_sha256``, ``open_loop`` (an open-loop
    experiment's name, or None: a load-emulation run), ``seed``,
    ``server_software_version``, ``worker_software_version``, ``created_at``,
    ``started_at``, ``ended_at`` (ISO 8601 UTC or None), ``samples``, ``schedule_name``,
    ``group_name``, ``repetition`` (None outside a campaign).
    ``profile`` / ``bench``: the profile and bench JSON the run used (the core's formats).
    ``summary``: the run's analysis (``ddtv simulate --json``'s document; empty for a run
    that failed before it started). ``validation``: the Section 6.2 replay of this run
    (``server.reports.validation.validate_run(...).as_dict()``) or None.
    ``columns``: names of the columns ``chunks`` yields (the worker's run-file columns,
    ``controller.data.rundata.RUN_FILE_COLUMNS``).
    """

    meta: dict[str, Any]
    profile: dict[str, Any]
    bench: dict[str, Any]
    summary: dict[str, Any]
    columns: tuple[str, ...]
    chunks: ChunkSource
    validation: dict[str, Any] | None = None
    loop_stats: dict[str, Any] | None = None
    alarms: list[dict[str, Any]] = field(default_factory=list)
    criteria: list[CriterionResult] = field(default_factory=list)

    @property
    def passed(self) -> bool | None:
        """True when every criterion passed, False when one failed, None without criteria."""
        if not self.criteria:
            return None
        return all(c.passed for c in self.criteria)


@dataclass(frozen=True)
class CampaignRecord:
    """A started schedule: its runs in schedule order (group, then repetition)."""

    meta: dict[str, Any]  # campaign_id, schedule_id, schedule_name, pace, bench_name, created_at
    runs: list[RunRecord]

    @property
    def passed(self) -> bool | None:
        verdicts = [r.passed for r in self.runs]
        if any(v is False for v in verdicts) or any(
            r.meta.get("state") != EndStatus.COMPLETED for r in self.runs
        ):
            return False
        if all(v is None for v in verdicts):
            return None
        return True
