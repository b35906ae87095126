"""What the figures of a run plot, gathered in one pass over its chunks, decimated.

:func:`collect_series` streams the run once and keeps, per plotted quantity, the min/max
extremes of each bucket (:class:`~server.reports.decimate.MinMaxBuckets`): a 1 h run costs
the memory of one chunk plus a few thousand points per curve. The filtered mu (T_ref and
T_act each through the 5 Hz zero-phase low-pass, then eq. (26), as the run's summary
computes it) comes from the same pass, through the streaming
:class:`~controller.analysis.mu.ZeroPhaseLowpass`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from controller.analysis.mu import EXCLUSION_NM, FILTER_CUTOFF_HZ, ZeroPhaseLowpass, mu_pct
from server.reports.columns import iter_columns_filled
from server.reports.decimate import MinMaxBuckets
from server.reports.record import FloatArray, RunRecord

SERIES_COLUMNS = (
    "t_s",
    "omega_ref_rad_s",
    "omega_act_l_rad_s",
    "omega_act_r_rad_s",
    "T_ref_total_Nm",
    "T_act_total_Nm",
    "mu_pct",
    "slope_deg",
)
VEHICLE_SERIES = ("t_s", "v_vehicle_kmh", "slip_l", "slip_r")
"""The emulated hull's speed and each track's slip: a run recorded with the vehicle columns
has them (docs/physics.md §18)."""
KMH_PER_M_S = 3.6
DEFAULT_RATE_HZ = 500.0

XY = tuple[FloatArray, FloatArray]


@dataclass(frozen=True)
class RunSeries:
    """Decimated curves of one run; each is ``(t_s, values)`` in time order.

    Speeds are in ``speed_unit`` (km/h: omega R 3.6; rad/s when the profile has no radius),
    torques in N m, mu in %, slope in deg.
    """

    samples: int
    speed_unit: str
    speed_ref: XY
    speed_left: XY
    speed_right: XY
    torque_ref_nm: XY
    torque_act_nm: XY
    mu_raw_pct: XY
    mu_filtered_pct: XY
    slope_deg: XY
    exclusion_nm: float
    hull_speed_kmh: XY | None = None
    """The emulated hull's speed (km/h); None: the run has no vehicle columns."""
    slip_l: XY | None = None
    slip_r: XY | None = None
    """Track slip per side (0..1); None as ``hull_speed_kmh``."""


class FilteredMu:
    """Eq. (26) of the 5 Hz zero-phase low-passed torques, for torques arriving in chunks.

    Non-finite torques (a row the worker could not complete) are taken as 0 N m for the
    filter, so one gap cannot spread NaN through the filter's memory; mu there is excluded
    anyway (|T_ref| below the threshold).
    """

    def __init__(
        self,
        sample_rate_hz: float,
        exclusion_nm: float = EXCLUSION_NM,
        cutoff_hz: float = FILTER_CUTOFF_HZ,
    ) -> None:
        self.exclusion_nm = exclusion_nm
        self._ref = ZeroPhaseLowpass(sample_rate_hz, cutoff_hz)
        self._act = ZeroPhaseLowpass(sample_rate_hz, cutoff_hz)
        self._t = np.zeros(0)  # times of the samples the filters still hold

    def push(self, t_s: FloatArray, t_ref_nm: FloatArray, t_act_nm: FloatArray) -> XY:
        """Add samples; returns ``(t_s, mu_pct)`` of the samples that became final."""
        self._t = np.concatenate([self._t, t_s])
        return self._out(self._ref.push(_finite(t_ref_nm)), self._act.push(_finite(t_act_nm)))

    def finish(self) -> XY:
        """The remaining samples, after the last chunk."""
        return self._out(self._ref.finish(), self._act.finish())

    def _out(self, f_ref: FloatArray, f_act: FloatArray) -> XY:
        m = f_ref.shape[0]
        t, self._t = self._t[:m], self._t[m:]
        return t, mu_pct(f_ref, f_act, self.exclusion_nm)


def _finite(x: FloatArray) -> FloatArray:
    return np.where(np.isfinite(x), x, 0.0)


def collect_series(record: RunRecord, max_buckets: int = 1000) -> RunSeries:
    """One pass over ``record.chunks``: every curve the run's figures draw, decimated."""
    radius = _number(record.profile.get("drive_wheel_radius_m"))
    rate = _number(record.bench.get("sample_rate_hz")) or DEFAULT_RATE_HZ
    mu_doc = record.summary.get("mu")
    exclusion = _number(mu_doc.get("exclusion_nm")) if isinstance(mu_doc, dict) else None
    exclusion = EXCLUSION_NM if exclusion is None else exclusion
    to_speed = radius * KMH_PER_M_S if radius else 1.0
    vehicle = all(name in record.columns for name in VEHICLE_SERIES)
    names = SERIES_COLUMNS + VEHICLE_SERIES[1:] if vehicle else SERIES_COLUMNS
    main = MinMaxBuckets(len(names) - 1, max_buckets)
    filtered = MinMaxBuckets(1, max_buckets)
    lowpass = FilteredMu(rate, exclusion)
    for block in iter_columns_filled(record.chunks, record.columns, names):
        t = block[:, 0]
        values = block[:, 1:].copy()
        values[:, 0:3] *= to_speed
        main.add(t, values)
        filtered.add(*lowpass.push(t, block[:, 4], block[:, 5]))
    filtered.add(*lowpass.finish())
    curves = main.result()
    hull, slip_l, slip_r = curves[7:10] if vehicle else (None, None, None)
    return RunSeries(
        samples=main.samples,
        speed_unit="km/h" if radius else "rad/s",
        speed_ref=curves[0],
        speed_left=curves[1],
        speed_right=curves[2],
        torque_ref_nm=curves[3],
        torque_act_nm=curves[4],
        mu_raw_pct=curves[5],
        mu_filtered_pct=filtered.result()[0],
        slope_deg=curves[6],
        exclusion_nm=exclusion,
        hull_speed_kmh=hull,
        slip_l=slip_l,
        slip_r=slip_r,
    )


def _number(value: Any) -> float | None:
    if isinstance(value, bool) or not isinstance(value, int | float):
        return None
    return float(value) if np.isfinite(value) else None
