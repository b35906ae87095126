"""Identification and verification jobs on a bench: queued, run one at a time in a
thread of their own, their results stored (``BenchJob``); an identification's model saved as
a new version of a stored bench parameter set.

On a simulated bench the jobs run at pace fast (``controller.sim.procedures``), with the
bench parameters the job names as its plant: a local simulated bench is a simulation of
exactly that. On a bench that reported itself not simulated (real hardware on CAN), the
identification's experiments and the verification checks' runs are runs on the bench, each
queued like any run and its stored data measured (:mod:`server.experiment_runs`).

A job that cannot go on ends ``failed`` with why in its ``detail``: a run of its that could
not be made, started, ended or measured says so as it is (:class:`JobRunError`); anything
else is named with its exception type.
"""

from __future__ import annotations

import logging
import threading
import time
import traceback
from datetime import timedelta
from typing import Any

import numpy as np
from sqlalchemy import select
from sqlalchemy.orm import Session, sessionmaker

from controller import __version__
from controller.data.builtin import load_profile
from controller.data.profile import VehicleProfile
from controller.jsonsafe import json_safe
from controller.procedures.experiments import Purpose
from controller.procedures.identification import BenchIdentification
from controller.sim.procedures import identify_bench, verify_bench
from controller.vocabulary import ControlLaw
from server.db.base import transaction
from server.db.models import (
    Bench,
    BenchJob,
    BenchParameterSet,
    BenchParameterVersion,
    JobKind,
    JobState,
    Profile,
    utcnow,
)
from server.experiment_runs import JobRunError, QueuedRuns, identify_with_runs
from server.resolve import bench_config, current_profile_version

log = logging.getLogger("ddtv.jobs")

DAILY_DUE = timedelta(days=1)
"""A daily check is due a day after the last one passed (40 CFR 1066.275)."""
FULL_DUE = timedelta(days=30)
"""A full verification is due 30 days after the last one passed (a lab's schedule; the rule
ties 1066.250-270 to calibration intervals, our default)."""
JOB_COMMIT_WAIT_S = 10.0
"""How long a job waits for the request that queued it to commit (s)."""
PLOT_POINTS = 600
"""Points per curve of an experiment's measured-against-fitted plot."""


def identified_set_name(bench: Bench) -> str:
    return f"{bench.name}-identified"


