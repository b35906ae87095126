"""The loop's ring row by name, and the cycle as the loop reads it: no bus."""

from __future__ import annotations

import math

import numpy as np

from controller.data.profile import VehicleProfile
from controller.data.rundata import RUN_FILE_COLUMNS
from controller.hw.interface import DRIVE_RUNNING, Readings
from controller.rt.rows import (
    RING_COL,
    RING_COLUMNS,
    RingRow,
    RunFileRow,
    TickTiming,
    run_file_row,
)
from controller.rt.schedule import CycleSchedule
from controller.rt.stats import TIMING_COLUMNS
from controller.vocabulary import RunStateCode
from tests.controller.rt.conftest import part_of

READINGS = Readings(
    counter=3,
    torque_nm=(1000.0, 1100.0),
    speed_rad_s=(10.0, 10.5),
    drive_torque_nm=(900.0, 950.0),
    drive_speed_rad_s=(10.01, 10.49),
    drive_status=(DRIVE_RUNNING, DRIVE_RUNNING),
    rtt_ns=250_000,
)


def test_the_ring_layout_is_the_run_file_then_the_timing() -> None:
    assert (*RUN_FILE_COLUMNS, *TIMING_COLUMNS) == RING_COLUMNS
    assert len(RING_COLUMNS) == 46  # 34 columns, the vehicle's 7 (issue 20), 5 of timing
    assert RunFileRow._fields == RUN_FILE_COLUMNS
    assert TickTiming._fields == TIMING_COLUMNS
    assert [RING_COL[name] for name in RING_COLUMNS] == list(range(46))


def test_a_sample_goes_into_its_named_columns() -> None:
    row = run_file_row(
        7, 0.014, 2.0, 15.0, 0.01, (9.0, 11.0), READINGS, (1200.0, 1300.0), RunStateCode.RUNNING
    )
    values = dict(zip(RUN_FILE_COLUMNS, row, strict=True))
    assert values["k"] == 7 and values["t_s"] == 0.014 and values["run_state"] == 1
    assert values["slope_deg"] == 2.0 and values["v_target_kmh"] == 15.0
    assert values["curvature_1_m"] == 0.01
    assert values["omega_ref_rad_s"] == 10.0  # the sides' mean
    assert (values["omega_ref_l_rad_s"], values["omega_ref_r_rad_s"]) == (9.0, 11.0)
    for name in ("omega_act", "omega_meas"):  # on a bench: the sensors' readings
        assert (values[f"{name}_l_rad_s"], values[f"{name}_r_rad_s"]) == (10.0, 10.5)
    for name in ("T_d", "T_d_meas"):
        assert (values[f"{name}_l_Nm"], values[f"{name}_r_Nm"]) == (1000.0, 1100.0)
    assert (values["T_D_cmd_l_Nm"], values["T_D_cmd_r_Nm"]) == (1200.0, 1300.0)
    assert (values["T_D_l_Nm"], values["T_D_r_Nm"]) == (900.0, 950.0)
    assert (values["drive_status_l"], values["drive_status_r"]) == (DRIVE_RUNNING,) * 2
    assert (values["omega_drive_l_rad_s"], values["omega_drive_r_rad_s"]) == (10.01, 10.49)
    recorders = ("T_ref_total_Nm", "T_act_total_Nm", "mu_pct", "T_ref_l_Nm", "mu_r_pct")
    assert all(math.isnan(values[name]) for name in recorders)  # the recorder's columns


def test_a_sample_without_readings_has_no_sensor_columns() -> None:
    row = run_file_row(0, 0.0, 0.0, math.nan, math.nan, (0.0, 0.0), None, (0.0, 0.0), 3)
    assert math.isnan(row.omega_meas_l_rad_s) and math.isnan(row.T_D_r_Nm)
    assert math.isnan(row.drive_status_l) and row.run_state == 3


def test_the_row_buffer_fills_by_name(profile_30t: VehicleProfile) -> None:
    schedule = CycleSchedule(profile_30t, part_of("straight", 1.0))
    row = RingRow(schedule, 0.002)
    row.put_sample(-3, READINGS, (9.0, 9.0), (1.0, 2.0), RunStateCode.SPIN_UP)
    timing = TickTiming(
        period_error_ns=12.0, compute_ns=34.0, can_rtt_ns=56.0, overrun=1.0, skipped=2.0
    )
    row.put_timing(timing)
    values = row.values
    assert values[RING_COL["k"]] == -3 and values[RING_COL["t_s"]] == -0.006
    assert values[RING_COL["slope_deg"]] == schedule.slope_deg[0]
    # the cycle's targets only in a running row
    assert math.isnan(values[RING_COL["v_target_kmh"]])
    for name, value in timing._asdict().items():
        assert values[RING_COL[name]] == value
    row.put_sample(5, READINGS, (9.0, 9.0), (1.0, 2.0), RunStateCode.RUNNING)
    assert values[RING_COL["v_target_kmh"]] == schedule.v_target_kmh[5]  # type: ignore[index]
    assert values[RING_COL["curvature_1_m"]] == 0.0
    row.put_timing(None)
    assert np.isnan(values[len(RUN_FILE_COLUMNS) :]).all()


def test_a_sample_after_skipped_deadlines_is_timed_on_the_bench_clock(
    profile_30t: VehicleProfile,
) -> None:
    row = RingRow(CycleSchedule(profile_30t, part_of("straight", 1.0)), 0.002)
    row.late_ticks = 3
    row.put_sample(10, READINGS, (9.0, 9.0), (1.0, 2.0), RunStateCode.RUNNING)
    assert row.values[RING_COL["t_s"]] == (10 + 3) * 0.002
    row.put_sample(0, READINGS, (9.0, 9.0), (1.0, 2.0), RunStateCode.RUNNING)
    assert row.values[RING_COL["t_s"]] == 0.0  # the cycle's clock starts at its first sample
    row.put_sample(-2, READINGS, (9.0, 9.0), (1.0, 2.0), RunStateCode.SPIN_UP)
    assert row.values[RING_COL["t_s"]] == -0.004
