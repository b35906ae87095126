"""Section 6.2 replay of a stored run: what validate_model computes, from chunks."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from controller.data.bench import BenchConfig
from controller.data.profile import VehicleProfile
from controller.data.rundata import COL
from controller.sim.validation import validate_model
from server.reports.record import FloatArray, RunRecord
from server.reports.validation import validate_run
from tests.server.reports.builders import chunk_source


def test_equals_validate_model_on_the_measured_columns(
    p30: VehicleProfile, combined_bench: BenchConfig, combined_run: tuple[RunRecord, FloatArray]
) -> None:
    record, data = combined_run
    got = validate_run(p30, combined_bench, record.chunks, record.columns)
    direct = validate_model(
        p30,
        combined_bench,
        data[:, COL["t_s"]],
        data[:, COL["slope_deg"]],
        data[:, [COL["T_d_meas_l_Nm"], COL["T_d_meas_r_Nm"]]],
        data[:, [COL["omega_meas_l_rad_s"], COL["omega_meas_r_rad_s"]]],
    )
    assert got.as_dict() == direct.as_dict()
    np.testing.assert_array_equal(got.simulated_rad_s, direct.simulated_rad_s)
    np.testing.assert_array_equal(got.recorded_rad_s, direct.recorded_rad_s)
    np.testing.assert_array_equal(got.t_s, direct.t_s)


def test_ideal_bench_replays_nearly_exactly(
    p30: VehicleProfile, ideal_bench: BenchConfig, ideal_run: tuple[RunRecord, FloatArray]
) -> None:
    """The only difference left on the ideal bench is the replay's zero-order hold of the
    drive torque (the run's motor torque moves within each sample): about 3e-4 rad/s, the
    level the README states for replaying the reference simulation."""
    record, data = ideal_run
    v = validate_run(p30, ideal_bench, record.chunks, record.columns)
    assert v.status == "completed"
    assert v.t_s.shape[0] == data.shape[0]
    for fit in (v.left, v.right):
        assert fit.rmse_rad_s < 1e-3
        assert fit.nrmse < 1e-4  # of a speed range of about 9 rad/s
        assert fit.rmse_kmh == pytest.approx(fit.rmse_rad_s * 0.286 * 3.6)


def test_non_idealities_show_as_a_larger_error(
    p30: VehicleProfile,
    ideal_bench: BenchConfig,
    combined_bench: BenchConfig,
    ideal_run: tuple[RunRecord, FloatArray],
    combined_run: tuple[RunRecord, FloatArray],
) -> None:
    """On the bench with torque-sensor noise, friction and an inertia error, the measured
    torques are not the true ones and the replay's noise differs from the run's."""
    ideal = validate_run(p30, ideal_bench, ideal_run[0].chunks, ideal_run[0].columns)
    noisy = validate_run(p30, combined_bench, combined_run[0].chunks, combined_run[0].columns)
    for a, b in ((ideal.left, noisy.left), (ideal.right, noisy.right)):
        assert b.rmse_rad_s > 3 * a.rmse_rad_s
        assert b.max_abs_rad_s > a.max_abs_rad_s


def test_reads_columns_by_name(
    p30: VehicleProfile, combined_bench: BenchConfig, combined_run: tuple[RunRecord, FloatArray]
) -> None:
    record, data = combined_run
    order = list(reversed(range(data.shape[1])))
    columns = tuple(record.columns[i] for i in order)
    a = validate_run(p30, combined_bench, chunk_source(data[:, order], 333), columns)
    b = validate_run(p30, combined_bench, record.chunks, record.columns)
    assert a.as_dict() == b.as_dict()


def test_fewer_than_two_samples(
    p30: VehicleProfile, combined_bench: BenchConfig, combined_run: tuple[RunRecord, FloatArray]
) -> None:
    record, data = combined_run
    with pytest.raises(ValueError, match=r"at least 2 samples.*has 1"):
        validate_run(p30, combined_bench, chunk_source(data[:1], 10), record.columns)
    with pytest.raises(ValueError, match="has 0"):
        validate_run(p30, combined_bench, chunk_source(data[:0], 10), record.columns)


def test_missing_column(
    p30: VehicleProfile, combined_bench: BenchConfig, combined_run: tuple[RunRecord, FloatArray]
) -> None:
    record, _ = combined_run
    renamed = dataclasses.replace(
        record, columns=tuple("x" if c == "T_d_meas_r_Nm" else c for c in record.columns)
    )
    with pytest.raises(ValueError, match="no column T_d_meas_r_Nm"):
        validate_run(p30, combined_bench, renamed.chunks, renamed.columns)


def test_skipped_deadlines_are_held_through_and_only_recorded_rows_compared(
    p30: VehicleProfile, ideal_bench: BenchConfig, ideal_run: tuple[RunRecord, FloatArray]
) -> None:
    """A deadline the realtime loop skipped leaves no row: its time step is 2 or more whole
    periods. Here one gap of 1 period and one of 3: 4 samples held, the rest compared."""
    record, data = ideal_run
    gone = [100, 1500, 1501, 1502]
    kept = np.delete(data, gone, axis=0)
    v = validate_run(p30, ideal_bench, chunk_source(kept, 777), record.columns)
    assert v.status == "completed"
    assert v.held_samples == 4
    assert v.as_dict()["held_samples"] == 4
    np.testing.assert_array_equal(v.t_s, kept[:, COL["t_s"]])
    speeds = [COL["omega_meas_l_rad_s"], COL["omega_meas_r_rad_s"]]
    np.testing.assert_array_equal(v.recorded_rad_s, kept[:, speeds])
    # holding the drive torque 2-6 ms barely moves a 30 t vehicle's speed
    for fit in (v.left, v.right):
        assert fit.rmse_rad_s < 1e-3


def test_a_step_that_is_not_whole_periods_is_refused(
    p30: VehicleProfile, combined_bench: BenchConfig, combined_run: tuple[RunRecord, FloatArray]
) -> None:
    record, data = combined_run
    shifted = data.copy()
    shifted[500:, COL["t_s"]] += 0.001  # a step of 1.5 periods; row 502 counts the header
    with pytest.raises(ValueError, match=r"t_s: row 502: irregular time step 0.003 s"):
        validate_run(p30, combined_bench, chunk_source(shifted, 333), record.columns)
