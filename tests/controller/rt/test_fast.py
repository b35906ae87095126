"""Pace fast's rows: the batch simulator's as a bench records them, and the stop to rest."""

from __future__ import annotations

import numpy as np

from controller.data.bench import BenchConfig
from controller.data.profile import VehicleProfile
from controller.data.rundata import (
    COL,
    EXTRA_COLUMNS,
    RUN_COLUMNS,
    RUN_FILE_COLUMNS,
    SIM_COLUMNS,
    VEHICLE_COLUMNS,
)
from controller.data.signals import R_COMMAND
from controller.hw.interface import DRIVE_OFF, DRIVE_RUNNING
from controller.hw.sim_backend import SimBackend
from controller.rt.fast import FAST_BLOCK_ROWS, bench_rows, stop_to_rest
from controller.rt.loop import SETTLE_TICKS
from controller.sim.run import BatchSimulator
from controller.vocabulary import Pace, RunStateCode
from tests.controller.rt.conftest import part_of

FILE = {name: i for i, name in enumerate(RUN_FILE_COLUMNS)}


def test_bench_rows_hold_the_sensors_readings() -> None:
    n_run = len(SIM_COLUMNS)
    raw = np.arange(3 * n_run, dtype=np.float64).reshape(3, n_run)
    before = raw.copy()
    rows = bench_rows(raw, 7)
    assert rows.shape == (3, len(RUN_FILE_COLUMNS))
    for side in "lr":
        np.testing.assert_array_equal(
            rows[:, FILE[f"omega_act_{side}_rad_s"]], before[:, FILE[f"omega_meas_{side}_rad_s"]]
        )
        np.testing.assert_array_equal(
            rows[:, FILE[f"T_d_{side}_Nm"]], before[:, FILE[f"T_d_meas_{side}_Nm"]]
        )
    for name in ("t_s", "omega_ref_rad_s", "omega_meas_l_rad_s", "T_D_cmd_r_Nm"):
        np.testing.assert_array_equal(rows[:, FILE[name]], before[:, FILE[name]])
    np.testing.assert_array_equal(rows[:, FILE["k"]], [7, 8, 9])
    assert (rows[:, FILE["run_state"]] == RunStateCode.RUNNING).all()
    assert (rows[:, [FILE["drive_status_l"], FILE["drive_status_r"]]] == DRIVE_RUNNING).all()
    for name in VEHICLE_COLUMNS:  # after every older column, as the simulator has them
        np.testing.assert_array_equal(rows[:, FILE[name]], before[:, COL[name]])
    assert RUN_FILE_COLUMNS[: len(RUN_COLUMNS) + 6] == RUN_COLUMNS + EXTRA_COLUMNS


def test_stop_to_rest_ends_in_the_safe_state(
    profile_30t: VehicleProfile, paper_bench: BenchConfig
) -> None:
    """After 1 s at 12 km/h: braking rows (stopping), then SETTLE_TICKS rows of zero torque
    with the drives off, the last one idle; one sample after another, in blocks."""
    cycle = part_of("slopes", 1.0)
    resolution = SimBackend(pace=Pace.FAST).resolution
    sim = BatchSimulator(profile_30t, paper_bench, cycle, resolution=resolution)
    k = 0
    omega_ref = (0.0, 0.0)
    while sim.running:
        raw = sim.raw_rows()
        k += raw.shape[0]
        if raw.shape[0]:
            omega_ref = (
                float(raw[-1, FILE["omega_ref_l_rad_s"]]),
                float(raw[-1, FILE["omega_ref_r_rad_s"]]),
            )
    blocks: list[np.ndarray] = []
    end, safe = stop_to_rest(
        sim, paper_bench, resolution[R_COMMAND], k, 0.0, omega_ref, False, blocks.append
    )
    assert safe
    assert all(len(block) <= FAST_BLOCK_ROWS for block in blocks)
    rows = np.concatenate(blocks)
    np.testing.assert_array_equal(rows[:, FILE["k"]], np.arange(k, end))
    state = rows[:, FILE["run_state"]]
    assert (state[:-1] == RunStateCode.STOPPING).all() and state[-1] == RunStateCode.IDLE
    settling = rows[-SETTLE_TICKS:]
    assert (settling[:, [FILE["T_D_cmd_l_Nm"], FILE["T_D_cmd_r_Nm"]]] == 0.0).all()
    assert (settling[:, [FILE["drive_status_l"], FILE["drive_status_r"]]] == DRIVE_OFF).all()
    braking = rows[:-SETTLE_TICKS]
    assert len(braking) > 0
    assert (braking[:, [FILE["drive_status_l"], FILE["drive_status_r"]]] == DRIVE_RUNNING).all()
    assert np.all(np.abs(rows[-1, [FILE["omega_act_l_rad_s"], FILE["omega_act_r_rad_s"]]]) < 0.05)
