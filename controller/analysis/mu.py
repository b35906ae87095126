"""The load-emulation error mu, eq. (26), raw and zero-phase filtered (docs/physics.md §9.3-§9.5).

    mu = (T_ref - T_act) / T_ref * 100 %                                   eq. (26)

Near T_ref = 0 the ratio explodes, so samples with |T_ref| below ``exclusion_nm`` (default
1000 N m, 2 % of the 50 kN m torque-sensor range) are excluded and counted. Two versions are
reported side by side:

* ``raw``: every 500 Hz sample;
* ``filtered``: T_ref and T_act each through a 5 Hz, 2nd-order Butterworth low-pass run
  forwards and backwards (zero phase, ``scipy.signal.sosfiltfilt``), then eq. (26). The
  exclusion applies to the filtered T_ref.

Statistics are accumulators (:class:`MuAccumulator`, :class:`NoiseAccumulator`) so a run of
any length is analysed chunk by chunk; the array functions feed them one chunk.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np
import numpy.typing as npt
from scipy.signal import butter, sosfiltfilt

from controller.vocabulary import MU_EXCLUSION_NM

FloatArray = npt.NDArray[np.float64]

EXCLUSION_NM = MU_EXCLUSION_NM
"""Samples with |T_ref| below this (N m) are left out of mu (one definition: the vocabulary)."""
FILTER_CUTOFF_HZ = 5.0
FILTER_ORDER = 2


@dataclass(frozen=True)
class MuStats:
    """Statistics of mu over the included samples (percent, shares in 0..1)."""

    n_included: int
    n_excluded: int
    within_2pct: float
    within_5pct: float
    mean_pct: float
    rms_pct: float
    max_abs_pct: float

    def as_dict(self) -> dict[str, float | int]:
        return asdict(self)


def mu_pct(
    t_ref_nm: FloatArray, t_act_nm: FloatArray, exclusion_nm: float = EXCLUSION_NM
) -> FloatArray:
    """Eq. (26) per sample (%); NaN where |T_ref| < ``exclusion_nm``."""
    t_ref = np.asarray(t_ref_nm, dtype=np.float64)
    keep = np.abs(t_ref) >= exclusion_nm
    out = np.full(t_ref.shape, np.nan)
    out[keep] = (t_ref[keep] - t_act_nm[keep]) / t_ref[keep] * 100.0
    return out


def butterworth_sos(
    sample_rate_hz: float, cutoff_hz: float = FILTER_CUTOFF_HZ
) -> npt.NDArray[np.float64]:
    return np.asarray(butter(FILTER_ORDER, cutoff_hz, fs=sample_rate_hz, output="sos"))


def _filtfilt(sos: npt.NDArray[np.float64], x: FloatArray) -> FloatArray:
    if x.shape[0] <= 3 * (2 * sos.shape[0] + 1):
        return np.array(x, dtype=np.float64)
    return np.asarray(sosfiltfilt(sos, x, axis=0))


def lowpass(
    signal: FloatArray, sample_rate_hz: float, cutoff_hz: float = FILTER_CUTOFF_HZ
) -> FloatArray:
    """Zero-phase Butterworth low-pass (order 2 each way). Short signals pass unchanged."""
    return _filtfilt(butterworth_sos(sample_rate_hz, cutoff_hz), np.asarray(signal, float))


class ZeroPhaseLowpass:
    """:func:`lowpass` of a signal that arrives in pieces, equal to it to rounding.

    A sample is final once ``margin`` samples on both sides have arrived: the filter's impulse
    response (slowest pole about 22 /s at 5 Hz) has decayed far below rounding over 2.5 s.
    The true ends of the signal are filtered exactly as :func:`lowpass` does. :meth:`push`
    returns the samples that became final, :meth:`finish` the rest, in order. With
    ``width`` the signal is ``width`` signals side by side, (n, width), filtered together
    (one call for all of them).
    """

    def __init__(
        self,
        sample_rate_hz: float,
        cutoff_hz: float = FILTER_CUTOFF_HZ,
        margin_s: float = 2.5,
        width: int | None = None,
    ) -> None:
        self.sos = butterworth_sos(sample_rate_hz, cutoff_hz)
        self.margin = max(64, round(margin_s * sample_rate_hz))
        self._shape: tuple[int, ...] = (0,) if width is None else (0, width)
        self._buf = np.zeros(self._shape)
        self._buf_start = 0  # global index of _buf[0]
        self._done = 0  # global index of the next sample to output

    def push(self, x: FloatArray) -> FloatArray:
        self._buf = np.concatenate([self._buf, np.asarray(x, dtype=np.float64)])
        ready = self._buf_start + self._buf.shape[0] - self.margin
        if ready - self._done < self.margin:
            return np.zeros(self._shape)
        y = _filtfilt(self.sos, self._buf)
        out = y[self._done - self._buf_start : ready - self._buf_start]
        self._done = ready
        drop = max(0, self._done - self.margin - self._buf_start)
        self._buf = self._buf[drop:]
        self._buf_start += drop
        return out

    def finish(self) -> FloatArray:
        y = _filtfilt(self.sos, self._buf)
        out = y[self._done - self._buf_start :]
        self._done = self._buf_start + self._buf.shape[0]
        self._buf = np.zeros(self._shape)
        self._buf_start = self._done
        return out


class MuAccumulator:
    """Counts, shares within +-2 % / +-5 %, mean, RMS and max |mu| of the non-NaN samples."""

    def __init__(self) -> None:
        self.n = 0
        self.n_total = 0
        self.n_within_2 = 0
        self.n_within_5 = 0
        self.total = 0.0
        self.total_sq = 0.0
        self.max_abs = 0.0

    def add(self, mu: FloatArray) -> None:
        self.n_total += int(mu.shape[0])
        valid = mu[~np.isnan(mu)]
        if valid.size == 0:
            return
        a = np.abs(valid)
        self.n += int(valid.size)
        self.n_within_2 += int(np.count_nonzero(a <= 2.0))
        self.n_within_5 += int(np.count_nonzero(a <= 5.0))
        self.total += float(valid.sum())
        self.total_sq += float(np.dot(valid, valid))
        self.max_abs = max(self.max_abs, float(a.max()))

    def result(self) -> MuStats:
        n = self.n
        if n == 0:
            nan = float("nan")
            return MuStats(0, self.n_total, nan, nan, nan, nan, nan)
        return MuStats(
            n_included=n,
            n_excluded=self.n_total - n,
            within_2pct=self.n_within_2 / n,
            within_5pct=self.n_within_5 / n,
            mean_pct=self.total / n,
            rms_pct=math.sqrt(self.total_sq / n),
            max_abs_pct=self.max_abs,
        )


def mu_stats(mu: FloatArray) -> MuStats:
    """Shares within +-2 % and +-5 %, mean, RMS and max |mu| over the non-NaN samples."""
    acc = MuAccumulator()
    acc.add(np.asarray(mu, dtype=np.float64))
    return acc.result()


def mu_filtered_pct(
    t_ref_nm: FloatArray,
    t_act_nm: FloatArray,
    sample_rate_hz: float,
    exclusion_nm: float = EXCLUSION_NM,
    cutoff_hz: float = FILTER_CUTOFF_HZ,
) -> FloatArray:
    """mu (%) of the zero-phase low-passed torques; NaN where filtered |T_ref| is small."""
    return mu_pct(
        lowpass(t_ref_nm, sample_rate_hz, cutoff_hz),
        lowpass(t_act_nm, sample_rate_hz, cutoff_hz),
        exclusion_nm,
    )


@dataclass(frozen=True)
class NoiseShare:
    """How much of the raw mu scatter is high-frequency (sensor noise and its echo)."""

    raw_rms_pct: float
    """RMS of raw mu about its mean, over samples where raw and filtered mu are defined."""
    high_frequency_rms_pct: float
    """RMS of (raw - filtered) mu: the scatter above the filter cut-off."""
    high_frequency_share: float
    """Share of the raw mu variance that lies above the cut-off (0..1)."""
    sensor_noise_expected_rms_pct: float
    """What torque-sensor noise alone puts into mu: 100 sqrt(n) sigma / |T_ref|, RMS, with n
    the sensors summed into T_act (2 for the vehicle, 1 for a side)."""

    def as_dict(self) -> dict[str, float]:
        return asdict(self)


class NoiseAccumulator:
    """Sums behind :class:`NoiseShare`, fed with aligned raw and filtered mu."""

    def __init__(self, sensor_sigma_nm: float, sensors: int = 2) -> None:
        self.sigma = sensor_sigma_nm
        self.sensors = sensors  # torque sensors summed into T_act
        self.sums = np.zeros(5)  # n, raw, raw^2, (raw - filt)^2, expected^2

    def add(self, mu_raw: FloatArray, mu_filt: FloatArray, t_ref_nm: FloatArray) -> None:
        both = ~np.isnan(mu_raw) & ~np.isnan(mu_filt)
        if not both.any():
            return
        raw, hf = mu_raw[both], mu_raw[both] - mu_filt[both]
        expected = 100.0 * math.sqrt(self.sensors) * self.sigma / np.abs(t_ref_nm[both])
        self.sums += (
            raw.size,
            raw.sum(),
            np.dot(raw, raw),
            np.dot(hf, hf),
            np.dot(expected, expected),
        )

    def result(self) -> NoiseShare:
        n, s, ss, hf, ex = (float(v) for v in self.sums)
        if n == 0:
            nan = float("nan")
            return NoiseShare(nan, nan, nan, nan)
        total_var = max(0.0, ss / n - (s / n) ** 2)
        hf_var = hf / n
        return NoiseShare(
            raw_rms_pct=math.sqrt(total_var),
            high_frequency_rms_pct=math.sqrt(hf_var),
            high_frequency_share=min(1.0, hf_var / total_var) if total_var > 0 else 0.0,
            sensor_noise_expected_rms_pct=math.sqrt(ex / n),
        )


def noise_share(
    mu_raw: FloatArray, mu_filt: FloatArray, t_ref_nm: FloatArray, sensor_sigma_nm: float
) -> NoiseShare:
    """Split the raw scatter into the slow part (the filter keeps it) and the fast part."""
    acc = NoiseAccumulator(sensor_sigma_nm)
    acc.add(mu_raw, mu_filt, t_ref_nm)
    return acc.result()
