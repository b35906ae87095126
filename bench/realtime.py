"""``python -m bench.realtime``: the real-time figures of the product as a user meets it.
Prints them; asserts nothing.

One ``ddtv serve --local-bench`` process on a fresh data directory (SQLite, its simulated
bench worker as a child process, the loop and the simulated bench as the worker's own
processes), the bench's default safety settings (``combined``), then:

1. **Realtime under the server, with a browser on the live page.** Three consecutive 500 Hz
   realtime runs of a 30 s cycle (the first 30 s of Table 2's ``slopes``), the run's live page
   open in Debian's Chromium (headless, Playwright) for each: how each run ended, the loop's
   period error p50 / p99 / p99.9, overruns, compute per tick p50 / p99, and the run's
   filtered mu within +-2 % and RMS. Targets: all complete; over the three, period error
   p99 < 300 us, p99.9 < 1 ms, at most 5 overruns in total; mu within +-2 % >= 99.9 %, RMS
   <= 0.3 %.
2. **The same runs without the browser** (compute per tick with the server, no page).
3. **Table 2 at pace fast through the server**: the seeded schedule ``Table 2 (paper)``
   started fast over the API, wall time from the start request to the last run's end
   (target <= 20 s), and each group's speed as a multiple of real time (its cycle time over
   its run time, from the run's ``started_at`` and ``ended_at``).

``bench.rt_loop`` gives the standalone figures (a 60 s run, nothing else running).
"""

from __future__ import annotations

import os
import statistics
import tempfile
import time
from datetime import datetime
from pathlib import Path
from typing import Any

import httpx

from bench.console import CHROMIUM, console_page
from bench.harness import Server, api_token, bearer, loop_figures, upload_cycle, wait_end

RUN_SECONDS = 30.0
RUNS = 3
PASSWORD = "bench-realtime-password"
BENCH = "bench-1"


def start(http: httpx.Client, cycle: str, pace: str = "realtime") -> dict[str, Any]:
    r = http.post(
        "/api/runs",
        json={"profile": "30t", "cycle": cycle, "bench": BENCH, "pace": pace},
    )
    r.raise_for_status()
    doc: dict[str, Any] = r.json()
    return doc


def full(http: httpx.Client, run_id: int) -> dict[str, Any]:
    doc: dict[str, Any] = http.get(f"/api/runs/{run_id}").json()
    return doc


def watched(server: Server, http: httpx.Client, cycle: str) -> dict[str, Any]:
    """A realtime run with its live page open in Chromium for the whole run."""
    with console_page(server, PASSWORD) as page:
        run = start(http, cycle)
        page.goto(f"/runs/{run['id']}")
        return wait_end(http, run["id"])


def describe(label: str, run: dict[str, Any]) -> dict[str, Any]:
    doc = run
    stats = loop_figures(doc)
    mu = ((doc.get("summary") or {}).get("mu") or doc.get("mu") or {}).get("filtered") or {}
    print(
        f"{label}: {doc['state']}{' (' + str(doc.get('reason')) + ')' if doc.get('reason') else ''}"
        f"; period error p50/p99/p99.9 {stats.get('period_error_p50_us')}/"
        f"{stats.get('period_error_p99_us')}/{stats.get('period_error_p999_us')} us,"
        f" overruns {stats.get('overruns')}, compute p50/p99 {stats.get('compute_p50_us')}/"
        f"{stats.get('compute_p99_us')} us; filtered mu within +-2 %"
        f" {100 * float(mu.get('within_2pct', float('nan'))):.2f} %, RMS"
        f" {float(mu.get('rms_pct', float('nan'))):.3f} %"
    )
    return stats


def table2_fast(http: httpx.Client) -> None:
    schedules = http.get("/api/schedules").json()
    table2 = next(s for s in schedules if s["name"] == "Table 2 (paper)")
    t0 = time.perf_counter()
    r = http.post(f"/api/schedules/{table2['id']}/start", json={"pace": "fast", "bench": BENCH})
    r.raise_for_status()
    ids = r.json()["run_ids"]
    runs = [wait_end(http, i) for i in ids]
    wall = time.perf_counter() - t0
    states = ", ".join(str(x["state"]) for x in runs)
    print(
        f"Table 2 at pace fast through the server: {len(ids)} groups in {wall:.1f} s of wall"
        f" time from the start request to the last end (target <= 20 s); {states}"
    )
    for run in runs:
        doc = full(http, run["id"])
        started = datetime.fromisoformat(doc["started_at"])
        ended = datetime.fromisoformat(doc["ended_at"])
        took = (ended - started).total_seconds()
        mu = (doc.get("mu") or {}).get("filtered") or {}
        print(
            f"  {doc['group']}: {doc['duration_s']:.0f} s of cycle in {took:.2f} s ="
            f" {doc['duration_s'] / took:.0f}x real time; filtered mu within +-2 %"
            f" {100 * float(mu.get('within_2pct', float('nan'))):.2f} %"
        )


def main() -> None:
    print("DDTV Bench: real time under the server (2-core machine; a figure here is a floor)\n")
    browser = os.path.exists(CHROMIUM)
    with tempfile.TemporaryDirectory() as tmp_name:
        tmp = Path(tmp_name)
        data = tmp / "data"
        admin = api_token(data, "admin")
        server = Server(data, tmp / "server.log")
        try:
            t0 = time.perf_counter()
            server.start(admin)
            print(f"ddtv serve up with its bench connected after {time.perf_counter() - t0:.1f} s")
            with httpx.Client(base_url=server.url, headers=bearer(admin), timeout=60) as http:
                http.post(
                    "/api/users",
                    json={"username": "bench", "password": PASSWORD, "role": "operator"},
                ).raise_for_status()
                upload_cycle(http, "slopes-30s", RUN_SECONDS)
                table2_fast(http)
                with_page = []
                for i in range(RUNS):
                    if browser:
                        done = watched(server, http, "slopes-30s")
                    else:
                        done = wait_end(http, start(http, "slopes-30s")["id"])
                    label = "live page open" if browser else "no browser (none installed)"
                    with_page.append(
                        describe(f"realtime run {i + 1}, {label}", full(http, done["id"]))
                    )
                total = sum(int(s.get("overruns") or 0) for s in with_page)
                p99 = max(float(s.get("period_error_p99_us") or 0) for s in with_page)
                p999 = max(float(s.get("period_error_p999_us") or 0) for s in with_page)
                print(
                    f"over the {RUNS} runs: period error p99 <= {p99:.0f} us (target < 300),"
                    f" p99.9 <= {p999:.0f} us (target < 1000), overruns {total} in total"
                    " (target <= 5)"
                )
                plain = [
                    describe(
                        f"realtime run {i + 1}, no browser",
                        full(http, wait_end(http, start(http, "slopes-30s")["id"])["id"]),
                    )
                    for i in range(2)
                ]
                compute = [float(s.get("compute_p99_us") or 0) for s in plain]
                print(
                    f"compute per tick p99 without the browser: {statistics.median(compute):.0f} us"
                    " (median of the runs; aim < 200 us)"
                )
        finally:
            server.stop()


if __name__ == "__main__":
    main()
