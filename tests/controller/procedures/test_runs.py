"""The procedures against their one runner interface, with runners that need no bench."""

from __future__ import annotations

import math

import numpy as np
import pytest

from controller.data.builtin import load_bench, load_profile
from controller.data.cycle import Cycle
from controller.data.rundata import COL, RUN_COLUMNS
from controller.procedures.experiments import EXPERIMENTS, Experiment, ExperimentRecord
from controller.procedures.identification import identify
from controller.procedures.runs import (
    DRIVE_SPEED,
    CheckNotMeasuredError,
    LoopTally,
    ProcedureStoppedError,
    cycle_samples,
)
from controller.procedures.verification import verify
from controller.vocabulary import RunStateCode

FloatArray = np.typing.NDArray[np.float64]


class StoppingRuns:
    """A runner whose cycles give nothing to measure and whose experiment ``stop_at`` (from
    1) does not complete."""

    speed_reference = DRIVE_SPEED

    def __init__(self, stop_at: int, safe_state: bool = True) -> None:
        self.stop_at, self.safe_state = stop_at, safe_state
        self.asked: list[str] = []
        self.loop = LoopTally()

    def experiment(self, experiment: Experiment) -> ExperimentRecord:
        self.asked.append(experiment.name)
        if len(self.asked) >= self.stop_at:
            raise ProcedureStoppedError(f"{experiment.name}: e-stop", self.safe_state)
        n = experiment.commands_nm(500.0).shape[0]
        zeros = np.zeros((n, 2))
        return ExperimentRecord(experiment.name, "", zeros, zeros, zeros, 0.002)

    def cycle(self, label: str, cycle: Cycle, initial_speed_kmh: float | None) -> FloatArray:
        raise CheckNotMeasuredError(f"{label}: nothing measured")


def test_identify_asks_its_runner_for_each_experiment_and_passes_a_stop_through() -> None:
    runs = StoppingRuns(stop_at=2)
    seen: list[tuple[int, int, str]] = []
    with pytest.raises(ProcedureStoppedError, match="e-stop"):
        identify(load_bench("paper"), runs, lambda i, n, e: seen.append((i, n, e.name)))
    assert runs.asked == [e.name for e in EXPERIMENTS]
    assert seen == [(i + 1, len(EXPERIMENTS), e.name) for i, e in enumerate(EXPERIMENTS)]


def test_a_stopped_verification_marks_the_rest_not_measured() -> None:
    runs = StoppingRuns(stop_at=1, safe_state=False)
    doc = verify(load_profile("20t"), load_bench("paper"), runs)
    names = [c["name"] for c in doc["checks"]]
    assert names[0] == "speed accuracy" and len(names) == 7
    speed, response, *rest = doc["checks"]
    assert speed["detail"] == "not measured: speed: nothing measured"
    assert response["detail"] == "not measured: response: e-stop"
    assert all(c["detail"].startswith("not measured: the verification stopped") for c in rest)
    assert doc["passed"] is False and doc["safe_state"] is False
    assert doc["stopped"] == "response: e-stop"
    assert runs.asked == ["response"]  # nothing ran after the stop


def test_cycle_samples_keeps_the_running_rows_with_the_drive_speeds_as_reference() -> None:
    columns = [*RUN_COLUMNS[:3], "run_state", "omega_drive_l_rad_s", "omega_drive_r_rad_s"]
    rows = np.array(
        [
            [0.0, 1.0, 2.0, RunStateCode.SPIN_UP, 5.0, 6.0],
            [0.002, 1.5, 2.5, RunStateCode.RUNNING, 7.0, 8.0],
        ]
    )
    out = cycle_samples(rows, columns)
    assert out.shape == (1, len(RUN_COLUMNS))
    assert out[0, :3].tolist() == [0.002, 1.5, 2.5]
    assert out[0, COL["omega_act_l_rad_s"]] == 7.0
    assert out[0, COL["omega_act_r_rad_s"]] == 8.0
    assert math.isnan(out[0, COL["omega_meas_l_rad_s"]])


def test_a_record_with_skipped_deadlines_is_put_back_on_the_bench_grid() -> None:
    """Rows at t = 0, h, 3h, 4h, ... (a deadline skipped after the second): the record has
    a sample per period; in the gap the command sent at h is held and the measured columns
    are interpolated between their neighbours."""
    experiment = EXPERIMENTS[0]
    h = 0.002
    n = experiment.commands_nm(1.0 / h).shape[0]
    columns = [
        "t_s",
        "T_D_cmd_l_Nm",
        "T_D_cmd_r_Nm",
        "T_D_l_Nm",
        "T_D_r_Nm",
        "omega_meas_l_rad_s",
        "omega_meas_r_rad_s",
    ]
    i = np.arange(n, dtype=np.float64)
    period = np.where(i >= 2, i + 1, i)
    rows = np.stack([period * h, i, -i, 10 * i, -10 * i, 100 * i, -100 * i], axis=1)
    record = ExperimentRecord.from_run_rows(experiment, rows, columns, h)
    assert record.command_nm.shape == (n + 1, 2)
    np.testing.assert_array_equal(record.command_nm[:4, 0], [0.0, 1.0, 1.0, 2.0])
    np.testing.assert_array_equal(record.reported_nm[:4, 1], [0.0, -10.0, -15.0, -20.0])
    np.testing.assert_array_equal(record.speed_rad_s[:4, 0], [0.0, 100.0, 150.0, 200.0])
    np.testing.assert_array_equal(record.speed_rad_s[-1], [100.0 * (n - 1), -100.0 * (n - 1)])
    on_grid = rows.copy()
    on_grid[:, 0] = i * h
    same = ExperimentRecord.from_run_rows(experiment, on_grid, columns, h)
    np.testing.assert_array_equal(same.command_nm, rows[:, 1:3])
