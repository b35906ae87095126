"""Speed tracking statistics and lag estimation against known synthetic signals."""

from __future__ import annotations

import math

import numpy as np
import pytest

from controller.analysis.tracking import MAX_LAG_S, lag_s, tracking

DT = 0.002
R_M = 0.286


def smooth(t: np.ndarray) -> np.ndarray:
    out: np.ndarray = 10.0 + np.sin(2 * np.pi * 1.0 * t) + 0.5 * np.sin(2 * np.pi * 0.37 * t + 1.0)
    return out


@pytest.mark.parametrize("delay_ms", [7.3, 1.1, 2.0, 10.0, 51.7, 199.0])
def test_lag_recovers_known_delay(delay_ms: float) -> None:
    t = np.arange(5000, dtype=np.float64) * DT
    ref = smooth(t)
    act = smooth(t - delay_ms / 1000.0)
    assert lag_s(ref, act, DT) == pytest.approx(delay_ms / 1000.0, abs=0.2e-3)


def test_lag_recovers_sub_half_sample_delay() -> None:
    t = np.arange(5000, dtype=np.float64) * DT
    ref = smooth(t)
    act = smooth(t - 0.0009)  # 0.45 sample
    assert lag_s(ref, act, DT) == pytest.approx(0.0009, abs=0.2e-3)


def test_lag_of_identical_signals_is_zero() -> None:
    t = np.arange(5000, dtype=np.float64) * DT
    ref = smooth(t)
    assert lag_s(ref, ref.copy(), DT) == pytest.approx(0.0, abs=1e-6)


def test_lag_of_constant_reference_is_zero() -> None:
    ref = np.full(1000, 5.0)
    act = 5.0 + 0.01 * np.sin(np.arange(1000))
    assert lag_s(ref, act, DT) == 0.0


def test_lag_is_capped_at_max_lag() -> None:
    t = np.arange(5000, dtype=np.float64) * DT
    ref = 10.0 + np.sin(2 * np.pi * 0.05 * t)  # very slow: a 0.5 s delay is unambiguous
    act = 10.0 + np.sin(2 * np.pi * 0.05 * (t - 0.5))
    assert MAX_LAG_S == 0.2
    assert lag_s(ref, act, DT) == pytest.approx(MAX_LAG_S, abs=1e-12)


def test_tracking_rms_and_max_in_kmh_by_hand() -> None:
    ref = np.full(4, 10.0)
    err = np.array([0.1, -0.2, 0.3, 0.0])  # rad/s
    tr = tracking(ref, ref + err, R_M, DT)
    kmh = err * R_M * 3.6
    assert tr.rms_kmh == pytest.approx(math.sqrt(float(np.mean(kmh**2))), rel=1e-12)
    assert tr.rms_kmh == pytest.approx(math.sqrt(0.14 / 4) * R_M * 3.6, rel=1e-12)
    assert tr.max_abs_kmh == pytest.approx(0.3 * R_M * 3.6, rel=1e-12)  # 0.30888 km/h
    assert tr.lag_ms == 0.0  # constant reference


def test_tracking_lag_in_ms_and_dict() -> None:
    t = np.arange(5000, dtype=np.float64) * DT
    ref = smooth(t)
    act = smooth(t - 0.0073)
    tr = tracking(ref, act, R_M, DT)
    assert tr.lag_ms == pytest.approx(7.3, abs=0.2)
    # error of a delayed signal: e(t) ~ -d * ref'(t)
    d_ref = np.gradient(ref, DT)
    expect_rms = math.sqrt(float(np.mean((0.0073 * d_ref) ** 2))) * R_M * 3.6
    assert tr.rms_kmh == pytest.approx(expect_rms, rel=0.02)
    assert set(tr.as_dict()) == {"rms_kmh", "max_abs_kmh", "lag_ms"}


def test_tracking_sign_does_not_matter_for_rms() -> None:
    ref = np.full(10, 3.0)
    a = tracking(ref, ref + 0.05, R_M, DT)
    b = tracking(ref, ref - 0.05, R_M, DT)
    assert a.rms_kmh == pytest.approx(b.rms_kmh)
    assert a.rms_kmh == pytest.approx(0.05 * R_M * 3.6)
