"""Energy per side: drive energy delivered and regenerated (kWh).

P = T_d omega_t per side (drive torque at the wheel times bench speed); delivered energy is
the integral of max(P, 0), regenerated the integral of max(-P, 0), rectangle rule over the
sample time (the inputs are held over each sample). Where a realtime loop skipped deadlines
(no rows there; the row times ``t_s`` step by whole periods), the row before the gap is held
over the periods it has no row for, as the bench held its last command.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from controller.data.cycle import whole_periods

FloatArray = npt.NDArray[np.float64]
J_PER_KWH = 3.6e6


class EnergyAccumulator:
    """Delivered and regenerated energy of both sides, chunk by chunk."""

    def __init__(self, dt_s: float) -> None:
        self.dt_s = dt_s
        self.joules = np.zeros(4)  # drive_l, drive_r, regen_l, regen_r
        self._last_t_s: float | None = None
        self._last_power_w = np.zeros(2)

    def add(
        self, drive_torque_nm: FloatArray, omega_rad_s: FloatArray, t_s: FloatArray | None = None
    ) -> None:
        """``drive_torque_nm`` and ``omega_rad_s`` are (n, 2): left, right; ``t_s`` (n,) the
        rows' times (s), for the periods a skipped deadline left without a row."""
        power_w = drive_torque_nm * omega_rad_s
        self.joules[:2] += np.clip(power_w, 0.0, None).sum(axis=0) * self.dt_s
        self.joules[2:] += np.clip(-power_w, 0.0, None).sum(axis=0) * self.dt_s
        if t_s is None or t_s.shape[0] == 0:
            return
        times = t_s if self._last_t_s is None else np.append(self._last_t_s, t_s)
        before = (
            power_w[:-1]
            if self._last_t_s is None
            else np.vstack([self._last_power_w, power_w[:-1]])
        )
        extra = (whole_periods(times, self.dt_s) - 1.0)[:, None]  # periods without a row
        if extra.any():
            held = before * extra  # each row before a gap, held through it
            self.joules[:2] += np.clip(held, 0.0, None).sum(axis=0) * self.dt_s
            self.joules[2:] += np.clip(-held, 0.0, None).sum(axis=0) * self.dt_s
        self._last_t_s, self._last_power_w = float(t_s[-1]), power_w[-1].copy()

    def result(self) -> dict[str, float]:
        kwh = self.joules / J_PER_KWH
        return {
            "drive_l_kwh": float(kwh[0]),
            "drive_r_kwh": float(kwh[1]),
            "regen_l_kwh": float(kwh[2]),
            "regen_r_kwh": float(kwh[3]),
        }
