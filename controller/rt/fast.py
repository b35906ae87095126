"""Pace fast's rows: the batch simulator's cycle as a bench records it, and the controlled
stop to rest after it, tick by tick on the simulated hardware, as the loop would record it.

:class:`~controller.rt.engine.RunEngine` runs the cycle with
:class:`~controller.sim.run.BatchSimulator` (``ddtv simulate``'s compiled step and plant) and
hands these rows to the recorder: the same run directory and telemetry as a run over the
bus, about a hundred times faster than real time.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import numpy.typing as npt

from controller.data.bench import BenchConfig
from controller.data.rundata import COL, EXTRA_COLUMNS, RUN_COLUMNS, RUN_FILE_COLUMNS
from controller.data.signals import DEMAND_ZERO, quantise
from controller.hw.interface import DRIVE_OFF, DRIVE_RUNNING, Readings
from controller.physics.plant import DYNO_TORQUE, OMEGA
from controller.rt.commands import SETTLE_TICKS
from controller.rt.phases import STATE_CODE
from controller.rt.rows import run_file_row
from controller.rt.safety import RampToRest
from controller.sim.run import BatchSimulator
from controller.vocabulary import Phase, RunStateCode

FloatArray = npt.NDArray[np.float64]

FAST_BLOCK_ROWS = 500
"""Rows per block (1 s of the run at 500 Hz; a block is a telemetry batch)."""


def bench_rows(raw: FloatArray, k0: int) -> FloatArray:
    """The batch simulator's rows ``raw`` (``SIM_COLUMNS``, samples ``k0``, ``k0 + 1``, ...)
    as a bench's run file has them (``RUN_FILE_COLUMNS``): the speed and torque columns hold
    the sensors' readings (``raw`` is changed so), then ``k``, ``run_state`` running, both
    drives running and the speed they report (the true one), then the vehicle's columns."""
    n_run = len(RUN_COLUMNS)
    rows = np.empty((raw.shape[0], len(RUN_FILE_COLUMNS)))
    rows[:, n_run + 4] = raw[:, COL["omega_act_l_rad_s"]]
    rows[:, n_run + 5] = raw[:, COL["omega_act_r_rad_s"]]
    for side in "lr":
        raw[:, COL[f"omega_act_{side}_rad_s"]] = raw[:, COL[f"omega_meas_{side}_rad_s"]]
        raw[:, COL[f"T_d_{side}_Nm"]] = raw[:, COL[f"T_d_meas_{side}_Nm"]]
    rows[:, :n_run] = raw[:, :n_run]
    rows[:, n_run] = np.arange(k0, k0 + raw.shape[0])
    rows[:, n_run + 1] = RunStateCode.RUNNING
    rows[:, n_run + 2 : n_run + 4] = DRIVE_RUNNING
    rows[:, n_run + len(EXTRA_COLUMNS) :] = raw[:, n_run:]
    return rows


def stop_to_rest(
    sim: BatchSimulator,
    bench: BenchConfig,
    command_step_nm: float,
    k0: int,
    slope_deg: float,
    omega_ref_rad_s: tuple[float, float],
    estop: bool,
    put: Callable[[FloatArray], None],
) -> tuple[int, bool]:
    """Brake both simulated shafts to rest (:class:`~controller.rt.safety.RampToRest`), settle
    with torque off, end in the safe state; the rows from sample ``k0`` on, as the loop would
    record them (``run_state`` e-stop or stopping, then idle), go to ``put`` in blocks.

    Commands are quantised to ``command_step_nm`` (the bus's torque resolution). Returns the
    next sample and whether the safe state was reached within the bench's stop timeout.
    """
    hw = sim.hardware
    h = bench.sample_time_s
    mode = np.full(2, DEMAND_ZERO, dtype=np.int64)
    value = np.zeros(2)
    state = STATE_CODE[Phase.ESTOP if estop else Phase.STOPPING]
    # from the dynamometers' present torque (about the emulation's last command)
    ramp = RampToRest(
        bench, SETTLE_TICKS, (float(hw.x[0, DYNO_TORQUE]), float(hw.x[1, DYNO_TORQUE]))
    )
    block: list[tuple[float, ...]] = []
    k = k0
    for _ in range(round(bench.safety.stop_timeout_s / h)):
        seen = hw.sense(k, mode, value)
        r = Readings(
            counter=0,
            torque_nm=(float(seen[0]), float(seen[1])),
            speed_rad_s=(float(seen[2]), float(seen[3])),
        )
        cmd, off, done = ramp.step(r)
        cmd = (quantise(cmd[0], command_step_nm), quantise(cmd[1], command_step_nm))
        reported = r._replace(
            drive_torque_nm=(float(hw.x[0, DYNO_TORQUE]), float(hw.x[1, DYNO_TORQUE])),
            drive_speed_rad_s=(float(hw.x[0, OMEGA]), float(hw.x[1, OMEGA])),
            drive_status=(DRIVE_OFF, DRIVE_OFF) if off else (DRIVE_RUNNING, DRIVE_RUNNING),
        )
        row_state = STATE_CODE[Phase.SAFE] if done else state
        block.append(
            run_file_row(
                k, k * h, slope_deg, math.nan, math.nan, omega_ref_rad_s, reported, cmd, row_state
            )
        )
        hw.actuate(k, cmd[0], cmd[1])
        k += 1
        if len(block) >= FAST_BLOCK_ROWS or done:
            put(np.array(block))
            block.clear()
        if done:
            return k, True
    if block:
        put(np.array(block))
    return k, False
