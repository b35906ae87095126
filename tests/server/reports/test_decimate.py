"""Streaming min/max decimation: extremes survive, memory is bounded, chunking is irrelevant."""

from __future__ import annotations

import numpy as np
import pytest

from server.reports.decimate import MinMaxBuckets


def feed(x: np.ndarray, y: np.ndarray, block: int, max_buckets: int) -> MinMaxBuckets:
    d = MinMaxBuckets(y.shape[1], max_buckets)
    for i in range(0, len(x), block):
        d.add(x[i : i + block], y[i : i + block])
    return d


def test_short_series_is_kept_whole() -> None:
    x = np.arange(50.0)
    y = np.sin(x)[:, None]
    ((xs, ys),) = feed(x, y, 7, 100).result()
    np.testing.assert_array_equal(xs, x)
    np.testing.assert_array_equal(ys, y[:, 0])


def test_long_series_is_bounded_and_keeps_every_spike() -> None:
    rng = np.random.default_rng(3)
    n = 200_003
    x = np.arange(n) * 0.002
    y = rng.standard_normal((n, 2))
    spikes = [17, 99_999, n - 1]
    y[spikes, 0] = [50.0, -60.0, 70.0]
    d = feed(x, y, 9_999, 250)
    (x0, y0), (_, y1) = d.result()
    assert d.samples == n
    assert len(y0) <= 4 * 250 + 2 and len(y1) <= 4 * 250 + 2
    for k in spikes:  # each spike is there, at its own time
        assert y[k, 0] in y0
        assert x0[np.flatnonzero(y0 == y[k, 0])[0]] == x[k]
    assert y1.max() == y[:, 1].max() and y1.min() == y[:, 1].min()
    assert np.all(np.diff(x0) >= 0)  # time order


def test_chunking_does_not_change_the_extremes() -> None:
    rng = np.random.default_rng(5)
    x = np.arange(30_000.0)
    y = rng.standard_normal((30_000, 1))
    ((_, a),) = feed(x, y, 1_000, 100).result()
    ((_, b),) = feed(x, y, 777, 100).result()
    assert a.max() == b.max() == y.max()
    assert a.min() == b.min() == y.min()


def test_nan_is_ignored_and_all_nan_buckets_give_no_point() -> None:
    x = np.arange(10_000.0)
    y = np.full((10_000, 1), np.nan)
    y[5_000, 0] = 3.0
    ((xs, ys),) = feed(x, y, 1_000, 50).result()
    np.testing.assert_array_equal(ys, [3.0])
    np.testing.assert_array_equal(xs, [5_000.0])


def test_empty() -> None:
    ((xs, ys),) = MinMaxBuckets(1).result()
    assert xs.size == 0 and ys.size == 0


def test_rejects_no_series() -> None:
    with pytest.raises(ValueError, match="at least 1"):
        MinMaxBuckets(0)
