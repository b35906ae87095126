"""The compiled reference model on soft soil (controller.control.soil_model) against the
closed-form steady state of docs/physics.md §18.5: driven by the steady drive torque on each
side, with the bench following its reference, the model settles at the closed form's slip
and sprocket speed and holds the hull's speed; on a grade past the soil's limit the hull
slows and the tracks spin."""

from __future__ import annotations

import math

import pytest

from controller.control.records import LAW_SPEED_TRACKING, Record
from controller.control.setup import controller_params, initial_controller_state
from controller.control.step import controller_step
from controller.data.builtin import load_bench, load_profile
from controller.data.errors import InputError
from controller.data.terrain import load_terrain
from controller.physics.soil import max_climbable_slope_rad, steady_state

H_S = 0.002
V_M_S = 10 / 3.6


def run(p: Record, s: Record, torque_nm: float, slope_rad: float, seconds: float) -> None:
    """The bench follows the reference exactly (the speeds it reads are the model's)."""
    for _ in range(round(seconds / H_S)):
        w_l, w_r = float(s.omega_ref_side_rad_s[0]), float(s.omega_ref_side_rad_s[1])
        controller_step(s, p, torque_nm, torque_nm, w_l, w_r, slope_rad, H_S)


def start(
    terrain_name: str, slope_rad: float, omega0_rad_s: float | None = None
) -> tuple[Record, Record]:
    """The model at 10 km/h, its sprockets at ``omega0_rad_s`` (default: rigid, no slip)."""
    profile = load_profile("20t")
    terrain = load_terrain(terrain_name)
    p = controller_params(profile, load_bench("paper"), terrains=[terrain])
    s = initial_controller_state(p, V_M_S / profile.drive_wheel_radius_m, (0, 0), (0, 0), 0.0)
    if omega0_rad_s is not None:
        s.omega_ref_side_rad_s[:] = omega0_rad_s
    return p, s


@pytest.mark.parametrize(
    ("terrain_name", "slope_deg"),
    [("dry-sand", 0.0), ("dry-sand", 10.0), ("snow", 0.0), ("snow", 10.0), ("clayey-soil", 10.0)],
)
def test_steady_straight_run_settles_at_the_closed_form(
    terrain_name: str, slope_deg: float
) -> None:
    """Started at the closed form's sprocket speed, the model stays there: its steady state
    is the closed form's. Started rigid (no slip), it finds the closed form's slip within
    milliseconds; the hull meanwhile loses a little speed (the thrust builds up), and the
    sprockets run at that speed over 1 - slip."""
    slope = math.radians(slope_deg)
    terrain = load_terrain(terrain_name)
    assert terrain is not None
    steady = steady_state(load_profile("20t"), terrain, V_M_S, slope)
    p, s = start(terrain_name, slope, steady.omega_rad_s)
    assert p.soil == 1 and p.law == LAW_SPEED_TRACKING
    run(p, s, steady.drive_torque_nm, slope, 2.0)
    for side in (0, 1):
        assert abs(100 * (s.slip[side] - steady.slip)) < 0.05  # percentage points
        assert s.omega_ref_side_rad_s[side] == pytest.approx(steady.omega_rad_s, abs=1e-4)
        assert s.thrust_n[side] == pytest.approx(steady.thrust_n, rel=1e-3)
    assert s.v_hull_m_s == pytest.approx(V_M_S, abs=1e-4)
    assert s.s_hull_m == pytest.approx(2.0 * V_M_S, rel=1e-4)
    p, s = start(terrain_name, slope)
    run(p, s, steady.drive_torque_nm, slope, 0.1)
    radius = load_profile("20t").drive_wheel_radius_m
    for side in (0, 1):
        assert abs(100 * (s.slip[side] - steady.slip)) < 0.05
        assert s.omega_ref_side_rad_s[side] * radius * (1 - steady.slip) == pytest.approx(
            s.v_hull_m_s, rel=1e-3
        )
    assert V_M_S - 0.05 < s.v_hull_m_s <= V_M_S


def test_a_grade_past_the_soil_s_limit_cannot_be_climbed() -> None:
    """Dry sand holds about 28.4 deg at crawl; at 32 deg the thrust saturates whatever the
    drive gives (here twice the thrust ceiling's torque): the hull slows and rolls back,
    and the tracks spin (slip towards 1)."""
    profile, terrain = load_profile("20t"), load_terrain("dry-sand")
    assert terrain is not None
    limit = max_climbable_slope_rad(profile, terrain)
    slope = math.radians(32.0)
    assert slope > limit
    p, s = start("dry-sand", slope)
    torque = 2 * 0.5 * profile.mass_kg * 9.81 * profile.drive_wheel_radius_m
    run(p, s, torque, slope, 3.0)
    assert s.v_hull_m_s < 0.5 * V_M_S
    assert min(s.slip[0], s.slip[1]) > 0.5


def test_soil_needs_tracks_and_refuses_imd() -> None:
    profile, bench, terrain = load_profile("20t"), load_bench("paper"), load_terrain("snow")
    with pytest.raises(InputError) as err:
        controller_params(profile, bench, "imd", terrains=[terrain])
    assert err.value.field == "imd" and "J_s" in str(err.value)
    bare = profile.model_copy(update={"tracks": None})
    with pytest.raises(InputError) as err:
        controller_params(bare, bench, terrains=[terrain])
    assert err.value.field == "tracks"
    rigid = controller_params(profile, bench, terrains=[None])
    assert rigid.soil == 0  # hard ground alone: the rigid model, as before
