"""Steady straight runs on soft soil through the batch simulator (what pace fast runs): the
whole bench (driver, motors, sensors, delays, plant) with the soil reference model, against
TERRAIN.md §4's closed form and its printed worked examples; hard ground's vehicle columns;
turns on soil against the hand derivation of tests/controller/control/test_soil_turn.py."""

from __future__ import annotations

import math

import numpy as np
import pytest

from controller.analysis.summary import summarise
from controller.data.builtin import load_bench, load_profile
from controller.data.cycle import Cycle, validate_cycle
from controller.data.terrain import BUILTIN_TERRAINS
from controller.physics.soil import steady_state
from controller.sim.run import SimRun, simulate
from tests.controller.control.test_soil_turn import hand_turn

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


# --- turns on soil (docs/physics.md §18.11) ----------------------------------------------


def soil_turn_run(terrain: str, radius_m: float, seconds: float = 30.0) -> SimRun:
    """STEERING.md's turn cycle (straight, the curvature ramped in over 2 s from 2 s on) on
    ``terrain``, 20 t on `paper`."""
    n = round(seconds * 500) + 1
    t = np.arange(n, dtype=np.float64) * 0.002
    kappa = np.asarray(np.clip((t - 2.0) / 2.0, 0.0, 1.0) / radius_m, dtype=np.float64)
    cycle = validate_cycle(
        "soil turn",
        {
            "t_s": t,
            "slope_deg": np.zeros(n),
            "v_target_kmh": np.full(n, V_KMH),
            "curvature_1_m": kappa,
        },
    )
    return simulate(
        load_profile("20t"), load_bench("paper"), cycle, terrain=BUILTIN_TERRAINS[terrain]
    )


def last_5s(run: SimRun, name: str) -> float:
    return float(np.mean(run.column(name)[-2500:]))


def test_a_steady_turn_on_dry_sand_through_the_bench_is_the_hand_derivation() -> None:
    """20 t, 15 m to the left at 10 km/h on dry sand, the whole bench: over the last 5 s the
    thrust per side is the hand derivation's within 0.1 % (inner -26.1 kN: it brakes; outer
    27.5 kN, half its ceiling), its slip within 0.01 percentage points, the drive torque per
    side within 1 % (the hard-ground turn's plus R R_c), the hull at 10 km/h, and the
    sprocket speeds' ratio that of the slipping tracks."""
    hand = hand_turn("dry-sand", 15.0)
    run = soil_turn_run("dry-sand", 15.0)
    assert run.status == "completed"
    for j, side in enumerate("lr"):
        assert last_5s(run, f"thrust_{side}_N") == pytest.approx(hand.thrust_n[j], rel=1e-3)
        assert abs(last_5s(run, f"slip_{side}") - hand.slip[j]) * 100 < 0.01
        assert last_5s(run, f"T_d_{side}_Nm") == pytest.approx(hand.drive_torque_nm[j], rel=0.01)
    assert last_5s(run, "v_vehicle_kmh") == pytest.approx(V_KMH, abs=0.01)
    ratio = last_5s(run, "omega_act_l_rad_s") / last_5s(run, "omega_act_r_rad_s")
    assert ratio == pytest.approx(hand.omega_rad_s[0] / hand.omega_rad_s[1], rel=0.002)


def test_a_turn_too_tight_for_snow_spins_the_outer_track_and_stays_stable() -> None:
    """20 t, 5 m at 10 km/h on snow: the outer track would need 44.7 kN against a ceiling
    of 36.8 kN. Through the bench the outer side's thrust sits at its ceiling (above 97 %
    of F_max), its slip past 0.5, the inner side within its ceiling, the hull slower than
    asked; the run completes, steady (no divergence)."""
    hand = hand_turn("snow", 5.0)
    run = soil_turn_run("snow", 5.0)
    assert run.status == "completed"
    thrust_r = run.column("thrust_r_N")[-2500:]
    assert np.all(thrust_r > 0.97 * hand.ceiling_n) and np.all(thrust_r < hand.ceiling_n)
    assert np.all(run.column("slip_r")[-2500:] > 0.5)
    assert np.all(np.abs(run.column("thrust_l_N")[-2500:]) < hand.ceiling_n)
    assert last_5s(run, "v_vehicle_kmh") < V_KMH
    assert float(np.std(run.column("omega_act_r_rad_s")[-2500:])) < 0.01


@pytest.mark.parametrize("terrain", ["dry-sand", "snow"])
def test_per_side_mu_in_a_turn_on_soil_compares_each_track_at_its_own_ground_speed(
    terrain: str,
) -> None:
    """In a turn each track meets the ground at its own speed (v -+ Omega B / 2), not the
    hull's: the run's per-side mu, rebuilt from the recorded columns, holds within +-2 % for
    at least 99 % of the samples on dry sand and on snow (15 m at 10 km/h, the paper bench:
    the bench follows the model, so a per-side mu away from 0 is the analysis' error)."""
    run = soil_turn_run(terrain, 15.0)
    assert run.status == "completed"
    per_side = summarise(run)["mu"]["per_side"]
    for side in ("left", "right"):
        assert per_side[side]["filtered"]["within_2pct"] >= 0.99, (side, per_side[side])


@pytest.mark.parametrize("terrain", ["dry-sand", "snow"])
def test_downhill_on_soil_the_braking_tracks_skid_and_the_hull_holds_its_target(
    terrain: str,
) -> None:
    """10 deg downhill every track brakes (thrust < 0) and skids, omega R = w (1 - s): the
    driver multiplies its sprocket target by (1 - s), and the hull holds 10 km/h (dividing,
    as for a driving track, would put it (1 - s)^-2 too fast: 10.2 km/h on snow)."""
    run = steady_run(terrain, -10.0)
    assert run.status == "completed"
    assert last_second(run, "thrust_l_N") < 0 and last_second(run, "thrust_r_N") < 0
    assert last_second(run, "slip_l") > 0.001  # a skid the driver has to allow for
    assert last_second(run, "v_vehicle_kmh") == pytest.approx(V_KMH, abs=0.01)
