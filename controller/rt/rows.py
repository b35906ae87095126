"""The loop's ring row by name: a tick as the run file records it, then the tick's timing.

The row ring (:mod:`controller.rt.ring`) holds float64 rows of :data:`RING_COLUMNS`: the
run file's columns (``RUN_FILE_COLUMNS``, a public format: the run file, telemetry, the
server's store), then the tick's timing (``TIMING_COLUMNS``, the worker's
:class:`~controller.rt.stats.LoopStats`). The loop fills them by name: a
:class:`RunFileRow` and a :class:`TickTiming` are built with keywords, and their fields are
the columns, in the columns' order (checked when this module loads).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
import numpy.typing as npt

from controller.data.rundata import RUN_FILE_COLUMNS
from controller.hw.interface import Readings
from controller.rt.hull import NO_VEHICLE, Vehicle
from controller.rt.schedule import CycleSchedule
from controller.rt.stats import TIMING_COLUMNS
from controller.vocabulary import RunStateCode

__all__ = ["RING_COL", "RING_COLUMNS", "RingRow", "RunFileRow", "TickTiming", "run_file_row"]

FloatArray = npt.NDArray[np.float64]
Pair = tuple[float, float]

RING_COLUMNS = (*RUN_FILE_COLUMNS, *TIMING_COLUMNS)
"""A ring row: the run file's columns, then the tick's timing (the worker's LoopStats)."""
RING_COL = {name: i for i, name in enumerate(RING_COLUMNS)}
"""Ring column index by name."""


class RunFileRow(NamedTuple):
    """A sample as the run file records it: one field per column of ``RUN_FILE_COLUMNS``
    (same names, same order); the columns' units are in their names."""

    t_s: float
    slope_deg: float
    v_target_kmh: float
    omega_ref_rad_s: float
    omega_act_l_rad_s: float
    omega_act_r_rad_s: float
    omega_meas_l_rad_s: float
    omega_meas_r_rad_s: float
    T_d_l_Nm: float
    T_d_r_Nm: float
    T_d_meas_l_Nm: float
    T_d_meas_r_Nm: float
    T_D_cmd_l_Nm: float
    T_D_cmd_r_Nm: float
    T_D_l_Nm: float
    T_D_r_Nm: float
    T_ref_total_Nm: float
    T_act_total_Nm: float
    mu_pct: float
    curvature_1_m: float
    omega_ref_l_rad_s: float
    omega_ref_r_rad_s: float
    T_ref_l_Nm: float
    T_ref_r_Nm: float
    T_act_l_Nm: float
    T_act_r_Nm: float
    mu_l_pct: float
    mu_r_pct: float
    k: float
    run_state: float
    drive_status_l: float
    drive_status_r: float
    omega_drive_l_rad_s: float
    omega_drive_r_rad_s: float
    v_vehicle_kmh: float
    s_m: float
    slip_l: float
    slip_r: float
    thrust_l_N: float
    thrust_r_N: float
    terrain: float


class TickTiming(NamedTuple):
    """A tick's timing, one field per column of ``TIMING_COLUMNS`` (same names, same order):
    ns, ns, ns (NaN: no round trip measured), 0 or 1, ticks skipped."""

    period_error_ns: float
    compute_ns: float
    can_rtt_ns: float
    overrun: float
    skipped: float


if RunFileRow._fields + TickTiming._fields != RING_COLUMNS:  # pragma: no cover
    raise ImportError("RunFileRow and TickTiming must have the ring's columns, in their order")

_N_FILE = len(RUN_FILE_COLUMNS)
_NAN = math.nan


def _readings(r: Readings | None) -> tuple[float, ...]:
    """What a bench's row holds of its readings ``r`` (NaN: none yet): the torque sensors'
    T_d l/r and the speed sensors' omega l/r (the speed and torque columns), the drives'
    reported torque T_D l/r, their reported speed and their status."""
    if r is None:
        return (_NAN,) * 10
    (tl, tr), (wl, wr) = r.torque_nm, r.speed_rad_s
    (dl, dr), (vl, vr) = r.drive_torque_nm, r.drive_speed_rad_s
    return tl, tr, wl, wr, dl, dr, vl, vr, float(r.drive_status[0]), float(r.drive_status[1])


def run_file_row(
    k: int,
    t_s: float,
    slope_deg: float,
    v_target_kmh: float,
    curvature_1_m: float,
    omega_ref_rad_s: Pair,
    r: Readings | None,
    cmd_nm: Pair,
    state: int,
    vehicle: Vehicle = NO_VEHICLE,
) -> RunFileRow:
    """Sample k as the run file records it (``RUN_FILE_COLUMNS``; the load columns are the
    recorder's, NaN here; :func:`_readings`); ``omega_ref_rad_s``: each side's reference."""
    tl, tr, wl, wr, dl, dr, vl, vr, sl, sr = _readings(r)
    ref_l, ref_r = omega_ref_rad_s
    nan = _NAN
    return RunFileRow(
        t_s=t_s,
        slope_deg=slope_deg,
        v_target_kmh=v_target_kmh,
        omega_ref_rad_s=0.5 * (ref_l + ref_r),
        omega_act_l_rad_s=wl,
        omega_act_r_rad_s=wr,
        omega_meas_l_rad_s=wl,
        omega_meas_r_rad_s=wr,
        T_d_l_Nm=tl,
        T_d_r_Nm=tr,
        T_d_meas_l_Nm=tl,
        T_d_meas_r_Nm=tr,
        T_D_cmd_l_Nm=cmd_nm[0],
        T_D_cmd_r_Nm=cmd_nm[1],
        T_D_l_Nm=dl,
        T_D_r_Nm=dr,
        T_ref_total_Nm=nan,
        T_act_total_Nm=nan,
        mu_pct=nan,
        curvature_1_m=curvature_1_m,
        omega_ref_l_rad_s=ref_l,
        omega_ref_r_rad_s=ref_r,
        T_ref_l_Nm=nan,
        T_ref_r_Nm=nan,
        T_act_l_Nm=nan,
        T_act_r_Nm=nan,
        mu_l_pct=nan,
        mu_r_pct=nan,
        k=k,
        run_state=int(state),
        drive_status_l=sl,
        drive_status_r=sr,
        omega_drive_l_rad_s=vl,
        omega_drive_r_rad_s=vr,
        v_vehicle_kmh=vehicle[0],
        s_m=vehicle[1],
        slip_l=vehicle[2],
        slip_r=vehicle[3],
        thrust_l_N=vehicle[4],
        thrust_r_N=vehicle[5],
        terrain=vehicle[6],
    )


class RingRow:
    """The loop's row buffer: a sample of ``schedule``'s cycle (:meth:`put_sample`) and its
    tick's timing (:meth:`put_timing`) into one float64 row of :data:`RING_COLUMNS`
    (:attr:`values`, what the ring takes); ``h`` the sample time (s).

    A sample's ``t_s`` is its time on the bench's clock: ``(k + late_ticks) h`` from the
    cycle's first sample, where :attr:`late_ticks` counts the deadlines the realtime pacer
    skipped since then (none at pace fast or lockstep, so there ``t_s`` is ``k h``). After
    a skip, a row stands for more than one period of the bench's time, and a fit over time
    (a coastdown's slope) needs that time, not the row's index."""

    def __init__(self, schedule: CycleSchedule, h: float) -> None:
        self.schedule = schedule
        self.h = h
        self.values: FloatArray = np.full(len(RING_COLUMNS), math.nan)
        self.late_ticks = 0
        """Deadlines skipped since the cycle's first sample (the loop counts them)."""

    def time_s(self, k: int) -> float:
        """Sample ``k``'s time (s) on the bench's clock: ``(k + late_ticks) h``, ``k h`` up
        to the cycle's first sample."""
        return (k + self.late_ticks) * self.h if k > 0 else k * self.h

    def put_sample(
        self,
        k: int,
        r: Readings | None,
        omega_ref_rad_s: Pair,
        cmd_nm: Pair,
        state: RunStateCode,
        vehicle: Vehicle = NO_VEHICLE,
        course: tuple[float, float, float] | None = None,
    ) -> None:
        """Sample ``k`` (negative in the spin-up) with the readings ``r``, each side's
        reference speed, the commands sent and the row's run state; the cycle's target
        columns only in a running row. ``vehicle``: the emulated vehicle's columns;
        ``course``: a course's (slope deg, target km/h, curvature) in place of the cycle's."""
        schedule = self.schedule
        i = schedule.index(k)
        if course is not None:  # a course's values at the hull's distance
            slope, v_target, curvature = course
        else:
            v_target, curvature = schedule.row_targets(i, state == RunStateCode.RUNNING)
            slope = schedule.slope_deg[i]
        row = run_file_row(
            k,
            self.time_s(k),
            slope,
            v_target,
            curvature,
            omega_ref_rad_s,
            r,
            cmd_nm,
            state,
            vehicle,
        )
        self.values[:_N_FILE] = row

    def put_timing(self, timing: TickTiming | None) -> None:
        """The tick's timing; None: not measured (the emergency shutdown's samples)."""
        self.values[_N_FILE:] = timing if timing is not None else math.nan
