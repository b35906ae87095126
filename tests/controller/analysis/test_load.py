"""Reference load torque, eqs. (2) and (24) (docs/physics.md §2.2, §9.1), against hand
computations."""

from __future__ import annotations

import math

import numpy as np
import pytest

from controller.analysis.load import LoadColumns, LoadModel
from controller.data.builtin import load_profile
from controller.data.profile import VehicleProfile
from controller.data.rundata import COL
from controller.physics.eri import eri_breakdown

# Built-in 30 t profile, written out by hand (controller/data/builtin/profiles/30t.json).
M_KG = 30_000.0
R_M = 0.286
F_ROLL = 0.05
CDA_M2 = 1.0 * 4.84
RHO = 1.22
G = 9.81
V_SIGN = 0.1  # m/s, sgn(v) ~ tanh(v / 0.1)
DT = 0.002  # 500 Hz


def hand_road_load_nm(omega_rad_s: float, slope_deg: float) -> float:
    """Eq. (2) times R: v in m/s, smooth sign, drag v|v|."""
    v = omega_rad_s * R_M
    th = math.radians(slope_deg)
    rolling = M_KG * G * F_ROLL * math.cos(th) * math.tanh(v / V_SIGN)
    grade = M_KG * G * math.sin(th)
    aero = 0.5 * RHO * CDA_M2 * v * abs(v)
    return (rolling + grade + aero) * R_M


@pytest.fixture(scope="module")
def model() -> LoadModel:
    return LoadModel.from_profile(load_profile("30t"))


def test_from_profile_copies_the_30t_parameters(profile_30t: VehicleProfile) -> None:
    lm = LoadModel.from_profile(profile_30t)
    assert lm.mass_kg == M_KG
    assert lm.radius_m == R_M
    assert lm.rolling_resistance == F_ROLL
    assert lm.drag_area_m2 == pytest.approx(CDA_M2, rel=1e-12)
    assert lm.air_density_kg_m3 == RHO
    assert lm.gravity_m_s2 == G
    assert lm.sign_speed_m_s == V_SIGN
    # docs/physics.md §3.5: J_total = 2777.25 kg m^2 for 30 t
    assert lm.j_total_kg_m2 == pytest.approx(2777.25, abs=0.05)


@pytest.mark.parametrize(
    ("v_kmh", "slope_deg"),
    [
        (12.0, 4.0),
        (30.0, 0.0),
        (60.0, 20.0),
        (12.0, -10.0),  # downhill
        (-8.0, 0.0),  # reverse on the flat
        (-20.0, 5.0),  # reverse uphill
        (0.2, 0.0),  # inside the regularised sign region
        (0.0, 8.0),  # at rest on a slope: grade only
    ],
)
def test_road_load_matches_eq2_by_hand(model: LoadModel, v_kmh: float, slope_deg: float) -> None:
    omega = v_kmh / 3.6 / R_M
    got = model.road_load_nm(np.array([omega]), np.array([math.radians(slope_deg)]))
    assert got.shape == (1,)
    assert float(got[0]) == pytest.approx(hand_road_load_nm(omega, slope_deg), rel=1e-12, abs=1e-9)


def test_road_load_vectorised_and_specific_numbers(model: LoadModel) -> None:
    # 36 km/h = 10 m/s on the flat: rolling 14,715 N, drag 1/2*1.22*4.84*100 = 295.24 N
    omega = np.array([10.0 / R_M, -10.0 / R_M, 0.0])
    slope = np.zeros(3)
    got = model.road_load_nm(omega, slope)
    full = (M_KG * G * F_ROLL * math.tanh(100.0) + 295.24) * R_M
    assert got[0] == pytest.approx(full, rel=1e-9)
    assert got[1] == pytest.approx(-full, rel=1e-9)  # reverse: both terms oppose motion
    assert got[2] == 0.0


