"""Identification and verification on a bench that is not simulated: each
experiment, and each run a verification check needs, is a run of its own on the bench,
queued like every run (:class:`QueuedRuns`).

The run's cycle is the experiment's (``identification-<experiment>``, a torque replay of
zeros: the test object's drives off), its ``open_loop`` the experiment's name: the worker's
500 Hz loop commands the experiment's dynamometer torque schedule open loop, with the
bench's limits and every stop path of a run (protocol ``start.open_loop``). Its data are
stored as any run's (live plots, CSV, MDF4, stop and e-stop from the console); once every
sample is stored, the command sent, the torque the drives reported and the speed sensor's
reading of the experiment's samples are the record the fits take
(:func:`~controller.procedures.identification.identify`). An experiment run that does not
complete ends the job, failed, with that run's reason.

A verification check's run is an ordinary run of the check's cycle (``verification-<check>-
<sha256 prefix>``, stored like the experiments' cycles) with the verified profile, control
law and start speed: a run that starts at speed begins with the worker's spin-up. Its cycle's
samples, with the drives' reported speeds as the independent speed reference, are what the
check measures (:func:`~controller.procedures.runs.cycle_samples`). A check run that does
not complete stops the verification (:class:`~controller.procedures.runs.
ProcedureStoppedError`): the job completes with what was measured, the rest marked not
measured.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable

import numpy as np
import numpy.typing as npt
from sqlalchemy import select
from sqlalchemy.orm import Session, sessionmaker

from controller.data.bench import BenchConfig
from controller.data.cycle import Cycle as CycleData
from controller.data.cycle import cycle_csv, parse_cycle_csv
from controller.data.rundata import RUN_COLUMNS
from controller.procedures.experiments import (
    Experiment,
    ExperimentRecord,
    Purpose,
    experiment_cycle_csv,
    experiment_cycle_name,
)
from controller.procedures.identification import BenchIdentification, identify
from controller.procedures.runs import (
    DRIVE_SPEED,
    LoopTally,
    ProcedureStoppedError,
    cycle_samples,
)
from controller.vocabulary import QUEUED, ControlLaw, EndStatus, Pace, Reason
from server.db.base import transaction
from server.db.models import Bench, Cycle, Profile, Run, utcnow
from server.db.runstore import read_rows
from server.runs import new_run
from server.seed import cycle_row

log = logging.getLogger("ddtv.jobs")

EXPERIMENT_PROFILE = "20t"
"""The profile an experiment run names (the test object is off: any vehicle would do)."""
QUEUE_WAIT_S = 600.0
"""An experiment run not started within this (the bench busy or offline) ends the job."""
SPIN_UP_MARGIN_S = 60.0
"""A check run's spin-up may take this long (s) before its cycle (s at 10 rad/s^2)."""
END_MARGIN_S = 300.0
"""Beyond its cycle, how long an experiment run may take to end and be stored (s)."""
POLL_S = 0.25
"""How often the job looks at its run."""
ENDED = tuple(str(s) for s in EndStatus)

Progress = Callable[[str], None]


class JobRunError(RuntimeError):
    """A job's run that could not be queued, started, ended or measured: its message says
    why, and is the failed job's detail as it is."""


FloatArray = npt.NDArray[np.float64]


def _stored_cycle(
    db: Session, name: str, data: bytes, sample_rate_hz: float, description: str
) -> Cycle:
    """The stored cycle ``name`` of CSV ``data`` (added on first use)."""
    parsed = parse_cycle_csv(name, data, sample_rate_hz)
    row = db.scalars(select(Cycle).where(Cycle.name == name)).first()
    if row is not None and row.sha256 == parsed.sha256:
        return row
    if row is not None:  # a cycle of that name that is not this one: not ours to use
        raise JobRunError(f"cycle {name!r} exists and is another cycle")
    row = cycle_row(
        name,
        data,
        parsed,
        builtin=False,  # sent as its CSV: the worker has no such built-in
        description=description,
    )
    db.add(row)
    db.flush()
    return row


