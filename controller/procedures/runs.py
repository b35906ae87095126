"""Where a procedure's runs go: the one runner interface of the identification and the
verification, for the three places they run.

* batch: the simulated bench simulated at pace fast (:class:`controller.sim.procedures.
  SimulatedRuns`);
* the run engine: each run a run of the 500 Hz loop on a bench, real or simulated
  (:mod:`controller.rt.experiments`);
* the server's queue: each run queued like every run, its stored data read back
  (:mod:`server.experiment_runs`).

A procedure (:func:`controller.procedures.identification.identify`,
:func:`controller.procedures.verification.verify`) asks its runner for runs and measures what
they give; it never knows which runner it has. A run on a bench that did not complete stops
the procedure (:class:`ProcedureStoppedError`); a check whose run gave nothing to measure is
not measured (:class:`CheckNotMeasuredError`), the others go on.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
import numpy.typing as npt

from controller.data.cycle import Cycle
from controller.data.rundata import COL, RUN_COLUMNS
from controller.procedures.experiments import Experiment, ExperimentRecord
from controller.vocabulary import RunStateCode

FloatArray = npt.NDArray[np.float64]

TRUE_SPEED = "the simulated shaft's true speed"
DRIVE_SPEED = "the speed each drive reported (its own encoder)"


class CheckNotMeasuredError(Exception):
    """A check's run gave nothing to measure (it went unstable; a bench run without the
    independent speed reference): this check is not measured, the others go on."""


class ProcedureStoppedError(Exception):
    """A procedure's run on a bench did not complete (operator stop, e-stop, limit, fault):
    the procedure stops there; of a verification, this check and those after it are not
    measured. ``safe_state``: whether that run ended with the bench in its safe state."""

    def __init__(self, message: str, safe_state: bool = True) -> None:
        super().__init__(message)
        self.safe_state = safe_state


@dataclass
class LoopTally:
    """How the real-time loop kept time over a procedure's runs so far: its ticks and
    overruns (ticks that began after their deadline), added from each realtime run's loop
    statistics; none for batch simulations or lockstep runs, which have no deadlines."""

    ticks: int = 0
    overruns: int = 0

    def add(self, stats: Mapping[str, Any] | None) -> None:
        """Add a run's loop statistics (``ticks``, ``overruns``: ``LoopStats.snapshot``)."""
        if stats:
            self.ticks += int(stats.get("ticks") or 0)
            self.overruns += int(stats.get("overruns") or 0)


class ExperimentRuns(Protocol):
    """Where an identification's runs go: open-loop experiments."""

    def experiment(self, experiment: Experiment) -> ExperimentRecord:
        """``experiment`` (open loop, from rest) on the bench; a run that did not complete:
        :class:`ProcedureStoppedError` (or the runner's own error, saying why)."""
        ...


class CheckRuns(ExperimentRuns, Protocol):
    """Where a verification's runs go: open-loop experiments and runs of cycles."""

    speed_reference: str
    """What ``omega_act`` of :meth:`cycle` is (:data:`TRUE_SPEED`, :data:`DRIVE_SPEED`): the
    speed check's detail names it."""

    loop: LoopTally
    """The realtime loop's ticks and overruns over the runs so far: each check's detail says
    how its runs kept time."""

    def cycle(self, label: str, cycle: Cycle, initial_speed_kmh: float | None) -> FloatArray:
        """The cycle's samples of a run of ``cycle`` from ``initial_speed_kmh`` (km/h; None:
        the cycle's first target speed), ``RUN_COLUMNS`` first, with ``omega_act`` the
        independent speed reference; ``label`` names the check."""
        ...


def cycle_samples(rows: FloatArray, columns: list[str] | tuple[str, ...]) -> FloatArray:
    """A bench run's rows (``columns``: a run file's) as a check reads them: the cycle's
    samples (``run_state`` running), ``RUN_COLUMNS`` in order, ``omega_act`` the speed each
    drive reported (``omega_drive``: the independent reference; NaN for a run recorded
    without it)."""
    index = {name: i for i, name in enumerate(columns)}
    running = (
        rows[:, index["run_state"]] == RunStateCode.RUNNING if "run_state" in index else slice(None)
    )
    picked = rows[running]
    out = np.full((picked.shape[0], len(RUN_COLUMNS)), math.nan)
    for i, name in enumerate(RUN_COLUMNS):
        if name in index:
            out[:, i] = picked[:, index[name]]
    for side in "lr":
        reference = f"omega_drive_{side}_rad_s"
        out[:, COL[f"omega_act_{side}_rad_s"]] = (
            picked[:, index[reference]] if reference in index else math.nan
        )
    return out