def test_downhill_road_load_is_negative(model: LoadModel) -> None:
    omega = np.full(3, 12.0 / 3.6 / R_M)
    slope = np.radians([-5.0, -10.0, -20.0])
    got = model.road_load_nm(omega, slope)
    assert np.all(got < 0)
    # -10 deg, 12 km/h: m g R (f cos - sin) + drag R
    v = 12.0 / 3.6
    th = math.radians(-10.0)
    expect = (
        M_KG * G * (F_ROLL * math.cos(th) * math.tanh(v / V_SIGN) + math.sin(th))
        + 0.5 * RHO * CDA_M2 * v * v
    ) * R_M
    assert got[1] == pytest.approx(expect, rel=1e-12)


def test_reference_load_forward_difference_and_backward_last(model: LoadModel) -> None:
    omega = np.array([10.0, 10.5, 10.25, 11.0])
    slope = np.radians([4.0, 4.0, 8.0, 8.0])
    j = model.j_total_kg_m2
    accel = [0.5 / DT, -0.25 / DT, 0.75 / DT, 0.75 / DT]  # last one looks back
    expect = [
        hand_road_load_nm(w, d) + j * a
        for w, d, a in zip(omega, [4.0, 4.0, 8.0, 8.0], accel, strict=True)
    ]
    got = model.reference_load_nm(omega, slope, DT)
    np.testing.assert_allclose(got, expect, rtol=1e-12)


def test_reference_load_uses_omega_next_for_last_sample(model: LoadModel) -> None:
    omega = np.array([10.0, 10.5, 10.25])
    slope = np.radians([4.0, 4.0, 4.0])
    j = model.j_total_kg_m2
    got = model.reference_load_nm(omega, slope, DT, omega_next_rad_s=9.75)
    assert got[-1] == pytest.approx(hand_road_load_nm(10.25, 4.0) + j * (-0.5 / DT), rel=1e-12)
    # the other samples do not depend on omega_next
    assert got[0] == pytest.approx(hand_road_load_nm(10.0, 4.0) + j * 0.5 / DT, rel=1e-12)


def test_reference_load_single_sample(model: LoadModel) -> None:
    one = np.array([5.0])
    sl = np.array([math.radians(12.0)])
    # no neighbour: no inertia term
    assert model.reference_load_nm(one, sl, DT)[0] == pytest.approx(
        hand_road_load_nm(5.0, 12.0), rel=1e-12
    )
    j = model.j_total_kg_m2
    assert model.reference_load_nm(one, sl, DT, omega_next_rad_s=5.01)[0] == pytest.approx(
        hand_road_load_nm(5.0, 12.0) + j * 0.01 / DT, rel=1e-9
    )


def test_reference_load_on_forward_euler_speed_equals_drive_torque(model: LoadModel) -> None:
    """docs/physics.md §9.2: T_ref of the reference-model speed is T_act to rounding."""
    rng = np.random.default_rng(7)
    n = 3000
    t = np.arange(n, dtype=np.float64) * DT
    # arbitrary drive torque: slow swings, steps and noise, between ~5 and ~45 kN m
    t_act = (
        20_000.0
        + 8_000.0 * np.sin(2 * np.pi * 0.3 * t)
        + 6_000.0 * (t > 2.5)
        + 2_000.0 * rng.standard_normal(n)
    )
    slope_deg = 4.0 + 12.0 * t / t[-1]
    j = model.j_total_kg_m2
    omega = np.empty(n + 1)
    omega[0] = 12.0 / 3.6 / R_M
    for k in range(n):
        omega[k + 1] = omega[k] + DT * (t_act[k] - hand_road_load_nm(omega[k], slope_deg[k])) / j
    slope = np.radians(slope_deg)
    t_ref = model.reference_load_nm(omega[:n], slope, DT, omega_next_rad_s=float(omega[n]))
    rel = np.abs(t_ref - t_act) / np.abs(t_act)
    assert rel.max() < 1e-6
    # without omega_next the last sample looks back and is off by the torque change
    t_ref2 = model.reference_load_nm(omega[:n], slope, DT)
    np.testing.assert_allclose(t_ref2[:-1], t_act[:-1], rtol=1e-6)
    back = hand_road_load_nm(omega[n - 1], slope_deg[-1]) + j * (omega[n - 1] - omega[n - 2]) / DT
    assert t_ref2[-1] == pytest.approx(back, rel=1e-9)
    assert abs(t_ref2[-1] - t_act[-1]) > 1.0


