"""Speed tracking of each bench side: RMS and max error, and the lag behind the reference.

The statistics are accumulators, so a run of any length is analysed chunk by chunk; the
array function :func:`tracking` feeds them one chunk.
"""

from __future__ import annotations

import math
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


class LagAccumulator:
    """Least-squares delay of ``actual`` behind ``reference`` over shifts -S..S samples.

    cost[s] = mean over S <= k < n - S of (actual[k] - reference[k - s])^2; the best shift is
    refined by a parabola through its neighbours, so a fraction of a sample is resolved and
    a lead shows as a negative lag. A best shift at the edge of the range is reported as is.
    """

    def __init__(self, max_shift: int) -> None:
        self.max_shift = max(0, max_shift)
        self.cost = np.zeros(2 * self.max_shift + 1)
        self.count = 0
        self._ref = np.zeros(0)
        self._act = np.zeros(0)
        self._start = 0  # global index of _ref[0] and _act[0]
        self._next = self.max_shift  # next global index k to cost
        self._ref_min = math.inf
        self._ref_max = -math.inf

    def add(self, reference: FloatArray, actual: FloatArray) -> None:
        if reference.size == 0:
            return
        S = self.max_shift
        self._ref_min = min(self._ref_min, float(reference.min()))
        self._ref_max = max(self._ref_max, float(reference.max()))
        self._ref = np.concatenate([self._ref, reference])
        self._act = np.concatenate([self._act, actual])
        end = self._start + self._ref.shape[0] - S  # k < end has its whole shift range
        if end > self._next:
            lo, hi = self._next - self._start, end - self._start
            act = self._act[lo:hi]
            for i, s in enumerate(range(-S, S + 1)):
                d = act - self._ref[lo - s : hi - s]
                self.cost[i] += float(np.dot(d, d))
            self.count += hi - lo
            self._next = end
        drop = max(0, self._next - 2 * S - self._start)
        self._ref, self._act = self._ref[drop:], self._act[drop:]
        self._start += drop

    def lag_samples(self) -> float:
        S = self.max_shift
        if self.count == 0 or S < 1 or self._ref_max == self._ref_min:
            return 0.0
        cost = self.cost / self.count
        best = int(np.argmin(cost))
        frac = 0.0
        if 0 < best < 2 * S:
            c0, c1, c2 = cost[best - 1], cost[best], cost[best + 1]
            denom = c0 - 2.0 * c1 + c2
            if denom > 0:
                frac = 0.5 * (c0 - c2) / denom
        return best - S + frac


def lag_s(
    reference: FloatArray, actual: FloatArray, dt_s: float, max_lag_s: float = MAX_LAG_S
) -> float:
    """Delay d (s) that best explains actual(t) = reference(t - d), to a fraction of a sample;
    at most ``max_lag_s`` either way (a quarter of the signal for short signals). Zero when
    the reference does not move."""
    shift = min(round(max_lag_s / dt_s), (reference.shape[0] - 1) // 4)
    acc = LagAccumulator(shift)
    acc.add(np.asarray(reference, float), np.asarray(actual, float))
    return acc.lag_samples() * dt_s


class TrackingAccumulator:
    """RMS, max |error| (km/h) and lag of one side, chunk by chunk."""

    def __init__(self, radius_m: float, dt_s: float, max_lag_s: float = MAX_LAG_S) -> None:
        self.kmh_per_rad_s = radius_m * 3.6
        self.dt_s = dt_s
        self.n = 0
        self.sum_sq = 0.0
        self.max_abs = 0.0
        self.lag = LagAccumulator(round(max_lag_s / dt_s))

    def add(self, omega_ref_rad_s: FloatArray, omega_act_rad_s: FloatArray) -> None:
        if omega_ref_rad_s.size == 0:
            return
        err = (omega_act_rad_s - omega_ref_rad_s) * self.kmh_per_rad_s
        self.n += int(err.size)
        self.sum_sq += float(np.dot(err, err))
        self.max_abs = max(self.max_abs, float(np.max(np.abs(err))))
        self.lag.add(omega_ref_rad_s, omega_act_rad_s)

    def result(self) -> Tracking:
        if self.n == 0:
            nan = float("nan")
            return Tracking(nan, nan, 0.0)
        return Tracking(
            math.sqrt(self.sum_sq / self.n),
            self.max_abs,
            self.lag.lag_samples() * self.dt_s * 1000.0,
        )


def tracking(
    omega_ref_rad_s: FloatArray, omega_act_rad_s: FloatArray, radius_m: float, dt_s: float
) -> Tracking:
    """Tracking statistics of one side (speeds at the drive wheel, rad/s)."""
    n = omega_ref_rad_s.shape[0]
    max_lag = min(MAX_LAG_S, (n - 1) // 4 * dt_s) if n > 0 else 0.0
    acc = TrackingAccumulator(radius_m, dt_s, max_lag)
    acc.add(np.asarray(omega_ref_rad_s, float), np.asarray(omega_act_rad_s, float))
    return acc.result()
