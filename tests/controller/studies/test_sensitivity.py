"""The sensitivity ranking's main effects, by hand (pure)."""

from __future__ import annotations

import math

import pytest

from controller.studies.sensitivity import MAX_LEVELS, heat_map, levels, main_effect, ranking


def test_main_effect_is_the_spread_of_level_means() -> None:
    # metric = 2 a + 0.1 b: a's levels 0, 1 -> spread 2; b's 0, 10 -> spread 1
    a = [0, 0, 1, 1]
    b = [0, 10, 0, 10]
    metric = [2 * x + 0.1 * y for x, y in zip(a, b, strict=True)]
    first, second = ranking({"b": b, "a": a}, metric)
    assert (first.path, second.path) == ("a", "b")
    assert first.spread == pytest.approx(2.0) and second.spread == pytest.approx(1.0)
    assert first.levels == [0, 1] and first.means == pytest.approx([0.5, 2.5])
    assert first.spearman == pytest.approx(math.sqrt(0.8))


def test_missing_metric_rows_are_left_out_and_categories_work() -> None:
    e = main_effect("controller", ["imd", "pid", "imd", "pid"], [1.0, 3.0, None, float("nan")])
    assert e.levels == ["imd", "pid"] and e.means == [1.0, 3.0] and e.counts == [1, 1]
    assert e.spread == 2.0 and e.spearman is None


def test_many_distinct_values_are_binned_equal_count() -> None:
    values = [float(i) for i in range(80)]
    lv = levels(values)
    assert len(lv.labels) == MAX_LEVELS
    assert [int((lv.of_row == b).sum()) for b in range(MAX_LEVELS)] == [10] * MAX_LEVELS
    assert lv.labels[0] == pytest.approx(4.5)


def test_heat_map_means_by_both_levels() -> None:
    xs, ys, z = heat_map([0, 1, 0, 1], ["u", "u", "v", "v"], [1.0, 2.0, 3.0, None])
    assert xs == [0, 1] and ys == ["u", "v"] and z == [[1.0, 2.0], [3.0, None]]
