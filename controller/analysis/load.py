"""Reference and actual load torque, eqs. (24)-(25), docs/physics.md §9.1-§9.2.

    T_ref = T_R(omega_t, theta) + J_total d(omega_t)/dt        eq. (24), at the bench speed
    T_act = T_d^l + T_d^r                                       eq. (25), torque sensors

Eq. (24) printed with the reference-model speed omega_r is identically T_act (eq. 19 makes
them equal), so mu would be zero by construction; with the actual bench speed omega_t it
measures how well the bench emulates the road. The derivative is the forward difference
(omega[k+1] - omega[k]) / dt, the same discretisation as the reference model's forward-Euler
update: fed with omega_r, T_ref equals T_act to rounding (a documented, tested property).
The last sample uses the backward difference.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from controller.data.profile import VehicleProfile
from controller.physics.constants import GRAVITY_M_S2, SIGN_SPEED_M_S
from controller.physics.eri import eri_breakdown
from controller.physics.road_load import road_load_torque_nm

FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True)
class LoadModel:
    """What eq. (24) needs of the emulated vehicle."""

    mass_kg: float
    radius_m: float
    rolling_resistance: float
    drag_area_m2: float
    air_density_kg_m3: float
    j_total_kg_m2: float
    gravity_m_s2: float = GRAVITY_M_S2
    sign_speed_m_s: float = SIGN_SPEED_M_S

    @classmethod
    def from_profile(cls, profile: VehicleProfile, *, paper_literal: bool = False) -> LoadModel:
        return cls(
            mass_kg=profile.mass_kg,
            radius_m=profile.drive_wheel_radius_m,
            rolling_resistance=profile.rolling_resistance,
            drag_area_m2=profile.drag_area_m2,
            air_density_kg_m3=profile.air_density_kg_m3,
            j_total_kg_m2=eri_breakdown(profile, paper_literal=paper_literal).total,
        )

    def road_load_nm(self, omega_rad_s: FloatArray, slope_rad: FloatArray) -> FloatArray:
        """T_R (N m), eq. (2), of the whole vehicle at drive-wheel speeds ``omega_rad_s``."""
        return road_load_torque_nm(
            np.ascontiguousarray(omega_rad_s, dtype=np.float64),
            np.ascontiguousarray(slope_rad, dtype=np.float64),
            self.mass_kg,
            self.radius_m,
            self.rolling_resistance,
            self.drag_area_m2,
            self.air_density_kg_m3,
            self.gravity_m_s2,
            self.sign_speed_m_s,
        )

    def reference_load_nm(
        self,
        omega_rad_s: FloatArray,
        slope_rad: FloatArray,
        dt_s: float,
        omega_next_rad_s: float | None = None,
    ) -> FloatArray:
        """T_ref (N m), eq. (24), per sample. ``omega_next_rad_s`` is the speed one sample
        after the last (when streaming in chunks); without it the last sample looks back."""
        omega = np.asarray(omega_rad_s, dtype=np.float64)
        accel = np.empty_like(omega)
        if omega.shape[0] > 1:
            accel[:-1] = np.diff(omega) / dt_s
        if omega_next_rad_s is not None:
            accel[-1] = (omega_next_rad_s - omega[-1]) / dt_s
        elif omega.shape[0] > 1:
            accel[-1] = accel[-2]
        else:
            accel[-1] = 0.0
        return self.road_load_nm(omega, slope_rad) + self.j_total_kg_m2 * accel


class LoadColumns:
    """Fills T_ref_total_Nm (eq. 24) and mu_pct (eq. 26) of run-data rows as they stream in.

    T_ref at sample k needs the speed at k + 1, so each pushed block's last row is held back
    and completed by the next block; :meth:`finish` completes the last row with the backward
    difference. Speeds are the mean of the two speed-sensor columns, T_act the sum of the two
    torque-sensor columns (``controller.data.rundata``).
    """

    def __init__(self, load: LoadModel, dt_s: float, exclusion_nm: float) -> None:
        from controller.data.rundata import COL

        self._col = COL
        self.load, self.dt_s, self.exclusion_nm = load, dt_s, exclusion_nm
        self._pending: FloatArray | None = None
        self._last_omega: float | None = None

    def _omega(self, rows: FloatArray) -> FloatArray:
        c = self._col
        return 0.5 * (rows[:, c["omega_meas_l_rad_s"]] + rows[:, c["omega_meas_r_rad_s"]])

    def push(self, rows: FloatArray) -> FloatArray:
        """Complete rows (all but the newest one), in order."""
        if rows.shape[0] == 0:
            return rows
        if self._pending is not None:
            rows = np.vstack([self._pending, rows])
        next_omega = float(self._omega(rows[-1:])[0])
        done = rows[:-1]
        self._fill(done, next_omega)
        self._pending = rows[-1:].copy()
        return done

    def finish(self) -> FloatArray:
        """The held-back last row, completed with the backward difference."""
        if self._pending is None:
            return np.zeros((0, len(self._col)))
        row, self._pending = self._pending, None
        self._fill(row, None)
        return row

    def _fill(self, rows: FloatArray, next_omega: float | None) -> None:
        if rows.shape[0] == 0:
            return
        c = self._col
        omega = self._omega(rows)
        slope = np.radians(rows[:, c["slope_deg"]])
        if next_omega is None and self._last_omega is not None and rows.shape[0] == 1:
            tref = (
                self.load.road_load_nm(omega, slope)
                + self.load.j_total_kg_m2 * (omega - self._last_omega) / self.dt_s
            )
        else:
            tref = self.reference(omega, slope, next_omega)
        rows[:, c["T_ref_total_Nm"]] = tref
        tact = rows[:, c["T_d_meas_l_Nm"]] + rows[:, c["T_d_meas_r_Nm"]]
        rows[:, c["T_act_total_Nm"]] = tact
        keep = np.abs(tref) >= self.exclusion_nm
        mu = np.full(tref.shape, np.nan)
        mu[keep] = (tref[keep] - tact[keep]) / tref[keep] * 100.0
        rows[:, c["mu_pct"]] = mu
        self._last_omega = float(omega[-1])

    def reference(
        self, omega: FloatArray, slope: FloatArray, next_omega: float | None
    ) -> FloatArray:
        return self.load.reference_load_nm(omega, slope, self.dt_s, next_omega)