def experiment_cycle(db: Session, experiment: Experiment, sample_rate_hz: float) -> Cycle:
    """The stored cycle of ``experiment`` at ``sample_rate_hz`` (added on first use)."""
    name = experiment_cycle_name(experiment)
    if sample_rate_hz != 500.0:
        name += f"-{sample_rate_hz:g}hz"
    return _stored_cycle(
        db,
        name,
        experiment_cycle_csv(experiment, sample_rate_hz),
        sample_rate_hz,
        f"Bench identification: {experiment.description} (run open loop)",
    )


def check_cycle(db: Session, label: str, cycle: CycleData, sample_rate_hz: float) -> Cycle:
    """The stored cycle of a verification check's run (added on first use)."""
    data = cycle_csv(cycle)
    sha = parse_cycle_csv(label, data, sample_rate_hz).sha256
    return _stored_cycle(
        db,
        f"{Purpose.VERIFICATION}-{label.replace(' ', '-')}-{sha[:10]}",
        data,
        sample_rate_hz,
        f"Bench verification: a run of the {label} check",
    )


def _wait(
    sessions: sessionmaker[Session], run_id: int, seconds: float, stopping: threading.Event
) -> Run:
    """The run once it has ended and every sample it reported is stored; a run still
    queued when the server shuts down is taken off the queue."""
    queued_until = time.monotonic() + QUEUE_WAIT_S
    deadline: float | None = None
    while True:
        with transaction(sessions) as db:
            run = db.get(Run, run_id)
            assert run is not None
            state = run.state
            if state in ENDED and run.end_received and run.stored_rows >= run.samples:
                db.expunge(run)
                return run
        now = time.monotonic()
        if stopping.is_set():
            _take_off_queue(sessions, run_id)
            raise JobRunError(f"the server shut down while run {run_id} was {state}")
        if state == QUEUED:
            if now > queued_until and _take_off_queue(sessions, run_id):
                raise JobRunError(
                    f"run {run_id} did not start within {QUEUE_WAIT_S:.0f} s (the bench busy or"
                    " offline); taken off the queue"
                )
        elif deadline is None:
            deadline = now + seconds + END_MARGIN_S
        elif now > deadline:
            raise JobRunError(f"run {run_id} did not end and store its data in time ({state})")
        stopping.wait(POLL_S)


def _take_off_queue(sessions: sessionmaker[Session], run_id: int) -> bool:
    """Abort the run if it is still queued (an experiment must not start unattended after
    its job gave up); whether it was."""
    with transaction(sessions) as db:
        run = db.get(Run, run_id, with_for_update=True)
        if run is None or run.state != QUEUED:
            return False
        run.state, run.reason, run.ended_at = EndStatus.ABORTED, Reason.OPERATOR, utcnow()
        run.detail = f"not started within {QUEUE_WAIT_S:.0f} s: its identification job gave up"
        return True


def _record(
    sessions: sessionmaker[Session], run: Run, experiment: Experiment, config: BenchConfig
) -> ExperimentRecord:
    columns = list(run.columns or RUN_COLUMNS)
    rows = read_rows(sessions, run.id, len(columns))
    try:
        record = ExperimentRecord.from_run_rows(experiment, rows, columns, config.sample_time_s)
    except ValueError as err:
        raise JobRunError(f"run {run.id} stored too few samples ({err})") from None
    if not record.started_at_rest:
        raise JobRunError(
            f"run {run.id}: the bench was not at rest when the experiment started"
            f" (shaft speeds {record.speed_rad_s[0].tolist()} rad/s)"
        )
    return record


