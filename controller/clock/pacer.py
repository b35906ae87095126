"""Pacing of the real-time loop against an absolute grid of deadlines.

Tick ``k`` is due at ``deadline_k = start_ns + k * period_ns`` (integer nanoseconds from
``time.perf_counter_ns``). Deadlines are never computed from "now", so waking a little late
on one tick does not push the following ones back: the loop cannot drift, however slow or
jittery its body is, as long as each cycle fits in a period.

Waiting is hybrid. ``time.sleep`` alone wakes up late whenever the machine is busy (on the
2-core bench PC: p99 about 20 ms under load), and spinning alone burns a whole core. So
:meth:`Pacer.wait` sleeps until ``spin_ns`` (default 300 us) before the deadline, rereading
the clock after every sleep, and spins on the clock for the rest (p50 0, p99 about 1.6 ms
under load; with SCHED_FIFO, see :mod:`controller.clock.sched`, p99 about 260 us).

Overruns. ``start()`` is the grid origin (tick 0); ``wait()`` returns ticks 1, 2, ... in
order. When the previous cycle ended after the next deadline, the tick is an *overrun*: it
is returned at once (no sleep) with ``overrun=True``. When the loop is a whole period late
or more, so that several deadlines have already passed (a cycle that took more than two
periods, or a sleep that woke up more than a period late), it does not catch up with a burst
of back-to-back ticks: it runs once, at once, on the latest deadline that has passed and
skips the earlier ones (``Tick.skipped``, counted in :attr:`Pacer.skipped`; such a tick is
an overrun too), then carries on along the same grid. So ``tick.index == previous.index + 1
+ tick.skipped`` always, and the period error is always less than one period.

:class:`PacingFast` has the same interface but never waits (pace ``fast``: as fast as the
machine goes), so the loop runs the identical code path in the simulator and on the bench.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol

from controller.vocabulary import Pace

__all__ = ["Pace", "Pacer", "Pacing", "PacingFast", "Tick", "make_pacer"]

Clock = Callable[[], int]
Sleep = Callable[[float], object]

DEFAULT_SPIN_S = 300e-6


@dataclass(frozen=True, slots=True)
class Tick:
    """One release of the loop.

    ``index`` is k (1 for the first tick after ``start()``); ``deadline_ns`` the grid point
    ``start_ns + k * period_ns``; ``woke_ns`` the clock when ``wait()`` returned;
    ``period_error_ns = woke_ns - deadline_ns`` (>= 0: the pacer never releases early, and
    < one period: deadlines a period late are skipped); ``elapsed_s`` the true time since the
    previous tick's wake (since ``start()`` for the first tick): the controller's dt;
    ``overrun`` whether the previous cycle ended after this tick's deadline or deadlines
    were skipped; ``skipped`` how many deadlines were skipped just before this one.
    """

    index: int
    deadline_ns: int
    woke_ns: int
    period_error_ns: int
    elapsed_s: float
    overrun: bool
    skipped: int = 0


class Pacing(Protocol):
    """What the loop needs from a pacer: :class:`Pacer` or :class:`PacingFast`."""

    @property
    def period_s(self) -> float: ...

    @property
    def period_ns(self) -> int: ...

    @property
    def ticks(self) -> int: ...

    @property
    def overruns(self) -> int: ...

    @property
    def skipped(self) -> int: ...

    def start(self) -> None: ...

    def wait(self) -> Tick: ...


def _period_ns(period_s: float) -> int:
    if not (math.isfinite(period_s) and period_s > 0):
        raise ValueError(f"period_s must be a positive finite number, got {period_s!r}")
    period_ns = round(period_s * 1e9)
    if period_ns < 1:
        raise ValueError(f"period_s must be at least 1 ns, got {period_s!r}")
    return period_ns


class Pacer:
    """Releases the loop on the absolute grid ``start_ns + k * period_ns``.

    ``clock`` (integer nanoseconds, monotonic) and ``sleep`` (seconds) are injectable so the
    tests can drive it with a fake clock.
    """

    def __init__(
        self,
        period_s: float,
        spin_s: float = DEFAULT_SPIN_S,
        clock: Clock = time.perf_counter_ns,
        sleep: Sleep = time.sleep,
    ) -> None:
        self._period_ns = _period_ns(period_s)
        if not (math.isfinite(spin_s) and spin_s >= 0):
            raise ValueError(f"spin_s must be a finite number >= 0, got {spin_s!r}")
        self._spin_ns = round(spin_s * 1e9)
        self._clock = clock
        self._sleep = sleep
        self._start_ns: int | None = None
        self._index = 0
        self._last_woke_ns = 0
        self._ticks = 0
        self._overruns = 0
        self._skipped = 0

    @property
    def period_s(self) -> float:
        return self._period_ns / 1e9

    @property
    def period_ns(self) -> int:
        return self._period_ns

    @property
    def spin_ns(self) -> int:
        return self._spin_ns

    @property
    def start_ns(self) -> int | None:
        """The grid origin (tick 0), or None before :meth:`start`."""
        return self._start_ns

    @property
    def ticks(self) -> int:
        """Ticks returned by :meth:`wait` since :meth:`start`."""
        return self._ticks

    @property
    def overruns(self) -> int:
        """Ticks returned with ``overrun=True``."""
        return self._overruns

    @property
    def skipped(self) -> int:
        """Deadlines skipped after overruns (never returned as ticks)."""
        return self._skipped

    def deadline_ns(self, k: int) -> int:
        """The deadline of tick ``k``: ``start_ns + k * period_ns`` exactly."""
        if self._start_ns is None:
            raise RuntimeError("Pacer.start() has not been called")
        return self._start_ns + k * self._period_ns

    def start(self) -> None:
        """Set the grid origin to now (tick 0) and reset the counters."""
        self._start_ns = self._clock()
        self._index = 0
        self._last_woke_ns = self._start_ns
        self._ticks = self._overruns = self._skipped = 0

    def wait(self) -> Tick:
        """Wait for the next deadline (starting the pacer first if needed); return its tick."""
        if self._start_ns is None:
            self.start()
        start_ns = self._start_ns
        assert start_ns is not None
        period_ns = self._period_ns
        k = self._index + 1
        deadline = start_ns + k * period_ns
        now = self._clock()
        overrun = now > deadline  # the previous cycle ended after this tick's deadline
        woke = now if overrun else self._wait_until(deadline, now)
        # Late by a period or more (a slow cycle or a late wake-up): release once, on the
        # latest deadline that has passed, and skip the ones before it.
        latest = (woke - start_ns) // period_ns
        skipped = 0
        if latest > k:
            skipped = latest - k
            k = latest
            deadline = start_ns + k * period_ns
            overrun = True
        self._index = k
        self._ticks += 1
        self._overruns += int(overrun)
        self._skipped += skipped
        elapsed_s = (woke - self._last_woke_ns) / 1e9
        self._last_woke_ns = woke
        return Tick(k, deadline, woke, woke - deadline, elapsed_s, overrun, skipped)

    def _wait_until(self, deadline: int, now: int) -> int:
        """Sleep until ``spin_ns`` before ``deadline``, then spin; return the wake time."""
        clock = self._clock
        spin_ns = self._spin_ns
        while now < deadline:
            remaining = deadline - now
            if remaining > spin_ns:
                self._sleep((remaining - spin_ns) / 1e9)
                now = clock()
            else:
                while now < deadline:
                    now = clock()
        return now


class PacingFast:
    """The :class:`Pacer` interface without waiting: every tick is due the moment it is
    asked for (``deadline_ns == woke_ns``, period error 0, never an overrun), and
    ``elapsed_s`` is the nominal period, so the controller integrates in simulated time.
    ``woke_ns`` is still the real clock, so compute times measured from it are true.
    ``spin_s`` and ``sleep`` are accepted for the same signature and not used.
    """

    def __init__(
        self,
        period_s: float,
        spin_s: float = DEFAULT_SPIN_S,
        clock: Clock = time.perf_counter_ns,
        sleep: Sleep = time.sleep,
    ) -> None:
        self._period_ns = _period_ns(period_s)
        self._period_s = self._period_ns / 1e9
        self._clock = clock
        self._started = False
        self._index = 0

    @property
    def period_s(self) -> float:
        return self._period_s

    @property
    def period_ns(self) -> int:
        return self._period_ns

    @property
    def ticks(self) -> int:
        return self._index

    @property
    def overruns(self) -> int:
        return 0

    @property
    def skipped(self) -> int:
        return 0

    def start(self) -> None:
        self._started = True
        self._index = 0

    def wait(self) -> Tick:
        if not self._started:
            self.start()
        self._index += 1
        now = self._clock()
        return Tick(self._index, now, now, 0, self._period_s, False, 0)


def make_pacer(
    pace: Pace | str,
    period_s: float,
    spin_s: float = DEFAULT_SPIN_S,
    clock: Clock = time.perf_counter_ns,
    sleep: Sleep = time.sleep,
) -> Pacer | PacingFast:
    """The pacer for a run's pace: ``realtime`` (:class:`Pacer`) or ``fast``."""
    if pace == Pace.REALTIME:
        return Pacer(period_s, spin_s, clock, sleep)
    if pace in (Pace.LOCKSTEP, Pace.FAST):
        return PacingFast(period_s, spin_s, clock, sleep)
    raise ValueError(f"unknown pace {pace!r}: expected one of {', '.join(Pace)}")
