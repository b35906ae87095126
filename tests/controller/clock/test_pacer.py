"""Pacer: absolute deadlines, the hybrid sleep/spin wait, overruns and skipped deadlines.

All but the last test drive the pacer with a fake clock, so they are exact and fast; the
real-clock test checks only the average period (no tight timing asserts in unit tests)."""

from __future__ import annotations

import itertools
import random
import time

import numpy as np
import pytest

from controller.clock.pacer import Pacer, PacingFast, Tick, make_pacer

PERIOD_NS = 2_000_000
PERIOD_S = 0.002
SPIN_NS = 300_000


class FakeTime:
    """A clock in integer ns that advances ``read_ns`` at every read (so spinning ends),
    and a sleep that advances it by ``sleep_fraction`` of the request plus ``oversleep_ns``
    (waking early or late); records the sleeps
    as (clock at the call, requested seconds)."""

    def __init__(self, start_ns: int = 7_000_000_123, read_ns: int = 1_000) -> None:
        self.now = start_ns
        self.read_ns = read_ns
        self.oversleep_ns = 0
        self.sleep_fraction = 1.0
        self.reads = 0
        self.sleeps: list[tuple[int, float]] = []

    def clock(self) -> int:
        self.now += self.read_ns
        self.reads += 1
        return self.now

    def sleep(self, seconds: float) -> None:
        assert seconds > 0
        self.sleeps.append((self.now, seconds))
        self.now += round(seconds * 1e9 * self.sleep_fraction) + self.oversleep_ns

    def advance(self, ns: int) -> None:
        """The loop body taking ``ns``."""
        self.now += ns


def fake_pacer(ft: FakeTime, spin_s: float = 300e-6) -> Pacer:
    return Pacer(PERIOD_S, spin_s=spin_s, clock=ft.clock, sleep=ft.sleep)


def test_deadlines_do_not_drift_over_10000_ticks_with_a_slow_body() -> None:
    ft = FakeTime()
    ft.oversleep_ns = 40_000  # a sleep that always wakes up late
    pacer = fake_pacer(ft)
    pacer.start()
    start = pacer.start_ns
    assert start is not None
    rng = random.Random(1)
    for k in range(1, 10_001):
        tick = pacer.wait()
        assert tick.index == k
        assert tick.deadline_ns == start + k * PERIOD_NS
        assert tick.deadline_ns == pacer.deadline_ns(k)
        assert 0 <= tick.period_error_ns < PERIOD_NS
        assert not tick.overrun
        ft.advance(rng.randrange(1_000_000, 1_900_000))  # slow, but within a period
    assert pacer.ticks == 10_000 and pacer.overruns == 0 and pacer.skipped == 0
    # A start-from-now pacer would have drifted by the sum of all the lateness (> 10 s).
    assert tick.deadline_ns - start == 10_000 * PERIOD_NS


def test_sleeps_until_spin_threshold_then_spins() -> None:
    ft = FakeTime(read_ns=1_000)
    pacer = fake_pacer(ft)
    pacer.start()
    start = pacer.start_ns
    assert start is not None
    ft.advance(500_000)  # the body took 0.5 ms
    tick = pacer.wait()
    # One sleep, for exactly deadline - spin - now, with now the last clock reading.
    assert len(ft.sleeps) == 1
    now_at_call, seconds = ft.sleeps[0]
    assert seconds == (start + PERIOD_NS - SPIN_NS - now_at_call) / 1e9
    assert now_at_call == start + 500_000 + 1_000
    # Then it spun on the clock (one read a microsecond) up to the deadline, no later.
    assert ft.reads > 250
    assert tick.woke_ns >= tick.deadline_ns
    assert tick.period_error_ns == tick.woke_ns - tick.deadline_ns < 2 * ft.read_ns


def test_early_wakeups_sleep_again_and_no_sleep_inside_the_spin_window() -> None:
    ft = FakeTime(read_ns=1_000)
    ft.sleep_fraction = 0.5  # every sleep wakes up after half the request
    pacer = fake_pacer(ft)
    pacer.start()
    tick = pacer.wait()
    assert len(ft.sleeps) > 3
    for now_at_call, seconds in ft.sleeps:
        assert seconds == (tick.deadline_ns - SPIN_NS - now_at_call) / 1e9
        assert tick.deadline_ns - now_at_call > SPIN_NS
    assert 0 <= tick.period_error_ns < 2 * ft.read_ns
    # Already inside the spin window when wait() is called: no sleep at all.
    ft.sleeps.clear()
    ft.advance(tick.deadline_ns + PERIOD_NS - 250_000 - ft.now - ft.read_ns)
    tick = pacer.wait()
    assert ft.sleeps == [] and not tick.overrun
    assert 0 <= tick.period_error_ns < 2 * ft.read_ns


