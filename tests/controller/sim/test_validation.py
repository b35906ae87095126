"""Model validation (Section 6.2): replay drive torques, compare simulated and recorded speeds."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
import pytest

from controller.data.bench import BenchConfig
from controller.data.builtin import load_bench, load_cycle, load_profile
from controller.data.cycle import validate_cycle
from controller.data.errors import InputError
from controller.data.profile import VehicleProfile
from controller.sim.run import COL, simulate
from controller.sim.validation import ModelValidation, speed_fit, validate_model

FloatArray = npt.NDArray[np.float64]

R_M = 0.286
M_KG = 30_000.0
J_TOTAL = 2777.25  # docs/physics.md §3.5, 30 t
H = 0.002


def hand_road_load_nm(omega: float, slope_deg: float) -> float:
    v = omega * R_M
    th = math.radians(slope_deg)
    return (
        M_KG * 9.81 * (0.05 * math.cos(th) * math.tanh(v / 0.1) + math.sin(th))
        + 0.5 * 1.22 * 4.84 * v * abs(v)
    ) * R_M


@dataclass(frozen=True)
class Recorded:
    profile: VehicleProfile
    bench: BenchConfig
    t_s: FloatArray
    slope_deg: FloatArray
    torque_nm: FloatArray  # (n, 2)
    omega_rad_s: FloatArray  # (n, 2)


@pytest.fixture(scope="module")
def recorded() -> Recorded:
    """A simulated run of the 30 t profile on the paper bench over the slopes cycle."""
    profile, bench = load_profile("30t"), load_bench("paper")
    chunks: list[FloatArray] = []
    run = simulate(profile, bench, load_cycle("slopes"), sink=chunks.append)
    assert run.status == "completed"
    rows = np.vstack(chunks)
    return Recorded(
        profile,
        bench,
        rows[:, COL["t_s"]].copy(),
        rows[:, COL["slope_deg"]].copy(),
        rows[:, [COL["T_d_l_Nm"], COL["T_d_r_Nm"]]].copy(),
        rows[:, [COL["omega_act_l_rad_s"], COL["omega_act_r_rad_s"]]].copy(),
    )


@pytest.fixture(scope="module")
def baseline(recorded: Recorded) -> ModelValidation:
    r = recorded
    return validate_model(r.profile, r.bench, r.t_s, r.slope_deg, r.torque_nm, r.omega_rad_s)


def test_speed_fit_by_hand() -> None:
    rec = np.array([10.0, 11.0, 12.0, 14.0])
    sim = rec + np.array([0.1, -0.1, 0.3, -0.1])
    fit = speed_fit(sim, rec, R_M)
    rmse = math.sqrt((0.01 + 0.01 + 0.09 + 0.01) / 4)
    assert fit.rmse_rad_s == pytest.approx(rmse, rel=1e-12)
    assert fit.max_abs_rad_s == pytest.approx(0.3, rel=1e-12)
    assert fit.nrmse == pytest.approx(rmse / 4.0, rel=1e-12)  # range 10..14
    assert fit.rmse_kmh == pytest.approx(rmse * R_M * 3.6, rel=1e-12)
    assert fit.max_abs_kmh == pytest.approx(0.3 * R_M * 3.6, rel=1e-12)
    assert set(fit.as_dict()) == {"rmse_rad_s", "max_abs_rad_s", "nrmse", "rmse_kmh", "max_abs_kmh"}


def test_speed_fit_constant_recording_has_no_nrmse() -> None:
    fit = speed_fit(np.array([1.0, 1.2]), np.array([1.0, 1.0]), R_M)
    assert math.isnan(fit.nrmse)
    assert fit.rmse_rad_s == pytest.approx(math.sqrt(0.02))


def test_steady_replay_holds_speed(profile_30t: VehicleProfile, paper_bench: BenchConfig) -> None:
    # drive torque = road load at 12 km/h on 4 deg: nothing accelerates
    n = 1001
    t = np.arange(n, dtype=np.float64) * H
    w0 = 12.0 / 3.6 / R_M
    torque = np.full((n, 2), 0.5 * hand_road_load_nm(w0, 4.0))
    rec = np.full((n, 2), w0)
    v = validate_model(profile_30t, paper_bench, t, np.full(n, 4.0), torque, rec)
    assert v.status == "completed"
    assert v.left.rmse_rad_s < 1e-6
    assert v.right.max_abs_rad_s < 1e-6
    assert math.isnan(v.left.nrmse)  # a constant recording has no range


def test_replay_follows_hand_reference_model_on_a_slope_change(
    profile_30t: VehicleProfile, paper_bench: BenchConfig
) -> None:
    # constant drive torque, slope 4 -> 8 deg at 1 s: the vehicle slows down; the bench
    # follows omega[k+1] = omega[k] + h (T_l + T_r - T_R(omega[k], theta[k])) / J_total
    n = 2501
    t = np.arange(n, dtype=np.float64) * H
    slope = np.where(t < 1.0, 4.0, 8.0)
    w0 = 12.0 / 3.6 / R_M
    total = hand_road_load_nm(w0, 4.0)
    w = np.empty(n)
    w[0] = w0
    for k in range(n - 1):
        w[k + 1] = w[k] + H * (total - hand_road_load_nm(w[k], slope[k])) / J_TOTAL
    assert w[0] - w[-1] > 8.0  # a real test: more than 8 rad/s of speed change
    torque = np.full((n, 2), 0.5 * total)
    v = validate_model(profile_30t, paper_bench, t, slope, torque, np.column_stack([w, w]))
    assert v.status == "completed"
    for fit in (v.left, v.right):
        assert fit.rmse_rad_s < 5e-4  # a one-sample slip of the slope would give ~4e-3
        assert fit.max_abs_rad_s < 5e-3
        assert fit.nrmse == pytest.approx(fit.rmse_rad_s / (w[0] - w[-1]), rel=1e-9)


def test_replayed_torque_is_measured_at_its_own_sample(
    profile_30t: VehicleProfile, paper_bench: BenchConfig
) -> None:
    n = 501
    t = np.arange(n, dtype=np.float64) * H
    w0 = 12.0 / 3.6 / R_M
    side = np.full(n, 0.5 * hand_road_load_nm(w0, 4.0))
    side[100:] += 5000.0
    cycle = validate_cycle(
        "step", {"t_s": t, "slope_deg": np.full(n, 4.0), "T_d_l_Nm": side, "T_d_r_Nm": side}
    )
    chunks: list[FloatArray] = []
    simulate(profile_30t, paper_bench, cycle, initial_speed_kmh=12.0, sink=chunks.append)
    rows = np.vstack(chunks)
    # paper bench: no torque noise, so the sensor reads the replayed torque exactly
    np.testing.assert_allclose(rows[:, COL["T_d_meas_l_Nm"]], side, atol=1e-9)


def test_replay_of_torque_step_follows_hand_reference_model(
    profile_30t: VehicleProfile, paper_bench: BenchConfig
) -> None:
    n = 2501
    t = np.arange(n, dtype=np.float64) * H
    w0 = 12.0 / 3.6 / R_M
    total = np.full(n, hand_road_load_nm(w0, 4.0))
    total[500:] += 10_000.0
    w = np.empty(n)
    w[0] = w0
    for k in range(n - 1):
        w[k + 1] = w[k] + H * (total[k] - hand_road_load_nm(w[k], 4.0)) / J_TOTAL
    torque = np.column_stack([total / 2, total / 2])
    v = validate_model(
        profile_30t, paper_bench, t, np.full(n, 4.0), torque, np.column_stack([w, w])
    )
    assert abs(v.simulated_rad_s[-1, 0] - w[-1]) < 1e-3


def test_replay_of_simulated_run_reproduces_its_speeds(baseline: ModelValidation) -> None:
    # A ZOH replay of a drive torque that moved within each sample (10 ms motor lag) cannot
    # be exact to 1e-6 rad/s; with the torque on time the residual is ~1e-5 rad/s.
    for fit in (baseline.left, baseline.right):
        assert fit.rmse_rad_s < 1e-4
        assert fit.max_abs_rad_s < 1e-3


def test_replay_of_simulated_run_shape_and_status(
    recorded: Recorded, baseline: ModelValidation
) -> None:
    n = recorded.t_s.shape[0]
    assert baseline.status == "completed"
    assert baseline.simulated_rad_s.shape == (n, 2)
    assert baseline.recorded_rad_s.shape == (n, 2)
    np.testing.assert_allclose(baseline.t_s, recorded.t_s, atol=1e-12)
    np.testing.assert_array_equal(baseline.recorded_rad_s, recorded.omega_rad_s)
    # the simulated bench starts at the recorded start speed
    np.testing.assert_allclose(baseline.simulated_rad_s[0], recorded.omega_rad_s[0], rtol=1e-12)
    # it is the same run within a small fraction of the speed range (~10.8 rad/s)
    for fit in (baseline.left, baseline.right):
        assert fit.nrmse < 0.05
        span = float(np.ptp(recorded.omega_rad_s[:, 0]))
        assert fit.nrmse == pytest.approx(fit.rmse_rad_s / span, rel=1e-12)
        assert fit.rmse_kmh == pytest.approx(fit.rmse_rad_s * R_M * 3.6, rel=1e-12)
    d = baseline.as_dict()
    assert set(d) == {"status", "left", "right", "held_samples"}
    assert d["held_samples"] == 0
    assert set(d["left"]) == {"rmse_rad_s", "max_abs_rad_s", "nrmse", "rmse_kmh", "max_abs_kmh"}


def test_perturbed_recording_gives_expected_rmse(
    recorded: Recorded, baseline: ModelValidation
) -> None:
    r = recorded
    t = r.t_s - r.t_s[0]
    a = 0.5  # rad/s; 100 s holds whole periods of 0.25 Hz
    d = np.column_stack([a * np.sin(2 * np.pi * 0.25 * t), np.where(t > 0, 0.3, 0.0)])
    assert np.all(d[0] == 0.0)  # the start speed (from the first sample) is unchanged
    pert = validate_model(r.profile, r.bench, r.t_s, r.slope_deg, r.torque_nm, r.omega_rad_s + d)
    # the simulation does not depend on the recording beyond its first sample
    np.testing.assert_array_equal(pert.simulated_rad_s, baseline.simulated_rad_s)
    n = t.shape[0]
    rms_d = (a / math.sqrt(2.0) * math.sqrt((n - 1) / n), 0.3 * math.sqrt((n - 1) / n))
    for i, (fit, base) in enumerate(
        zip((pert.left, pert.right), (baseline.left, baseline.right), strict=True)
    ):
        # triangle inequality: | rms(e - d) - rms(d) | <= rms(e), e = baseline error
        assert abs(fit.rmse_rad_s - rms_d[i]) <= base.rmse_rad_s + 1e-12
        # exactly: the error is the baseline error minus the perturbation
        e = baseline.simulated_rad_s[:, i] - r.omega_rad_s[:, i] - d[:, i]
        assert fit.rmse_rad_s == pytest.approx(math.sqrt(float(np.mean(e * e))), rel=1e-9)
        span = float(np.ptp(r.omega_rad_s[:, i] + d[:, i]))
        assert fit.nrmse == pytest.approx(fit.rmse_rad_s / span, rel=1e-12)
    # the sine peaks at +-0.5: max |error| is 0.5 to within the baseline's max error
    assert abs(pert.left.max_abs_rad_s - a) <= baseline.left.max_abs_rad_s + 1e-3


def test_start_speed_is_mean_of_recorded_first_sample(
    profile_30t: VehicleProfile, paper_bench: BenchConfig
) -> None:
    n = 11
    t = np.arange(n, dtype=np.float64) * H
    rec = np.full((n, 2), 10.0)
    rec[0] = (9.0, 11.0)
    torque = np.full((n, 2), 0.5 * hand_road_load_nm(10.0, 0.0))
    v = validate_model(profile_30t, paper_bench, t, np.zeros(n), torque, rec)
    np.testing.assert_allclose(v.simulated_rad_s[0], [10.0, 10.0], rtol=1e-12)


def test_mismatched_sample_rate_raises_input_error(
    profile_30t: VehicleProfile, paper_bench: BenchConfig
) -> None:
    n = 100
    t = np.arange(n, dtype=np.float64) * 0.001  # 1 kHz against the 500 Hz bench
    with pytest.raises(InputError) as exc:
        validate_model(
            profile_30t,
            paper_bench,
            t,
            np.zeros(n),
            np.full((n, 2), 1000.0),
            np.full((n, 2), 5.0),
            source="rec.csv",
        )
    assert exc.value.field == "t_s"
    assert exc.value.source == "rec.csv"
    assert "500" in exc.value.rule
