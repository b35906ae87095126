"""Coastdown fit: coefficients recovered from roll-outs integrated here by hand (RK4)."""

from __future__ import annotations

import numpy as np
import numpy.typing as npt
import pytest

from controller.analysis.coastdown import fit_coastdown

FloatArray = npt.NDArray[np.float64]

# a road load of the size a 20 t vehicle's coastdown gives (A ~ f m g, f ~ 0.009; B the
# running gear's speed-proportional loss; C ~ rho C_D A / 2)
A_N, B_N_S_M, C_N_S2_M2 = 1800.0, 25.0, 2.4
MASS_KG = 21_000.0
SAMPLE_S = 0.1
NOISE_KMH = 0.05


def roll_out(v0_kmh: float = 60.0, stop_kmh: float = 10.0) -> tuple[FloatArray, FloatArray]:
    """m dv/dt = -(A + B v + C v^2), classical RK4 at 10 ms, sampled every 0.1 s."""

    def decel(v: float) -> float:
        return -(A_N + B_N_S_M * v + C_N_S2_M2 * v * v) / MASS_KG

    dt, v = 0.01, v0_kmh / 3.6
    speeds = [v]
    while v > stop_kmh / 3.6:
        k1 = decel(v)
        k2 = decel(v + dt / 2 * k1)
        k3 = decel(v + dt / 2 * k2)
        k4 = decel(v + dt * k3)
        v += dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        speeds.append(v)
    every = round(SAMPLE_S / dt)
    speed = np.array(speeds[::every], dtype=np.float64)
    return np.arange(speed.size, dtype=np.float64) * SAMPLE_S, speed


def test_an_exact_roll_out_gives_its_coefficients() -> None:
    t, v = roll_out()
    fit = fit_coastdown(t, v, MASS_KG)
    assert fit.a_n == pytest.approx(A_N, rel=1e-5)
    assert fit.b_n_s_m == pytest.approx(B_N_S_M, rel=1e-5)
    assert fit.c_n_s2_m2 == pytest.approx(C_N_S2_M2, rel=1e-5)
    assert fit.residual_max_abs_kmh < 1e-4
    assert fit.n_samples == t.size


def test_noisy_roll_outs_stay_within_their_standard_errors() -> None:
    """20 recordings with 0.05 km/h of white noise: each coefficient is within 2 standard
    errors in most of them (95 % for a calibrated error), the residual is the noise."""
    t, v = roll_out()
    within = np.zeros(3)
    runs = 20
    for seed in range(runs):
        noisy = v + np.random.default_rng(seed).normal(0.0, NOISE_KMH / 3.6, v.size)
        fit = fit_coastdown(t, noisy, MASS_KG)
        errors = np.array([fit.a_n - A_N, fit.b_n_s_m - B_N_S_M, fit.c_n_s2_m2 - C_N_S2_M2])
        se = np.array([fit.a_se_n, fit.b_se_n_s_m, fit.c_se_n_s2_m2])
        within += np.abs(errors) <= 2 * se
        assert fit.a_n == pytest.approx(A_N, rel=0.02)
        assert fit.residual_rms_kmh == pytest.approx(NOISE_KMH, rel=0.15)
    assert np.all(within >= 0.8 * runs)


def test_mass_scales_the_coefficients() -> None:
    # the same speed trace with twice the effective mass needs twice the force
    t, v = roll_out()
    fit = fit_coastdown(t, v, 2 * MASS_KG)
    assert fit.a_n == pytest.approx(2 * A_N, rel=1e-5)
    assert fit.c_n_s2_m2 == pytest.approx(2 * C_N_S2_M2, rel=1e-5)
