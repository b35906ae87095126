"""Window table like the paper's Table 3: mean reference and actual load torque per window."""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
import numpy.typing as npt

from controller.physics.constants import GRAVITY_M_S2

FloatArray = npt.NDArray[np.float64]
Windows = list[tuple[float, float]] | tuple[tuple[float, float], ...]

TABLE3_WINDOWS_S: tuple[tuple[float, float], ...] = (
    (3.0, 4.0),
    (20.0, 21.0),
    (48.0, 49.0),
    (71.0, 72.0),
    (85.0, 86.0),
    (97.0, 98.0),
)
"""Table 3's time ranges on the slopes cycle (4, 8, 12, 15, 18, 20 deg)."""

TABLE3_PAPER: tuple[tuple[float, float, float], ...] = (
    (4.0, 10_173.59, 10_034.42),
    (8.0, 16_163.96, 16_018.54),
    (12.0, 21_587.55, 21_215.22),
    (15.0, 25_693.44, 25_188.42),
    (18.0, 30_045.67, 29_829.72),
    (20.0, 33_130.49, 32_680.25),
)
"""(slope deg, reference load N m, actual load N m) as printed in Table 3 (30 t)."""


@dataclass(frozen=True)
class WindowRow:
    """One window: means over start_s <= t < end_s; error = (ref - act) / ref (%)."""

    start_s: float
    end_s: float
    slope_deg: float
    reference_load_nm: float
    actual_load_nm: float
    error_pct: float
    road_load_only_nm: float
    """m g R (f cos theta + sin theta) at the window's mean slope (docs/physics.md §11)."""

    def as_dict(self) -> dict[str, float]:
        return asdict(self)


class WindowAccumulator:
    """Sums per window (start_s <= t < end_s) of T_ref, T_act and the slope, chunk by chunk."""

    def __init__(
        self, windows: Windows, mass_kg: float, radius_m: float, rolling_resistance: float
    ) -> None:
        self.windows = [(float(a), float(b)) for a, b in windows]
        self.sums = np.zeros((len(self.windows), 4))  # n, T_ref, T_act, slope
        self.mass_kg, self.radius_m, self.f = mass_kg, radius_m, rolling_resistance

    def add(
        self, t_s: FloatArray, slope_rad: FloatArray, t_ref_nm: FloatArray, t_act_nm: FloatArray
    ) -> None:
        if t_s.size == 0:
            return
        first, last = float(t_s[0]), float(t_s[-1])
        for i, (start, end) in enumerate(self.windows):
            if end <= first or start > last:
                continue
            sel = (t_s >= start) & (t_s < end)
            n = int(np.count_nonzero(sel))
            if n:
                self.sums[i] += (n, t_ref_nm[sel].sum(), t_act_nm[sel].sum(), slope_rad[sel].sum())

    def result(self) -> list[WindowRow]:
        """Rows for every window that holds samples (windows outside the run are skipped)."""
        rows = []
        for (start, end), (n, s_ref, s_act, s_slope) in zip(self.windows, self.sums, strict=True):
            if n == 0:
                continue
            ref, act, theta = s_ref / n, s_act / n, s_slope / n
            road = (
                self.mass_kg
                * GRAVITY_M_S2
                * self.radius_m
                * (self.f * np.cos(theta) + np.sin(theta))
            )
            rows.append(
                WindowRow(
                    start_s=start,
                    end_s=end,
                    slope_deg=float(np.degrees(theta)),
                    reference_load_nm=float(ref),
                    actual_load_nm=float(act),
                    error_pct=float((ref - act) / ref * 100.0) if ref != 0 else float("nan"),
                    road_load_only_nm=float(road),
                )
            )
        return rows


def window_table(
    t_s: FloatArray,
    slope_rad: FloatArray,
    t_ref_nm: FloatArray,
    t_act_nm: FloatArray,
    windows: Windows,
    mass_kg: float,
    radius_m: float,
    rolling_resistance: float,
) -> list[WindowRow]:
    """Rows for every window that holds samples (windows outside the run are skipped)."""
    acc = WindowAccumulator(windows, mass_kg, radius_m, rolling_resistance)
    acc.add(t_s, slope_rad, t_ref_nm, t_act_nm)
    return acc.result()
