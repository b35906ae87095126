"""The identification experiments and the verification's runs on a bench through the run
engine (docs/physics.md §17.1, §17.4): ``ddtv bench identify|verify --backend can``
(real hardware) and ``--backend sim --pace realtime|lockstep`` (the simulated bench's
process over its bus).

The run engine's runners of :mod:`controller.procedures` (:class:`BenchExperiments`, an
:class:`~controller.procedures.runs.ExperimentRuns`; :class:`BenchRuns`, a
:class:`~controller.procedures.runs.CheckRuns`). Each experiment is one run of its own, from
rest: the 500 Hz loop commands the experiment's dynamometer torque schedule open loop
(:class:`~controller.rt.loop.ControlLoop`'s ``open_loop_nm``) while the test object's drives
are asked for 0 N m, and records per sample and side the command sent, the torque the
drives report (``DriveFeedback.ActualTorque``) and the speed sensor's reading. The run has
every limit (but the tracking error: there is no reference) and every stop path of a test
run, and ends with the controlled stop to rest and the torque off; its directory (run file,
CAN log, loop statistics) is kept. An experiment that did not complete, or a bench that was
not at rest when it started, stops the identification (:class:`ExperimentAbortedError`).

The verification's runs (:class:`BenchRuns`) are ordinary runs of the checks' cycles with
the profile and control law verified; one that starts at speed begins with the spin-up
(:mod:`controller.rt.spinup`). A run that does not complete stops the verification.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path

import numpy as np
import numpy.typing as npt

from controller.data.bench import BenchConfig
from controller.data.builtin import load_profile
from controller.data.cycle import Cycle
from controller.data.profile import VehicleProfile
from controller.data.rundata import RUN_FILE_COLUMNS
from controller.hw.interface import BenchBackend
from controller.procedures.experiments import Experiment, ExperimentRecord, experiment_cycle
from controller.procedures.identification import (
    BenchIdentification,
    ExperimentProgress,
    identify,
)
from controller.procedures.runs import (
    DRIVE_SPEED,
    LoopTally,
    ProcedureStoppedError,
    cycle_samples,
)
from controller.rt.engine import Outcome, RunEngine
from controller.vocabulary import Pace

FloatArray = npt.NDArray[np.float64]

BackendFactory = Callable[[Path], BenchBackend]
"""A fresh backend for one experiment, given the experiment's run directory (its CAN log)."""


class ExperimentAbortedError(ProcedureStoppedError):
    """An experiment did not give a usable record; ``outcome`` is its run's (its directory
    holds what was measured)."""

    def __init__(self, experiment: str, detail: str, outcome: Outcome) -> None:
        super().__init__(f"experiment {experiment!r}: {detail}", outcome.safe_state)
        self.experiment, self.detail, self.outcome = experiment, detail, outcome


def run_experiment_on_bench(
    make_backend: BackendFactory,
    bench: BenchConfig,
    experiment: Experiment,
    out_dir: Path,
    pace: Pace = Pace.REALTIME,
) -> ExperimentRecord:
    """``experiment`` as one run on the bench, recorded in ``out_dir``."""
    schedule = experiment.side_commands_nm(bench.sample_rate_hz)
    n = schedule.shape[0]
    blocks: list[FloatArray] = []
    engine = RunEngine(
        make_backend(out_dir),
        load_profile("20t"),  # the test object is off: which vehicle it is does not matter
        bench,
        experiment_cycle(experiment, bench.sample_rate_hz),
        out_dir,
        pace=pace,
        on_rows=lambda rows: blocks.append(np.array(rows)),
        open_loop_nm=schedule,
    )
    outcome = engine.run()
    if outcome.reason is not None or outcome.cycle_samples < n:
        raise ExperimentAbortedError(
            experiment.name,
            f"{outcome.label} after {outcome.cycle_samples} of {n} samples: {outcome.detail}",
            outcome,
        )
    record = ExperimentRecord.from_run_rows(
        experiment, np.concatenate(blocks), RUN_FILE_COLUMNS, bench.sample_time_s
    )
    if not record.started_at_rest:
        raise ExperimentAbortedError(
            experiment.name,
            "the bench was not at rest when it started"
            f" (shaft speeds {record.speed_rad_s[0].tolist()} rad/s)",
            outcome,
        )
    return record


