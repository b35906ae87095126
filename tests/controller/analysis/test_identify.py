"""The identification fits (docs/physics.md §17.2) on records made by hand."""

from __future__ import annotations

import math

import numpy as np
import pytest

from controller.analysis.identify import Segment, fit_dynamometer, fit_shaft

H = 0.002


def lagged(command: np.ndarray, delay: int, tau_s: float) -> np.ndarray:
    """T[k+1] = a T[k] + (1 - a) c[k - d], a = exp(-h / tau): eq. (23) with a ZOH command."""
    a = math.exp(-H / tau_s)
    out = np.zeros(command.shape[0])
    for k in range(command.shape[0] - 1):
        applied = command[k - delay] if k >= delay else 0.0
        out[k + 1] = a * out[k] + (1 - a) * applied
    return out


@pytest.mark.parametrize(("delay", "tau_s"), [(0, 0.001), (2, 0.001), (5, 0.01)])
def test_the_dynamometers_delay_and_lag_come_back(delay: int, tau_s: float) -> None:
    command = np.repeat([0.0, -3000.0, 1000.0, 2500.0, 0.0], 200)
    fit = fit_dynamometer(command, lagged(command, delay, tau_s), H)
    assert fit.command_delay_samples == delay
    assert fit.time_constant_s.value == pytest.approx(tau_s, rel=1e-9)


def test_a_step_that_reaches_the_drive_a_sample_late_is_seen_as_late() -> None:
    """Unlocked clocks: two of eight steps reach the drive one sample late (delay 3 where
    the path has 2). Step by step, each step's own response says 1 ms, and the delay is the
    steps' median; one regression over the whole record would call the dynamometer slower."""
    levels = [0.0, -6000.0, -2000.0, 0.0, 3000.0, 1500.0, 0.0, -1500.0, 0.0]
    command = np.repeat(levels, 250)
    late = {2, 5}  # the 2nd and 5th steps
    applied = command.copy()
    for i in late:
        applied[i * 250 : i * 250 + 1] = levels[i - 1]  # the old command one sample longer
    reported = lagged(applied, 2, 0.001)
    fit = fit_dynamometer(command, reported, H)
    assert fit.command_delay_samples == 2
    assert fit.time_constant_s.value == pytest.approx(0.001, rel=1e-9)
    from controller.analysis.identify import step_responses

    delays = [d for d, _ in step_responses(command, reported)]
    assert delays == [2, 3, 2, 2, 3, 2, 2, 2]


def test_a_record_without_a_command_change_is_refused() -> None:
    with pytest.raises(ValueError, match="command_nm"):
        fit_dynamometer(np.zeros(100), np.zeros(100), H)


def test_a_shaft_under_known_torque_gives_back_its_inertia_and_losses() -> None:
    """A shaft integrated by hand (J omega' = -T - B omega - T_c sgn omega, small steps):
    a torque step spins it up, then it coasts."""
    j, b, tc = 600.0, 30.0, 150.0
    command = np.concatenate([np.full(1500, -6000.0), np.zeros(6000)])
    n = command.shape[0]
    omega = np.zeros(n)
    w, fine = 0.0, 40
    for k in range(n - 1):
        for _ in range(fine):
            w += H / fine * (-command[k] - b * w - tc * math.tanh(w / 0.01)) / j
        omega[k + 1] = w
    from controller.analysis.identify import DynamometerFit, Estimate

    dyno = DynamometerFit(0, Estimate(0.0, 0.0), 0.0)
    fit = fit_shaft([Segment(command, omega)], dyno, H, (541.65, 27.0, 0.0), max_delay=2)
    assert fit.inertia_kg_m2.value == pytest.approx(j, rel=1e-3)
    assert fit.viscous_damping_nm_s_rad.value == pytest.approx(b, rel=1e-2)
    assert fit.coulomb_friction_nm.value == pytest.approx(tc, rel=1e-2)
    assert fit.measurement_delay_samples == 0
