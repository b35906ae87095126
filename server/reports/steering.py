"""What the steering page of a run's report shows, gathered in one pass over its chunks.

For a run that turned (its cycle's ``curvature_1_m`` non-zero somewhere, a profile with
``steering``): the path the bench drove and the one the cycle asked for, each integrated
from speed and yaw rate (docs/physics.md §16.1: v = R (omega_l + omega_r) / 2,
Omega = R (omega_r - omega_l) / B; the cycle's v_target and v_target kappa), heading
psi' = Omega, x' = v cos psi, y' = v sin psi; the per-side load torques with their
references and the per-side filtered mu (decimated, extremes kept); and the steady turns.

A **steady turn** is a stretch of at least ``STEADY_MIN_S`` where the cycle holds one
non-zero curvature, one target speed and one slope. Its second half (the driver has turned
in by then) is averaged, and set beside the closed form (§16.3) at the motion the bench
measured (mean speed, and turning radius mean |v| / mean |Omega|): outer and inner drive
torque, and the track speed ratio beside the kinematic one.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from controller.analysis.load import SIDE_EXCLUSION_SHARE
from controller.analysis.mu import EXCLUSION_NM
from controller.data.profile import VehicleProfile
from controller.physics.road_load import road_terms
from controller.physics.steering import steady_turn
from server.reports.columns import iter_columns
from server.reports.decimate import MinMaxBuckets
from server.reports.record import FloatArray, RunRecord
from server.reports.series import DEFAULT_RATE_HZ, XY, FilteredMu

STEERING_COLUMNS = (
    "t_s",
    "v_target_kmh",
    "curvature_1_m",
    "slope_deg",
    "omega_act_l_rad_s",
    "omega_act_r_rad_s",
    "T_d_l_Nm",
    "T_d_r_Nm",
    "T_ref_l_Nm",
    "T_ref_r_Nm",
    "T_act_l_Nm",
    "T_act_r_Nm",
)
_C = {name: i for i, name in enumerate(STEERING_COLUMNS)}
STEADY_MIN_S = 4.0
"""The shortest held turn the steady-turn table lists (s); its second half is averaged."""
STEADY_BIN_S = 0.5
"""A held turn is summed in bins of this length (s), so its second half can be averaged
without keeping its samples."""
PATH_POINTS = 4000
"""About this many points (at most twice as many) of each path are kept for the plot."""


@dataclass(frozen=True)
class SteadyTurnRow:
    """One held turn: the cycle's target, the bench's measured means over its second half,
    and the closed form at the measured motion (N m, m, m/s)."""

    start_s: float
    end_s: float
    direction: str
    target_radius_m: float
    target_speed_m_s: float
    measured_radius_m: float
    measured_speed_m_s: float
    outer_nm: float
    inner_nm: float
    closed_outer_nm: float
    closed_inner_nm: float
    speed_ratio: float
    """inner / outer track speed, measured."""
    kinematic_ratio: float
    """(1 - B / 2 R) / (1 + B / 2 R) at the measured radius."""

    def as_dict(self) -> dict[str, Any]:
        return dict(self.__dict__)


@dataclass(frozen=True)
class SteeringSeries:
    """The steering page's curves (each ``(x, y)`` or ``(t_s, values)``) and steady turns."""

    samples: int
    path_bench_m: XY
    path_target_m: XY
    torque_ref_l_nm: XY
    torque_act_l_nm: XY
    torque_ref_r_nm: XY
    torque_act_r_nm: XY
    mu_l_filtered_pct: XY
    mu_r_filtered_pct: XY
    steady_turns: list[SteadyTurnRow]


class _Path:
    """x-y of a path from speed and yaw rate per sample, integrated (forward Euler) as the
    samples arrive; keeps every ``stride``-th point, the stride doubling to bound memory."""

    def __init__(self, dt_s: float) -> None:
        self.dt_s = dt_s
        self.x = self.y = self.psi = 0.0
        self.k = 0
        self.stride = 1
        self._xs: list[FloatArray] = []
        self._ys: list[FloatArray] = []
        self._ks: list[FloatArray] = []
        self._n = 0

    def add(self, speed_m_s: FloatArray, yaw_rate_rad_s: FloatArray) -> None:
        h = self.dt_s
        psi = self.psi + np.concatenate([[0.0], np.cumsum(yaw_rate_rad_s * h)])
        x = self.x + np.concatenate([[0.0], np.cumsum(speed_m_s * np.cos(psi[:-1]) * h)])
        y = self.y + np.concatenate([[0.0], np.cumsum(speed_m_s * np.sin(psi[:-1]) * h)])
        k = self.k + np.arange(speed_m_s.shape[0])
        keep = k % self.stride == 0
        self._xs.append(x[:-1][keep])
        self._ys.append(y[:-1][keep])
        self._ks.append(k[keep])
        self._n += int(np.count_nonzero(keep))
        self.psi, self.x, self.y = float(psi[-1]), float(x[-1]), float(y[-1])
        self.k += speed_m_s.shape[0]
        if self._n > 2 * PATH_POINTS:
            self.stride *= 2
            xs, ys, ks = (np.concatenate(a) for a in (self._xs, self._ys, self._ks))
            keep = ks % self.stride == 0
            self._xs, self._ys, self._ks = [xs[keep]], [ys[keep]], [ks[keep]]
            self._n = int(np.count_nonzero(keep))

    def result(self) -> XY:
        xs = [*self._xs, np.array([self.x])]
        ys = [*self._ys, np.array([self.y])]
        return np.concatenate(xs), np.concatenate(ys)


