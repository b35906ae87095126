"""Load-emulation error mu, eq. (26) (docs/physics.md §9.3-§9.5): hand values, exclusion,
filter, stats."""

from __future__ import annotations

import math

import numpy as np
import pytest

from controller.analysis.mu import (
    EXCLUSION_NM,
    FILTER_CUTOFF_HZ,
    lowpass,
    mu_filtered_pct,
    mu_pct,
    mu_stats,
    noise_share,
)

FS = 500.0


def test_defaults_are_the_documented_ones() -> None:
    assert EXCLUSION_NM == 1000.0  # 2 % of the 50 kN m sensor range
    assert FILTER_CUTOFF_HZ == 5.0


def test_mu_hand_values_and_sign() -> None:
    t_ref = np.array([10_000.0, 10_000.0, -10_000.0, -10_000.0, 20_000.0, 5_000.0])
    t_act = np.array([9_800.0, 10_200.0, -9_800.0, -10_200.0, 20_000.0, 0.0])
    # (ref - act) / ref * 100
    expect = [2.0, -2.0, 2.0, -2.0, 0.0, 100.0]
    np.testing.assert_allclose(mu_pct(t_ref, t_act), expect, rtol=1e-12, atol=1e-12)


def test_mu_positive_when_bench_under_loads() -> None:
    # actual load lower than the reference (like P1-P3 in the paper): mu > 0
    assert mu_pct(np.array([25_000.0]), np.array([24_000.0]))[0] == pytest.approx(4.0)


def test_mu_exclusion_threshold() -> None:
    t_ref = np.array([999.999, -999.999, 1000.0, -1000.0, 0.0, 1000.001, 500.0])
    t_act = np.array([900.0, -900.0, 990.0, -1010.0, 5.0, 1000.001, 400.0])
    mu = mu_pct(t_ref, t_act)
    assert np.isnan(mu[[0, 1, 4, 6]]).all()
    assert mu[2] == pytest.approx(1.0)  # exactly at the threshold: included
    assert mu[3] == pytest.approx(-1.0)
    assert mu[5] == pytest.approx(0.0, abs=1e-12)


def test_mu_custom_exclusion() -> None:
    t_ref = np.array([400.0, 600.0])
    t_act = np.array([396.0, 600.0])
    mu = mu_pct(t_ref, t_act, exclusion_nm=400.0)
    assert mu[0] == pytest.approx(1.0)
    assert mu[1] == pytest.approx(0.0)
    assert np.isnan(mu_pct(t_ref, t_act, exclusion_nm=601.0)).all()


def _sine_fit(x: np.ndarray, t: np.ndarray, f: float) -> tuple[float, float]:
    """Amplitude and phase (rad) of the f-Hz component of ``x`` by least squares."""
    a = np.column_stack([np.sin(2 * np.pi * f * t), np.cos(2 * np.pi * f * t)])
    (s, c), *_ = np.linalg.lstsq(a, x, rcond=None)
    return math.hypot(s, c), math.atan2(c, s)


def test_lowpass_is_zero_phase_with_unit_gain_in_the_pass_band() -> None:
    t = np.arange(5000, dtype=np.float64) / FS  # 10 s
    x = np.sin(2 * np.pi * 1.0 * t)
    y = lowpass(x, FS)
    mid = slice(500, 4500)  # away from the edges
    amp, phase = _sine_fit(y[mid], t[mid], 1.0)
    # forward-backward 2nd-order Butterworth: |H|^2 = 1 / (1 + (f/fc)^4) = 0.99840 at 1 Hz
    assert amp == pytest.approx(1.0 / (1.0 + (1.0 / 5.0) ** 4), abs=1e-3)
    assert abs(phase) < 1e-3  # a causal 2nd-order filter would lag ~0.29 rad here
    # sample by sample, no shift
    assert np.max(np.abs(y[mid] - x[mid])) < 3e-3


def test_lowpass_attenuates_50_hz() -> None:
    t = np.arange(5000, dtype=np.float64) / FS
    x = np.sin(2 * np.pi * 50.0 * t)
    y = lowpass(x, FS)
    mid = slice(500, 4500)
    # |H|^2 at 50 Hz is about 1e-4 (analog prototype; the bilinear map makes it smaller)
    assert np.max(np.abs(y[mid])) < 2e-4


def test_lowpass_separates_mixed_signal() -> None:
    t = np.arange(5000, dtype=np.float64) / FS
    slow = 3.0 + np.sin(2 * np.pi * 0.5 * t)
    y = lowpass(slow + 0.5 * np.sin(2 * np.pi * 80.0 * t), FS)
    np.testing.assert_allclose(y[500:4500], slow[500:4500], atol=2e-3)


def test_lowpass_short_signal_passes_unchanged_as_a_copy() -> None:
    x = np.arange(9, dtype=np.float64) ** 2
    y = lowpass(x, FS)
    np.testing.assert_array_equal(y, x)
    y[0] = -1.0
    assert x[0] == 0.0


