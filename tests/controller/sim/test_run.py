"""Batch simulation: the mu identity, determinism, the steady start, profile options (the
paper-literal ERI, coastdown coefficients) and turns."""

from __future__ import annotations

import numpy as np
import pytest

from controller.analysis.summary import summarise
from controller.data.bench import BenchConfig
from controller.data.builtin import load_bench, load_cycle, load_profile
from controller.data.cycle import Cycle, validate_cycle
from controller.data.errors import InputError
from controller.data.profile import PHYSICAL_ROAD_LOAD
from controller.sim import simulate
from controller.sim.run import COL, SIM_COLUMNS
from tests.controller.sim.batch import rows_of


def test_mu_with_the_reference_model_speed_is_zero(paper_bench: BenchConfig) -> None:
    """docs/physics.md §9.2: eq. (24) evaluated with omega_r instead of omega_t equals eq. (25)
    to rounding, because the reference model is eq. (19) integrated with the same forward
    difference."""
    profile = load_profile("30t")
    for cycle in ("straight", "slopes"):
        rows = rows_of(profile, paper_bench, cycle)
        run_load = simulate(profile, paper_bench, load_cycle(cycle)).load
        t_ref = run_load.reference_load_nm(
            rows[:, COL["omega_ref_rad_s"]], np.radians(rows[:, COL["slope_deg"]]), 0.002
        )
        t_act = rows[:, COL["T_act_total_Nm"]]
        np.testing.assert_allclose(t_ref[:-1], t_act[:-1], rtol=0, atol=1e-8 * 40_000)


def test_deterministic_and_independent_of_chunk_size() -> None:
    profile, bench, cycle = load_profile("30t"), load_bench("combined"), load_cycle("slopes")
    a: list[np.ndarray] = []
    b: list[np.ndarray] = []
    c: list[np.ndarray] = []
    simulate(profile, bench, cycle, sink=a.append)
    simulate(profile, bench, cycle, sink=b.append, chunk_samples=777)
    simulate(profile, bench, cycle, sink=c.append)
    np.testing.assert_array_equal(np.vstack(a), np.vstack(b))
    np.testing.assert_array_equal(np.vstack(a), np.vstack(c))
    assert np.vstack(a).shape == (50_001, len(SIM_COLUMNS))
    other = bench.model_copy(update={"seed": 1})
    d: list[np.ndarray] = []
    simulate(profile, other, cycle, sink=d.append)
    assert not np.array_equal(np.vstack(a), np.vstack(d))


def test_slopes_cycle_starts_in_steady_state(paper_bench: BenchConfig) -> None:
    rows = rows_of(load_profile("30t"), paper_bench, "slopes")[:500]
    omega = rows[:, COL["omega_act_l_rad_s"]]
    np.testing.assert_allclose(omega, 12 / 3.6 / 0.286, rtol=1e-9)
    np.testing.assert_allclose(rows[:, COL["mu_pct"]], 0.0, atol=1e-6)


def test_paper_literal_eri_emulates_a_heavier_vehicle(paper_bench: BenchConfig) -> None:
    profile = load_profile("30t")
    normal = simulate(profile, paper_bench, load_cycle("straight"))
    literal = simulate(profile, paper_bench, load_cycle("straight"), paper_literal_eri=True)
    assert literal.load.j_total_kg_m2 > normal.load.j_total_kg_m2
    # more inertia, same driver: the vehicle accelerates more slowly at first
    k = 3000  # 6 s, accelerating
    assert literal.omega_ref_rad_s[k] < normal.omega_ref_rad_s[k]


# --- turns (docs/physics.md §16) ---------------------------------------------------------


def turn_cycle(seconds: float = 30.0, radius_m: float = 15.0, v_kmh: float = 10.0) -> Cycle:
    """Straight at ``v_kmh``, then the curvature ramps to a left turn of ``radius_m`` over
    2 s (from 2 s on) and holds."""
    n = round(seconds * 500) + 1
    t = np.arange(n, dtype=np.float64) * 0.002
    kappa = np.asarray(np.clip((t - 2.0) / 2.0, 0.0, 1.0) / radius_m, dtype=np.float64)
    return validate_cycle(
        "turn",
        {
            "t_s": t,
            "slope_deg": np.zeros(n),
            "v_target_kmh": np.full(n, v_kmh),
            "curvature_1_m": kappa,
        },
    )