def _thin(values: np.ndarray[Any, Any], points: int = PLOT_POINTS) -> list[float]:
    step = max(1, values.shape[0] // points)
    return [float(v) for v in values[::step]]


def identification_result(ident: BenchIdentification) -> dict[str, Any]:
    """The stored result: ``ddtv bench identify --json``'s document, plus per experiment and
    side the measured and the fitted speed (thinned) for the plots."""
    doc = ident.as_dict()
    plots = []
    for i, rec in enumerate(ident.records):
        h = rec.sample_time_s
        t = np.arange(rec.command_nm.shape[0]) * h
        entry: dict[str, Any] = {"name": rec.name, "t_s": _thin(t)}
        for j, side in enumerate(("left", "right")):
            fitted = ident.side(j).shaft.simulated_rad_s[i]
            entry[side] = {
                "measured_rad_s": _thin(rec.speed_rad_s[:, j]),
                "fitted_rad_s": _thin(fitted),
            }
        plots.append(entry)
    doc["plots"] = plots
    return doc


def _profile(db: Session, ref: str) -> VehicleProfile:
    row = db.scalars(select(Profile).where(Profile.name == ref)).first()
    if row is None:
        return load_profile(ref)
    return VehicleProfile.model_validate(current_profile_version(db, row).data)


def _save_model(db: Session, bench: Bench, data: dict[str, Any], source: str) -> dict[str, Any]:
    name = identified_set_name(bench)
    row = db.scalars(select(BenchParameterSet).where(BenchParameterSet.name == name)).first()
    if row is None:
        row = BenchParameterSet(name=name, current_version=0)
        db.add(row)
        db.flush()
    row.current_version += 1
    row.updated_at = utcnow()
    data = {**data, "name": name}
    db.add(
        BenchParameterVersion(set_id=row.id, version=row.current_version, data=data, source=source)
    )
    return {"name": name, "version": row.current_version}


def run_job(sessions: sessionmaker[Session], job_id: int, stopping: threading.Event) -> None:
    """Run the queued job ``job_id`` and store what came of it (never raises); ``stopping``
    set: the server shuts down, and a job waiting on a bench gives up."""
    deadline = time.monotonic() + JOB_COMMIT_WAIT_S
    while True:  # the request that queued the job commits it as it answers
        with transaction(sessions) as db:
            job = db.get(BenchJob, job_id)
            if job is not None:
                if job.state != JobState.QUEUED:
                    return
                job.state, job.started_at = JobState.RUNNING, utcnow()
                request, kind, bench_id = dict(job.request), job.kind, job.bench_id
                break
        if time.monotonic() > deadline:
            log.warning("job %s was never committed", job_id)
            return
        time.sleep(0.05)
    try:
        with transaction(sessions) as db:
            bench_row = db.get(Bench, bench_id)
            assert bench_row is not None
            caps = bench_row.capabilities
            on_bench = bool(caps) and not caps.get("simulated")
            config = bench_config(request.get("bench_parameters"), db=db)
            resolution = _resolution(caps)
            profile = _profile(db, request["profile"]) if kind == JobKind.VERIFY else None
        if kind == JobKind.IDENTIFY:
            run_ids: list[int] = []
            if on_bench:
                ident, run_ids = identify_with_runs(
                    sessions,
                    job_id,
                    bench_id,
                    config,
                    lambda text: _progress(sessions, job_id, text),
                    stopping,
                )
            else:
                ident = identify_bench(config, resolution)
            result = identification_result(ident)
            result["runs"] = run_ids
            stamp = utcnow().strftime("%Y-%m-%dT%H:%M:%SZ")
            with transaction(sessions) as db:
                bench_row = db.get(Bench, bench_id)
                assert bench_row is not None
                origin = (
                    f"experiment runs {', '.join(map(str, run_ids))}"
                    if on_bench
                    else f"plant {config.name}"
                )
                source = (
                    f"identified {stamp} by ddtv {__version__} (job {job_id}, bench"
                    f" {bench_row.name}, {origin})"
                )
                data = config.model_dump(mode="json")
                data["model"] = ident.model_section(source)
                result["saved_as"] = _save_model(db, bench_row, data, source)
                _finish(db, job_id, JobState.COMPLETED, json_safe(result), None, "")
        else:
            assert profile is not None
            law = str(request.get("controller", ControlLaw.SPEED_TRACKING))
            runs = None
            if on_bench:
                runs = QueuedRuns(
                    sessions,
                    job_id,
                    bench_id,
                    config,
                    lambda text: _progress(sessions, job_id, text),
                    stopping,
                    kind=Purpose.VERIFICATION,
                    profile=str(request["profile"]),
                    law=law,
                )

            def progress(i: int, n: int, name: str) -> None:
                if runs is not None:
                    runs.stage = f"check {i}/{n}: {name}: "
                _progress(sessions, job_id, f"check {i}/{n}: {name}")

            doc = verify_bench(
                profile,
                config,
                law,
                resolution,
                progress,
                daily_only=bool(request.get("daily")),
                runs=runs,
            )
            doc["runs"] = runs.run_ids if runs is not None else []
            doc["bench_parameters"] = config.name
            doc["model_source"] = config.controller_model().source
            with transaction(sessions) as db:
                _finish(db, job_id, JobState.COMPLETED, json_safe(doc), bool(doc["passed"]), "")
    except Exception as err:  # a job ends failed and says why, whatever went wrong
        log.warning("job %s failed: %s", job_id, err)
        log.debug("%s", traceback.format_exc())
        why = str(err) if isinstance(err, JobRunError) else f"{type(err).__name__}: {err}"
        with transaction(sessions) as db:
            _finish(db, job_id, JobState.FAILED, None, None, why)


def _progress(sessions: sessionmaker[Session], job_id: int, text: str) -> None:
    """Where a running job is (its ``detail`` until it ends)."""
    with transaction(sessions) as db:
        job = db.get(BenchJob, job_id)
        if job is not None:
            job.detail = text


def _resolution(capabilities: dict[str, Any]) -> tuple[float, float, float, float]:
    """The CAN signals' steps the bench reported (exact values when it reported none)."""
    steps = capabilities.get("resolution")
    if isinstance(steps, list) and len(steps) == 4:
        return (float(steps[0]), float(steps[1]), float(steps[2]), float(steps[3]))
    return (0.0, 0.0, 0.0, 0.0)


def _finish(
    db: Session,
    job_id: int,
    state: JobState,
    result: dict[str, Any] | None,
    passed: bool | None,
    detail: str,
) -> None:
    job = db.get(BenchJob, job_id)
    assert job is not None
    job.state, job.result, job.passed, job.detail = state, result, passed, detail
    job.ended_at = utcnow()
