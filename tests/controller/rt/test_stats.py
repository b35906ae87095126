"""LoopStats histograms against numpy.percentile, overflow and max, the snapshot and its
JSON; OverrunBurst trips exactly when the limit is exceeded within the window."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from controller.clock.pacer import Tick
from controller.rt.stats import (
    KINDS,
    SNAPSHOT_KEYS,
    TIMING_COLUMNS,
    Histogram,
    LoopStats,
    OverrunBurst,
)

QS = [0.0, 1.0, 10.0, 25.0, 50.0, 75.0, 90.0, 99.0, 99.9, 100.0]


def feed(stats: LoopStats, period: np.ndarray, compute: np.ndarray) -> None:
    for p, c in zip(period.tolist(), compute.tolist(), strict=True):
        stats.record(int(p), int(c))


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_percentiles_match_numpy_within_one_bin(seed: int) -> None:
    rng = np.random.default_rng(seed)
    n = 20_000
    period = rng.exponential(80_000, n).astype(np.int64)  # long tail, ns
    compute = rng.normal(300_000, 40_000, n).clip(0).astype(np.int64)
    can = rng.lognormal(np.log(600_000), 0.5, n).astype(np.int64)
    stats = LoopStats()
    for p, c, r in zip(period.tolist(), compute.tolist(), can.tolist(), strict=True):
        stats.record(p, c, r)
    for kind, data in (("period_error", period), ("compute", compute), ("can_rtt", can)):
        for q in QS:
            got = stats.percentile(kind, q)  # type: ignore[arg-type]
            assert got is not None
            expected_us = float(np.percentile(data, q)) / 1000
            assert abs(got - expected_us) <= 1.0, (kind, q, got, expected_us)
        assert stats.max_us(kind) == data.max() / 1000  # type: ignore[arg-type]
        assert stats.count(kind) == n  # type: ignore[arg-type]


def test_small_samples_and_exact_values() -> None:
    h = Histogram()
    assert h.percentile(50) is None
    h.add(1_234)
    assert h.percentile(0) == h.percentile(50) == h.percentile(100) == 1_234
    h.add(5_678)
    assert h.percentile(0) == 1_234 and h.percentile(100) == 5_678
    assert abs((h.percentile(50) or 0) - np.percentile([1_234, 5_678], 50)) <= 500
    with pytest.raises(ValueError, match="percentile"):
        h.percentile(101)
    with pytest.raises(ValueError, match="percentile"):
        h.percentile(float("nan"))


def test_overflow_counts_and_exact_max() -> None:
    stats = LoopStats()
    values = [10_000] * 98 + [150_000_000, 2_000_000_000]  # 150 ms and 2 s
    feed(stats, np.array(values), np.array([5_000] * 100))
    assert stats.overflow("period_error") == 2 and stats.overflow("compute") == 0
    assert stats.max_us("period_error") == 2_000_000.0
    assert stats.percentile("period_error", 50) == pytest.approx(10.0, abs=0.5)
    # Order statistics in the overflow are reported as the exact max.
    assert stats.percentile("period_error", 100) == 2_000_000.0
    assert stats.percentile("period_error", 99.9) == 2_000_000.0
    # The boundary: exactly 100 ms overflows, one ns below does not.
    h = Histogram()
    h.add(100_000_000)
    h.add(99_999_999)
    assert h.overflow == 1 and h.max_ns == 100_000_000


def test_negative_values_count_in_the_first_bin() -> None:
    h = Histogram()
    for v in (-5_000, 200, 800):
        h.add(v)
    assert h.count == 3 and h.overflow == 0 and h.min_ns == -5_000
    assert h.percentile(0) == -5_000


def test_memory_is_bounded() -> None:
    stats = LoopStats()
    before = [stats.histogram(k)._bins.nbytes for k in KINDS]
    rng = np.random.default_rng(3)
    feed(stats, rng.integers(0, 10**9, 50_000), rng.integers(0, 10**9, 50_000))
    assert [stats.histogram(k)._bins.nbytes for k in KINDS] == before == [800_000] * 3


def test_counts_overruns_and_skipped_from_ticks() -> None:
    stats = LoopStats()
    ticks = [
        Tick(1, 2_000_000, 2_010_000, 10_000, 0.00201, False, 0),
        Tick(2, 4_000_000, 4_900_000, 900_000, 0.00289, True, 0),
        Tick(5, 10_000_000, 10_500_000, 500_000, 0.0056, True, 2),
    ]
    for tick in ticks:
        stats.record_tick(tick, compute_ns=300_000, can_rtt_ns=None)
    assert (stats.ticks, stats.overruns, stats.skipped) == (3, 2, 2)
    assert stats.max_us("period_error") == 900.0
    assert stats.count("can_rtt") == 0


def test_snapshot_keys_units_and_none_without_samples(tmp_path: Path) -> None:
    stats = LoopStats()
    empty = stats.snapshot()
    assert list(empty) == list(SNAPSHOT_KEYS)
    assert (empty["ticks"], empty["overruns"], empty["skipped"]) == (0, 0, 0)
    assert all(empty[k] is None for k in SNAPSHOT_KEYS[3:])

    for i in range(1000):
        stats.record(20_000 + i, 300_000, None, overrun=i == 10, skipped=3 if i == 10 else 0)
    snap = stats.snapshot()
    assert list(snap) == [
        "ticks",
        "overruns",
        "skipped",
        "period_error_p50_us",
        "period_error_p99_us",
        "period_error_p999_us",
        "period_error_max_us",
        "compute_p50_us",
        "compute_p99_us",
        "compute_max_us",
        "can_rtt_p50_us",
        "can_rtt_p99_us",
        "can_rtt_max_us",
    ]
    assert (snap["ticks"], snap["overruns"], snap["skipped"]) == (1000, 1, 3)
    assert snap["period_error_p50_us"] == pytest.approx(20.5, abs=0.5)
    assert snap["period_error_max_us"] == 20.999
    assert snap["compute_p50_us"] == snap["compute_max_us"] == 300.0
    assert snap["can_rtt_p50_us"] is None and snap["can_rtt_max_us"] is None

    path = tmp_path / "loop_stats.json"
    stats.write_json(path)
    assert json.loads(path.read_text()) == snap
    assert [p.name for p in tmp_path.iterdir()] == ["loop_stats.json"]


def test_unknown_kind_rejected() -> None:
    with pytest.raises(ValueError, match="kind"):
        LoopStats().percentile("latency", 50)  # type: ignore[arg-type]


def test_overrun_burst_trips_exactly_when_limit_exceeded_within_window() -> None:
    burst = OverrunBurst(limit=3, window=10)
    # Exactly `limit` overruns in every window of 10 ticks: never trips.
    pattern = [True, False, False, True, False, False, True, False, False, False]
    for overrun in pattern * 50:
        assert burst.update(overrun) is False
    assert burst.count == 3 and not burst.tripped
    # One more inside the window trips it, on that very tick.
    burst.reset()
    for i, overrun in enumerate([True, False, True, False, False, True, False, False, False]):
        assert burst.update(overrun) is False, i
    assert burst.update(True) is True  # 4 in the last 10
    assert burst.tripped_at == 10 and burst.count == 4
    # Latched: stays tripped when the window clears, until reset.
    for _ in range(20):
        assert burst.update(False) is True
    assert burst.count == 0
    burst.reset()
    assert not burst.tripped and burst.count == 0 and burst.tripped_at is None


def test_overrun_burst_old_overruns_leave_the_window() -> None:
    burst = OverrunBurst(limit=2, window=5)
    for overrun in [True, True, False, False, False]:
        burst.update(overrun)
    # Each new overrun pushes an old one out of the last 5 ticks: still 2.
    assert burst.update(True) is False and burst.count == 2  # T F F F T
    assert burst.update(True) is False and burst.count == 2  # F F F T T
    assert burst.update(True) is True and burst.count == 3  # F F T T T


def test_overrun_burst_against_brute_force() -> None:
    rng = np.random.default_rng(5)
    flags = (rng.random(5_000) < 0.08).tolist()
    for limit, window in ((0, 1), (1, 3), (2, 25), (5, 50)):
        burst = OverrunBurst(limit, window)
        expected_trip = next(
            (
                i + 1
                for i in range(len(flags))
                if sum(flags[max(0, i + 1 - window) : i + 1]) > limit
            ),
            None,
        )
        for flag in flags:
            burst.update(flag)
        assert burst.tripped_at == expected_trip, (limit, window)


@pytest.mark.parametrize(("limit", "window"), [(0, 0), (-1, 5), (5, 5), (6, 5)])
def test_overrun_burst_bad_arguments(limit: int, window: int) -> None:
    with pytest.raises(ValueError):
        OverrunBurst(limit, window)


def test_timing_columns_from_the_ring() -> None:
    """Rows as the loop's ring carries them: period error, compute, CAN round trip (NaN:
    none), overrun, skipped; a row with a NaN period error (the emergency shutdown's) is no
    tick."""
    nan = np.nan
    timing = np.array(
        [
            [10_000.0, 300_000.0, 150_000.0, 0.0, 0.0],
            [900_000.0, 400_000.0, nan, 1.0, 2.0],
            [nan, nan, nan, nan, nan],
            [20_000.0, 350_000.0, 250_000.0, 0.0, 0.0],
        ]
    )
    stats = LoopStats()
    stats.record_timing(timing)
    assert (stats.ticks, stats.overruns, stats.skipped) == (3, 1, 2)
    assert stats.max_us("period_error") == 900.0
    assert stats.max_us("compute") == 400.0
    assert stats.count("can_rtt") == 2 and stats.max_us("can_rtt") == 250.0
    assert TIMING_COLUMNS == ("period_error_ns", "compute_ns", "can_rtt_ns", "overrun", "skipped")
