"""Records the report tests share: simulated once per session (a few seconds at 500 Hz)."""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import pytest

from controller.data.bench import BenchConfig
from controller.data.builtin import load_bench, load_profile
from controller.data.profile import VehicleProfile
from controller.data.rundata import RUN_FILE_COLUMNS
from server.reports.record import CriterionResult, FloatArray, RunRecord
from tests.server.reports.builders import meta_for, short_cycle, simulated_record


@pytest.fixture(scope="session")
def p30() -> VehicleProfile:
    return load_profile("30t")


@pytest.fixture(scope="session")
def combined_bench() -> BenchConfig:
    return load_bench("combined")


@pytest.fixture(scope="session")
def ideal_bench() -> BenchConfig:
    return load_bench("paper")


@pytest.fixture(scope="session")
def combined_run(p30: VehicleProfile, combined_bench: BenchConfig) -> tuple[RunRecord, FloatArray]:
    """30 t on the bench with non-idealities: noise makes raw mu scatter, criteria fail."""
    return simulated_record(p30, combined_bench, run_id="run-combined-0001")


@pytest.fixture(scope="session")
def ideal_run(p30: VehicleProfile, ideal_bench: BenchConfig) -> tuple[RunRecord, FloatArray]:
    """30 t on the ideal ``paper`` bench: its criterion (filtered mu within 2 %) passes."""
    return simulated_record(p30, ideal_bench, run_id="run-ideal-0001", threshold=0.5)


@pytest.fixture(scope="session")
def failed_run(p30: VehicleProfile, combined_bench: BenchConfig) -> RunRecord:
    """A run that failed before it started: empty summary, no samples, a failed criterion."""

    def no_chunks() -> Iterator[FloatArray]:
        return iter([np.zeros((0, len(RUN_FILE_COLUMNS)))])

    meta = meta_for(
        "run-failed-0001",
        p30,
        combined_bench,
        short_cycle(),
        0,
        state="failed",
        reason="worker_lost",
        detail="the worker disconnected before the run started <no data> & no summary",
        started_at=None,
        ended_at=None,
    )
    return RunRecord(
        meta=meta,
        profile=p30.model_dump(mode="json"),
        bench=combined_bench.model_dump(mode="json"),
        summary={},
        columns=RUN_FILE_COLUMNS,
        chunks=no_chunks,
        criteria=[
            CriterionResult("mu.filtered.within_2pct", ">=", 0.99, None, False, "filtered µ")
        ],
    )
