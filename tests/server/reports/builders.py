"""Run and campaign records built from batch simulations, as the server would build them."""

from __future__ import annotations

import dataclasses
from collections.abc import Iterator
from typing import Any

import numpy as np

from controller.analysis.summary import summarise
from controller.data.bench import BenchConfig
from controller.data.cycle import Cycle
from controller.data.profile import VehicleProfile
from controller.data.rundata import (
    COL,
    EXTRA_COLUMNS,
    FILE_COL,
    RUN_COLUMNS,
    RUN_FILE_COLUMNS,
    file_rows_of,
)
from controller.data.synthetic import Segment, build_cycle
from controller.jsonsafe import json_safe
from controller.procedures.experiments import Experiment, experiment_cycle
from controller.sim.procedures import run_experiment
from controller.sim.run import simulate
from server.reports.record import CriterionResult, FloatArray, RunRecord

WINDOWS_S = ((0.5, 1.0), (2.0, 2.5), (3.2, 3.8))
"""Table 3 style windows inside :func:`short_cycle`: flat, 8 deg, 12 deg."""


def short_cycle(name: str = "short") -> Cycle:
    """4 s at 500 Hz: flat at 10 km/h, up 8 deg accelerating to 20 km/h, 12 deg at 15 km/h."""
    return build_cycle(
        name,
        [Segment(1.0, 10.0, 0.0), Segment(1.5, 20.0, 8.0, 1.0), Segment(1.5, 15.0, 12.0, 0.5)],
        v0_kmh=10.0,
    )


def run_file_rows(rows: FloatArray) -> FloatArray:
    """Simulation rows (``SIM_COLUMNS``) in the run file's layout (``RUN_FILE_COLUMNS``),
    with the worker's extra columns: k, run_state 1, drive statuses 0, drive speeds the true
    ones."""
    n = rows.shape[0]
    out = file_rows_of(rows)
    out[:, FILE_COL["k"]] = np.arange(n, dtype=np.float64)
    out[:, FILE_COL["run_state"]] = 1.0
    out[:, FILE_COL["drive_status_l"]] = 0.0
    out[:, FILE_COL["drive_status_r"]] = 0.0
    out[:, FILE_COL["omega_drive_l_rad_s"]] = rows[:, COL["omega_act_l_rad_s"]]
    out[:, FILE_COL["omega_drive_r_rad_s"]] = rows[:, COL["omega_act_r_rad_s"]]
    return out


LEGACY_COLUMNS = RUN_FILE_COLUMNS[: len(RUN_COLUMNS) + len(EXTRA_COLUMNS)]
"""The 34 columns of a run stored before the vehicle columns."""


def legacy_record(record: RunRecord, data: FloatArray, block: int = 500) -> RunRecord:
    """``record`` as a run stored before the vehicle columns: its first 34 columns, and a
    summary without the terrain statistics."""
    old = {"terrain", "traction_limited_s"}
    return dataclasses.replace(
        record,
        summary={k: v for k, v in record.summary.items() if k not in old},
        columns=LEGACY_COLUMNS,
        chunks=chunk_source(data[:, : len(LEGACY_COLUMNS)], block),
    )


def chunk_source(data: FloatArray, block: int) -> Any:
    """A re-iterable chunk source over ``data`` in blocks of ``block`` rows."""

    def chunks() -> Iterator[FloatArray]:
        for i in range(0, data.shape[0], block):
            yield data[i : i + block]

    return chunks


