"""A run's directory: how the run ended (:class:`Outcome`) and its record there, the run's
``meta.json`` (what ran, written at the start, and again with the outcome at the end) and
``summary.json``; and the files the command line leaves there to stop a run
(``ddtv controller stop|estop DIR``: :data:`STOP_FILE`, :data:`ESTOP_FILE`).

The run file (``run.csv``) is the recorder's (:mod:`controller.rt.recorder`), the loop
statistics' file :class:`~controller.rt.stats.LoopStats`'s, the CAN log
:mod:`controller.rt.canlog`'s.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from controller import __version__
from controller.data.bench import BenchConfig
from controller.data.cycle import Cycle
from controller.data.profile import VehicleProfile
from controller.data.rundata import RUN_FILE_COLUMNS
from controller.jsonsafe import json_safe
from controller.rt.phases import Trigger

STOP_FILE, ESTOP_FILE = "STOP", "ESTOP"
"""The command line's stop and e-stop requests: a file of this name in the run directory."""


@dataclass
class Outcome:
    """How a run ended. ``status``: completed, aborted (with ``reason``) or failed."""

    status: str
    reason: str | None
    detail: str
    samples: int
    cycle_samples: int
    safe_state: bool
    out_dir: Path
    summary: dict[str, Any] = field(default_factory=dict)
    alarms: list[dict[str, Any]] = field(default_factory=list)

    @property
    def label(self) -> str:
        return f"{self.status} ({self.reason})" if self.reason else self.status


def clear_control_files(out_dir: Path) -> None:
    """Remove the command line's requests a former run in ``out_dir`` left."""
    for name in (STOP_FILE, ESTOP_FILE):
        (out_dir / name).unlink(missing_ok=True)


def take_control_file(out_dir: Path) -> Trigger | None:
    """The command line's request in ``out_dir`` (an e-stop first), removing its file."""
    for name, trigger in ((ESTOP_FILE, Trigger.ESTOP), (STOP_FILE, Trigger.STOP)):
        if (out_dir / name).exists():
            (out_dir / name).unlink(missing_ok=True)
            return trigger
    return None


@dataclass(frozen=True)
class RunInfo:
    """What ran: the record's fixed part."""

    profile: VehicleProfile
    bench: BenchConfig
    cycle: Cycle
    law: str
    pace: str
    backend: dict[str, Any]
    """The backend's capabilities."""


def write_meta(
    out_dir: Path,
    info: RunInfo,
    status: str,
    outcome: Outcome | None,
    startup_s: float | None,
) -> None:
    """``meta.json``: what ran, its ``status`` and, at the end, its ``outcome``."""
    meta: dict[str, Any] = {
        "software_version": __version__,
        "status": status,
        "written_at": datetime.now(UTC).isoformat(),
        "profile": info.profile.model_dump(),
        "bench": info.bench.model_dump(),
        "cycle": {
            "name": info.cycle.name,
            "sha256": info.cycle.sha256,
            "samples": info.cycle.n_samples,
        },
        "controller": info.law,
        "pace": info.pace,
        "seed": info.bench.seed,
        "backend": info.backend,
        "columns": list(RUN_FILE_COLUMNS),
    }
    if outcome is not None:
        meta.update(
            {
                "reason": outcome.reason,
                "detail": outcome.detail,
                "samples": outcome.samples,
                "cycle_samples": outcome.cycle_samples,
                "safe_state": outcome.safe_state,
                "alarms": outcome.alarms,
                "startup_s": startup_s,
            }
        )
    (out_dir / "meta.json").write_text(json.dumps(json_safe(meta), indent=2))


def write_summary(out_dir: Path, summary: dict[str, Any]) -> None:
    """``summary.json``: the run's figures."""
    (out_dir / "summary.json").write_text(json.dumps(json_safe(summary), indent=2))