# --- per side (docs/physics.md §16.6) ----------------------------------------------------


def _rows(omega_l: np.ndarray, omega_r: np.ndarray, t_l: np.ndarray, t_r: np.ndarray) -> np.ndarray:
    rows = np.full((omega_l.shape[0], len(COL)), np.nan)
    rows[:, COL["slope_deg"]] = 0.0
    rows[:, COL["omega_meas_l_rad_s"]] = omega_l
    rows[:, COL["omega_meas_r_rad_s"]] = omega_r
    rows[:, COL["T_d_meas_l_Nm"]] = t_l
    rows[:, COL["T_d_meas_r_Nm"]] = t_r
    return rows


def _filled(load: LoadModel, rows: np.ndarray, split: int) -> np.ndarray:
    """The rows through LoadColumns in two pushes (a block boundary at ``split``)."""
    cols = LoadColumns(load, DT, 1000.0)
    return np.vstack(
        [cols.push(rows[:split].copy()), cols.push(rows[split:].copy()), cols.finish()]
    )


def test_straight_run_per_side_is_half_the_vehicle_at_each_sides_speed(model: LoadModel) -> None:
    omega_l = np.array([10.0, 10.5, 10.25, 11.0, 11.5])
    omega_r = np.array([10.1, 10.4, 10.5, 11.0, 11.25])
    t_l = np.array([9000.0, 900.0, -700.0, 5000.0, 6000.0])
    t_r = t_l + 100.0
    got = _filled(model, _rows(omega_l, omega_r, t_l, t_r), 2)
    j_side = model.j_total_kg_m2 / 2
    for side, omega, t_act in (("l", omega_l, t_l), ("r", omega_r, t_r)):
        accel = np.append(np.diff(omega), omega[-1] - omega[-2]) / DT  # last looks back
        expect = [
            hand_road_load_nm(w, 0.0) / 2 + j_side * a for w, a in zip(omega, accel, strict=True)
        ]
        np.testing.assert_allclose(got[:, COL[f"T_ref_{side}_Nm"]], expect, rtol=1e-12)
        np.testing.assert_array_equal(got[:, COL[f"T_act_{side}_Nm"]], t_act)
        ref = got[:, COL[f"T_ref_{side}_Nm"]]
        mu = got[:, COL[f"mu_{side}_pct"]]
        # a side's exclusion threshold is half the vehicle's: 500 N m
        keep = np.abs(ref) >= 500.0
        np.testing.assert_allclose(
            mu[keep], (ref[keep] - t_act[keep]) / ref[keep] * 100, rtol=1e-12
        )
        assert np.isnan(mu[~keep]).all()
    # the vehicle's columns are as before: eq. (24) at the mean speed
    total = LoadModel.reference_load_nm(model, 0.5 * (omega_l + omega_r), np.zeros(5), DT)
    np.testing.assert_array_equal(got[:, COL["T_ref_total_Nm"]], total)


def test_a_steady_turn_per_side_is_the_worked_example() -> None:
    """STEERING.md: 20 t, 15 m to the left at 10 km/h, at the kinematic track speeds: the
    road puts -6,264 N m on the inner (left) side and 9,077 N m on the outer (right) one."""
    profile = load_profile("20t")
    load = LoadModel.from_profile(profile, steer=True)
    v, kappa, b, r = 10 / 3.6, 1 / 15, 2.55, profile.drive_wheel_radius_m
    n = 6
    omega_l = np.full(n, v * (1 - kappa * b / 2) / r)
    omega_r = np.full(n, v * (1 + kappa * b / 2) / r)
    got = _filled(load, _rows(omega_l, omega_r, np.full(n, -6000.0), np.full(n, 9000.0)), 3)
    np.testing.assert_allclose(got[:, COL["T_ref_l_Nm"]], -6264, atol=1.0)
    np.testing.assert_allclose(got[:, COL["T_ref_r_Nm"]], 9077, atol=1.0)
    assert got[0, COL["mu_r_pct"]] == pytest.approx((9077 - 9000) / 9077 * 100, abs=0.02)


