"""Reference load torque, eqs. (2) and (24) (docs/physics.md §2.2, §9.1), against hand
computations."""

from __future__ import annotations

import math

import numpy as np
import pytest

from controller.analysis.load import LoadModel
from controller.data.builtin import load_profile
from controller.data.profile import VehicleProfile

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
