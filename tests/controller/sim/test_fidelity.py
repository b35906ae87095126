"""Batch simulation against the independent reference simulation, and its fidelity (mu,
tracking, window errors) on the shared cycles, nominal and with the combined bench."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from controller.analysis.mu import MuStats, mu_filtered_pct, mu_stats
from controller.analysis.summary import summarise
from controller.data.bench import BenchConfig
from controller.data.builtin import load_bench, load_cycle, load_profile
from controller.data.cycle import validate_cycle
from controller.data.synthetic import demanding_cycle
from controller.sim import simulate
from controller.sim.run import COL
from controller.vocabulary import MU_EXCLUSION_NM
from tests.controller.sim.batch import rows_of

REPLAY_MAX_RAD_S = 5e-4
REPLAY_RMS_RAD_S = 2.5e-4
REFERENCE_RATE_HZ = 50.0  # the reference outputs keep every 10th 500 Hz sample


@pytest.mark.parametrize(
    "name", ["a_20t_nominal", "a_30t_nominal", "b_20t_nominal", "b_30t_nominal"]
)
def test_replaying_reference_drive_torques_reproduces_its_speeds(
    reference_dir: Path, name: str
) -> None:
    """Section 6.2 style check against the independent reference simulation: its recorded
    T_d_side_Nm (50 Hz, linearly interpolated to 500 Hz) on both sides gives its reference
    and bench speeds within 5e-4 rad/s max (0.0005 km/h) and 2.5e-4 rad/s RMS over 100 s.
    The residual is the 50 Hz, 6-digit recording integrated over 100 s, not the model."""
    ref = np.genfromtxt(reference_dir / f"ref_out_{name}.csv", delimiter=",", names=True)
    t = np.round(np.arange(0.0, ref["t_s"][-1] + 1e-9, 0.002), 6).astype(np.float64)
    torque = np.interp(t, ref["t_s"], ref["T_d_side_Nm"]).astype(np.float64)
    slope = ref["slope_deg"][np.searchsorted(ref["t_s"], t, side="right") - 1].astype(np.float64)
    cycle = validate_cycle(
        name, {"t_s": t, "slope_deg": slope, "T_d_l_Nm": torque, "T_d_r_Nm": torque.copy()}
    )
    chunks: list[np.ndarray] = []
    run = simulate(
        load_profile(name.split("_")[1]),
        load_bench("paper"),
        cycle,
        initial_speed_kmh=float(ref["v_act_kmh"][0]),
        sink=chunks.append,
    )
    rows = np.vstack(chunks)[::10]
    assert run.status == "completed"
    for ours, theirs in (
        ("omega_ref_rad_s", "omega_r_rad_s"),
        ("omega_act_l_rad_s", "omega_t_rad_s"),
        ("omega_act_r_rad_s", "omega_t_rad_s"),
    ):
        err = rows[:, COL[ours]] - ref[theirs]
        assert np.max(np.abs(err)) < REPLAY_MAX_RAD_S
        assert np.sqrt(np.mean(err**2)) < REPLAY_RMS_RAD_S


@pytest.mark.parametrize(
    ("cycle", "mass"), [("straight", "20t"), ("straight", "30t"), ("slopes", "30t")]
)
def test_target_speed_runs_match_the_reference_closely(
    reference_dir: Path, cycle: str, mass: str
) -> None:
    """Same driver model as the reference (README of shared/reference): speeds agree to the
    recording's precision and drive torques to 0.5 N m."""
    letter = "a" if cycle == "straight" else "b"
    ref = np.genfromtxt(
        reference_dir / f"ref_out_{letter}_{mass}_nominal.csv", delimiter=",", names=True
    )
    rows = rows_of(load_profile(mass), load_bench("paper"), cycle)[::10]
    assert np.max(np.abs(rows[:, COL["omega_act_l_rad_s"]] - ref["omega_t_rad_s"])) < 2e-4
    assert np.max(np.abs(rows[:, COL["T_d_l_Nm"]] - ref["T_d_side_Nm"])) < 0.5


@pytest.mark.parametrize(
    ("cycle", "mass"),
    [("straight", "20t"), ("straight", "30t"), ("slopes", "30t"), ("slopes", "20t")],
)
def test_fidelity_nominal_shared_cycles(cycle: str, mass: str, paper_bench: BenchConfig) -> None:
    s = summarise(simulate(load_profile(mass), paper_bench, load_cycle(cycle)))
    assert s["mu"]["filtered"]["within_2pct"] >= 0.995
    for side in ("left", "right"):
        assert s["tracking"][side]["rms_kmh"] < 0.005
    for row in s["windows"]:
        assert abs(row["error_pct"]) < 0.05


