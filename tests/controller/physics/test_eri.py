"""ERI breakdown, eqs. (4)-(13) as in docs/physics.md §3."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from controller.data.profile import VehicleProfile
from controller.physics.eri import eri_breakdown

R = 0.286


def test_notes_totals(profile_20t: VehicleProfile, profile_30t: VehicleProfile) -> None:
    # docs/physics.md §3.5: J_total = 1959.29 (20 t) and 2777.25 (30 t) kg m^2
    assert eri_breakdown(profile_20t).total == pytest.approx(1959.29, abs=0.005)
    assert eri_breakdown(profile_30t).total == pytest.approx(2777.25, abs=0.005)
    # per side, delta = 0.5: 1.81x and 2.56x the bench's J_t = 541.65
    assert eri_breakdown(profile_20t).side / 541.65 == pytest.approx(1.81, abs=0.005)
    assert eri_breakdown(profile_30t).side / 541.65 == pytest.approx(2.56, abs=0.005)


def test_breakdown_by_hand(profile_30t: VehicleProfile) -> None:
    e = eri_breakdown(profile_30t)
    assert e.body == pytest.approx((30_000 - 2 * 1500) * R**2)
    assert e.track_front == pytest.approx(2 * 152.3 * R**2 * (1 - math.cos(math.radians(28.3))))
    assert e.track_upper == pytest.approx(4 * 731.2 * R**2)
    assert e.track_rear == pytest.approx(2 * 144.0 * R**2 * (1 - math.cos(math.radians(30.1))))
    assert e.track_lower == 0.0
    assert e.track_side == pytest.approx(e.track_front + e.track_upper + e.track_rear)
    # eq. (12) corrected: n 1/2 m (r1^2 + r2^2) (R/r1)^2
    assert e.roadwheels_side == pytest.approx(6 * 0.5 * 110 * (0.33**2 + 0.22**2) * (R / 0.33) ** 2)
    assert e.total == pytest.approx(e.body + 2 * e.track_side + 2 * e.roadwheels_side)
    assert e.side == pytest.approx(e.total / 2)


def test_paper_literal_reproduces_printed_equations(profile_30t: VehicleProfile) -> None:
    lit = eri_breakdown(profile_30t, paper_literal=True)
    phys = eri_breakdown(profile_30t)
    assert lit.body == pytest.approx(30_000 * R**2)  # eq. (5) as printed: m R^2
    assert lit.roadwheels_side == pytest.approx(
        6 * 0.5 * 110 * (0.33**2 + 0.22**2) * (0.22**2 / 0.33**2)
    )  # eq. (12) as printed
    assert lit.track_side == pytest.approx(phys.track_side)  # eqs. (7)-(10) are right
    # printed eq. (5) double-counts both tracks: +2 m_track R^2 on the body
    assert lit.body - phys.body == pytest.approx(2 * 1500 * R**2)


@settings(max_examples=200, deadline=None)
@given(
    lower_m=st.floats(1.0, 6.0),
    height_m=st.floats(0.2, 1.2),
    approach_deg=st.floats(5.0, 85.0),
    departure_deg=st.floats(5.0, 85.0),
    density_kg_m=st.floats(20.0, 200.0),
    radius_m=st.floats(0.2, 0.5),
)
def test_eq10_is_2_m_track_R2_for_any_closed_track(
    lower_m: float,
    height_m: float,
    approach_deg: float,
    departure_deg: float,
    density_kg_m: float,
    radius_m: float,
) -> None:
    """docs/physics.md §3.3: for a closed track whose run masses follow its geometry, eq. (10)
    sums to exactly 2 m_track R^2. Front and rear runs rise to the same height H at phi_A, phi_D;
    the upper run spans the ground run plus both runs' horizontal reach."""
    phi_a, phi_d = math.radians(approach_deg), math.radians(departure_deg)
    front = height_m / math.sin(phi_a)
    rear = height_m / math.sin(phi_d)
    upper = lower_m + front * math.cos(phi_a) + rear * math.cos(phi_d)
    masses = {
        k: density_kg_m * length
        for k, length in (
            ("front_kg", front),
            ("upper_kg", upper),
            ("rear_kg", rear),
            ("lower_kg", lower_m),
        )
    }
    m_track = sum(masses.values())
    profile = VehicleProfile.model_validate(
        {
            "name": "geom",
            "mass_kg": 2 * m_track + 10_000,
            "drive_wheel_radius_m": radius_m,
            "frontal_area_m2": 4.0,
            "drag_coefficient": 1.0,
            "air_density_kg_m3": 1.2,
            "rolling_resistance": 0.05,
            "approach_angle_deg": approach_deg,
            "departure_angle_deg": departure_deg,
            "wheel_reducer_ratio": 30,
            "track": masses,
            "roadwheels": {
                "count_per_side": 0,
                "mass_kg": 0,
                "outer_radius_m": 0.3,
                "inner_radius_m": 0.2,
            },
        }
    )
    assert eri_breakdown(profile).track_side == pytest.approx(2 * m_track * radius_m**2, rel=1e-9)
