"""Speed tracking of each bench side: RMS and max error, and the lag behind the reference."""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]

MAX_LAG_S = 0.2


@dataclass(frozen=True)
class Tracking:
    """Error e = omega_t - omega_r of one side, in km/h of vehicle speed, and the lag (ms)."""

    rms_kmh: float
    max_abs_kmh: float
    lag_ms: float

    def as_dict(self) -> dict[str, float]:
        return asdict(self)


def lag_s(
    reference: FloatArray, actual: FloatArray, dt_s: float, max_lag_s: float = MAX_LAG_S
) -> float:
    """Delay d (s) that best explains actual(t) = reference(t - d), to a fraction of a sample.

    Least squares over integer shifts 0..max_lag, refined by a parabola through the best
    shift and its neighbours. Zero when the reference does not move.
    """
    n = reference.shape[0]
    max_shift = min(round(max_lag_s / dt_s), n // 4)
    if max_shift < 1 or np.ptp(reference) == 0.0:
        return 0.0
    m = n - max_shift
    cost = np.array(
        [
            np.mean((actual[max_shift:] - reference[max_shift - s : max_shift - s + m]) ** 2)
            for s in range(max_shift + 1)
        ]
    )
    best = int(np.argmin(cost))
    frac = 0.0
    if 0 < best < max_shift:
        c0, c1, c2 = cost[best - 1], cost[best], cost[best + 1]
        denom = c0 - 2.0 * c1 + c2
        if denom > 0:
            frac = 0.5 * (c0 - c2) / denom
    return (best + frac) * dt_s


def tracking(
    omega_ref_rad_s: FloatArray, omega_act_rad_s: FloatArray, radius_m: float, dt_s: float
) -> Tracking:
    """Tracking statistics of one side (speeds at the drive wheel, rad/s)."""
    err_kmh = (omega_act_rad_s - omega_ref_rad_s) * radius_m * 3.6
    return Tracking(
        rms_kmh=float(np.sqrt(np.mean(err_kmh * err_kmh))) if err_kmh.size else float("nan"),
        max_abs_kmh=float(np.max(np.abs(err_kmh))) if err_kmh.size else float("nan"),
        lag_ms=lag_s(omega_ref_rad_s, omega_act_rad_s, dt_s) * 1000.0,
    )