def assert_worked_example_turn(last: np.ndarray) -> None:
    """STEERING.md's 15 m left turn at 10 km/h (20 t) over the rows ``last``: mean drive
    torque per side within 1 % of the closed form (inner, left, -6,264 N m; outer, right,
    9,077 N m), track speed ratio within 0.2 % of (1 - kappa B / 2) / (1 + kappa B / 2)."""
    assert last[:, COL["T_d_l_Nm"]].mean() == pytest.approx(-6264, rel=0.01)
    assert last[:, COL["T_d_r_Nm"]].mean() == pytest.approx(9077, rel=0.01)
    ratio = last[:, COL["omega_act_l_rad_s"]].mean() / last[:, COL["omega_act_r_rad_s"]].mean()
    half = 2.55 / 2 / 15.0
    assert ratio == pytest.approx((1 - half) / (1 + half), rel=0.002)


@pytest.mark.parametrize("bench", ["paper", "combined"])
def test_a_steady_turn_takes_the_closed_form_torques(bench: str) -> None:
    """STEERING.md's worked example driven on the bench: 20 t, 15 m to the left at 10 km/h.
    Over the last 5 s the mean drive torque per side is the closed form's within 1 %
    (outer, right, 9,077 N m; inner, left, -6,264 N m: it brakes) and the track speed ratio
    the kinematics' (1 - kappa B / 2) / (1 + kappa B / 2) = 0.8433 within 0.2 %."""
    chunks: list[np.ndarray] = []
    run = simulate(load_profile("20t"), load_bench(bench), turn_cycle(), sink=chunks.append)
    assert run.status == "completed"
    last = np.vstack(chunks)[-2500:]
    assert_worked_example_turn(last)
    # the road's load per side, from the bench speeds, is the closed form's too
    assert last[:, COL["T_ref_l_Nm"]].mean() == pytest.approx(-6264, rel=0.01)
    assert last[:, COL["T_ref_r_Nm"]].mean() == pytest.approx(9077, rel=0.01)
    s = summarise(run)
    # the whole vehicle's mu holds in the turn (the turning moment cancels in the sum)
    assert s["mu"]["filtered"]["within_2pct"] >= 0.995
    for side in ("left", "right"):
        assert s["mu"]["per_side"][side]["exclusion_nm"] == 500.0
        assert s["mu"]["per_side"][side]["filtered"]["within_2pct"] >= 0.99
    st = s["steering"]
    assert st["turning_samples"] == 28 * 500  # curvature non-zero from t = 2 s on
    assert st["peak_outer_torque_nm"] > 9077 * 0.99
    assert st["peak_inner_torque_nm"] < -6264 * 0.99  # the inner side brakes
    # 15 m held from 4 s on, ramped in over the 1000 samples before (kappa = i / 1000 / 15 m,
    # i = 1 .. 1000): the cycle's radius of the mean motion, mean v / mean (v kappa), is
    # 14000 samples x 15 m / (13000 + 500.5) = 15.555 m
    assert st["mean_target_radius_m"] == pytest.approx(14000 * 15 / 13500.5, rel=1e-9)
    # the bench's lags the cycle's (the driver turns in over a few seconds)
    assert 15.56 < st["mean_turning_radius_m"] < 20.0
    assert st["mean_yaw_rate_rad_s"] == pytest.approx(
        (10 / 3.6) / st["mean_turning_radius_m"], rel=0.01
    )


def test_a_right_turn_mirrors_a_left_one() -> None:
    left = np.vstack(list(_rows(turn_cycle(8.0))))
    right_cycle = turn_cycle(8.0)
    assert right_cycle.curvature_1_m is not None
    mirrored = validate_cycle(
        "right",
        {
            "t_s": np.array(right_cycle.t_s),
            "slope_deg": np.array(right_cycle.slope_deg),
            "v_target_kmh": np.array(right_cycle.v_target_kmh),
            "curvature_1_m": -np.array(right_cycle.curvature_1_m),
        },
    )
    right = np.vstack(list(_rows(mirrored)))
    np.testing.assert_allclose(
        right[-1, COL["T_d_l_Nm"]], left[-1, COL["T_d_r_Nm"]], rtol=1e-6, atol=1e-3
    )
    np.testing.assert_allclose(
        right[-1, COL["omega_act_r_rad_s"]], left[-1, COL["omega_act_l_rad_s"]], rtol=1e-6
    )


