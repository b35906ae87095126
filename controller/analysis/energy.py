"""Energy per side: drive energy delivered and regenerated (kWh).

P = T_d omega_t per side (drive torque at the wheel times bench speed); delivered energy is
the integral of max(P, 0), regenerated the integral of max(-P, 0), rectangle rule over the
sample time (the inputs are held over each sample).
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]
J_PER_KWH = 3.6e6


class EnergyAccumulator:
    """Delivered and regenerated energy of both sides, chunk by chunk."""

    def __init__(self, dt_s: float) -> None:
        self.dt_s = dt_s
        self.joules = np.zeros(4)  # drive_l, drive_r, regen_l, regen_r

    def add(self, drive_torque_nm: FloatArray, omega_rad_s: FloatArray) -> None:
        """``drive_torque_nm`` and ``omega_rad_s`` are (n, 2): left, right."""
        power_w = drive_torque_nm * omega_rad_s
        self.joules[:2] += np.clip(power_w, 0.0, None).sum(axis=0) * self.dt_s
        self.joules[2:] += np.clip(-power_w, 0.0, None).sum(axis=0) * self.dt_s

    def result(self) -> dict[str, float]:
        kwh = self.joules / J_PER_KWH
        return {
            "drive_l_kwh": float(kwh[0]),
            "drive_r_kwh": float(kwh[1]),
            "regen_l_kwh": float(kwh[2]),
            "regen_r_kwh": float(kwh[3]),
        }
