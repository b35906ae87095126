"""Steady straight runs on soft soil through the batch simulator (what pace fast runs): the
whole bench (driver, motors, sensors, delays, plant) with the soil reference model, against
TERRAIN.md §4's closed form and its printed worked examples; hard ground's vehicle columns."""

from __future__ import annotations

import math

import numpy as np
import pytest

from controller.data.builtin import load_bench, load_profile
from controller.data.cycle import Cycle
from controller.data.terrain import BUILTIN_TERRAINS
from controller.physics.soil import steady_state
from controller.sim.run import SimRun, simulate

SECONDS = 10.0
V_KMH = 10.0

WORKED = {
    # TERRAIN.md §4, 20 t at 10 km/h: slip (%), T_d per side (N m)
    ("dry-sand", 0.0): (0.018, 1603.0),
    ("dry-sand", 10.0): (0.609, 6448.0),
    ("snow", 0.0): (0.324, 2798.8),
    ("snow", 10.0): (2.489, 7615.3),
    ("clayey-soil", 10.0): (0.603, 6291.7),
}


def steady_cycle(slope_deg: float, seconds: float = SECONDS) -> Cycle:
    n = round(seconds * 500) + 1
    return Cycle(
        name=f"steady {slope_deg:g} deg",
        t_s=np.arange(n) / 500,
        slope_deg=np.full(n, slope_deg),
        v_target_kmh=np.full(n, V_KMH),
    )


def steady_run(terrain: str, slope_deg: float) -> SimRun:
    return simulate(
        load_profile("20t"),
        load_bench("paper"),
        steady_cycle(slope_deg),
        terrain=BUILTIN_TERRAINS[terrain],
    )


def last_second(run: SimRun, name: str) -> float:
    return float(np.mean(run.column(name)[-500:]))


@pytest.mark.parametrize("slope_deg", [0.0, 10.0])
@pytest.mark.parametrize("terrain", sorted(BUILTIN_TERRAINS))
def test_steady_run_on_each_soil_matches_the_closed_form(terrain: str, slope_deg: float) -> None:
    """Slip per side within 0.05 percentage points, drive torque per side within 1 %, hull
    at the target (the driver holds it on the hull speed)."""
    run = steady_run(terrain, slope_deg)
    assert run.status == "completed"
    closed = steady_state(
        load_profile("20t"), BUILTIN_TERRAINS[terrain], V_KMH / 3.6, math.radians(slope_deg)
    )
    for side in "lr":
        assert abs(last_second(run, f"slip_{side}") - closed.slip) * 100 <= 0.05
        torque = last_second(run, f"T_d_{side}_Nm")
        assert torque == pytest.approx(closed.drive_torque_nm, rel=0.01)
    assert last_second(run, "v_vehicle_kmh") == pytest.approx(V_KMH, abs=0.01)
    terrain_cols = run.column("terrain")
    assert np.all(terrain_cols == terrain_cols[0]) and terrain_cols[0] > 0


@pytest.mark.parametrize(("terrain", "slope_deg"), sorted(WORKED))
def test_steady_run_matches_the_printed_worked_examples(terrain: str, slope_deg: float) -> None:
    """The spec's table itself (slip printed to 0.001 %, torque to 0.1 N m)."""
    slip_pct, torque_nm = WORKED[(terrain, slope_deg)]
    run = steady_run(terrain, slope_deg)
    for side in "lr":
        assert abs(last_second(run, f"slip_{side}") * 100 - slip_pct) <= 0.05
        assert last_second(run, f"T_d_{side}_Nm") == pytest.approx(torque_nm, rel=0.01)


def test_hard_ground_vehicle_columns() -> None:
    """No slip; the hull at omega_ref R; each side's thrust its half of the road load as a
    force; terrain code 0 (and every older column as before: the Table 2/3 tests)."""
    profile = load_profile("20t")
    run = simulate(profile, load_bench("paper"), steady_cycle(5.0, 2.0))
    radius = profile.drive_wheel_radius_m
    assert np.all(run.column("slip_l") == 0.0) and np.all(run.column("slip_r") == 0.0)
    assert np.all(run.column("terrain") == 0.0)
    np.testing.assert_allclose(
        run.column("v_vehicle_kmh"), run.column("omega_ref_rad_s") * radius * 3.6, rtol=1e-12
    )
    load = run.load.road_load_nm(run.column("omega_ref_rad_s"), run.slope_rad)
    np.testing.assert_allclose(run.column("thrust_l_N"), 0.5 * load / radius, rtol=1e-9)
    s = run.column("s_m")
    assert s[0] == 0.0 and np.all(np.diff(s) > 0)
    assert s[-1] == pytest.approx(V_KMH / 3.6 * 2.0, rel=1e-3)
    assert run.analysis is not None
    assert run.analysis["traction_limited_s"] == 0.0
    assert run.analysis["terrain"]["hard"]["samples"] == run.n_samples


def test_summary_terrain_section_on_soil() -> None:
    run = steady_run("snow", 10.0)
    assert run.analysis is not None
    snow = run.analysis["terrain"]["snow"]
    closed = steady_state(load_profile("20t"), BUILTIN_TERRAINS["snow"], V_KMH / 3.6, 0.17453)
    assert snow["code"] == 5 and snow["samples"] == run.n_samples
    assert snow["slip_mean"]["left"] == pytest.approx(closed.slip, rel=0.05)
    assert snow["compaction_resistance_n"] == pytest.approx(4750, rel=0.01)  # TERRAIN.md §4
    assert 0.2 < snow["thrust_share_peak"]["left"] < 0.95
    assert run.analysis["traction_limited_s"] == 0.0