def meta_for(
    run_id: str,
    profile: VehicleProfile,
    bench: BenchConfig,
    cycle: Cycle,
    samples: int,
    **extra: Any,
) -> dict[str, Any]:
    meta: dict[str, Any] = {
        "run_id": run_id,
        "state": "completed",
        "reason": None,
        "detail": "",
        "bench_name": bench.name,
        "pace": "fast",
        "controller": "speed-tracking",
        "profile_name": profile.name,
        "profile_version": 3,
        "cycle_name": cycle.name,
        "cycle_sha256": "ab" * 32,
        "seed": bench.seed,
        "server_software_version": "0.1.0",
        "worker_software_version": "0.1.0-worker",
        "created_at": "2026-01-02T03:04:05Z",
        "started_at": "2026-01-02T03:04:06Z",
        "ended_at": "2026-01-02T03:04:10Z",
        "samples": samples,
        "schedule_name": None,
        "group_name": None,
        "repetition": None,
    }
    meta.update(extra)
    return meta


def mu_criterion(summary: dict[str, Any], threshold: float = 0.99) -> CriterionResult:
    value = summary.get("mu", {}).get("filtered", {}).get("within_2pct")
    return CriterionResult(
        metric="mu.filtered.within_2pct",
        op=">=",
        threshold=threshold,
        value=value,
        passed=value is not None and value >= threshold,
        label="filtered µ within ±2 %",
    )


def simulated_record(
    profile: VehicleProfile,
    bench: BenchConfig,
    cycle: Cycle | None = None,
    *,
    run_id: str = "run-0001",
    block: int = 500,
    threshold: float = 0.99,
    **meta: Any,
) -> tuple[RunRecord, FloatArray]:
    """A completed run's record from a batch simulation, and its run-file rows."""
    cycle = cycle or short_cycle()
    sim = simulate(profile, bench, cycle, "speed-tracking", keep_rows=True)
    assert sim.rows is not None
    data = run_file_rows(sim.rows)
    summary = json_safe(summarise(sim, WINDOWS_S))
    record = RunRecord(
        meta=meta_for(run_id, profile, bench, cycle, data.shape[0], **meta),
        profile=profile.model_dump(mode="json"),
        bench=bench.model_dump(mode="json"),
        summary=summary,
        columns=RUN_FILE_COLUMNS,
        chunks=chunk_source(data, block),
        loop_stats={"ticks": data.shape[0], "overruns": 0, "period_error_p99_us": 12.5},
        alarms=[],
        criteria=[mu_criterion(summary, threshold)],
    )
    return record, data


def experiment_record(
    profile: VehicleProfile,
    bench: BenchConfig,
    experiment: Experiment,
    *,
    run_id: str = "run-experiment-0001",
    block: int = 500,
) -> tuple[RunRecord, FloatArray]:
    """A completed open-loop experiment's run on the simulated ``bench`` (its true plant,
    from rest) as the worker records it: the command sent, the dynamometers' reported
    torque and the speed sensors in their run-file columns; the load-emulation columns
    NaN (there is none); no criteria and no analysis."""
    rec = run_experiment(bench, experiment)
    n = rec.command_nm.shape[0]
    data = np.full((n, len(RUN_FILE_COLUMNS)), np.nan)
    index = {name: i for i, name in enumerate(RUN_FILE_COLUMNS)}
    data[:, index["t_s"]] = np.arange(n) * rec.sample_time_s
    data[:, index["slope_deg"]] = 0.0
    for quantity, values in (
        ("T_D_cmd_{}_Nm", rec.command_nm),
        ("T_D_{}_Nm", rec.reported_nm),
        ("omega_meas_{}_rad_s", rec.speed_rad_s),
    ):
        for j, side in enumerate("lr"):
            data[:, index[quantity.format(side)]] = values[:, j]
    data[:, index["k"]] = np.arange(n)
    data[:, index["run_state"]] = 1.0
    cycle = experiment_cycle(experiment, bench.sample_rate_hz)
    record = RunRecord(
        meta=meta_for(run_id, profile, bench, cycle, n, pace="realtime", open_loop=experiment.name),
        profile=profile.model_dump(mode="json"),
        bench=bench.model_dump(mode="json"),
        summary={},
        columns=RUN_FILE_COLUMNS,
        chunks=chunk_source(data, block),
        loop_stats={"ticks": n, "overruns": 0, "period_error_p99_us": 12.5},
    )
    return record, data
