"""The load-emulation error mu, eq. (26), raw and zero-phase filtered (NOTES 8).

    mu = (T_ref - T_act) / T_ref * 100 %                                   eq. (26)

Near T_ref = 0 the ratio explodes, so samples with |T_ref| below ``exclusion_nm`` (default
1000 N m, 2 % of the 50 kN m torque-sensor range) are excluded and counted. Two versions are
reported side by side:

* ``raw``: every 500 Hz sample;
* ``filtered``: T_ref and T_act each through a 5 Hz, 2nd-order Butterworth low-pass run
  forwards and backwards (zero phase, ``scipy.signal.sosfiltfilt``), then eq. (26). The
  exclusion applies to the filtered T_ref.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
import numpy.typing as npt
from scipy.signal import butter, sosfiltfilt

FloatArray = npt.NDArray[np.float64]

EXCLUSION_NM = 1000.0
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


def lowpass(
    signal: FloatArray, sample_rate_hz: float, cutoff_hz: float = FILTER_CUTOFF_HZ
) -> FloatArray:
    """Zero-phase Butterworth low-pass (order 2 each way). Short signals pass unchanged."""
    sos = butter(FILTER_ORDER, cutoff_hz, fs=sample_rate_hz, output="sos")
    x = np.asarray(signal, dtype=np.float64)
    if x.shape[0] <= 3 * (2 * sos.shape[0] + 1):
        return x.copy()
    return np.asarray(sosfiltfilt(sos, x))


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


def mu_stats(mu: FloatArray) -> MuStats:
    """Shares within +-2 % and +-5 %, mean, RMS and max |mu| over the non-NaN samples."""
    valid = mu[~np.isnan(mu)]
    n = int(valid.shape[0])
    if n == 0:
        return MuStats(
            0,
            int(mu.shape[0]),
            float("nan"),
            float("nan"),
            float("nan"),
            float("nan"),
            float("nan"),
        )
    a = np.abs(valid)
    return MuStats(
        n_included=n,
        n_excluded=int(mu.shape[0]) - n,
        within_2pct=float(np.mean(a <= 2.0)),
        within_5pct=float(np.mean(a <= 5.0)),
        mean_pct=float(np.mean(valid)),
        rms_pct=float(np.sqrt(np.mean(valid * valid))),
        max_abs_pct=float(a.max()),
    )


@dataclass(frozen=True)
class NoiseShare:
    """How much of the raw mu scatter is high-frequency (sensor noise and its echo)."""

    raw_rms_pct: float
    """RMS of raw mu about the filtered mu, over samples where both are defined."""
    high_frequency_rms_pct: float
    """RMS of (raw - filtered) mu: the scatter above the filter cut-off."""
    high_frequency_share: float
    """Share of the raw mu variance that lies above the cut-off (0..1)."""
    sensor_noise_expected_rms_pct: float
    """What torque-sensor noise alone puts into mu: 100 sqrt(2) sigma / |T_ref|, RMS."""

    def as_dict(self) -> dict[str, float]:
        return asdict(self)


def noise_share(
    mu_raw: FloatArray, mu_filt: FloatArray, t_ref_nm: FloatArray, sensor_sigma_nm: float
) -> NoiseShare:
    """Split the raw scatter into the slow part (the filter keeps it) and the fast part."""
    both = ~np.isnan(mu_raw) & ~np.isnan(mu_filt)
    if not both.any():
        nan = float("nan")
        return NoiseShare(nan, nan, nan, nan)
    raw, filt = mu_raw[both], mu_filt[both]
    hf = raw - filt
    total_var = float(np.mean((raw - np.mean(raw)) ** 2))
    hf_var = float(np.mean(hf * hf))
    expected = 100.0 * np.sqrt(2.0) * sensor_sigma_nm / np.abs(t_ref_nm[both])
    return NoiseShare(
        raw_rms_pct=float(np.sqrt(total_var)),
        high_frequency_rms_pct=float(np.sqrt(hf_var)),
        high_frequency_share=min(1.0, hf_var / total_var) if total_var > 0 else 0.0,
        sensor_noise_expected_rms_pct=float(np.sqrt(np.mean(expected * expected))),
    )
