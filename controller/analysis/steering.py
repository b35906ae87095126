"""The ``steering`` part of a run's summary: how the bench turned (docs/physics.md §16.6).

Over the samples where the cycle turns (``curvature_1_m`` non-zero), from the bench speeds
``omega_act_l/r`` (the speed sensors' readings on a bench): the vehicle speed
v = R (omega_l + omega_r) / 2 and the yaw rate Omega = R (omega_r - omega_l) / B; the mean
turning radius is that of the mean motion, mean |v| / mean |Omega| (exact in a steady turn,
0 in a pivot turn, and not thrown by the near-straight samples of a lane change), the target
one likewise from the cycle, mean |v_target| / mean |v_target kappa|; and the drive torques
``T_d_l/r`` of the outer side (the right one in a left turn) and of the inner side.
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

from controller.data.rundata import COL

FloatArray = npt.NDArray[np.float64]


class SteeringAccumulator:
    """Sums behind the ``steering`` summary, chunk by chunk. ``tread_m`` None: the profile
    has no steering section, and a run of it never turns."""

    def __init__(self, radius_m: float, tread_m: float | None) -> None:
        self.radius_m, self.tread_m = radius_m, tread_m
        self.n = 0
        self.sums = np.zeros(4)  # |Omega|, |v|, |v_target|, |v_target kappa|
        self.outer_peak = -math.inf
        self.inner_peak = 0.0  # signed, largest magnitude

    def add(self, rows: FloatArray) -> None:
        if self.tread_m is None or rows.shape[0] == 0:
            return
        kappa = rows[:, COL["curvature_1_m"]]
        turning = np.nan_to_num(kappa) != 0.0
        if not turning.any():
            return
        rows, kappa = rows[turning], kappa[turning]
        left = rows[:, COL["omega_act_l_rad_s"]]
        right = rows[:, COL["omega_act_r_rad_s"]]
        speed = self.radius_m * (left + right) / 2.0
        yaw = np.abs(self.radius_m * (right - left) / self.tread_m)
        self.n += int(rows.shape[0])
        target = np.abs(rows[:, COL["v_target_kmh"]]) / 3.6
        self.sums += (yaw.sum(), np.abs(speed).sum(), target.sum(), (target * np.abs(kappa)).sum())
        torque_l, torque_r = rows[:, COL["T_d_l_Nm"]], rows[:, COL["T_d_r_Nm"]]
        outer = np.where(kappa > 0, torque_r, torque_l)
        inner = np.where(kappa > 0, torque_l, torque_r)
        self.outer_peak = max(self.outer_peak, float(np.nanmax(outer)))
        at = int(np.nanargmax(np.abs(inner)))
        if abs(inner[at]) > abs(self.inner_peak):
            self.inner_peak = float(inner[at])

    def result(self) -> dict[str, float | int | None]:
        """Turning samples and time share; mean |Omega| (rad/s); mean turning radius from the
        bench speeds and mean target radius 1 / |kappa| (m); peak outer and inner drive
        torque (N m, the inner one signed: negative where it brakes). None where no sample
        turned."""
        if self.n == 0:
            return {
                "turning_samples": 0,
                "mean_yaw_rate_rad_s": None,
                "mean_turning_radius_m": None,
                "mean_target_radius_m": None,
                "peak_outer_torque_nm": None,
                "peak_inner_torque_nm": None,
            }
        yaw, speed, target, target_yaw = (float(v) for v in self.sums)
        return {
            "turning_samples": self.n,
            "mean_yaw_rate_rad_s": yaw / self.n,
            "mean_turning_radius_m": speed / yaw if yaw > 0 else None,
            "mean_target_radius_m": target / target_yaw if target_yaw > 0 else None,
            "peak_outer_torque_nm": self.outer_peak,
            "peak_inner_torque_nm": self.inner_peak,
        }
