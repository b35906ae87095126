"""Timing of the 500 Hz pacer alone (no CAN, no physics). Prints figures; asserts nothing.

Four variants of ``seconds`` each: the machine idle and with a second process loading one
core (``python -c "while True: pass"``, killed afterwards), each without and with SCHED_FIFO
(:func:`controller.clock.sched.try_realtime`: priority 50, pinned to the last CPU). The loop
body is a small numpy computation calibrated to about 50 us. Per variant: p50 / p99 / p99.9
/ max period error (how late each tick woke), overruns and skipped deadlines, the body's
compute time, and the CPU the loop process used (``os.times``, user + system, in % of one
core: the spin before each deadline is most of it).

    .venv/bin/python bench/rt_pacer.py [SECONDS]
"""

from __future__ import annotations

import os
import statistics
import subprocess
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from controller.clock.pacer import Pacer
from controller.clock.sched import restore, try_realtime
from controller.rt.stats import LoopStats

PERIOD_S = 0.002
BODY_TARGET_NS = 50_000
WARMUP_TICKS = 25
LOAD_SETTLE_S = 0.5


@dataclass(frozen=True)
class Result:
    name: str
    fifo: bool
    ticks: int
    overruns: int
    skipped: int
    p50_us: float | None
    p99_us: float | None
    p999_us: float | None
    max_us: float | None
    compute_p50_us: float | None
    cpu_pct: float
    note: str


def make_body(target_ns: int = BODY_TARGET_NS) -> tuple[Callable[[], None], float]:
    """A small numpy computation (matrix-vector products and a tanh) repeated so that it
    takes about ``target_ns`` inside the paced loop (after each sleep the caches are cold,
    so it runs slower there than back to back); returns it with its median in us."""
    rng = np.random.default_rng(0)
    a = rng.standard_normal((24, 24)) / 5.0
    v0 = rng.standard_normal(24)
    repeats = 1

    def body() -> None:
        v = v0
        for _ in range(repeats):
            v = np.tanh(a @ v)

    def median_ns(ticks: int = 150) -> float:
        pacer = Pacer(PERIOD_S)
        pacer.start()
        samples = []
        for _ in range(ticks):
            pacer.wait()
            t0 = time.perf_counter_ns()
            body()
            samples.append(time.perf_counter_ns() - t0)
        return statistics.median(samples)

    for _ in range(3):  # the overhead is not proportional to repeats: iterate
        repeats = max(1, round(repeats * target_ns / median_ns()))
    return body, median_ns() / 1000


def run_variant(name: str, seconds: float, fifo: bool, body: Callable[[], None]) -> Result:
    note = ""
    report = try_realtime() if fifo else None
    if report is not None and not report.fifo:
        note = "; ".join(report.messages)
    try:
        pacer = Pacer(PERIOD_S)
        stats = LoopStats()
        n = WARMUP_TICKS + round(seconds / PERIOD_S)
        cpu0, wall0 = os.times(), time.perf_counter()
        pacer.start()
        for i in range(n):
            tick = pacer.wait()
            body()
            compute_ns = time.perf_counter_ns() - tick.woke_ns
            if i >= WARMUP_TICKS:
                stats.record_tick(tick, compute_ns)
        cpu1, wall1 = os.times(), time.perf_counter()
    finally:
        if report is not None:
            restore(report)
    cpu_s = (cpu1.user - cpu0.user) + (cpu1.system - cpu0.system)
    snap = stats.snapshot()

    def us(key: str) -> float | None:
        value = snap[key]
        return None if value is None else float(value)

    return Result(
        name=name,
        fifo=report is not None and report.fifo,
        ticks=stats.ticks,
        overruns=stats.overruns,
        skipped=stats.skipped,
        p50_us=us("period_error_p50_us"),
        p99_us=us("period_error_p99_us"),
        p999_us=us("period_error_p999_us"),
        max_us=us("period_error_max_us"),
        compute_p50_us=us("compute_p50_us"),
        cpu_pct=100.0 * cpu_s / (wall1 - wall0),
        note=note,
    )


def start_load() -> subprocess.Popen[bytes]:
    proc = subprocess.Popen([sys.executable, "-c", "while True: pass"])
    time.sleep(LOAD_SETTLE_S)
    return proc


def stop_load(proc: subprocess.Popen[bytes]) -> None:
    proc.kill()
    proc.wait()


def fmt(value: float | None) -> str:
    return "-" if value is None else f"{value:,.1f}"


def main(seconds: float = 10.0) -> list[Result]:
    """Run the four variants for ``seconds`` each, print the table, return the figures."""
    body, body_us = make_body()
    print(
        f"500 Hz pacer alone (sleep to 300 us before each deadline, then spin),"
        f" {seconds:g} s per variant, body ~{body_us:.0f} us of numpy; {os.cpu_count()} CPUs\n"
    )
    results: list[Result] = []
    for load in (False, True):
        proc = start_load() if load else None
        try:
            for fifo in (False, True):
                name = (
                    f"{'1 core loaded' if load else 'idle'}, {'SCHED_FIFO' if fifo else 'normal'}"
                )
                results.append(run_variant(name, seconds, fifo, body))
        finally:
            if proc is not None:
                stop_load(proc)

    header = (
        f"{'variant':<27} {'p50 us':>7} {'p99 us':>7} {'p99.9 us':>8} {'max us':>8}"
        f" {'overruns':>8} {'skipped':>7} {'body us':>7} {'CPU %':>6}"
    )
    print(header)
    print("-" * len(header))
    for r in results:
        label = r.name if r.fifo or "FIFO" not in r.name else f"{r.name} (refused)"
        print(
            f"{label:<27} {fmt(r.p50_us):>7} {fmt(r.p99_us):>7} {fmt(r.p999_us):>8}"
            f" {fmt(r.max_us):>8} {r.overruns:>8} {r.skipped:>7} {fmt(r.compute_p50_us):>7}"
            f" {r.cpu_pct:>6.1f}"
        )
    for r in results:
        if r.note:
            print(f"note: {r.name}: {r.note}")
    print(
        f"\nperiod error = wake time - absolute deadline; {results[0].ticks:,} ticks a variant;"
        " CPU % of one core for the loop process (user + system)."
    )
    return results


if __name__ == "__main__":
    main(float(sys.argv[1]) if len(sys.argv) > 1 else 10.0)
