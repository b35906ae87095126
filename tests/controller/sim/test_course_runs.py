"""Courses by distance in the batch simulator: every value looked up at the hull's
distance, the end at the last ``s_m`` (completed) or at 3x the nominal duration (limit,
with where it stuck); ``sand-hill`` on the ``paper`` bench within the mu figure."""

from __future__ import annotations

import numpy as np
import pytest

from controller.data.builtin import load_bench, load_course, load_profile
from controller.data.course import parse_course_csv
from controller.data.course_run import course_run
from controller.data.terrain import BUILTIN_TERRAIN_CODES
from controller.sim.run import SimRun, simulate
from tests.controller.control.test_soil_turn import hand_turn

STEEP = (
    b"s_m,slope_deg,v_target_kmh,terrain\n0,0,10,snow\n20,0,10,snow\n25,25,10,snow\n60,25,10,snow\n"
)
"""20 m of level snow, then 25 deg of snow: past snow's 17.93 deg limit (TERRAIN.md §4)."""


def run_course(csv: bytes | None, name: str = "sand-hill") -> SimRun:
    profile = load_profile("20t")
    course = parse_course_csv("steep", csv) if csv is not None else load_course(name)
    run = course_run(course, profile.drive_wheel_radius_m, 500.0)
    return simulate(profile, load_bench("paper"), run.cycle, course=run)


@pytest.fixture(scope="module")
def sand_hill() -> SimRun:
    return run_course(None)


def test_sand_hill_completes_at_its_last_row(sand_hill: SimRun) -> None:
    course = load_course("sand-hill")
    s = sand_hill.column("s_m")
    assert sand_hill.status == "completed"
    assert s[-1] < course.length_m <= s[-1] + 0.01  # ends the sample it gets there
    assert sand_hill.duration_s < 1.1 * course.nominal_duration_s()
    # the course's values at the hull's distance, row by row
    np.testing.assert_allclose(sand_hill.column("slope_deg"), course.slope_deg_at(s), atol=1e-9)
    np.testing.assert_allclose(
        sand_hill.column("v_target_kmh"), course.v_target_kmh_at(s), atol=1e-9
    )
    # the terrain column changes where the course's rows say (the sample after the distance)
    codes = sand_hill.column("terrain").astype(int)
    expected = course.terrain_code_at(s)
    assert np.mean(codes == expected) > 0.9999
    assert set(codes) == {BUILTIN_TERRAIN_CODES[n] for n in ("hard", "dry-sand", "snow")}


def test_sand_hill_per_side_filtered_mu_within_2pct_99pct(sand_hill: SimRun) -> None:
    """Issue 20's figure: per-side filtered mu within +-2 % for >= 99 % of the samples."""
    assert sand_hill.analysis is not None
    for side in ("left", "right"):
        assert sand_hill.analysis["mu"]["per_side"][side]["filtered"]["within_2pct"] >= 0.99


def test_a_grade_past_the_soils_limit_ends_limit_where_it_stuck() -> None:
    run = run_course(STEEP)
    course = parse_course_csv("steep", STEEP)
    assert run.status == "limit"
    assert run.duration_s == pytest.approx(3 * course.nominal_duration_s(), abs=0.01)
    last = slice(-2500, None)  # the last 5 s
    assert np.mean(run.column("v_vehicle_kmh")[last]) < 5.0  # below half the target
    for side in "lr":
        assert np.min(run.column(f"slip_{side}")[last]) > 0.5
    s_end = float(run.column("s_m")[-1])
    assert 20.0 < s_end < 30.0
    assert "stuck at s = " in run.detail and "terrain snow" in run.detail
    assert f"slope {float(course.slope_deg_at(s_end)):.2f} deg" in run.detail
    assert run.analysis is not None
    assert run.analysis["traction_limited_s"] > 0.5 * run.duration_s


CURVY = (
    b"s_m,slope_deg,v_target_kmh,curvature_1_m,terrain\n"
    b"0,0,10,0,hard\n30,0,10,0,dry-sand\n40,0,10,0,dry-sand\n"
    b"50,0,10,0.0666666666666667,dry-sand\n130,0,10,0.0666666666666667,dry-sand\n"
    b"140,0,10,0,hard\n150,0,10,-0.05,hard\n190,0,10,-0.05,hard\n200,0,10,0,hard\n"
)
"""Hard road, a 15 m left turn on dry sand, a 20 m right turn on hard road."""


def test_a_course_turns_on_soft_ground_by_the_steering_model() -> None:
    """Curvature on soft ground (docs/physics.md §18.11): the course completes; in the sand
    curve each side's thrust is the hand derivation's (tests/controller/control/
    test_soil_turn.py) within 0.2 %, the outer track pulling and the inner one braking; in
    the hard-road curve the tracks hardly slip (below 0.02 %)."""
    hand = hand_turn("dry-sand", 15.0)
    run = run_course(CURVY)
    assert run.status == "completed"
    s = run.column("s_m")
    sand = (s > 100.0) & (s < 125.0)
    for j, side in enumerate("lr"):
        thrust = float(np.mean(run.column(f"thrust_{side}_N")[sand]))
        assert thrust == pytest.approx(hand.thrust_n[j], rel=2e-3)
    road = (s > 175.0) & (s < 190.0)
    assert np.all(run.column("terrain")[road] == BUILTIN_TERRAIN_CODES["hard"])
    for side in "lr":
        assert np.all(run.column(f"slip_{side}")[road] < 2e-4)
    assert float(np.mean(run.column("thrust_l_N")[road])) > 0.0  # a right turn: left outer
    assert float(np.mean(run.column("thrust_r_N")[road])) < 0.0