def test_spin_zero_sleeps_to_the_deadline_and_spin_period_never_sleeps() -> None:
    ft = FakeTime()
    pacer = fake_pacer(ft, spin_s=0.0)
    pacer.start()
    tick = pacer.wait()
    assert len(ft.sleeps) == 1 and tick.woke_ns >= tick.deadline_ns
    ft2 = FakeTime(read_ns=10_000)
    spinner = fake_pacer(ft2, spin_s=PERIOD_S)
    spinner.start()
    for _ in range(10):
        spinner.wait()
    assert ft2.sleeps == []


def test_elapsed_is_the_true_time_between_wakes() -> None:
    ft = FakeTime()
    ft.oversleep_ns = 123_000  # late wake-ups
    pacer = fake_pacer(ft)
    pacer.start()
    start = pacer.start_ns
    assert start is not None
    ticks: list[Tick] = []
    for body_ns in (100_000, 1_500_000, 3_100_000, 200_000, 2_500_000, 0):
        ticks.append(pacer.wait())
        ft.advance(body_ns)
    assert ticks[0].elapsed_s == (ticks[0].woke_ns - start) / 1e9
    for previous, tick in itertools.pairwise(ticks):
        assert tick.elapsed_s == (tick.woke_ns - previous.woke_ns) / 1e9
    assert sum(t.elapsed_s for t in ticks) == pytest.approx((ticks[-1].woke_ns - start) / 1e9)


