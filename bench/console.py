"""``python -m bench.console``: live-plot figures of the operator console. Prints them;
asserts nothing.

One ``ddtv serve --local-bench`` process (SQLite, its simulated bench worker as a child
process) on a fresh data directory, then 500 Hz realtime runs of the same 75 s cycle, in
pairs (twice), alternating:

1. no browser: the worker's loop statistics (the baseline; its spread over the pairs is the
   noise the page's effect is judged against);
2. the run's live page ``/runs/{id}`` open in Debian's Chromium (headless, 1280x800,
   Playwright): the page's plot redraws per second of wall time over the run's middle
   (its ``data-draws`` attribute, read every 0.5 s once the 60 s window is full: the
   costliest redraws), the time one redraw takes in the
   browser (``data-draw-ms``, sampled at the same times), the points in the window, the
   browser's CPU, and the worker's loop statistics with the page open.

The issue's target: at least 10 updates per second, with the loop statistics unchanged
within noise. On a 2-core machine the browser, the server and the worker share the cores,
so the figures move with whatever else runs.
"""

from __future__ import annotations

import contextlib
import os
import statistics
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path
from typing import TYPE_CHECKING, Any

import httpx

if TYPE_CHECKING:
    from playwright.sync_api import Page

from bench.harness import (
    Server,
    api_token,
    bearer,
    children,
    cpu_seconds,
    loop_figures,
    pct,
    report_loop,
    start_run,
    upload_cycle,
    wait_end,
)

CHROMIUM = os.environ.get("BENCH_CHROMIUM", "/usr/bin/chromium")
"""The browser (``BENCH_CHROMIUM``: for instance a wrapper that runs it under ``nice``)."""
RUN_SECONDS = 75.0
PAIRS = int(os.environ.get("BENCH_CONSOLE_PAIRS", "2"))
"""Runs without and with the page, alternating: the baseline's own spread is the noise."""
SETTLE_S = 62.0  # the page's 60 s window is full: the redraws measured are the costliest
PASSWORD = "bench-console-password"


def chromium_cpu() -> float:
    """CPU seconds of every Chromium process on the machine (the benchmark's browser)."""
    total = 0.0
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            with contextlib.suppress(OSError):
                if "chrom" in (entry / "comm").read_text():
                    total += cpu_seconds(int(entry.name))
    return total


def cpu_tree(pid: int) -> float:
    """CPU seconds of a process and all its descendants."""
    total = 0.0
    todo = [pid]
    while todo:
        p = todo.pop()
        with contextlib.suppress(OSError):
            total += cpu_seconds(p)
            todo += children(p)
    return total


class Cpu:
    """CPU of the server process and of its children (the worker) over a ``with`` block,
    in % of one core."""

    def __init__(self, pid: int) -> None:
        self.pid = pid
        self.percent: dict[str, float] = {}

    def _now(self) -> tuple[float, float, float]:
        server = cpu_seconds(self.pid)
        return time.monotonic(), server, cpu_tree(self.pid) - server

    def __enter__(self) -> Cpu:
        self.t0, self.server0, self.worker0 = self._now()
        return self

    def __exit__(self, *exc: object) -> None:
        t1, server1, worker1 = self._now()
        wall = t1 - self.t0
        self.percent = {
            "server": 100 * (server1 - self.server0) / wall,
            "worker": 100 * (worker1 - self.worker0) / wall,
        }


@contextlib.contextmanager
def console_page(server: Server, password: str) -> Iterator[Page]:
    """Chromium (headless, 1280x800) signed in as ``bench`` with ``password``, on the run
    list: the app and plotly.js are loaded before a run starts."""
    from playwright.sync_api import sync_playwright

    with sync_playwright() as pw:
        browser = pw.chromium.launch(
            executable_path=CHROMIUM, args=["--no-sandbox", "--disable-gpu"], headless=True
        )
        try:
            ctx = browser.new_context(viewport={"width": 1280, "height": 800}, base_url=server.url)
            ctx.request.post("/api/auth/login", data={"username": "bench", "password": password})
            page = ctx.new_page()
            page.goto("/runs")
            page.wait_for_selector("main h1")
            yield page
        finally:
            browser.close()