def test_mu_filtered_of_constant_ratio() -> None:
    n = 2000
    t_ref = np.full(n, 5000.0)
    t_act = np.full(n, 4900.0)
    np.testing.assert_allclose(mu_filtered_pct(t_ref, t_act, FS), 2.0, atol=1e-9)


def test_mu_filtered_exclusion_uses_filtered_reference() -> None:
    # T_ref alternates +-1500 N m at the Nyquist rate: every raw sample is above the
    # threshold, the low-passed T_ref is ~0 and every filtered sample is excluded (away from
    # the first and last 0.2 s, where the filter's edge padding leaves a transient)
    n = 2000
    t_ref = 1500.0 * (-1.0) ** np.arange(n, dtype=np.float64)
    t_act = t_ref * 0.99
    raw = mu_pct(t_ref, t_act)
    assert not np.isnan(raw).any()
    np.testing.assert_allclose(raw, 1.0, rtol=1e-9)
    assert np.isnan(mu_filtered_pct(t_ref, t_act, FS)[100:-100]).all()


def test_mu_stats_hand_array() -> None:
    mu = np.array([1.0, -2.0, np.nan, 2.0, 3.0, np.nan, -6.0])
    s = mu_stats(mu)
    assert s.n_included == 5
    assert s.n_excluded == 2
    assert s.within_2pct == pytest.approx(3 / 5)  # 1, -2, 2 (2 itself is within)
    assert s.within_5pct == pytest.approx(4 / 5)
    assert s.mean_pct == pytest.approx(-2 / 5)
    assert s.rms_pct == pytest.approx(math.sqrt((1 + 4 + 4 + 9 + 36) / 5))
    assert s.max_abs_pct == 6.0
    d = s.as_dict()
    assert set(d) == {
        "n_included",
        "n_excluded",
        "within_2pct",
        "within_5pct",
        "mean_pct",
        "rms_pct",
        "max_abs_pct",
    }
    assert d["n_included"] == 5


def test_mu_stats_boundaries_just_outside() -> None:
    s = mu_stats(np.array([2.0000001, -5.0000001, 5.0]))
    assert s.within_2pct == 0.0
    assert s.within_5pct == pytest.approx(2 / 3)  # 5.0 itself is within


def test_mu_stats_all_excluded() -> None:
    s = mu_stats(np.full(4, np.nan))
    assert s.n_included == 0
    assert s.n_excluded == 4
    for v in (s.within_2pct, s.within_5pct, s.mean_pct, s.rms_pct, s.max_abs_pct):
        assert math.isnan(v)


def test_noise_share_of_white_sensor_noise() -> None:
    rng = np.random.default_rng(1234)
    n = 20_000  # 40 s
    sigma = 50.0
    t = np.arange(n, dtype=np.float64) / FS
    t_ref = 20_000.0 + 5_000.0 * np.sin(2 * np.pi * 0.1 * t)
    # two torque sensors, each with white noise sigma, plus a steady 1 % under-load
    t_act = 0.99 * t_ref + sigma * rng.standard_normal(n) + sigma * rng.standard_normal(n)
    raw = mu_pct(t_ref, t_act)
    filt = mu_filtered_pct(t_ref, t_act, FS)
    ns = noise_share(raw, filt, t_ref, sigma)
    # 100 sqrt(2) sigma / |T_ref| in RMS over the samples, by hand
    expected = 100.0 * math.sqrt(2.0) * sigma * math.sqrt(float(np.mean(1.0 / t_ref**2)))
    assert ns.sensor_noise_expected_rms_pct == pytest.approx(expected, rel=1e-9)
    # white noise: almost all of the raw scatter lies above 5 Hz (5/250 of the band below)
    assert ns.high_frequency_share > 0.95
    assert ns.high_frequency_share <= 1.0
    assert ns.raw_rms_pct == pytest.approx(expected, rel=0.05)
    assert ns.high_frequency_rms_pct == pytest.approx(expected, rel=0.05)
    assert ns.high_frequency_rms_pct <= ns.raw_rms_pct * 1.001
    assert set(ns.as_dict()) == {
        "raw_rms_pct",
        "high_frequency_rms_pct",
        "high_frequency_share",
        "sensor_noise_expected_rms_pct",
    }


def test_noise_share_of_slow_error_is_near_zero() -> None:
    n = 20_000
    t = np.arange(n, dtype=np.float64) / FS
    t_ref = np.full(n, 20_000.0)
    t_act = t_ref * (1.0 - 0.02 * np.sin(2 * np.pi * 0.5 * t))  # mu = 2 sin(...) %, slow
    raw = mu_pct(t_ref, t_act)
    filt = mu_filtered_pct(t_ref, t_act, FS)
    ns = noise_share(raw, filt, t_ref, 0.0)
    assert ns.raw_rms_pct == pytest.approx(2.0 / math.sqrt(2.0), rel=1e-3)
    assert ns.high_frequency_share < 0.01
    assert ns.sensor_noise_expected_rms_pct == 0.0


def test_noise_share_nothing_defined() -> None:
    nan = np.full(3, np.nan)
    ns = noise_share(nan, nan, np.ones(3), 10.0)
    assert all(math.isnan(v) for v in ns.as_dict().values())
