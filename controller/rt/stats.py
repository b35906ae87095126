"""Loop statistics with bounded memory for any run length, and an overrun-burst detector.

:class:`LoopStats` is fed once per tick with the period error (how late the tick woke),
the compute time of the cycle and, when there was one, the CAN round trip, all in integer
nanoseconds. Each goes into a fixed-bin histogram: 1 us bins from 0 to 100 ms (100,000
counters, 800 kB), an overflow count for values at or beyond 100 ms and the exact min and
max. A 10 h run costs the same memory as a 10 s one.

Percentiles follow ``numpy.percentile`` (linear interpolation between the order statistics
at rank ``(n - 1) q / 100``), with each order statistic estimated by the middle of its bin
(clamped to the exact min and max), so they are within half a bin (0.5 us) of the exact
value; the smallest and largest are exact. An order statistic in the overflow is reported
as the exact max. Negative values (a
clock that went backwards) count in the first bin.

The loop's ring rows carry each tick's timing after the run-file columns
(:data:`TIMING_COLUMNS`); :meth:`LoopStats.record_timing` takes them as they come.

:meth:`LoopStats.snapshot` gives the figures in microseconds under fixed keys, and
:meth:`LoopStats.write_json` writes them as ``loop_stats.json`` of a run directory.

:class:`OverrunBurst` trips when more than ``limit`` of the last ``window`` ticks overran:
one late cycle is tolerated, a machine that cannot keep up is not.
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path
from typing import Literal

import numpy as np
import numpy.typing as npt

from controller.clock.pacer import Tick

__all__ = ["KINDS", "TIMING_COLUMNS", "Histogram", "Kind", "LoopStats", "OverrunBurst"]

Kind = Literal["period_error", "compute", "can_rtt"]
KINDS: tuple[Kind, ...] = ("period_error", "compute", "can_rtt")

TIMING_COLUMNS = ("period_error_ns", "compute_ns", "can_rtt_ns", "overrun", "skipped")
"""A tick's timing as the loop's ring rows carry it (:meth:`LoopStats.record_timing`): ns,
ns, ns (NaN: no round trip measured), 0 or 1, ticks skipped."""

BIN_NS = 1_000
RANGE_NS = 100_000_000

SNAPSHOT_KEYS = (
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
)


class Histogram:
    """Fixed-bin histogram of integer nanoseconds: ``range_ns // bin_ns`` bins from 0, an
    overflow count for values >= ``range_ns``, the exact min and max."""

    def __init__(self, bin_ns: int = BIN_NS, range_ns: int = RANGE_NS) -> None:
        if bin_ns < 1 or range_ns < bin_ns or range_ns % bin_ns:
            raise ValueError(
                f"need 1 <= bin_ns <= range_ns with range_ns a multiple of bin_ns,"
                f" got bin_ns={bin_ns}, range_ns={range_ns}"
            )
        self.bin_ns = bin_ns
        self.range_ns = range_ns
        self._bins: npt.NDArray[np.int64] = np.zeros(range_ns // bin_ns, dtype=np.int64)
        self.count = 0
        self.overflow = 0
        self.min_ns: int | None = None
        self.max_ns: int | None = None

    def add(self, value_ns: int) -> None:
        value_ns = int(value_ns)
        self.count += 1
        if self.max_ns is None or value_ns > self.max_ns:
            self.max_ns = value_ns
        if self.min_ns is None or value_ns < self.min_ns:
            self.min_ns = value_ns
        if value_ns >= self.range_ns:
            self.overflow += 1
        elif value_ns < 0:
            self._bins[0] += 1
        else:
            self._bins[value_ns // self.bin_ns] += 1

    def percentiles(self, qs: list[float]) -> list[float | None]:
        """Percentiles (0 <= q <= 100) in nanoseconds; None for each when empty."""
        for q in qs:
            if not (math.isfinite(q) and 0 <= q <= 100):
                raise ValueError(f"percentile must be within [0, 100], got {q!r}")
        if self.count == 0 or self.min_ns is None or self.max_ns is None:
            return [None for _ in qs]
        cumulative = np.cumsum(self._bins)
        in_bins = int(cumulative[-1])
        lo_ns, hi_ns = self.min_ns, self.max_ns

        def order_statistic(rank: int) -> float:
            if rank == 0:
                return float(lo_ns)
            if rank >= in_bins or rank == self.count - 1:
                return float(hi_ns)
            index = int(np.searchsorted(cumulative, rank, side="right"))
            middle = (index + 0.5) * self.bin_ns
            return float(min(max(middle, lo_ns), hi_ns))

        out: list[float | None] = []
        for q in qs:
            position = (self.count - 1) * q / 100.0
            lower = math.floor(position)
            fraction = position - lower
            value = order_statistic(lower)
            if fraction > 0:
                value += fraction * (order_statistic(lower + 1) - value)
            out.append(value)
        return out

    def percentile(self, q: float) -> float | None:
        return self.percentiles([q])[0]


def _us(value_ns: float | None) -> float | None:
    return None if value_ns is None else round(value_ns / 1000.0, 3)


class LoopStats:
    """Per-tick loop statistics: period error, compute time, CAN round trip (ns in, us
    out), overruns and skipped ticks."""

    def __init__(self, bin_ns: int = BIN_NS, range_ns: int = RANGE_NS) -> None:
        self._histograms: dict[Kind, Histogram] = {
            kind: Histogram(bin_ns, range_ns) for kind in KINDS
        }
        self._period_error = self._histograms["period_error"]
        self._compute = self._histograms["compute"]
        self._can_rtt = self._histograms["can_rtt"]
        self.ticks = 0
        self.overruns = 0
        self.skipped = 0

    def record(
        self,
        period_error_ns: int,
        compute_ns: int,
        can_rtt_ns: int | None = None,
        *,
        overrun: bool = False,
        skipped: int = 0,
    ) -> None:
        """One tick: how late it woke, how long its cycle computed, its CAN round trip."""
        self.ticks += 1
        self.overruns += int(overrun)
        self.skipped += int(skipped)
        self._period_error.add(period_error_ns)
        self._compute.add(compute_ns)
        if can_rtt_ns is not None:
            self._can_rtt.add(can_rtt_ns)

    def record_tick(self, tick: Tick, compute_ns: int, can_rtt_ns: int | None = None) -> None:
        """:meth:`record` with the period error, overrun and skipped count of ``tick``."""
        self.record(
            tick.period_error_ns,
            compute_ns,
            can_rtt_ns,
            overrun=tick.overrun,
            skipped=tick.skipped,
        )

    def record_timing(self, timing: npt.NDArray[np.float64]) -> None:
        """Ticks as rows of :data:`TIMING_COLUMNS`; a row whose period error is not finite
        is no tick of the loop's clock (the emergency shutdown's rows) and is left out."""
        for period_error, compute, rtt, overrun, skipped in timing:
            if math.isfinite(period_error):
                self.record(
                    int(period_error),
                    int(compute),
                    None if math.isnan(rtt) else int(rtt),
                    overrun=bool(overrun),
                    skipped=int(skipped),
                )

    def histogram(self, kind: Kind) -> Histogram:
        try:
            return self._histograms[kind]
        except KeyError:
            raise ValueError(f"unknown kind {kind!r}: expected one of {KINDS}") from None

    def count(self, kind: Kind) -> int:
        return self.histogram(kind).count

    def overflow(self, kind: Kind) -> int:
        """Samples at or beyond the histogram range (100 ms)."""
        return self.histogram(kind).overflow

    def max_us(self, kind: Kind) -> float | None:
        """The exact maximum in microseconds (None without samples)."""
        return _us(self.histogram(kind).max_ns)

    def percentile(self, kind: Kind, q: float) -> float | None:
        """The ``q``-th percentile (0..100, as ``numpy.percentile``) of ``kind`` in
        microseconds, within 0.5 us; None without samples."""
        return _us(self.histogram(kind).percentile(q))

    def snapshot(self) -> dict[str, int | float | None]:
        """The figures of ``loop_stats.json``: counts, then percentiles and max in us."""
        pe = self._period_error.percentiles([50.0, 99.0, 99.9])
        cp = self._compute.percentiles([50.0, 99.0])
        can = self._can_rtt.percentiles([50.0, 99.0])
        values: list[int | float | None] = [
            self.ticks,
            self.overruns,
            self.skipped,
            *(_us(v) for v in pe),
            _us(self._period_error.max_ns),
            *(_us(v) for v in cp),
            _us(self._compute.max_ns),
            *(_us(v) for v in can),
            _us(self._can_rtt.max_ns),
        ]
        return dict(zip(SNAPSHOT_KEYS, values, strict=True))

    def write_json(self, path: str | os.PathLike[str]) -> None:
        """Write :meth:`snapshot` to ``path`` as JSON (atomically: temporary file, rename)."""
        target = Path(path)
        temporary = target.with_name(target.name + ".tmp")
        temporary.write_text(json.dumps(self.snapshot(), indent=2) + "\n", encoding="utf-8")
        os.replace(temporary, target)


class OverrunBurst:
    """Trips when more than ``limit`` overruns happen within the last ``window`` ticks.

    Fed one boolean a tick (:meth:`update`); memory is a ring of ``window`` bytes. Once
    tripped it stays tripped until :meth:`reset`.
    """

    def __init__(self, limit: int, window: int) -> None:
        if window < 1:
            raise ValueError(f"window must be >= 1, got {window}")
        if not 0 <= limit < window:
            raise ValueError(f"limit must be within [0, window), got {limit} for window {window}")
        self.limit = limit
        self.window = window
        self._ring = bytearray(window)
        self._position = 0
        self._count = 0
        self._ticks = 0
        self._tripped_at: int | None = None

    @property
    def count(self) -> int:
        """Overruns among the last ``window`` ticks."""
        return self._count

    @property
    def tripped(self) -> bool:
        return self._tripped_at is not None

    @property
    def tripped_at(self) -> int | None:
        """The tick (1 = the first fed since construction or reset) that tripped it."""
        return self._tripped_at

    def update(self, overrun: bool) -> bool:
        """Feed one tick; return whether the detector has tripped."""
        new = 1 if overrun else 0
        position = self._position
        self._count += new - self._ring[position]
        self._ring[position] = new
        self._position = position + 1 if position + 1 < self.window else 0
        self._ticks += 1
        if self._tripped_at is None and self._count > self.limit:
            self._tripped_at = self._ticks
        return self._tripped_at is not None

    def reset(self) -> None:
        """Forget the window and un-trip."""
        self._ring = bytearray(self.window)
        self._position = self._count = self._ticks = 0
        self._tripped_at = None