class _SteadyTurns:
    """Held turns (one curvature, speed and slope for ``STEADY_MIN_S`` or more), summed in
    bins: per bin n, |v|, |Omega|, T_d,l, T_d,r, omega_l, omega_r."""

    def __init__(self, profile: VehicleProfile, dt_s: float) -> None:
        assert profile.steering is not None
        self.profile, self.dt_s = profile, dt_s
        self.bin = max(1, round(STEADY_BIN_S / dt_s))
        self.rows: list[SteadyTurnRow] = []
        self._key: tuple[float, float, float] | None = None
        self._start_s = 0.0
        self._end_s = 0.0
        self._bins: list[FloatArray] = []
        self._n_in_segment = 0

    def add(self, block: FloatArray, speed: FloatArray, yaw: FloatArray) -> None:
        kappa = block[:, _C["curvature_1_m"]]
        v_t = block[:, _C["v_target_kmh"]]
        slope = block[:, _C["slope_deg"]]
        values = np.column_stack(
            [
                np.abs(speed),
                np.abs(yaw),
                block[:, _C["T_d_l_Nm"]],
                block[:, _C["T_d_r_Nm"]],
                block[:, _C["omega_act_l_rad_s"]],
                block[:, _C["omega_act_r_rad_s"]],
            ]
        )
        t = block[:, _C["t_s"]]
        for start, stop in _runs(kappa, v_t, slope):
            key = (float(kappa[start]), float(v_t[start]), float(slope[start]))
            if key != self._key:
                self._close()
                self._key, self._start_s = key, float(t[start])
            self._absorb(values[start:stop])
            self._end_s = float(t[stop - 1])

    def _absorb(self, values: FloatArray) -> None:
        if self._key is None or self._key[0] == 0.0 or not math.isfinite(self._key[0]):
            return
        m = values.shape[0]
        index = (self._n_in_segment + np.arange(m)) // self.bin
        first = self._n_in_segment // self.bin
        while len(self._bins) <= int(index[-1]):
            self._bins.append(np.zeros(7))
        part = np.zeros((int(index[-1]) - first + 1, 7))
        np.add.at(part, index - first, np.column_stack([np.ones(m), values]))
        for j, row in enumerate(part):
            self._bins[first + j] += row
        self._n_in_segment += m

    def finish(self) -> list[SteadyTurnRow]:
        self._close()
        return self.rows

    def _close(self) -> None:
        key, bins = self._key, self._bins
        self._bins, self._n_in_segment = [], 0
        if key is None or not bins or self._end_s - self._start_s < STEADY_MIN_S - self.dt_s:
            return
        kappa, v_target_kmh, slope_deg = key
        if kappa == 0.0 or not math.isfinite(kappa) or not v_target_kmh > 0:
            return
        sums = np.sum(bins[len(bins) // 2 :], axis=0)
        speed, yaw, t_l, t_r, w_l, w_r = (float(v) / float(sums[0]) for v in sums[1:])
        st = self.profile.steering
        assert st is not None
        radius = speed / yaw if yaw > 0 else math.inf
        left = kappa > 0
        outer, inner = (t_r, t_l) if left else (t_l, t_r)
        w_out, w_in = (w_r, w_l) if left else (w_l, w_r)
        p = self.profile
        road = road_terms(p)
        closed = steady_turn(
            p.mass_kg,
            p.drive_wheel_radius_m,
            road.rolling_resistance,
            road.drag_area_m2,
            road.air_density_kg_m3,
            st.track_contact_length_m,
            st.tread_m,
            st.lateral_resistance_max,
            speed,
            radius,
            math.radians(slope_deg),
            high_speed=st.high_speed_correction,
            linear_n_s_m=road.linear_n_s_m,
        )
        self.rows.append(
            SteadyTurnRow(
                start_s=self._start_s,
                end_s=self._end_s,
                direction="left" if left else "right",
                target_radius_m=1.0 / abs(kappa),
                target_speed_m_s=v_target_kmh / 3.6,
                measured_radius_m=radius,
                measured_speed_m_s=speed,
                outer_nm=outer,
                inner_nm=inner,
                closed_outer_nm=closed.outer_nm,
                closed_inner_nm=closed.inner_nm,
                speed_ratio=w_in / w_out if w_out else math.nan,
                kinematic_ratio=closed.inner_over_outer_speed,
            )
        )


def _runs(*keys: FloatArray) -> list[tuple[int, int]]:
    """[start, stop) of the stretches where every one of ``keys`` stays the same."""
    n = keys[0].shape[0]
    change = np.zeros(n, dtype=bool)
    change[0] = True
    for key in keys:
        k = np.nan_to_num(key, nan=np.inf)
        change[1:] |= k[1:] != k[:-1]
    starts = np.flatnonzero(change)
    stops = np.append(starts[1:], n)
    return list(zip(starts.tolist(), stops.tolist(), strict=True))


def collect_steering(record: RunRecord, max_buckets: int = 1000) -> SteeringSeries | None:
    """One pass over ``record.chunks``; None for a run that did not turn, a run recorded
    before the per-side columns, or a profile without steering."""
    if any(name not in record.columns for name in STEERING_COLUMNS):
        return None
    steering = record.summary.get("steering")
    if not isinstance(steering, dict) or not steering.get("turning_samples"):
        return None
    try:
        profile = VehicleProfile.model_validate(record.profile)
    except ValueError:
        return None
    if profile.steering is None:
        return None
    rate = record.bench.get("sample_rate_hz")
    rate = float(rate) if isinstance(rate, int | float) and rate > 0 else DEFAULT_RATE_HZ
    h = 1.0 / rate
    r, b = profile.drive_wheel_radius_m, profile.steering.tread_m
    side_exclusion = SIDE_EXCLUSION_SHARE * _exclusion(record)
    torques = MinMaxBuckets(4, max_buckets)
    mu = MinMaxBuckets(2, max_buckets)
    mu_l, mu_r = FilteredMu(rate, side_exclusion), FilteredMu(rate, side_exclusion)
    bench_path, target_path = _Path(h), _Path(h)
    steady = _SteadyTurns(profile, h)
    samples = 0
    for block in iter_columns(record.chunks, record.columns, STEERING_COLUMNS):
        t = block[:, _C["t_s"]]
        samples += block.shape[0]
        w_l = np.nan_to_num(block[:, _C["omega_act_l_rad_s"]])
        w_r = np.nan_to_num(block[:, _C["omega_act_r_rad_s"]])
        speed, yaw = r * (w_l + w_r) / 2.0, r * (w_r - w_l) / b
        bench_path.add(speed, yaw)
        v_t = np.nan_to_num(block[:, _C["v_target_kmh"]]) / 3.6
        target_path.add(v_t, v_t * np.nan_to_num(block[:, _C["curvature_1_m"]]))
        torques.add(
            t, block[:, [_C[c] for c in ("T_ref_l_Nm", "T_act_l_Nm", "T_ref_r_Nm", "T_act_r_Nm")]]
        )
        tl, ml = mu_l.push(t, block[:, _C["T_ref_l_Nm"]], block[:, _C["T_act_l_Nm"]])
        _, mr = mu_r.push(t, block[:, _C["T_ref_r_Nm"]], block[:, _C["T_act_r_Nm"]])  # same t
        mu.add(tl, np.column_stack([ml, mr]))
        steady.add(block, speed, yaw)
    tl, ml = mu_l.finish()
    _, mr = mu_r.finish()
    mu.add(tl, np.column_stack([ml, mr]))
    curves, mus = torques.result(), mu.result()
    return SteeringSeries(
        samples=samples,
        path_bench_m=bench_path.result(),
        path_target_m=target_path.result(),
        torque_ref_l_nm=curves[0],
        torque_act_l_nm=curves[1],
        torque_ref_r_nm=curves[2],
        torque_act_r_nm=curves[3],
        mu_l_filtered_pct=mus[0],
        mu_r_filtered_pct=mus[1],
        steady_turns=steady.finish(),
    )


def _exclusion(record: RunRecord) -> float:
    mu = record.summary.get("mu")
    value = mu.get("exclusion_nm") if isinstance(mu, dict) else None
    return float(value) if isinstance(value, int | float) else EXCLUSION_NM
