"""`make bench`: performance figures of the emulation core. Prints them; asserts nothing.

1. A 100 s two-sided run at 500 Hz of the full model with its analysis, as
   ``ddtv simulate --json`` does it (no CSV): in-process time of simulate + summarise
   (median of 7, after one warm-up that loads numba's cache), and the same work with numba
   switched off (``NUMBA_DISABLE_JIT=1``: the identical code as a plain per-sample Python
   loop) as the baseline in the same run; plus the whole ``ddtv simulate --json`` process.
2. A 1 h run streaming its 500 Hz output to CSV: wall time and peak memory (max RSS).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DDTV = Path(sys.executable).with_name("ddtv")

TIMED_RUN = """
import json, statistics, sys, time
from controller.analysis.summary import summarise
from controller.data.builtin import load_bench, load_cycle, load_profile
from controller.sim import simulate
profile, bench, cycle = load_profile("30t"), load_bench("paper"), load_cycle("slopes")
repeats = int(sys.argv[1])
times = []
for i in range(repeats + 1):
    t0 = time.perf_counter()
    summarise(simulate(profile, bench, cycle, keep_rows=False))
    times.append(time.perf_counter() - t0)
print(json.dumps({"median_s": statistics.median(times[1:] if repeats > 1 else times),
                  "first_s": times[0], "simulated_s": cycle.duration_s}))
"""

LONG_RUN = """
import json, resource, sys, time
from pathlib import Path
from controller.analysis.summary import summarise
from controller.data.builtin import load_bench, load_profile
from controller.data.synthetic import demanding_cycle
from controller.io.csv_out import CsvSink
from controller.sim import simulate
cycle = demanding_cycle(repeat=24)
sink = CsvSink(Path(sys.argv[1]))
t0 = time.perf_counter()
run = simulate(load_profile("30t"), load_bench("combined"), cycle, sink=sink.write,
               keep_rows=False)
s = summarise(run)
sink.close()
print(json.dumps({"wall_s": time.perf_counter() - t0, "simulated_s": cycle.duration_s,
                  "rows": sink.rows, "status": s["status"],
                  "mu_filtered_within_2pct": s["mu"]["filtered"]["within_2pct"],
                  "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}))
"""


def run_python(code: str, *args: str, env: dict[str, str] | None = None) -> dict[str, float]:
    out = subprocess.run(
        [sys.executable, "-c", code, *args],
        check=True,
        capture_output=True,
        text=True,
        cwd=ROOT,
        env={**os.environ, **(env or {})},
    )
    return json.loads(out.stdout)  # type: ignore[no-any-return]


def main() -> None:
    print("DDTV Bench: emulation-core benchmarks (2-core machine figures vary with load)\n")
    fast = run_python(TIMED_RUN, "7")
    rt = fast["simulated_s"] / fast["median_s"]
    print(
        f"100 s two-sided run at 500 Hz + analysis (in process, median of 7):"
        f" {fast['median_s'] * 1000:.1f} ms = {rt:,.0f}x real time"
        f" (target: >= 500x, <= 200 ms); first run incl. numba cache load"
        f" {fast['first_s'] * 1000:.0f} ms"
    )
    plain = run_python(TIMED_RUN, "1", env={"NUMBA_DISABLE_JIT": "1"})
    print(
        f"same code as a plain per-sample Python loop (NUMBA_DISABLE_JIT=1):"
        f" {plain['median_s']:.2f} s = {plain['simulated_s'] / plain['median_s']:.0f}x"
        f" real time; compiled is {plain['median_s'] / fast['median_s']:,.0f}x faster"
    )

    t0 = time.perf_counter()
    subprocess.run(
        [str(DDTV), "simulate", "--profile", "30t", "--cycle", "slopes", "--json"],
        check=True,
        capture_output=True,
        cwd=ROOT,
    )
    whole = time.perf_counter() - t0
    print(
        f"whole `ddtv simulate --profile 30t --cycle slopes --json` process:"
        f" {whole:.2f} s (interpreter start, imports, CSV parse, run, analysis)"
    )

    with tempfile.TemporaryDirectory() as tmp:
        long = run_python(LONG_RUN, str(Path(tmp) / "long.csv"))
        size_mb = (Path(tmp) / "long.csv").stat().st_size / 1e6
    print(
        f"1 h run ({long['simulated_s']:.0f} s simulated, combined non-idealities), "
        f"streamed to CSV ({long['rows']:,} rows, {size_mb:,.0f} MB): {long['wall_s']:.1f} s, "
        f"peak memory {long['peak_rss_mb']:.0f} MB (target < 300 MB), status {long['status']}, "
        f"filtered mu within +-2 %: {100 * long['mu_filtered_within_2pct']:.2f} %"
    )


if __name__ == "__main__":
    main()