def _rows(cycle: Cycle) -> list[np.ndarray]:
    chunks: list[np.ndarray] = []
    simulate(load_profile("20t"), load_bench("paper"), cycle, sink=chunks.append)
    return chunks


def test_a_zero_curvature_column_drives_exactly_straight() -> None:
    straight = load_cycle("slopes")
    assert straight.v_target_kmh is not None
    with_column = validate_cycle(
        "slopes+curvature",
        {
            "t_s": np.array(straight.t_s),
            "slope_deg": np.array(straight.slope_deg),
            "v_target_kmh": np.array(straight.v_target_kmh),
            "curvature_1_m": np.zeros(straight.n_samples),
        },
    )
    profile, bench = load_profile("30t"), load_bench("combined")
    a = rows_of(profile, bench, "slopes")
    chunks: list[np.ndarray] = []
    simulate(profile, bench, with_column, sink=chunks.append)
    np.testing.assert_array_equal(np.vstack(chunks), a)


def test_turns_need_a_steering_profile_and_a_tight_enough_turn() -> None:
    profile = load_profile("20t")
    straight_only = profile.model_copy(update={"steering": None})
    with pytest.raises(InputError, match="curvature_1_m: the cycle turns: the profile needs"):
        simulate(straight_only, load_bench("paper"), turn_cycle(3.0))
    with pytest.raises(InputError, match=r"must be <= 2 / tread = 0\.784314 1/m"):
        simulate(profile, load_bench("paper"), turn_cycle(4.0, radius_m=1.0))


def test_imd_in_a_steady_turn_takes_the_closed_form_torques() -> None:
    """IMD per side with the cross-coupling (docs/physics.md §16.8) on the ideal bench, 20 t:
    its yaw mode, (J_ll - J_lr) / J_t = 3.60, is inside the no-delay limit 4.37 (§8.8). The
    steady turn's drive torques are the closed form's within 1 %, the track speed ratio the
    kinematics' within 0.2 %."""
    chunks: list[np.ndarray] = []
    run = simulate(
        load_profile("20t"), load_bench("paper"), turn_cycle(), "imd", sink=chunks.append
    )
    assert run.status == "completed"
    last = np.vstack(chunks)[-2500:]
    assert_worked_example_turn(last)
    s = summarise(run)
    for side in ("left", "right"):
        assert s["mu"]["per_side"][side]["filtered"]["within_2pct"] >= 0.99


def test_imd_in_a_turn_beyond_its_yaw_mode_limit_goes_unstable() -> None:
    """The same turn on the combined bench (2 samples of command delay): the yaw mode's
    3.60 exceeds the 2-sample limit 2.17 (§8.8), so IMD diverges and the run says so, as
    for straight running beyond the limit."""
    run = simulate(load_profile("20t"), load_bench("combined"), turn_cycle(), "imd")
    assert run.status == "unstable"


@pytest.mark.parametrize("mass", ["20t", "30t"])
@pytest.mark.parametrize(("bench", "target"), [("paper", 0.995), ("combined", 0.99)])
def test_fidelity_in_turns(mass: str, bench: str, target: float) -> None:
    """The built-in ``turns`` cycle: the filtered mu within +-2 % for >= 99.5 % of the
    included samples per side (>= 99 % with ``combined``), and for the whole vehicle; each
    side tracking its own reference."""
    s = summarise(simulate(load_profile(mass), load_bench(bench), load_cycle("turns")))
    assert s["status"] == "completed"
    assert s["mu"]["filtered"]["within_2pct"] >= target
    for side in ("left", "right"):
        per_side = s["mu"]["per_side"][side]["filtered"]
        assert per_side["within_2pct"] >= target
        assert per_side["n_included"] > 0.9 * s["n_samples"]
    for side in ("left", "right"):
        assert s["tracking"][side]["rms_kmh"] < 0.005