class BenchExperiments:
    """The identification's experiments on a bench (an
    :class:`~controller.procedures.runs.ExperimentRuns`), each through the run engine,
    recorded in ``out_dir/<experiment>/``; one that did not give a usable record:
    :class:`ExperimentAbortedError`."""

    def __init__(
        self,
        make_backend: BackendFactory,
        bench: BenchConfig,
        out_dir: Path,
        pace: Pace = Pace.REALTIME,
    ) -> None:
        self.make_backend, self.bench, self.out_dir, self.pace = make_backend, bench, out_dir, pace

    def experiment(self, experiment: Experiment) -> ExperimentRecord:
        return run_experiment_on_bench(
            self.make_backend, self.bench, experiment, self.out_dir / experiment.slug, self.pace
        )


def identify_on_bench(
    make_backend: BackendFactory,
    bench: BenchConfig,
    out_dir: Path,
    pace: Pace = Pace.REALTIME,
    progress: ExperimentProgress | None = None,
) -> BenchIdentification:
    """The identification (:func:`~controller.procedures.identification.identify`) with its
    experiments on the bench (:class:`BenchExperiments`)."""
    return identify(bench, BenchExperiments(make_backend, bench, out_dir, pace), progress)


class BenchRuns:
    """The verification's runs (:class:`~controller.procedures.runs.CheckRuns`) on a bench,
    each through the run engine, recorded in ``out_dir/NN-<label>/`` (run file, CAN log, loop
    statistics); ``runs`` lists the directories in order."""

    speed_reference = DRIVE_SPEED

    def __init__(
        self,
        make_backend: BackendFactory,
        profile: VehicleProfile,
        bench: BenchConfig,
        law: str,
        out_dir: Path,
        pace: Pace = Pace.REALTIME,
    ) -> None:
        self.make_backend, self.profile, self.bench, self.law = make_backend, profile, bench, law
        self.out_dir, self.pace = out_dir, pace
        self.runs: list[Path] = []
        self.loop = LoopTally()

    def _count_loop(self, out_dir: Path) -> None:
        """Add the run's loop statistics to :attr:`loop` (realtime runs: lockstep has no
        deadlines)."""
        stats = out_dir / "loop_stats.json"
        if self.pace == Pace.REALTIME and stats.is_file():
            self.loop.add(json.loads(stats.read_text()))

    def _next_dir(self, label: str) -> Path:
        path = self.out_dir / f"{len(self.runs) + 1:02d}-{label.replace(' ', '-')}"
        self.runs.append(path)
        return path

    def cycle(self, label: str, cycle: Cycle, initial_speed_kmh: float | None) -> FloatArray:
        out_dir = self._next_dir(label)
        blocks: list[FloatArray] = []
        engine = RunEngine(
            self.make_backend(out_dir),
            self.profile,
            self.bench,
            cycle,
            out_dir,
            law=self.law,
            pace=self.pace,
            initial_speed_kmh=initial_speed_kmh,
            on_rows=lambda rows: blocks.append(np.array(rows)),
        )
        outcome = engine.run()
        self._count_loop(out_dir)
        if outcome.reason is not None or outcome.cycle_samples < cycle.n_samples:
            raise ProcedureStoppedError(
                f"run {out_dir.name} {outcome.label} after {outcome.cycle_samples} of"
                f" {cycle.n_samples} samples: {outcome.detail}",
                outcome.safe_state,
            )
        return cycle_samples(np.concatenate(blocks), RUN_FILE_COLUMNS)

    def experiment(self, experiment: Experiment) -> ExperimentRecord:
        out_dir = self._next_dir(experiment.slug)
        try:
            return run_experiment_on_bench(
                self.make_backend, self.bench, experiment, out_dir, self.pace
            )
        except ExperimentAbortedError as err:
            raise ProcedureStoppedError(
                f"run {out_dir.name}: {err.detail}", err.outcome.safe_state
            ) from err
        finally:
            self._count_loop(out_dir)