def watched_run(server: Server, http: httpx.Client, cycle: str) -> dict[str, Any]:
    """A realtime run with its live page open: redraw figures and the finished run."""
    with console_page(server, PASSWORD) as page:
        run = start_run(http, cycle)
        t_start = time.monotonic()
        page.goto(f"/runs/{run['id']}")
        strip = page.locator(".strip")
        samples: list[tuple[float, int, float, int]] = []
        cpu0 = None
        while time.monotonic() - t_start < RUN_SECONDS - 2:
            now = time.monotonic()
            if now - t_start >= SETTLE_S:
                draws = int(strip.get_attribute("data-draws") or 0)
                ms = float(strip.get_attribute("data-draw-ms") or 0)
                points = int(strip.get_attribute("data-points") or 0)
                samples.append((now, draws, ms, points))
                if cpu0 is None:
                    cpu0 = (now, chromium_cpu())
            time.sleep(0.5)
        cpu1 = (time.monotonic(), chromium_cpu())
        done = wait_end(http, run["id"])
    (t0, d0, _, _), (t1, d1, _, _) = samples[0], samples[-1]
    browser_cpu = 100 * (cpu1[1] - cpu0[1]) / (cpu1[0] - cpu0[0]) if cpu0 else float("nan")
    return {
        "done": done,
        "rate": (d1 - d0) / (t1 - t0),
        "draw_ms": [s[2] for s in samples],
        "points": max(s[3] for s in samples),
        "span_s": t1 - t0,
        "browser_cpu": browser_cpu,
    }


def main() -> None:
    print("DDTV Bench: operator console live plots (2-core machine: figures vary with load)\n")
    with tempfile.TemporaryDirectory() as tmp_name:
        tmp = Path(tmp_name)
        data = tmp / "data"
        admin = api_token(data, "admin")
        server = Server(data, tmp / "server.log")
        baselines: list[tuple[dict[str, Any], dict[str, float]]] = []
        pages: list[tuple[dict[str, Any], dict[str, float]]] = []
        try:
            server.start(admin)
            assert server.proc is not None
            with httpx.Client(base_url=server.url, headers=bearer(admin), timeout=60) as http:
                http.post(
                    "/api/users",
                    json={"username": "bench", "password": PASSWORD, "role": "operator"},
                ).raise_for_status()
                upload_cycle(http, "slopes-console", RUN_SECONDS)
                pid = server.proc.pid
                for _ in range(PAIRS):
                    with Cpu(pid) as cpu:
                        base = wait_end(http, start_run(http, "slopes-console")["id"])
                    baselines.append((base, cpu.percent))
                    with Cpu(pid) as cpu:
                        watched = watched_run(server, http, "slopes-console")
                    pages.append((watched, cpu.percent))
        finally:
            server.stop()
    for watched, _ in pages:
        ms = watched["draw_ms"]
        print(
            f"live page of a {RUN_SECONDS:g} s 500 Hz realtime run: {watched['rate']:.1f} plot"
            f" updates/s over the last {watched['span_s']:.0f} s (target >= 10); one update"
            f" {statistics.median(ms):.0f} ms median, p90 {pct(ms, 90):.0f} ms of browser"
            f" time; {watched['points']} samples in the window; browser CPU"
            f" {watched['browser_cpu']:.0f} % (of one core)"
        )
    for i, ((base, base_cpu), (watched, page_cpu)) in enumerate(zip(baselines, pages, strict=True)):
        report_loop(f"pair {i + 1}, no browser (baseline)", base, base_cpu)
        report_loop(f"pair {i + 1}, live page open", watched["done"], page_cpu)

    def spread(runs: list[dict[str, Any]], key: str) -> str:
        values = [float(loop_figures(r).get(key) or 0) for r in runs]
        return f"{min(values):.0f}-{max(values):.0f}"

    without = [b for b, _ in baselines]
    with_page = [w["done"] for w, _ in pages]
    print(
        f"worker loop over {PAIRS} runs each, without / with the page: period error p99"
        f" {spread(without, 'period_error_p99_us')} / {spread(with_page, 'period_error_p99_us')}"
        f" us, overruns {spread(without, 'overruns')} / {spread(with_page, 'overruns')},"
        f" skipped {spread(without, 'skipped')} / {spread(with_page, 'skipped')}"
        " (the baseline's own spread is the noise)"
    )


if __name__ == "__main__":
    main()