def test_overrun_within_one_period_runs_late_at_once_without_skipping() -> None:
    ft = FakeTime()
    pacer = fake_pacer(ft)
    pacer.start()
    first = pacer.wait()
    ft.sleeps.clear()
    ft.advance(PERIOD_NS + PERIOD_NS // 2)  # the cycle took 1.5 periods
    late = pacer.wait()
    assert late.overrun and late.skipped == 0
    assert late.index == first.index + 1
    assert ft.sleeps == []  # released at once
    assert late.period_error_ns == late.woke_ns - late.deadline_ns
    assert PERIOD_NS // 2 <= late.period_error_ns < PERIOD_NS
    assert late.elapsed_s == (late.woke_ns - first.woke_ns) / 1e9 > 1.5 * PERIOD_S
    # Back on the grid: the next tick is on time at its own deadline.
    after = pacer.wait()
    assert not after.overrun and after.index == late.index + 1
    assert after.deadline_ns == late.deadline_ns + PERIOD_NS
    assert pacer.overruns == 1 and pacer.skipped == 0


def test_overrun_by_several_periods_skips_missed_deadlines_instead_of_a_burst() -> None:
    ft = FakeTime()
    pacer = fake_pacer(ft)
    pacer.start()
    start = pacer.start_ns
    assert start is not None
    first = pacer.wait()
    ft.advance(4 * PERIOD_NS + 700_000)  # the cycle took 4.35 periods
    late = pacer.wait()
    # Deadlines 2, 3, 4, 5 have passed: run once on 5, skip 2..4.
    assert late.overrun
    assert late.index == first.index + 4 and late.skipped == 3
    assert late.deadline_ns == start + late.index * PERIOD_NS
    assert 0 <= late.period_error_ns < PERIOD_NS
    after = pacer.wait()
    assert not after.overrun and after.skipped == 0
    assert after.index == late.index + 1 and after.deadline_ns == start + after.index * PERIOD_NS
    assert after.woke_ns - late.woke_ns < PERIOD_NS  # no back-to-back burst either way
    assert pacer.ticks == 3 and pacer.overruns == 1 and pacer.skipped == 3


def test_random_overruns_keep_the_grid_and_account_for_every_deadline() -> None:
    ft = FakeTime()
    pacer = fake_pacer(ft)
    pacer.start()
    start = pacer.start_ns
    assert start is not None
    rng = random.Random(7)
    previous = pacer.wait()
    for _ in range(5_000):
        ft.advance(rng.choice([200_000, 1_200_000, 2_300_000, 5_100_000, 9_999_000]))
        ft.oversleep_ns = rng.choice([0, 0, 0, 50_000, 1_500_000, 4_100_000])
        called_ns = ft.now + ft.read_ns  # what wait() will read first
        due = previous.index + 1
        tick = pacer.wait()
        expected_index = max(due, (tick.woke_ns - start) // PERIOD_NS)
        assert tick.index == expected_index == previous.index + 1 + tick.skipped
        assert tick.overrun == (called_ns > start + due * PERIOD_NS or tick.skipped > 0)
        assert tick.deadline_ns == start + tick.index * PERIOD_NS
        assert 0 <= tick.period_error_ns < PERIOD_NS
        previous = tick
    assert pacer.ticks + pacer.skipped == previous.index
    assert 0 < pacer.overruns < pacer.ticks


def test_a_sleep_waking_up_periods_late_skips_instead_of_a_burst() -> None:
    ft = FakeTime()
    pacer = fake_pacer(ft)
    pacer.start()
    first = pacer.wait()
    ft.advance(100_000)
    ft.oversleep_ns = 2 * PERIOD_NS + PERIOD_NS // 2  # the sleep wakes 2.5 periods late
    late = pacer.wait()
    assert late.index == first.index + 3 and late.skipped == 2 and late.overrun
    assert 0 <= late.period_error_ns < PERIOD_NS
    ft.oversleep_ns = 0
    ft.advance(100_000)
    after = pacer.wait()  # waits for its own deadline: not released back-to-back
    assert after.index == late.index + 1 and not after.overrun
    assert after.woke_ns >= after.deadline_ns == late.deadline_ns + PERIOD_NS
    assert (pacer.ticks, pacer.overruns, pacer.skipped) == (3, 1, 2)


def test_wait_starts_the_pacer_and_start_resets_it() -> None:
    ft = FakeTime()
    pacer = fake_pacer(ft)
    assert pacer.start_ns is None
    with pytest.raises(RuntimeError):
        pacer.deadline_ns(1)
    tick = pacer.wait()
    assert tick.index == 1 and pacer.start_ns is not None
    ft.advance(10 * PERIOD_NS)
    assert pacer.wait().overrun
    pacer.start()
    tick = pacer.wait()
    assert tick.index == 1 and not tick.overrun
    assert (pacer.ticks, pacer.overruns, pacer.skipped) == (1, 0, 0)


@pytest.mark.parametrize("period_s", [0.0, -1.0, float("nan"), float("inf"), 1e-12])
def test_bad_period_rejected(period_s: float) -> None:
    with pytest.raises(ValueError, match="period_s"):
        Pacer(period_s)
    with pytest.raises(ValueError, match="period_s"):
        PacingFast(period_s)


def test_bad_spin_rejected() -> None:
    with pytest.raises(ValueError, match="spin_s"):
        Pacer(PERIOD_S, spin_s=-1e-6)


def test_fast_pacing_never_waits_and_reports_nominal_period() -> None:
    ft = FakeTime()
    pacer = PacingFast(PERIOD_S, clock=ft.clock, sleep=ft.sleep)
    pacer.start()
    for k in range(1, 1001):
        ft.advance(5 * PERIOD_NS)  # far slower than real time: still no overrun
        tick = pacer.wait()
        assert tick.index == k
        assert tick.elapsed_s == PERIOD_S
        assert tick.period_error_ns == 0 and tick.deadline_ns == tick.woke_ns == ft.now
        assert not tick.overrun and tick.skipped == 0
    assert ft.sleeps == []
    assert (pacer.ticks, pacer.overruns, pacer.skipped) == (1000, 0, 0)
    assert pacer.period_ns == PERIOD_NS and pacer.period_s == PERIOD_S


def test_make_pacer() -> None:
    assert isinstance(make_pacer("realtime", PERIOD_S), Pacer)
    assert isinstance(make_pacer("fast", PERIOD_S), PacingFast)
    with pytest.raises(ValueError, match="pace"):
        make_pacer("slow", PERIOD_S)


def test_real_clock_average_period_is_2_ms() -> None:
    """200 ticks at 500 Hz on the real clock: the least-squares slope of wake time against
    tick index (robust to a few late ticks on a loaded machine) is 2 ms within 1 %."""
    pacer = Pacer(PERIOD_S)
    pacer.start()
    ticks: list[Tick] = []
    for _ in range(200):
        ticks.append(pacer.wait())
        t0 = time.perf_counter_ns()
        while time.perf_counter_ns() - t0 < 50_000:  # a 50 us body
            pass
    index = np.array([t.index for t in ticks], dtype=float)
    woke = np.array([t.woke_ns for t in ticks], dtype=float)
    slope_ns = np.polyfit(index, woke, 1)[0]
    assert slope_ns == pytest.approx(PERIOD_NS, rel=0.01)
    assert all(t.period_error_ns >= 0 for t in ticks)
