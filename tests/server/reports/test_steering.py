"""The steering page of a run's report: path, per-side curves, steady turns."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from controller.data.builtin import load_bench, load_profile
from controller.data.cycle import Cycle, validate_cycle
from server.reports.pdf import write_run_pdf
from server.reports.record import FloatArray, RunRecord
from server.reports.steering import collect_steering
from tests.server.reports.builders import simulated_record
from tests.server.reports.test_pdf import flat, pdf_text

V_KMH, RADIUS_M, SECONDS = 10.0, 15.0, 16.0


def circle_cycle() -> Cycle:
    """STEERING.md's worked example as a cycle: 15 m to the left at 10 km/h from the start."""
    n = round(SECONDS * 500) + 1
    return validate_cycle(
        "circle",
        {
            "t_s": np.arange(n, dtype=np.float64) * 0.002,
            "slope_deg": np.zeros(n),
            "v_target_kmh": np.full(n, V_KMH),
            "curvature_1_m": np.full(n, 1 / RADIUS_M),
        },
    )


@pytest.fixture(scope="module")
def turning_run() -> tuple[RunRecord, FloatArray]:
    return simulated_record(
        load_profile("20t"), load_bench("paper"), circle_cycle(), run_id="run-turn-0001"
    )


def test_the_cycles_path_is_the_circle_it_asks_for(
    turning_run: tuple[RunRecord, FloatArray],
) -> None:
    series = collect_steering(turning_run[0])
    assert series is not None
    x, y = series.path_target_m
    # left at 15 m from the origin heading +x: the centre is at (0, 15 m)
    np.testing.assert_allclose(np.hypot(x, y - RADIUS_M), RADIUS_M, atol=0.05)
    assert x.shape[0] > 100
    # the bench's path is as long as its distance travelled: 10 km/h for 16 s = 44.4 m
    bx, by = series.path_bench_m
    length = float(np.sum(np.hypot(np.diff(bx), np.diff(by))))
    assert length == pytest.approx(V_KMH / 3.6 * SECONDS, rel=0.01)


def test_the_held_turn_is_the_closed_form(turning_run: tuple[RunRecord, FloatArray]) -> None:
    """The issue's numbers for a steady turn: mean drive torque per side within 1 % of the
    closed form, track speed ratio within 0.2 % of the kinematics."""
    series = collect_steering(turning_run[0])
    assert series is not None
    (turn,) = series.steady_turns
    assert (turn.start_s, turn.end_s, turn.direction) == (0.0, SECONDS, "left")
    assert turn.target_radius_m == pytest.approx(RADIUS_M)
    assert turn.outer_nm == pytest.approx(turn.closed_outer_nm, rel=0.01)
    assert turn.inner_nm == pytest.approx(turn.closed_inner_nm, rel=0.01)
    assert turn.speed_ratio == pytest.approx(turn.kinematic_ratio, rel=0.002)
    # the bench has turned in by the second half: near the worked example's 9,077 / -6,264
    assert turn.outer_nm == pytest.approx(9077, rel=0.03)
    assert turn.inner_nm == pytest.approx(-6264, rel=0.03)
    # the per-side curves are there, decimated
    assert 0 < series.torque_ref_r_nm[0].shape[0] < series.samples // 1.5
    assert np.nanmax(series.torque_ref_r_nm[1]) == pytest.approx(9077, rel=0.05)


def test_a_straight_run_has_no_steering_page(
    ideal_run: tuple[RunRecord, FloatArray], tmp_path: Path
) -> None:
    assert collect_steering(ideal_run[0]) is None
    path = tmp_path / "straight.pdf"
    write_run_pdf(ideal_run[0], path)
    assert "Skid steering" not in pdf_text(path)[0]


def test_the_pdf_has_the_steering_page(
    turning_run: tuple[RunRecord, FloatArray], tmp_path: Path
) -> None:
    record = turning_run[0]
    path = tmp_path / "turn.pdf"
    write_run_pdf(record, path)
    text = flat(pdf_text(path)[0])
    assert "Skid steering: load and µ per side" in text
    assert "Steady turns against the closed form" in text
    series = collect_steering(record)
    assert series is not None
    (turn,) = series.steady_turns
    assert f"{turn.outer_nm:.0f}" in text.replace(",", "")
    left = record.summary["mu"]["per_side"]["left"]["filtered"]["within_2pct"]
    assert f"{100 * left:.2f} %" in text
    assert "0.0-16.0 s left" in text


def test_a_turning_runs_model_validation_replays_the_coupled_model(
    turning_run: tuple[RunRecord, FloatArray],
) -> None:
    """Section 6.2 on a turn: replayed on the straight model the two sides would share one
    reference and miss the recorded 15 m turn by the speed difference of the tracks
    (v kappa B / 2 = 0.236 km/h per side); on the coupled model they follow it."""
    from server.reports.validation import validate_run

    record = turning_run[0]
    profile, bench = load_profile("20t"), load_bench("paper")
    v = validate_run(profile, bench, record.chunks, record.columns).as_dict()
    for side in ("left", "right"):
        assert v[side]["rmse_kmh"] < 0.01