class QueuedRuns:
    """A job's runs on a bench, queued like every run and waited for in turn: the
    identification's experiments (:meth:`experiment`) and the verification's check runs
    (:meth:`cycle`: a :class:`~controller.procedures.runs.CheckRuns`). ``run_ids`` lists
    them; ``stage`` (set by the job, or :meth:`experiment_stage`) prefixes the job's
    progress."""

    speed_reference = DRIVE_SPEED

    def __init__(
        self,
        sessions: sessionmaker[Session],
        job_id: int,
        bench_id: int,
        config: BenchConfig,
        progress: Progress,
        stopping: threading.Event,
        *,
        kind: Purpose,
        profile: str = EXPERIMENT_PROFILE,
        law: str = ControlLaw.SPEED_TRACKING,
    ) -> None:
        self.sessions, self.job_id, self.bench_id, self.config = sessions, job_id, bench_id, config
        self.progress, self.stopping = progress, stopping
        self.kind, self.profile, self.law = kind, profile, law
        self.run_ids: list[int] = []
        self.stage = ""
        self.loop = LoopTally()

    def _queue(
        self,
        cycle: Callable[[Session], Cycle],
        profile: str,
        initial_speed_kmh: float | None = None,
        open_loop: str | None = None,
    ) -> int:
        with transaction(self.sessions) as db:
            bench = db.get(Bench, self.bench_id)
            assert bench is not None
            row = db.scalars(select(Profile).where(Profile.name == profile)).first()
            if row is None or row.deleted_at is not None:
                raise JobRunError(f"profile {profile!r}: not found (the {self.kind} runs name it)")
            run = new_run(
                db,
                profile=row,
                cycle=cycle(db),
                bench=bench,
                bench_parameters=self.config,
                pace=str(Pace.REALTIME),
                controller=self.law if open_loop is None else ControlLaw.SPEED_TRACKING,
                created_by=f"{self.kind} job {self.job_id}",
                initial_speed_kmh=initial_speed_kmh,
                open_loop=open_loop,
            )
            run_id = run.id
        self.run_ids.append(run_id)
        return run_id

    def _completed(self, run_id: int, seconds: float, what: str, label: str) -> Run:
        """The run ``run_id`` (``what``; ``label`` in the job's progress) once it ended and its
        data are stored; one that did not complete:
        :class:`~controller.procedures.runs.ProcedureStoppedError`."""
        self.progress(f"{self.stage}{label} (run {run_id})")
        run = _wait(self.sessions, run_id, seconds, self.stopping)
        self.loop.add(run.loop_stats)  # the worker's last statistics come before the run's end
        if run.state != "completed":
            raise ProcedureStoppedError(
                f"{what}: run {run_id} {run.state} ({run.reason}): {run.detail}"
            )
        return run

    def experiment_stage(self, i: int, n: int, experiment: Experiment) -> None:
        """Before experiment ``i`` of ``n``: it prefixes the job's progress."""
        self.stage = f"experiment {i}/{n}: "

    def experiment(self, experiment: Experiment) -> ExperimentRecord:
        rate = self.config.sample_rate_hz
        run_id = self._queue(
            lambda db: experiment_cycle(db, experiment, rate),
            EXPERIMENT_PROFILE,
            open_loop=experiment.name,
        )
        seconds = experiment.commands_nm(rate).shape[0] * self.config.sample_time_s
        run = self._completed(run_id, seconds, f"experiment {experiment.name!r}", experiment.name)
        record = _record(self.sessions, run, experiment, self.config)
        log.info("job %s: experiment %s recorded (run %s)", self.job_id, experiment.name, run_id)
        return record

    def cycle(self, label: str, cycle: CycleData, initial_speed_kmh: float | None) -> FloatArray:
        rate = self.config.sample_rate_hz
        run_id = self._queue(
            lambda db: check_cycle(db, label, cycle, rate), self.profile, initial_speed_kmh
        )
        run = self._completed(
            run_id, cycle.duration_s + SPIN_UP_MARGIN_S, f"check {label!r}", f"{label} run"
        )
        columns = list(run.columns or RUN_COLUMNS)
        return cycle_samples(read_rows(self.sessions, run.id, len(columns)), columns)


def identify_with_runs(
    sessions: sessionmaker[Session],
    job_id: int,
    bench_id: int,
    config: BenchConfig,
    progress: Progress,
    stopping: threading.Event,
) -> tuple[BenchIdentification, list[int]]:
    """Every experiment as a run on the bench, in turn, then the fits; and the runs' ids.
    An experiment run that does not complete ends the job (a :class:`JobRunError` saying
    why)."""
    runs = QueuedRuns(
        sessions, job_id, bench_id, config, progress, stopping, kind=Purpose.IDENTIFICATION
    )
    try:
        ident = identify(config, runs, runs.experiment_stage)
    except ProcedureStoppedError as err:
        raise JobRunError(str(err)) from None
    return ident, runs.run_ids
