"""Identification on the simulated bench (its accuracy targets) and its payoff."""

from __future__ import annotations

from typing import Any

import pytest

from controller.analysis.summary import summarise
from controller.data.bench import BenchConfig
from controller.data.builtin import load_bench, load_profile
from controller.data.synthetic import demanding_cycle
from controller.hw.dbc import can_resolution
from controller.procedures.identification import BenchIdentification
from controller.sim import simulate
from controller.sim.procedures import identify_bench

# the combined bench's truth, from its JSON: J_t = 491.10 + 42.60 + 7.95 = 541.65 kg m^2,
# 5 % more in truth; B 27 + 10 N m s/rad; 200 N m Coulomb; 2 samples of delay; tau 1 ms
COMBINED_TRUTH = (541.65 * 1.05, 37.0, 200.0, 2, 0.001)
OTHER: dict[str, dict[str, float]] = {
    "nonideal": {
        "coulomb_friction_nm": 350,
        "viscous_friction_nm_s_rad": 4,
        "true_inertia_factor": 0.97,
        "torque_noise_nm": 50,
        "encoder_pulses_per_rev": 2048,
    },
    "delays": {"command_samples": 4, "measurement_samples": 1},
    "dynamometer": {"time_constant_s": 0.004},
}
OTHER_TRUTH = (541.65 * 0.97, 31.0, 350.0, 4, 0.004)


@pytest.fixture(scope="module")
def combined() -> BenchIdentification:
    return identify_bench(load_bench("combined"), can_resolution())


def check(ident: BenchIdentification, truth: tuple[float, float, float, int, float]) -> None:
    check_identified(ident.as_dict()["identified"], truth)


def check_identified(
    identified: dict[str, Any],
    truth: tuple[float, float, float, int, float],
    path_delays: tuple[int, ...] = (),
) -> None:
    """``identified`` (``ddtv bench identify --json``'s) within the issue's targets of
    ``truth`` (inertia, total damping, Coulomb friction, delay, time constant), per side;
    ``path_delays``: what the command path adds to the plant's delay (samples)."""
    inertia, damping, coulomb, delay, tau = truth
    for side in ("left", "right"):
        v = {k: e["value"] for k, e in identified[side].items()}
        assert v["inertia_kg_m2"] == pytest.approx(inertia, rel=0.01)
        assert v["coulomb_friction_nm"] == pytest.approx(coulomb, rel=0.10)
        assert v["viscous_damping_nm_s_rad"] == pytest.approx(damping, rel=0.15)
        assert v["command_delay_samples"] in {delay + extra for extra in (0, *path_delays)}
        assert v["dynamometer_time_constant_s"] == pytest.approx(tau, rel=0.20)


def test_the_combined_bench_is_identified_within_the_targets(combined: BenchIdentification) -> None:
    check(combined, COMBINED_TRUTH)
    names = [e["name"] for e in combined.as_dict()["experiments"]]
    assert names == ["torque steps", "coastdown", "slow torque reversal"]


def test_another_bench_with_an_encoder_and_a_measurement_delay_too() -> None:
    base = load_bench("combined").model_dump()
    doc = {**base, "name": "other"}
    for section, values in OTHER.items():
        doc[section] = {**base[section], **values}
    ident = identify_bench(BenchConfig.model_validate(doc), can_resolution())
    check(ident, OTHER_TRUTH)
    # 1 sample of measurement delay, and the encoder's difference quotient lags half a sample
    assert ident.as_dict()["fit"]["left"]["measurement_delay_samples"] in (1, 2)


def test_the_identified_model_pays_off_on_a_harsh_cycle(combined: BenchIdentification) -> None:
    """Speed steps, stops to rest and downhill (``demanding_cycle``), 30 t on the combined
    bench: filtered mu within +-2 % >= 98.5 % with the identified model (the issue's
    figure; aim 99 %), and better than without it."""
    bench = load_bench("combined")
    modelled = BenchConfig.model_validate(
        {**bench.model_dump(), "model": combined.model_section("identified (test)")}
    )
    profile, cycle = load_profile("30t"), demanding_cycle()
    without = summarise(simulate(profile, bench, cycle))["mu"]["filtered"]["within_2pct"]
    with_model = summarise(simulate(profile, modelled, cycle))["mu"]["filtered"]["within_2pct"]
    assert with_model >= 0.985
    assert with_model > without + 0.005
