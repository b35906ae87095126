"""Identification on a bench that is not simulated (issue 12): each experiment is a run of
its own on the bench, queued like every run.

The run's cycle is the experiment's (``identification-<experiment>``, a torque replay of
zeros: the test object's drives off), its ``open_loop`` the experiment's name: the worker's
500 Hz loop commands the experiment's dynamometer torque schedule open loop, with the
bench's limits and every stop path of a run (protocol ``start.open_loop``). Its data are
stored as any run's (live plots, CSV, MDF4, stop and e-stop from the console); once every
sample is stored, the command sent, the torque the drives reported and the speed sensor's
reading of the experiment's samples are the record the fits take
(:func:`~controller.sim.experiments.identify_records`). An experiment run that does not
complete ends the job, failed, with that run's reason.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable

from sqlalchemy import select
from sqlalchemy.orm import Session, sessionmaker

from controller.data.bench import BenchConfig
from controller.data.cycle import parse_cycle_csv
from controller.data.rundata import RUN_COLUMNS
from controller.sim.experiments import (
    EXPERIMENTS,
    BenchIdentification,
    Experiment,
    ExperimentRecord,
    experiment_cycle_csv,
    experiment_cycle_name,
    identify_records,
)
from controller.vocabulary import EndStatus, Pace, Reason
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
END_MARGIN_S = 300.0
"""Beyond its cycle, how long an experiment run may take to end and be stored (s)."""
POLL_S = 0.25
"""How often the job looks at its run."""
ENDED = tuple(str(s) for s in EndStatus)

Progress = Callable[[str], None]


def experiment_cycle(db: Session, experiment: Experiment, sample_rate_hz: float) -> Cycle:
    """The stored cycle of ``experiment`` at ``sample_rate_hz`` (added on first use)."""
    data = experiment_cycle_csv(experiment, sample_rate_hz)
    name = experiment_cycle_name(experiment)
    if sample_rate_hz != 500.0:
        name += f"-{sample_rate_hz:g}hz"
    parsed = parse_cycle_csv(name, data, sample_rate_hz)
    row = db.scalars(select(Cycle).where(Cycle.name == name)).first()
    if row is not None and row.sha256 == parsed.sha256:
        return row
    if row is not None:  # a cycle of that name that is not the experiment's: not ours to use
        raise RuntimeError(f"cycle {name!r} exists and is not the experiment's cycle")
    row = cycle_row(
        name,
        data,
        parsed,
        builtin=False,  # sent as its CSV: the worker has no such built-in
        description=f"Bench identification: {experiment.description} (run open loop)",
    )
    db.add(row)
    db.flush()
    return row


def _queue(
    sessions: sessionmaker[Session],
    bench_id: int,
    config: BenchConfig,
    experiment: Experiment,
    job_id: int,
) -> int:
    with transaction(sessions) as db:
        bench = db.get(Bench, bench_id)
        assert bench is not None
        profile = db.scalars(select(Profile).where(Profile.name == EXPERIMENT_PROFILE)).first()
        if profile is None or profile.deleted_at is not None:
            raise RuntimeError(
                f"profile {EXPERIMENT_PROFILE!r}: not found (experiment runs name it)"
            )
        run = new_run(
            db,
            profile=profile,
            cycle=experiment_cycle(db, experiment, config.sample_rate_hz),
            bench=bench,
            bench_parameters=config,
            pace=str(Pace.REALTIME),
            controller="speed-tracking",
            created_by=f"identification job {job_id}",
            open_loop=experiment.name,
        )
        return run.id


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
            raise RuntimeError(f"the server shut down while run {run_id} was {state}")
        if state == "queued":
            if now > queued_until and _take_off_queue(sessions, run_id):
                raise RuntimeError(
                    f"run {run_id} did not start within {QUEUE_WAIT_S:.0f} s (the bench busy or"
                    " offline); taken off the queue"
                )
        elif deadline is None:
            deadline = now + seconds + END_MARGIN_S
        elif now > deadline:
            raise RuntimeError(f"run {run_id} did not end and store its data in time ({state})")
        stopping.wait(POLL_S)


def _take_off_queue(sessions: sessionmaker[Session], run_id: int) -> bool:
    """Abort the run if it is still queued (an experiment must not start unattended after
    its job gave up); whether it was."""
    with transaction(sessions) as db:
        run = db.get(Run, run_id, with_for_update=True)
        if run is None or run.state != "queued":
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
        raise RuntimeError(f"run {run.id} stored too few samples ({err})") from None
    if not record.started_at_rest:
        raise RuntimeError(
            f"run {run.id}: the bench was not at rest when the experiment started"
            f" (shaft speeds {record.speed_rad_s[0].tolist()} rad/s)"
        )
    return record


def identify_with_runs(
    sessions: sessionmaker[Session],
    job_id: int,
    bench_id: int,
    config: BenchConfig,
    progress: Progress,
    stopping: threading.Event,
) -> tuple[BenchIdentification, list[int]]:
    """Every experiment as a run on the bench, in turn, then the fits; and the runs' ids."""
    records, run_ids = [], []
    for i, experiment in enumerate(EXPERIMENTS):
        run_id = _queue(sessions, bench_id, config, experiment, job_id)
        run_ids.append(run_id)
        progress(f"experiment {i + 1}/{len(EXPERIMENTS)}: {experiment.name} (run {run_id})")
        seconds = experiment.commands_nm(config.sample_rate_hz).shape[0] * config.sample_time_s
        run = _wait(sessions, run_id, seconds, stopping)
        if run.state != "completed":
            raise RuntimeError(
                f"experiment {experiment.name!r}: run {run_id} {run.state}"
                f" ({run.reason}): {run.detail}"
            )
        records.append(_record(sessions, run, experiment, config))
        log.info("job %s: experiment %s recorded (run %s)", job_id, experiment.name, run_id)
    return identify_records(config, records), run_ids
