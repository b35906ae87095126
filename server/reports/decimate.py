"""Min/max decimation for plotting, streamed: a run of any length in bounded memory.

A plot of 1.8 M samples (1 h at 500 Hz) is no better than one of a few thousand points, as
long as the extremes survive: a spike that decimation by picking every n-th sample would
drop is what an engineer looks for. So each bucket of consecutive samples keeps its minimum
and its maximum, each with the time it occurred, and the plot draws both in time order.

The run's length is not known in advance (the chunks are streamed), so the bucket size
adapts: buckets start one sample wide, and whenever there are more than ``2 * max_buckets``
neighbouring buckets are merged pairwise and the width doubles. Memory stays at about
``2 * max_buckets`` buckets plus one chunk, whatever the length. Only the plot is
decimated, never the stored data.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from server.reports.record import FloatArray

IntArray = npt.NDArray[np.intp]


class MinMaxBuckets:
    """Streaming min/max per bucket of ``n_series`` series sharing one x (time) axis.

    NaN values are ignored (a bucket with only NaN yields no point), so series with gaps
    (mu below its exclusion threshold) plot as they are.
    """

    def __init__(self, n_series: int, max_buckets: int = 1000) -> None:
        if n_series < 1 or max_buckets < 1:
            raise ValueError("n_series and max_buckets must be at least 1")
        self.n_series = n_series
        self.max_buckets = max_buckets
        self.width = 1  # samples per bucket of the next full bucket
        self.samples = 0
        self._carry_x = np.zeros(0)
        self._carry_y = np.zeros((0, n_series))
        # per bucket and series: min value, its x, max value, its x; one array per add()
        self._parts: list[FloatArray] = []
        self._count = 0

    def add(self, x: FloatArray, y: FloatArray) -> None:
        """Append samples: ``x`` shape (n,), ``y`` shape (n, n_series) (or (n,) for one)."""
        y2 = np.asarray(y, dtype=np.float64).reshape(len(x), self.n_series)
        self.samples += len(x)
        xs = np.concatenate([self._carry_x, np.asarray(x, dtype=np.float64)])
        ys = np.concatenate([self._carry_y, y2])
        full = (len(xs) // self.width) * self.width
        if full:
            self._append(_buckets(xs[:full], ys[:full], self.width))
        self._carry_x, self._carry_y = xs[full:], ys[full:]

    def _append(self, part: FloatArray) -> None:
        self._parts.append(part)
        self._count += part.shape[0]
        if self._count > 2 * self.max_buckets:
            merged = np.concatenate(self._parts)
            while merged.shape[0] > 2 * self.max_buckets:
                merged = _merge_pairs(merged)
                self.width *= 2
            self._parts = [merged]
            self._count = merged.shape[0]

    def result(self) -> list[tuple[FloatArray, FloatArray]]:
        """Per series, ``(x, y)`` of the kept extremes in time order (NaN buckets left out)."""
        parts = list(self._parts)
        if len(self._carry_x):
            parts.append(_buckets(self._carry_x, self._carry_y, len(self._carry_x)))
        if not parts:
            return [(np.zeros(0), np.zeros(0)) for _ in range(self.n_series)]
        b = np.concatenate(parts)  # (n_buckets, 4, n_series)
        out = []
        for j in range(self.n_series):
            lo_v, lo_x, hi_v, hi_x = b[:, 0, j], b[:, 1, j], b[:, 2, j], b[:, 3, j]
            lo_first = lo_x <= hi_x
            x = np.column_stack([np.where(lo_first, lo_x, hi_x), np.where(lo_first, hi_x, lo_x)])
            y = np.column_stack([np.where(lo_first, lo_v, hi_v), np.where(lo_first, hi_v, lo_v)])
            keep = np.isfinite(y)
            keep[:, 1] &= x[:, 1] != x[:, 0]  # min and max at one sample: one point
            out.append((x[keep], y[keep]))
        return out


def _buckets(x: FloatArray, y: FloatArray, width: int) -> FloatArray:
    """Buckets of ``width`` consecutive samples: array (n_buckets, 4, n_series)."""
    n_b = len(x) // width
    xb = x.reshape(n_b, width)
    yb = y.reshape(n_b, width, y.shape[1])
    missing = np.isnan(yb)
    lo_src = np.where(missing, np.inf, yb)
    hi_src = np.where(missing, -np.inf, yb)
    i_lo = np.argmin(lo_src, axis=1)  # (n_b, n_series)
    i_hi = np.argmax(hi_src, axis=1)
    rows = np.arange(n_b)[:, None]
    out = np.empty((n_b, 4, y.shape[1]))
    out[:, 0] = np.take_along_axis(lo_src, i_lo[:, None, :], axis=1)[:, 0]
    out[:, 1] = xb[rows, i_lo]
    out[:, 2] = np.take_along_axis(hi_src, i_hi[:, None, :], axis=1)[:, 0]
    out[:, 3] = xb[rows, i_hi]
    return out


def _merge_pairs(b: FloatArray) -> FloatArray:
    """Neighbouring buckets merged pairwise; an odd last bucket stays as it is (buckets need
    not be equally wide for plotting)."""
    n_pairs = b.shape[0] // 2
    a, c = b[0 : 2 * n_pairs : 2], b[1 : 2 * n_pairs : 2]
    merged = np.empty((n_pairs, 4, b.shape[2]))
    lo_c = c[:, 0] < a[:, 0]
    merged[:, 0] = np.where(lo_c, c[:, 0], a[:, 0])
    merged[:, 1] = np.where(lo_c, c[:, 1], a[:, 1])
    hi_c = c[:, 2] > a[:, 2]
    merged[:, 2] = np.where(hi_c, c[:, 2], a[:, 2])
    merged[:, 3] = np.where(hi_c, c[:, 3], a[:, 3])
    if b.shape[0] % 2:
        return np.concatenate([merged, b[-1:]])
    return merged
