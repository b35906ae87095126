"""Table 3 window table: window means, error sign, skipping, and the road-load-only column."""

from __future__ import annotations

import math

import numpy as np
import pytest

from controller.analysis.windows import TABLE3_PAPER, TABLE3_WINDOWS_S, window_table

M_KG = 30_000.0
R_M = 0.286
F_ROLL = 0.05
SLOPES_DEG = (4.0, 8.0, 12.0, 15.0, 18.0, 20.0)
# road load only, m g R (f cos theta + sin theta), 30 t (docs/physics.md §11)
NOTES9_NM = (10_069.6, 15_881.7, 21_616.4, 25_849.8, 30_012.4, 32_742.5)


def test_table3_constants() -> None:
    assert [w[1] - w[0] for w in TABLE3_WINDOWS_S] == [1.0] * 6
    assert tuple(row[0] for row in TABLE3_PAPER) == SLOPES_DEG
    # the printed reference loads of Table 3 (30 t)
    assert TABLE3_PAPER[0][1] == 10_173.59
    assert TABLE3_PAPER[5][1] == 33_130.49


def test_window_means_use_half_open_interval() -> None:
    # one sample per second: t = 0..5; window [1, 3) holds t = 1 and 2, not 3
    t = np.arange(6, dtype=np.float64)
    slope = np.radians([0.0, 4.0, 8.0, 30.0, 30.0, 30.0])
    t_ref = np.array([0.0, 100.0, 300.0, 1e6, 1e6, 1e6])
    t_act = np.array([0.0, 90.0, 290.0, -1e6, -1e6, -1e6])
    (row,) = window_table(t, slope, t_ref, t_act, [(1.0, 3.0)], M_KG, R_M, F_ROLL)
    assert row.start_s == 1.0
    assert row.end_s == 3.0
    assert row.reference_load_nm == pytest.approx(200.0)
    assert row.actual_load_nm == pytest.approx(190.0)
    assert row.error_pct == pytest.approx(5.0)
    assert row.slope_deg == pytest.approx(6.0)  # mean of 4 and 8 deg


def test_constant_per_window_signals_at_500_hz() -> None:
    n = 10 * 500
    t = np.arange(n, dtype=np.float64) / 500.0
    seg = np.minimum((t // 2).astype(int), 4)  # 2 s segments 0..4
    ref_level = np.array([5_000.0, 10_000.0, 20_000.0, -8_000.0, 30_000.0])
    act_level = np.array([4_900.0, 10_100.0, 20_000.0, -7_600.0, 29_400.0])
    slope_level = np.array([2.0, 4.0, 8.0, -6.0, 18.0])
    table = window_table(
        t,
        np.radians(slope_level[seg]),
        ref_level[seg],
        act_level[seg],
        [(0.5, 1.5), (2.0, 4.0), (4.25, 5.0), (6.0, 7.999), (8.0, 9.0)],
        M_KG,
        R_M,
        F_ROLL,
    )
    assert len(table) == 5
    np.testing.assert_allclose([r.reference_load_nm for r in table], ref_level)
    np.testing.assert_allclose([r.actual_load_nm for r in table], act_level)
    np.testing.assert_allclose([r.slope_deg for r in table], slope_level)
    # error = (ref - act) / ref * 100: positive when the bench under-loads
    np.testing.assert_allclose([r.error_pct for r in table], [2.0, -1.0, 0.0, 5.0, 2.0])


def test_error_sign() -> None:
    t = np.arange(10, dtype=np.float64) * 0.002
    slope = np.zeros(10)
    ref = np.full(10, 10_000.0)
    (under,) = window_table(t, slope, ref, ref - 100.0, [(0.0, 1.0)], M_KG, R_M, F_ROLL)
    (over,) = window_table(t, slope, ref, ref + 100.0, [(0.0, 1.0)], M_KG, R_M, F_ROLL)
    assert under.error_pct == pytest.approx(1.0)
    assert over.error_pct == pytest.approx(-1.0)
    (zero,) = window_table(t, slope, np.zeros(10), ref, [(0.0, 1.0)], M_KG, R_M, F_ROLL)
    assert math.isnan(zero.error_pct)


def test_windows_outside_the_run_are_skipped() -> None:
    t = np.arange(5000, dtype=np.float64) / 500.0  # 0 .. 9.998 s
    slope = np.full(5000, math.radians(4.0))
    ref = np.full(5000, 10_000.0)
    table = window_table(t, slope, ref, ref, TABLE3_WINDOWS_S, M_KG, R_M, F_ROLL)
    assert [(r.start_s, r.end_s) for r in table] == [(3.0, 4.0)]
    windows = [(-2.0, -1.0), (20.0, 21.0), (1.0, 2.0), (9.999, 12.0), (5.0, 6.0)]
    table = window_table(t, slope, ref, ref, windows, M_KG, R_M, F_ROLL)
    assert [(r.start_s, r.end_s) for r in table] == [(1.0, 2.0), (5.0, 6.0)]
    assert window_table(t, slope, ref, ref, [], M_KG, R_M, F_ROLL) == []


def _table3_like() -> list[float]:
    t = np.arange(100 * 500 + 1, dtype=np.float64) / 500.0
    slope_deg = np.zeros_like(t)
    for (start, end), deg in zip(TABLE3_WINDOWS_S, SLOPES_DEG, strict=True):
        slope_deg[(t >= start - 0.5) & (t < end + 0.5)] = deg
    ref = np.full_like(t, 1.0)
    table = window_table(t, np.radians(slope_deg), ref, ref, TABLE3_WINDOWS_S, M_KG, R_M, F_ROLL)
    assert len(table) == 6
    np.testing.assert_allclose([r.slope_deg for r in table], SLOPES_DEG, atol=1e-12)
    return [r.road_load_only_nm for r in table]


def test_road_load_only_matches_notes9() -> None:
    road = _table3_like()
    for got, deg, notes in zip(road, SLOPES_DEG, NOTES9_NM, strict=True):
        th = math.radians(deg)
        hand = M_KG * 9.81 * R_M * (F_ROLL * math.cos(th) + math.sin(th))
        assert got == pytest.approx(hand, rel=1e-12)
        assert got == pytest.approx(notes, abs=0.1)


def test_road_load_only_within_2pct_of_table3() -> None:
    road = _table3_like()
    for got, (_, ref_paper, _) in zip(road, TABLE3_PAPER, strict=True):
        assert abs(got - ref_paper) / ref_paper < 0.02


def test_row_as_dict_keys() -> None:
    t = np.arange(10, dtype=np.float64) * 0.002
    (row,) = window_table(
        t, np.zeros(10), np.ones(10), np.ones(10), [(0.0, 1.0)], M_KG, R_M, F_ROLL
    )
    assert set(row.as_dict()) == {
        "start_s",
        "end_s",
        "slope_deg",
        "reference_load_nm",
        "actual_load_nm",
        "error_pct",
        "road_load_only_nm",
    }
    # flat road: m g R f
    assert row.road_load_only_nm == pytest.approx(M_KG * 9.81 * R_M * F_ROLL)
