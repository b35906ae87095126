"""`make bench`: performance figures of the emulation core. Prints them; asserts nothing.

1. A 100 s two-sided run at 500 Hz of the full model with its analysis, as
   ``ddtv simulate --json`` does it (no CSV): in-process time of simulate + summarise
   (median of 7, after one warm-up that loads numba's cache), and the same work with numba
   switched off (``NUMBA_DISABLE_JIT=1``: the identical code as a plain per-sample Python
   loop) as the baseline in the same run; plus the whole ``ddtv simulate --json`` process.
2. Skid steering: per-side filtered mu on the built-in ``turns`` and ``pivot``
   cycles, and the straight Table 2 figures beside them (the straight path is unchanged by
   the steering code: a zero-curvature cycle gives the straight rows bit for bit, a test).
3. A 1 h run through the command line, from a 1 h cycle CSV to a 1 h output CSV with the
   JSON summary: wall time and the process's peak memory (max RSS, imports included).
"""

from __future__ import annotations

import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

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

STEERING_RUNS = """
import json
from controller.analysis.summary import summarise
from controller.data.builtin import load_bench, load_cycle, load_profile
from controller.sim import simulate
out = []
for mass, cycle in (("20t", "straight"), ("30t", "straight"), ("30t", "slopes"),
                    ("20t", "turns"), ("30t", "turns"), ("20t", "pivot")):
    for bench in ("paper", "combined"):
        s = summarise(simulate(load_profile(mass), load_bench(bench), load_cycle(cycle)))
        sides = s["mu"]["per_side"]
        out.append([mass, cycle, bench, s["mu"]["filtered"]["within_2pct"],
                    sides["left"]["filtered"]["within_2pct"],
                    sides["right"]["filtered"]["within_2pct"]])
print(json.dumps({"rows": out}))
"""

WRITE_LONG_CYCLE = """
import sys
import numpy as np
from controller.data.synthetic import demanding_cycle
c = demanding_cycle(repeat=24)
np.savetxt(sys.argv[1], np.column_stack([c.t_s, c.slope_deg, c.v_target_kmh]),
           fmt=["%.3f", "%.4f", "%.4f"], delimiter=",", header="t_s,slope_deg,v_target_kmh",
           comments="")
print("{}")
"""


def run_python(code: str, *args: str, env: dict[str, str] | None = None) -> dict[str, Any]:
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

    print(
        "\nskid steering: filtered mu within +-2 %, vehicle / left / right"
        " (targets on turns: >= 99.5 % per side, >= 99 % with combined)"
    )
    for mass, cycle_name, bench, total, left, right in run_python(STEERING_RUNS)["rows"]:
        print(
            f"  {mass} {cycle_name:8} {bench:8}: {100 * total:6.2f} / {100 * left:6.2f} /"
            f" {100 * right:6.2f} %"
        )
    print()

    with tempfile.TemporaryDirectory() as tmp:
        cycle, out = Path(tmp) / "one_hour.csv", Path(tmp) / "run.csv"
        run_python(WRITE_LONG_CYCLE, str(cycle))
        before = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
        t0 = time.perf_counter()
        proc = subprocess.run(
            [
                str(DDTV),
                "simulate",
                "--profile",
                "30t",
                "--bench",
                "combined",
                "--cycle",
                str(cycle),
                "--out",
                str(out),
                "--json",
            ],
            check=True,
            capture_output=True,
            text=True,
            cwd=ROOT,
        )
        wall = time.perf_counter() - t0
        peak_mb = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024
        s = json.loads(proc.stdout)
        rows = sum(1 for _ in out.open()) - 1
        print(
            f"1 h run: `ddtv simulate --cycle <1 h CSV, {cycle.stat().st_size / 1e6:.0f} MB>"
            f" --bench combined --out <CSV> --json`: {s['duration_s']:.0f} s simulated in"
            f" {wall:.1f} s, {rows:,} rows ({out.stat().st_size / 1e6:.0f} MB) streamed;"
            f" peak memory {peak_mb:.0f} MB (target < 300 MB; largest child so far"
            f" {before / 1024:.0f} MB); status {s['status']}, filtered mu within +-2 %:"
            f" {100 * s['mu']['filtered']['within_2pct']:.2f} %"
        )


if __name__ == "__main__":
    main()
    from bench import can_codec, rt_loop, rt_pacer

    print()
    rt_pacer.main(10.0)
    print()
    rt_loop.main(60.0)
    from bench import soil

    print()
    soil.main()
    print()
    can_codec.main()
    from bench import console, realtime, reports, server, trust, uploads

    print()
    realtime.main()
    print()
    reports.main()
    print()
    server.main()
    print()
    uploads.main()
    print()
    trust.main()
    print()
    console.main()
    from bench import studies

    print()
    studies.main()