@pytest.mark.parametrize("mass", ["20t", "30t"])
def test_fidelity_steps_stops_and_downhill(mass: str, paper_bench: BenchConfig) -> None:
    cycle = demanding_cycle()
    assert cycle.v_target_kmh is not None
    assert (cycle.v_target_kmh == 0).any() and (cycle.slope_deg < 0).any()
    s = summarise(simulate(load_profile(mass), paper_bench, cycle))
    assert s["status"] == "completed"
    assert s["mu"]["filtered"]["within_2pct"] >= 0.985
    assert s["tracking"]["left"]["rms_kmh"] < 0.005
    assert s["energy_kwh"]["regen_l_kwh"] > 0  # downhill and braking regenerate


# The reference's own figures (tests/data/reference/README.md): share of mu samples within
# +-2 %, 5 Hz low-pass, at 500 Hz, for the combined scenario on cycles a and b, 30 t.
REFERENCE_COMBINED_FILTERED_WITHIN_2PCT = {"a": 0.999, "b": 1.000}
REFERENCE_FIGURE_ROUNDING = 0.001  # the README gives them to 0.1 %


@pytest.mark.parametrize(("letter", "cycle"), [("a", "straight"), ("b", "slopes")])
def test_combined_bench_statistics_match_the_reference(
    reference_dir: Path, letter: str, cycle: str
) -> None:
    """The ``combined`` bench is the reference's ``combined`` scenario (sensor noise 50 N m,
    2 samples of command delay, 200 N m + 10 N m s/rad unmodelled friction, bench inertia 5 %
    above the controller's). Its noise is random, so the comparison is of statistics, both
    sides taken the same way: every 10th sample (the reference's 50 Hz), the same 5 Hz
    zero-phase low-pass and exclusion threshold.

    Tolerances: bench speed within 0.01 rad/s (0.01 km/h; the noise moves it by a few
    mrad/s through the driver and the loop); filtered mu share within +-2 % within 2 points
    of the reference's, its RMS within 5 % and its mean within 0.05 %; the raw RMS within
    15 % (ours is 7-10 % lower); and at 500 Hz the filtered share no worse than the
    README's figure."""
    ref = np.genfromtxt(
        reference_dir / f"ref_out_{letter}_30t_combined.csv", delimiter=",", names=True
    )
    chunks: list[np.ndarray] = []
    run = simulate(
        load_profile("30t"), load_bench("combined"), load_cycle(cycle), sink=chunks.append
    )
    rows = np.vstack(chunks)[::10]
    assert len(rows) == len(ref)
    speed_error = rows[:, COL["omega_act_l_rad_s"]] - ref["omega_t_rad_s"]
    assert np.max(np.abs(speed_error)) < 0.01

    def filtered(t_ref: np.ndarray, t_act: np.ndarray) -> MuStats:
        return mu_stats(mu_filtered_pct(t_ref, t_act, REFERENCE_RATE_HZ))

    ours = filtered(rows[:, COL["T_ref_total_Nm"]], rows[:, COL["T_act_total_Nm"]])
    theirs = filtered(ref["T_ref_total_Nm"], ref["T_act_total_Nm"])
    assert abs(ours.within_2pct - theirs.within_2pct) <= 0.02
    assert ours.rms_pct == pytest.approx(theirs.rms_pct, rel=0.05)
    assert abs(ours.mean_pct - theirs.mean_pct) <= 0.05

    def raw_rms(t_ref: np.ndarray, mu: np.ndarray) -> float:
        included = np.abs(t_ref) >= MU_EXCLUSION_NM
        return float(np.sqrt(np.mean(mu[included] ** 2)))

    ours_raw = raw_rms(rows[:, COL["T_ref_total_Nm"]], rows[:, COL["mu_pct"]])
    theirs_raw = raw_rms(ref["T_ref_total_Nm"], ref["mu_pct"])
    assert ours_raw == pytest.approx(theirs_raw, rel=0.15)

    s = summarise(run)
    figure = REFERENCE_COMBINED_FILTERED_WITHIN_2PCT[letter]
    assert s["mu"]["filtered"]["within_2pct"] >= figure - REFERENCE_FIGURE_ROUNDING


@pytest.mark.parametrize("cycle", ["straight", "slopes"])
def test_fidelity_with_combined_non_idealities(cycle: str) -> None:
    s = summarise(simulate(load_profile("30t"), load_bench("combined"), load_cycle(cycle)))
    assert s["mu"]["filtered"]["within_2pct"] >= 0.99
    noise = s["mu"]["noise"]
    # most of the raw scatter is fast, i.e. sensor noise and its echo through the loop
    assert noise["high_frequency_share"] > 0.9
    assert noise["sensor_noise_expected_rms_pct"] > 0
    assert s["mu"]["raw"]["within_2pct"] < s["mu"]["filtered"]["within_2pct"]
