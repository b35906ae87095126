"""Stability: IMD's sampled limit (docs/physics.md §8.8) and speed tracking over a wide
inertia range."""

from __future__ import annotations

import pytest

from controller.analysis.summary import summarise
from controller.control.stability import imd_spectral_radius, imd_stability_limit
from controller.data.bench import BenchConfig
from controller.data.builtin import load_cycle
from controller.data.profile import VehicleProfile
from controller.data.synthetic import demanding_cycle
from controller.sim import simulate
from tests.helpers import bench_with, scaled_profile

J_T = 541.65


def test_ideal_actuator_limit_is_twice_the_bench_inertia() -> None:
    # the paper's "unstable beyond twice the bench inertia" holds for tau = 0, no delay
    assert imd_stability_limit(0.0, 0.002, 0) == pytest.approx(2.0, abs=1e-6)


@pytest.mark.parametrize(("delay", "limit"), [(0, 4.37), (1, 2.37), (2, 2.17), (3, 2.10)])
def test_notes7_limits_with_1ms_lag(delay: int, limit: float) -> None:
    found = imd_stability_limit(0.001, 0.002, delay)
    assert found == pytest.approx(limit, abs=0.006)
    assert imd_spectral_radius(0.99 * found, 0.001, 0.002, delay) < 1.0
    assert imd_spectral_radius(1.01 * found, 0.001, 0.002, delay) > 1.0


@pytest.mark.parametrize("delay", [1, 2])
@pytest.mark.parametrize("factor", [0.97, 1.03])
def test_imd_in_the_full_simulation(
    profile_30t: VehicleProfile, paper_bench: BenchConfig, delay: int, factor: float
) -> None:
    """The batch model (driver, motor lag, road load, damping) agrees with the analysis:
    stable at 0.97x the §8.8 limit, diverging at 1.03x, reported as unstable."""
    limit = imd_stability_limit(0.001, 0.002, delay)
    profile = scaled_profile(profile_30t, factor * limit * J_T)
    bench = bench_with(paper_bench, delays={"command_samples": delay})
    run = simulate(profile, bench, load_cycle("straight"), "imd")
    if factor < 1:
        assert run.status == "completed"
        assert summarise(run)["mu"]["filtered"]["within_2pct"] > 0.99
    else:
        assert run.status == "unstable"
        assert run.unstable_at_s is not None and run.unstable_at_s < 20.0


@pytest.mark.parametrize("ratio", [0.5, 1.0, 2.0, 5.0, 10.0])
def test_speed_tracking_stable_from_half_to_ten_times_the_bench_inertia(
    profile_30t: VehicleProfile, paper_bench: BenchConfig, ratio: float
) -> None:
    """docs/physics.md §8.2: the error dynamics do not depend on J_e,side / J_t; IMD would be
    unstable above ~4.4 even without delay."""
    profile = scaled_profile(profile_30t, ratio * J_T)
    for bench in (paper_bench, bench_with(paper_bench, delays={"command_samples": 2})):
        run = simulate(profile, bench, demanding_cycle(), "speed-tracking")
        s = summarise(run)
        assert run.status == "completed"
        assert s["tracking"]["left"]["rms_kmh"] < 0.005
        assert s["mu"]["filtered"]["within_2pct"] > 0.98
