"""The bench verification (docs/physics.md §17.4): the checks of
:mod:`controller.procedures.checks` in turn, their runs on a runner
(:class:`~controller.procedures.runs.CheckRuns`: the batch simulation, the run engine or the
server's queue); a run that did not complete stops the verification, the checks after it not
measured.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

from controller.data.bench import BenchConfig
from controller.data.profile import VehicleProfile
from controller.procedures.checks import Check, Verifier
from controller.procedures.runs import CheckNotMeasuredError, CheckRuns, ProcedureStoppedError

CheckProgress = Callable[[int, int, str], None]
"""``progress(i, n, label)``: before check ``i`` of ``n`` (from 1)."""


CHECKS: tuple[tuple[str, Callable[[Verifier], Check]], ...] = (
    ("speed accuracy", Verifier.speed),
    ("response", Verifier.response),
    ("inertia", Verifier.inertia),
    ("parasitic loss", Verifier.parasitic),
    ("acceleration", Verifier.acceleration),
    ("coastdown", Verifier.coastdown),
    ("daily", Verifier.daily),
)


def verify(
    profile: VehicleProfile,
    bench: BenchConfig,
    runs: CheckRuns,
    progress: CheckProgress | None = None,
    daily_only: bool = False,
) -> dict[str, Any]:
    """``ddtv bench verify --json``: every check (or the daily one) of ``bench`` emulating
    ``profile``, and whether all pass; their runs go to ``runs``. A verification that stopped
    (:class:`~controller.procedures.runs.ProcedureStoppedError`) says why in ``stopped``, and
    whether its last run left the bench in the safe state in ``safe_state``."""
    v = Verifier(profile, bench, runs)
    selected = [c for c in CHECKS if not daily_only or c[0] == "daily"]
    checks = []
    stopped: str | None = None
    safe_state = True
    for i, (label, run) in enumerate(selected):
        if progress is not None:
            progress(i + 1, len(selected), label)
        if stopped is not None:
            checks.append(_not_measured(label, f"the verification stopped: {stopped}"))
            continue
        ticks_before, overruns_before = v.runs.loop.ticks, v.runs.loop.overruns
        try:
            check = run(v).as_dict()
            ticks = v.runs.loop.ticks - ticks_before  # this check's runs only
            if ticks:
                overruns = v.runs.loop.overruns - overruns_before
                check["detail"] = f"{check['detail']}; {loop_detail(overruns, ticks)}"
            checks.append(check)
        except CheckNotMeasuredError as err:
            checks.append(_not_measured(label, str(err)))
        except ProcedureStoppedError as err:
            stopped, safe_state = str(err), err.safe_state
            checks.append(_not_measured(label, stopped))
    doc: dict[str, Any] = {"checks": checks, "passed": all(c["passed"] for c in checks)}
    if stopped is not None:
        doc["stopped"] = stopped
        doc["safe_state"] = safe_state
    return doc


def loop_detail(overruns: int, ticks: int) -> str:
    """How a check's realtime runs kept time, as its detail ends."""
    return f"loop: {overruns} overruns in {ticks} ticks"


def _not_measured(label: str, why: str) -> dict[str, Any]:
    return Check(label, math.nan, 0.0, math.nan, "", False, f"not measured: {why}").as_dict()
