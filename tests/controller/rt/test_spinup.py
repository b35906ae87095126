"""The spin-up before a run that starts at speed: its ramp, its commands (hand-derived), and
its speed loop on a shaft written out here (not the simulator's plant): the truth of the
``combined`` bench against the nominal model the controller has of it."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from controller.data.bench import BenchConfig
from controller.data.builtin import load_bench, load_profile
from controller.data.cycle import Cycle, validate_cycle
from controller.hw.sim_backend import Faults, SimBackend
from controller.rt.engine import Outcome, RunEngine
from controller.rt.spinup import HOLD_S, SpinUp, needed, tolerance_rad_s
from controller.vocabulary import REST_RAD_S, Pace, RunStateCode

J_PAPER = 491.10 + 42.60 + 7.95  # the paper's bench J_t per side (kg m^2)
B_PAPER = 27.0  # its damping (N m s/rad)


def test_length_and_reference_of_the_ramp() -> None:
    bench = load_bench("paper")  # stop deceleration 10 rad/s^2, 500 Hz
    spin = SpinUp(bench, (0.0, 0.0), (30.0, 30.0))
    assert spin.ramp_s == pytest.approx(3.0)
    assert spin.ticks == round((3.0 + HOLD_S) * 500)
    assert spin.reference(250, 0) == pytest.approx((5.0, 10.0))  # 0.5 s: 5 rad/s, 10 rad/s^2
    assert spin.reference(1500, 1) == pytest.approx((30.0, 0.0))  # the hold
    # sides with different distances arrive together: the longer one sets the ramp
    turn = SpinUp(bench, (0.0, 0.0), (20.0, 30.0))
    assert turn.reference(750, 0) == pytest.approx((10.0, 20.0 / 3.0))
    assert turn.reference(750, 1) == pytest.approx((15.0, 10.0))


def test_commands_are_the_models_equation_of_motion() -> None:
    bench = load_bench("paper")
    spin = SpinUp(bench, (0.0, 0.0), (30.0, 30.0))
    # on the reference: the feedforward only, -(J a + B w), negative (driving)
    left, right = spin.command(250, (5.0, 5.0))
    assert left == pytest.approx(-(J_PAPER * 10.0 + B_PAPER * 5.0))
    assert right == left
    # 1 rad/s behind: 2 J w_c more (the proportional term, w_c = 8 rad/s)
    behind, _ = SpinUp(bench, (0.0, 0.0), (30.0, 30.0)).command(250, (4.0, 5.0))
    assert behind == pytest.approx(-(J_PAPER * 10.0 + B_PAPER * 5.0) - 2 * J_PAPER * 8.0)


def test_commands_keep_to_the_ratings() -> None:
    paper = load_bench("paper")
    rating = paper.dynamometer.model_copy(
        update={"torque_limit_nm": 3000.0, "power_limit_w": 60_000.0}
    )
    bench = paper.model_copy(update={"dynamometer": rating})
    spin = SpinUp(bench, (0.0, 0.0), (30.0, 30.0))
    assert spin.command(0, (0.0, 0.0)) == (-3000.0, -3000.0)
    assert spin.command(1500, (25.0, 25.0))[0] == pytest.approx(-60_000.0 / 25.0)  # P = T w


def test_tolerance_and_need() -> None:
    assert tolerance_rad_s(40.0) == pytest.approx(0.2)  # 0.5 %
    assert tolerance_rad_s(2.0) == pytest.approx(0.05)  # at least the rest threshold
    assert needed((0.0, 0.0), (30.0, 30.0))
    assert not needed((29.9, 30.1), (30.0, 30.0))
    assert not needed((0.01, -0.02), (0.0, 0.0))
    assert needed((30.0, 28.0), (30.0, 30.0))


def test_the_loop_reaches_the_start_speed_of_a_bench_it_knows_badly() -> None:
    """The combined bench's truth per side: 5 % more inertia, 200 N m of Coulomb friction,
    10 N m s/rad more damping, 2 samples of command delay, 1 ms lag; the controller knows
    only the nominal plant. Euler steps of the shaft, J dw/dt = -T_D - B w - T_c sign(w)."""
    bench = load_bench("combined")
    assert bench.model is None  # the controller assumes the nominal plant
    h = bench.sample_time_s
    j, b, tc, delay, tau = J_PAPER * 1.05, B_PAPER + 10.0, 200.0, 2, 0.001
    target = 45.0 / 3.6 / 0.313  # 45 km/h at a 0.313 m sprocket (rad/s)
    spin = SpinUp(bench, (0.0, 0.0), (target, target))
    w, torque, queue = 0.0, 0.0, [0.0] * delay
    worst_lag = 0.0
    for i in range(spin.ticks):
        cmd = spin.command(i, (w, w))[0]
        queue.append(cmd)
        applied = queue.pop(0)
        for _ in range(10):  # the shaft at 10 substeps a sample
            torque += (applied - torque) * (h / 10) / tau
            friction = math.copysign(tc, w) if abs(w) > 1e-9 else max(-tc, min(tc, -torque))
            w += (-torque - b * w - friction) * (h / 10) / j
        worst_lag = max(worst_lag, abs(spin.reference(i + 1, 0)[0] - w))
    assert spin.reached((w, w)), (w, target)
    assert abs(w - target) < 0.2 * tolerance_rad_s(target)
    assert worst_lag < 2.0  # it follows the ramp closely (rad/s)


# --- through the loop, on the simulated bench that starts at rest -------------------------


def _replay(seconds: float, torque_nm: float) -> Cycle:
    n = round(seconds * 500) + 1
    return validate_cycle(
        "replay",
        {
            "t_s": np.arange(n) / 500.0,
            "slope_deg": np.zeros(n),
            "T_d_l_Nm": np.full(n, torque_nm),
            "T_d_r_Nm": np.full(n, torque_nm),
        },
        500.0,
    )


def _run(
    tmp_path: Path,
    bench: BenchConfig,
    at_rest: bool,
    kmh: float,
    faults: Faults | None = None,
    pace: Pace = Pace.LOCKSTEP,
) -> tuple[Outcome, Any]:
    outcome = RunEngine(
        SimBackend(pace=pace, start_at_rest=at_rest, faults=faults),
        load_profile("20t"),
        bench,
        _replay(3.0, 3000.0),
        tmp_path,
        pace=pace,
        initial_speed_kmh=kmh,
    ).run()
    return outcome, np.genfromtxt(tmp_path / "run.csv", delimiter=",", names=True)


def test_a_run_that_starts_at_speed_spins_the_bench_up_first(tmp_path: Path) -> None:
    bench = load_bench("combined")
    outcome, rows = _run(tmp_path / "spun", bench, True, 30.0)
    assert outcome.status == "completed" and outcome.safe_state, outcome.detail
    target = 30.0 / 3.6 / load_profile("20t").drive_wheel_radius_m
    ticks = math.ceil((target / bench.safety.stop_deceleration_rad_s2 + HOLD_S) * 500)
    state = rows["run_state"]
    assert (state[:ticks] == RunStateCode.SPIN_UP).all()
    assert (state[ticks : ticks + 1501] == RunStateCode.RUNNING).all()
    assert outcome.cycle_samples == 1501
    # the spin-up's rows come before the cycle's 0, in its time base
    np.testing.assert_array_equal(rows["k"][: ticks + 1501], np.arange(-ticks, 1501))
    np.testing.assert_allclose(rows["t_s"][: ticks + 1501], np.arange(-ticks, 1501) / 500.0)
    assert np.isnan(rows["v_target_kmh"][:ticks]).all()
    assert rows["omega_meas_l_rad_s"][0] == pytest.approx(0.0, abs=0.01)  # from rest
    assert (rows["T_D_cmd_l_Nm"][10 : ticks // 2] < 0).all()  # the dynamometers drive
    for side in "lr":  # the hand-over: at the start speed
        assert rows[f"omega_meas_{side}_rad_s"][ticks] == pytest.approx(
            target, abs=tolerance_rad_s(target)
        )
    # and it emulates about as well as a run on a bench that was at speed already
    direct, _ = _run(tmp_path / "direct", bench, False, 30.0)
    assert direct.status == "completed"
    spun_mu, direct_mu = outcome.summary["mu"]["filtered"], direct.summary["mu"]["filtered"]
    assert spun_mu["n_included"] == direct_mu["n_included"]
    assert abs(spun_mu["within_2pct"] - direct_mu["within_2pct"]) < 0.03


def test_a_spin_up_that_misses_the_start_speed_stops_the_run(tmp_path: Path) -> None:
    """Dynamometers rated 3000 N m cannot take the paper's bench (541.65 kg m^2 a side) to
    30 km/h at 10 rad/s^2: the run stops before its first sample, at rest, torque off."""
    paper = load_bench("paper")
    weak = paper.model_copy(
        update={"dynamometer": paper.dynamometer.model_copy(update={"torque_limit_nm": 3000.0})}
    )
    outcome, rows = _run(tmp_path, weak, True, 30.0)
    assert outcome.status == "aborted" and outcome.reason == "fault"
    assert "spin-up did not reach the start speed" in outcome.detail
    assert outcome.safe_state and outcome.cycle_samples == 0
    assert not (rows["run_state"] == RunStateCode.RUNNING).any()
    assert rows["run_state"][-1] == RunStateCode.IDLE
    assert abs(rows["omega_meas_l_rad_s"][-1]) < REST_RAD_S


@pytest.mark.parametrize("pace", [Pace.LOCKSTEP, Pace.REALTIME])
def test_sensors_that_go_silent_in_the_spin_up_e_stop_the_run(tmp_path: Path, pace: Pace) -> None:
    """The spin-up's speed loop drives the shafts from the sensors' speeds: when they go
    silent half a second in, the feedback is lost and the run e-stops (it must not go on
    commanding torque on the last speeds it read)."""
    bench = load_bench("combined")
    outcome, rows = _run(tmp_path, bench, True, 30.0, Faults(silence_sensors_at=250), pace)
    assert outcome.status == "aborted" and outcome.reason == "fault", outcome.detail
    assert "lost CAN feedback" in outcome.detail
    assert outcome.cycle_samples == 0
    assert not (rows["run_state"] == RunStateCode.RUNNING).any()
    # the e-stop comes one feedback timeout after the silence, not at the spin-up's end
    first_estop = int(np.argmax(rows["run_state"] == RunStateCode.ESTOP))
    timeout_ticks = round(bench.safety.feedback_timeout_s * 500)
    assert (rows["run_state"][:first_estop] == RunStateCode.SPIN_UP).all()
    assert 250 <= first_estop <= 250 + timeout_ticks + 10, (first_estop, timeout_ticks)
