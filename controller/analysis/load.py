"""Reference and actual load torque, eqs. (24)-(25) with NOTES 8.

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
