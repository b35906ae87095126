"""Road load, eq. (2) as in docs/physics.md §2.2, against hand calculations and the paper's
Table 3."""

from __future__ import annotations

import math

import numpy as np
import pytest

from controller.data.profile import VehicleProfile
from controller.physics.constants import GRAVITY_M_S2, SIGN_SPEED_M_S
from controller.physics.road_load import road_load_force_n, road_load_torque_nm


def physical(p: VehicleProfile) -> tuple[float, float, float]:
    """f, C_D A (m^2), rho (kg/m^3) of a profile that gives them."""
    f, cda, rho = p.rolling_resistance, p.drag_area_m2, p.air_density_kg_m3
    assert f is not None and cda is not None and rho is not None
    return f, cda, rho


def torque(p: VehicleProfile, omega: float, slope_deg: float) -> float:
    return float(
        road_load_torque_nm(
            omega,
            math.radians(slope_deg),
            p.mass_kg,
            p.drive_wheel_radius_m,
            *physical(p),
            GRAVITY_M_S2,
            SIGN_SPEED_M_S,
        )
    )


def test_hand_calculation_30t_12kmh_4deg(profile_30t: VehicleProfile) -> None:
    v = 12 / 3.6  # m/s
    omega = v / 0.286
    theta = math.radians(4)
    rolling = 30_000 * 9.81 * 0.05 * math.cos(theta) * math.tanh(v / 0.1)
    grade = 30_000 * 9.81 * math.sin(theta)
    aero = 0.5 * 1.22 * 1.0 * 4.84 * v * v  # v in m/s (docs/physics.md §2.2), not km/h
    assert torque(profile_30t, omega, 4.0) == pytest.approx(
        (rolling + grade + aero) * 0.286, rel=1e-12
    )


def test_aero_drag_uses_metres_per_second(profile_30t: VehicleProfile) -> None:
    # flat road, 36 km/h = 10 m/s: drag is 1/2 rho C_D A v^2 = 295.24 N, not 12.96x that
    flat_rolling = 30_000 * 9.81 * 0.05 * math.tanh(10 / 0.1)
    force = road_load_force_n(10.0, 0.0, 30_000.0, 0.05, 4.84, 1.22, 9.81, SIGN_SPEED_M_S)
    assert force - flat_rolling == pytest.approx(295.24, abs=0.01)


def test_opposes_motion_through_zero_and_in_reverse(profile_30t: VehicleProfile) -> None:
    for omega in (0.05, 1.0, 20.0):
        assert torque(profile_30t, -omega, 0.0) == pytest.approx(-torque(profile_30t, omega, 0.0))
        assert torque(profile_30t, omega, 0.0) > 0
    assert torque(profile_30t, 0.0, 0.0) == 0.0
    # smooth through zero: no jump between tiny negative and tiny positive speeds
    assert abs(torque(profile_30t, 1e-6, 0.0) - torque(profile_30t, -1e-6, 0.0)) < 1.0


def test_downhill_road_load_is_negative(profile_30t: VehicleProfile) -> None:
    # on -8 deg gravity outweighs rolling resistance: the road drives the vehicle
    t = torque(profile_30t, 10.0, -8.0)
    theta = math.radians(-8)
    expected = 30_000 * 9.81 * 0.286 * (0.05 * math.cos(theta) + math.sin(theta))
    assert t < 0
    assert t == pytest.approx(expected, abs=15.0)  # aero at 10.3 km/h is ~10 N m


def test_arrays_and_scalars_agree(profile_30t: VehicleProfile) -> None:
    omega = np.linspace(-5, 40, 11)
    slope = np.radians(np.linspace(-20, 20, 11))
    p = profile_30t
    vec = road_load_torque_nm(
        omega,
        slope,
        p.mass_kg,
        p.drive_wheel_radius_m,
        *physical(p),
        GRAVITY_M_S2,
        SIGN_SPEED_M_S,
    )
    scal = [torque(p, float(w), math.degrees(float(s))) for w, s in zip(omega, slope, strict=True)]
    np.testing.assert_allclose(vec, scal, rtol=1e-12)


@pytest.mark.parametrize(
    ("slope_deg", "paper_reference_nm"),
    [
        (4, 10_173.59),
        (8, 16_163.96),
        (12, 21_587.55),
        (15, 25_693.44),
        (18, 30_045.67),
        (20, 33_130.49),
    ],
)
def test_table3_slopes_within_2pct(
    profile_30t: VehicleProfile, slope_deg: float, paper_reference_nm: float
) -> None:
    # docs/physics.md §11: Table 3's reference load is the total at both drive wheels, road
    # load only, here at the cycle's 12 km/h.
    t = torque(profile_30t, 12 / 3.6 / 0.286, slope_deg)
    assert abs(t - paper_reference_nm) / paper_reference_nm < 0.02


# --- coastdown coefficients (docs/physics.md §2.5) ------------------------------


def test_coastdown_coefficients_give_a_plus_b_v_plus_c_v_squared() -> None:
    from controller.data.builtin import load_profile
    from controller.physics.road_load import road_load_force_n, road_terms

    a, b, c = 9000.0, 120.0, 2.5
    base = load_profile("20t")
    coefficients = {"a_n": a, "b_n_s_m": b, "c_n_s2_m2": c}
    profile = base.model_validate({**base.model_dump(), "road_load": coefficients})
    t = road_terms(profile)
    for v, slope_deg in ((10.0, 0.0), (4.0, 8.0), (-3.0, 0.0)):
        th = math.radians(slope_deg)
        f = road_load_force_n(
            v,
            th,
            profile.mass_kg,
            t.rolling_resistance,
            t.drag_area_m2,
            t.air_density_kg_m3,
            9.81,
            0.1,
            t.linear_n_s_m,
        )
        # by hand: A sgn(v) cos(theta) + B v + C v |v| + m g sin(theta)
        expect = (
            a * math.tanh(v / 0.1) * math.cos(th)
            + b * v
            + c * v * abs(v)
            + 20_000 * 9.81 * math.sin(th)
        )
        assert f == pytest.approx(expect, rel=1e-12)
    # the physical parameters are B = 0 and the printed eq. (2)
    plain = road_terms(base)
    assert (
        plain.rolling_resistance,
        plain.drag_area_m2,
        plain.air_density_kg_m3,
        plain.linear_n_s_m,
    ) == (0.05, 4.84, 1.22, 0.0)


def test_bad_coastdown_coefficients_are_named() -> None:
    import json

    from controller.data.builtin import load_profile, parse_json_model
    from controller.data.errors import InputError
    from controller.data.profile import VehicleProfile

    doc = load_profile("20t").model_dump()
    doc["road_load"] = {"a_n": -1.0, "b_n_s_m": 0.0, "c_n_s2_m2": 1.0}
    with pytest.raises(InputError, match=r"road_load\.a_n"):
        parse_json_model("p.json", json.dumps(doc).encode(), VehicleProfile)