def test_a_pivot_turn_from_standstill_is_stable_and_takes_the_hand_torques() -> None:
    """The built-in ``pivot`` cycle on 20 t: at the tightest curvature, 2 / B, the inner
    track stands and v = Omega B / 2, so D = 0.925 Omega B + 0.15 v = Omega B and Nikitin's
    moment is mu_max W L / 4 = 0.7 x 20,000 x 9.81 x 3.6 / 4 = 123,606 N m whatever the speed
    (docs/physics.md §16.7). Held at 3 km/h (t 7-11 s): outer (right) drive torque
    R f W / 2 + (R / B) M_r = 1,402.8 + 13,863.3 = 15,266 N m (aero < 1 N m); inner (left)
    -13,863.3 N m plus its own track's rolling resistance 1,402.8 tanh(R omega_l / 0.1)."""
    profile = load_profile("20t")
    chunks: list[np.ndarray] = []
    run = simulate(profile, load_bench("paper"), load_cycle("pivot"), sink=chunks.append)
    assert run.status == "completed"
    rows = np.vstack(chunks)
    assert np.isfinite(rows[:, COL["T_ref_l_Nm"]]).all()
    t = rows[:, COL["t_s"]]
    held = (t >= 7.0) & (t < 11.0)
    r, b = 0.286, 2.55
    turn = r / b * 0.7 * 20_000 * 9.81 * 3.6 / 4
    rolling = r * 0.05 * 20_000 * 9.81 / 2
    outer_speed = 2 * 3 / 3.6 / r  # the outer track at twice the centre speed
    assert rows[held, COL["omega_act_r_rad_s"]].mean() == pytest.approx(outer_speed, rel=0.002)
    inner = rows[held, COL["omega_act_l_rad_s"]]
    assert np.abs(inner).max() < 0.05 * outer_speed  # the inner track (nearly) stands
    assert rows[held, COL["T_d_r_Nm"]].mean() == pytest.approx(rolling + turn, rel=0.005)
    inner_rolling = rolling * np.tanh(r * inner / 0.1)
    assert rows[held, COL["T_d_l_Nm"]].mean() == pytest.approx(
        (-turn + inner_rolling).mean(), rel=0.005
    )
    # at rest between and after the turns the model stays put: no drift, no chatter
    rest = (t >= 14.5) & (t < 16.0)
    assert np.abs(rows[rest][:, [COL["omega_act_l_rad_s"], COL["omega_act_r_rad_s"]]]).max() < 0.2
    s = summarise(run)
    for side in ("left", "right"):
        assert s["mu"]["per_side"][side]["filtered"]["within_2pct"] >= 0.99


def test_a_pivot_turn_beyond_the_motors_is_limited_and_stays_stable() -> None:
    """30 t asks R f W / 2 + (R / B) mu_max W L / 4 = 2,104 + 20,795 = 22,899 N m of the
    outer drive motor: more than its 20 kN m. The driver holds it at the limit, the vehicle
    turns slower than asked, and the run stays stable and completes."""
    chunks: list[np.ndarray] = []
    run = simulate(
        load_profile("30t"), load_bench("paper"), load_cycle("pivot"), sink=chunks.append
    )
    assert run.status == "completed"
    rows = np.vstack(chunks)
    t = rows[:, COL["t_s"]]
    held = (t >= 7.0) & (t < 11.0)
    assert rows[held, COL["T_d_r_Nm"]].max() == pytest.approx(20_000, rel=1e-6)
    assert rows[held, COL["omega_act_r_rad_s"]].mean() < 0.5 * 2 * 3 / 3.6 / 0.286
    s = summarise(run)
    assert s["steering"]["peak_outer_torque_nm"] == pytest.approx(20_000, rel=1e-6)
    assert s["steering"]["mean_turning_radius_m"] > s["steering"]["mean_target_radius_m"]
    assert np.isfinite(rows[:, COL["omega_act_l_rad_s"]]).all()


