"""`make bench` (soft soil): the compute per tick of the control law on soil against hard
ground, in the same run (issue 20's budget: growth at most 50 us p99).

1. In process: ``controller_step`` called 20 000 times on hard ground and on dry sand
   (a steady 10 km/h, 20 t, the ``paper`` bench's parameters), each call timed alone with
   ``perf_counter_ns``: p50 / p99 / max per call.
2. The 500 Hz loop: ``ddtv controller run --bench sim --pace realtime`` on a 20 s cycle at
   10 km/h, once on ``hard`` and once with ``--terrain dry-sand``: the loop's own compute p99
   (``loop_stats.json``, the tick's work from reading to the row in the ring).
"""

from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from bench.rt_loop import one_run, save_cycle

CALLS = 20_000


def step_times_us(terrain: str) -> dict[str, float]:
    """Per-call times of ``controller_step`` (us) on ``terrain``."""
    from controller.control.setup import controller_params, controller_start
    from controller.control.step import controller_step
    from controller.data.builtin import load_bench, load_profile
    from controller.data.terrain import load_terrain

    profile, bench = load_profile("20t"), load_bench("paper")
    soil = load_terrain(terrain)
    cp = controller_params(profile, bench, terrains=() if soil is None else (soil,))
    omega = 10 / 3.6 / profile.drive_wheel_radius_m
    cs = controller_start(cp, (1600.0, 1600.0, omega, omega), (1500.0, 1500.0), 0.0)
    h = bench.sample_time_s
    times = np.empty(CALLS)
    for i in range(CALLS + 100):
        t0 = time.perf_counter_ns()
        controller_step(cs, cp, 1603.0, 1603.0, omega, omega, 0.0, h)
        if i >= 100:
            times[i - 100] = (time.perf_counter_ns() - t0) / 1e3
    return {q: float(np.percentile(times, p)) for q, p in (("p50", 50), ("p99", 99))} | {
        "max": float(times.max())
    }


def write_cycle(path: Path, seconds: float) -> None:
    t = np.arange(round(seconds * 500) + 1) / 500
    save_cycle(path, t, np.zeros_like(t), np.full_like(t, 10.0), ["%.3f", "%.1f", "%.1f"])


def main(seconds: float = 20.0) -> None:
    step = {t: step_times_us(t) for t in ("hard", "dry-sand")}
    for terrain, s in step.items():
        print(
            f"soil: controller_step on {terrain:<8} p50 {s['p50']:.2f} / p99 {s['p99']:.2f}"
            f" / max {s['max']:.1f} us per call ({CALLS} calls)"
        )
    grown = step["dry-sand"]["p99"] - step["hard"]["p99"]
    print(f"soil: controller_step growth on dry-sand: p99 {grown:+.2f} us (target <= 50 us)")
    with tempfile.TemporaryDirectory() as tmp:
        cycle = Path(tmp) / "cycle.csv"
        write_cycle(cycle, seconds)
        loops = {
            t: one_run(cycle, Path(tmp) / t, profile="20t", options=("--terrain", t))
            for t in ("hard", "dry-sand")
        }
    for terrain, s in loops.items():
        print(
            f"soil: 500 Hz loop, {seconds:.0f} s on {terrain:<8} compute p50"
            f" {s['compute_p50_us']} / p99 {s['compute_p99_us']} us, period error p99"
            f" {s['period_error_p99_us']} us, overruns {s['overruns']}; run {s['status']}"
        )
    growth = loops["dry-sand"]["compute_p99_us"] - loops["hard"]["compute_p99_us"]
    print(f"soil: loop compute p99 growth on dry-sand: {growth:+.1f} us (target <= 50 us)")


if __name__ == "__main__":
    main(float(sys.argv[1]) if len(sys.argv) > 1 else 20.0)
