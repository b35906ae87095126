"""Window table like the paper's Table 3: mean reference and actual load torque per window."""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
import numpy.typing as npt

from controller.physics.constants import GRAVITY_M_S2

FloatArray = npt.NDArray[np.float64]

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
    """m g R (f cos theta + sin theta) at the window's mean slope (NOTES 9)."""

    def as_dict(self) -> dict[str, float]:
        return asdict(self)


def window_table(
    t_s: FloatArray,
    slope_rad: FloatArray,
    t_ref_nm: FloatArray,
    t_act_nm: FloatArray,
    windows: tuple[tuple[float, float], ...] | list[tuple[float, float]],
    mass_kg: float,
    radius_m: float,
    rolling_resistance: float,
) -> list[WindowRow]:
    """Rows for every window that holds samples (windows outside the run are skipped)."""
    rows = []
    for start, end in windows:
        sel = (t_s >= start) & (t_s < end)
        if not sel.any():
            continue
        ref = float(np.mean(t_ref_nm[sel]))
        act = float(np.mean(t_act_nm[sel]))
        theta = float(np.mean(slope_rad[sel]))
        road = (
            mass_kg * GRAVITY_M_S2 * radius_m * (rolling_resistance * np.cos(theta) + np.sin(theta))
        )
        rows.append(
            WindowRow(
                start_s=start,
                end_s=end,
                slope_deg=float(np.degrees(theta)),
                reference_load_nm=ref,
                actual_load_nm=act,
                error_pct=(ref - act) / ref * 100.0 if ref != 0 else float("nan"),
                road_load_only_nm=float(road),
            )
        )
    return rows