def test_the_high_speed_correction_is_a_profile_option() -> None:
    """``steering.high_speed_correction``: Wong's factor on the turning moment. 30 m at
    20 km/h: a_y = 1.029 m/s^2, mu_t = 0.7 / (0.925 + 0.15 x 30 / 2.55) = 0.2603, so the
    factor is 1 - (a_y / (mu_t g))^2 = 1 - 0.4030^2 = 0.8376 (docs/physics.md §16.2); the
    bench's steady drive torques follow the corrected closed form, not the plain one."""
    base = load_profile("20t")
    assert base.steering is not None and not base.steering.high_speed_correction
    fast = base.model_copy(
        update={"steering": base.steering.model_copy(update={"high_speed_correction": True})}
    )
    v, radius, r, b = 20 / 3.6, 30.0, 0.286, 2.55
    mu_t = 0.7 / (0.925 + 0.15 * radius / b)
    factor = 1 - (v * v / radius / (mu_t * 9.81)) ** 2
    assert factor == pytest.approx(0.8376, abs=5e-4)
    moment = mu_t * 20_000 * 9.81 * 3.6 / 4
    straight = r * (0.05 * 20_000 * 9.81 / 2 + 0.5 * 1.22 * 4.84 * v * v / 2)
    cycle = turn_cycle(30.0, radius_m=radius, v_kmh=20.0)
    for profile, f in ((fast, factor), (base, 1.0)):
        chunks: list[np.ndarray] = []
        simulate(profile, load_bench("paper"), cycle, sink=chunks.append)
        last = np.vstack(chunks)[-2500:]
        outer = straight + r / b * moment * f
        inner = straight - r / b * moment * f
        assert last[:, COL["T_d_r_Nm"]].mean() == pytest.approx(outer, rel=0.005)
        assert last[:, COL["T_d_l_Nm"]].mean() == pytest.approx(inner, rel=0.01)
        # the analysis' per-side reference has the same model: mu per side holds
        assert last[:, COL["T_ref_r_Nm"]].mean() == pytest.approx(outer, rel=0.005)


def test_a_profile_with_coastdown_coefficients_emulates_them() -> None:
    """``road_load`` instead of the physical parameters (docs/physics.md §2.5). The
    coefficients of the 20t profile itself (A = f m g, B = 0, C = rho C_D A / 2) drive the
    same run to rounding; with a B term the emulated vehicle coasts as m_e dv/dt =
    -(A + B v + C v^2), m_e = J_total / R^2, checked by hand at 40, 30 and 20 km/h."""
    base = load_profile("20t")
    a, c = 0.05 * 20_000 * 9.81, 0.5 * 1.22 * 4.84
    # the coefficients alone: the physical road-load fields left out
    alone = {k: v for k, v in base.model_dump().items() if k not in PHYSICAL_ROAD_LOAD}
    same = base.model_validate({**alone, "road_load": {"a_n": a, "b_n_s_m": 0.0, "c_n_s2_m2": c}})
    assert same.drag_area_m2 is None
    np.testing.assert_allclose(
        rows_of(same, load_bench("paper"), "slopes"),
        rows_of(base, load_bench("paper"), "slopes"),
        rtol=1e-9,
        atol=1e-6,
    )
    b = 300.0
    viscous = base.model_validate(
        {**base.model_dump(), "road_load": {"a_n": a, "b_n_s_m": b, "c_n_s2_m2": c}}
    )
    n = 30 * 500 + 1
    coast = validate_cycle(
        "coast",
        {
            "t_s": np.arange(n, dtype=np.float64) * 0.002,
            "slope_deg": np.zeros(n),
            "T_d_l_Nm": np.zeros(n),
            "T_d_r_Nm": np.zeros(n),
        },
    )
    chunks: list[np.ndarray] = []
    simulate(viscous, load_bench("paper"), coast, initial_speed_kmh=50.0, sink=chunks.append)
    rows = np.vstack(chunks)
    r = 0.286
    v = r * rows[:, COL["omega_act_l_rad_s"]]
    m_e = 1959.29 / r**2  # J_total of 20t (README) over R^2
    for kmh in (40.0, 30.0, 20.0):
        k = int(np.argmin(np.abs(v - kmh / 3.6)))
        decel = -(v[k + 50] - v[k - 50]) / (100 * 0.002)
        hand = (a + b * v[k] + c * v[k] ** 2) / m_e
        assert decel == pytest.approx(hand, rel=0.005)