def test_a_turning_run_couples_the_sides_inertia() -> None:
    """J [alpha_l, alpha_r] with J_ll = m_b R^2 / 4 + I_z R^2 / B^2 + J_s and
    J_lr = m_b R^2 / 4 - I_z R^2 / B^2 (docs/physics.md §16.1), by hand from the ERI parts."""
    profile = load_profile("20t")
    load = LoadModel.from_profile(profile, steer=True)
    eri = eri_breakdown(profile)
    r, b, length = profile.drive_wheel_radius_m, 2.55, 3.6
    i_z = 20_000.0 * ((1.6 * length) ** 2 + b**2) / 12
    own = eri.body / 4 + i_z * r**2 / b**2 + eri.track_side + eri.roadwheels_side
    cross = eri.body / 4 - i_z * r**2 / b**2
    omega_l = np.array([10.0, 10.0, 10.02])  # the left side speeds up at the end
    omega_r = np.array([10.0, 10.01, 10.01])  # the right one first
    got = _filled(load, _rows(omega_l, omega_r, np.zeros(3), np.zeros(3)), 1)
    road = hand_road_load_nm_20t(10.0) / 2  # both tracks at 10 rad/s: no turn yet
    alpha_l, alpha_r = 0.0, 0.01 / DT
    assert got[0, COL["T_ref_l_Nm"]] == pytest.approx(
        road + own * alpha_l + cross * alpha_r, rel=1e-9
    )
    assert got[0, COL["T_ref_r_Nm"]] == pytest.approx(
        road + cross * alpha_l + own * alpha_r, rel=1e-9
    )


def hand_road_load_nm_20t(omega_rad_s: float) -> float:
    """Eq. (2) times R on the flat for the 20t profile (its other values are the 30t's)."""
    v = omega_rad_s * R_M
    return (20_000.0 * G * F_ROLL * math.tanh(v / V_SIGN) + 0.5 * RHO * CDA_M2 * v * abs(v)) * R_M


def test_a_turning_run_needs_the_steering_section() -> None:
    straight_only = load_profile("20t").model_copy(update={"steering": None})
    with pytest.raises(ValueError, match="needs a steering section"):
        LoadModel.from_profile(straight_only, steer=True)


def test_rows_after_skipped_deadlines_are_differentiated_over_their_time(
    model: LoadModel,
) -> None:
    """A realtime loop that skipped deadlines left no rows there: t_s steps by 2 and 3
    periods. On a speed ramp of 2 rad/s^2 every row's J d(omega)/dt is J 2 rad/s^2 (a
    forward difference of a line over its own step); over the nominal period the rows
    before the gaps would read 2x and 3x that. One gap falls between the two pushes."""
    k = np.array([0, 1, 2, 4, 5, 8, 9])
    t_s = k * DT
    omega = 10.0 + 2.0 * t_s
    rows = _rows(omega, omega, np.full(7, 5000.0), np.full(7, 5000.0))
    rows[:, COL["t_s"]] = t_s
    got = _filled(model, rows, 4)  # rows 0-3 first: the step from k = 5 to 8 crosses pushes
    j_side = model.j_total_kg_m2 / 2
    expect = [hand_road_load_nm(w, 0.0) / 2 + j_side * 2.0 for w in omega]
    for side in "lr":
        np.testing.assert_allclose(got[:, COL[f"T_ref_{side}_Nm"]], expect, rtol=1e-9)
    total = [hand_road_load_nm(w, 0.0) + model.j_total_kg_m2 * 2.0 for w in omega]
    np.testing.assert_allclose(got[:, COL["T_ref_total_Nm"]], total, rtol=1e-9)
