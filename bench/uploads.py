"""``python -m bench.uploads``: the server's responsiveness during a large upload. Prints the
figures; asserts nothing.

One ``ddtv serve --local-bench`` process (SQLite, its simulated bench worker as a child
process) on a fresh data directory. A 120 MB cycle CSV (about 4000 s at 500 Hz, four
columns) is uploaded with an operator token while another client polls ``/api/health``
every 50 ms and a third watches the bench's link (``/api/benches``, every 250 ms): the
upload's wall time, and the health latency p50 / p99 / max over the upload (target: p99
< 100 ms; a stalled event loop shows as the max), and whether the bench stayed connected.
"""

from __future__ import annotations

import tempfile
import threading
import time
from pathlib import Path

import httpx
import numpy as np

from bench.harness import BENCH, Server, api_token, bearer, pct

CYCLE_MB = 120
ROWS = 2_000_000
"""4000 s at 500 Hz; 60 bytes a row make the file about 120 MB."""
HEALTH_PERIOD_S = 0.05
LINK_PERIOD_S = 0.25


def write_cycle(path: Path, rows: int = ROWS) -> None:
    """A valid turning-cycle CSV (t_s, slope_deg, v_target_kmh, curvature_1_m), its numbers
    written with many digits so that the file is about ``CYCLE_MB`` MB."""
    t = np.arange(rows) * 0.002
    table = np.column_stack(
        [t, 10 * np.sin(t / 300), 60 + 40 * np.sin(t / 50), 0.01 * np.sin(t / 20)]
    )
    np.savetxt(
        path,
        table,
        fmt=["%.3f", "%.14f", "%.14f", "%.15f"],
        delimiter=",",
        header="t_s,slope_deg,v_target_kmh,curvature_1_m",
        comments="",
    )


class Poller(threading.Thread):
    """GET ``path`` every ``period_s`` until stopped: (start time, latency s, answer)."""

    def __init__(self, url: str, path: str, period_s: float, token: str | None = None) -> None:
        super().__init__(daemon=True)
        self.client = httpx.Client(base_url=url, headers=bearer(token) if token else {})
        self.path, self.period_s = path, period_s
        self.samples: list[tuple[float, float, object]] = []
        self.halt = threading.Event()

    def run(self) -> None:
        with self.client:
            while not self.halt.is_set():
                t0 = time.perf_counter()
                answer = self.client.get(self.path, timeout=60).json()
                latency = time.perf_counter() - t0
                self.samples.append((t0, latency, answer))
                self.halt.wait(max(0.0, self.period_s - latency))

    def stop(self) -> None:
        self.halt.set()
        self.join(120)

    def between(self, t0: float, t1: float) -> list[tuple[float, float, object]]:
        return [s for s in self.samples if t0 <= s[0] <= t1]


def main() -> None:
    print("DDTV Bench: the server during a large upload (2-core machine: figures vary)\n")
    with tempfile.TemporaryDirectory() as tmp_name:
        tmp = Path(tmp_name)
        data, cycle = tmp / "data", tmp / "big.csv"
        write_cycle(cycle)
        cycle_bytes = cycle.stat().st_size
        operator, viewer = api_token(data, "operator"), api_token(data, "viewer")
        server = Server(data, tmp / "server.log")
        try:
            server.start(viewer)
            health = Poller(server.url, "/api/health", HEALTH_PERIOD_S)
            link = Poller(server.url, f"/api/benches/{BENCH}", LINK_PERIOD_S, viewer)
            health.start()
            link.start()
            time.sleep(1.0)  # a baseline before the upload
            with (
                httpx.Client(base_url=server.url, headers=bearer(operator), timeout=600) as http,
                cycle.open("rb") as f,
            ):
                t0 = time.perf_counter()
                r = http.post(
                    "/api/cycles",
                    data={"name": "big-upload"},
                    files={"file": ("big.csv", f, "text/csv")},
                )
                t1 = time.perf_counter()
            time.sleep(1.0)
            health.stop()
            link.stop()
        finally:
            server.stop()
    doc = r.json() if r.headers.get("content-type", "").startswith("application/json") else {}
    during = [s[1] * 1000 for s in health.between(t0, t1)]
    before = [s[1] * 1000 for s in health.samples if s[0] < t0]
    links = [s[2] for s in link.between(t0, t1 + 1.0)]
    dropped = sum(1 for a in links if isinstance(a, dict) and not a.get("connected"))
    print(
        f"upload of a {cycle_bytes / 1e6:.0f} MB cycle CSV ({doc.get('n_samples', '?')} samples,"
        f" {doc.get('duration_s', 0):.0f} s at 500 Hz): HTTP {r.status_code} in {t1 - t0:.2f} s"
    )
    if during:
        print(
            f"/api/health during the upload ({len(during)} polls, every"
            f" {HEALTH_PERIOD_S * 1000:.0f} ms): p50 {pct(during, 50):.1f} ms, p99"
            f" {pct(during, 99):.1f} ms, max {max(during):.1f} ms (target: p99 < 100 ms);"
            f" before it: p50 {pct(before, 50):.1f} ms"
        )
    print(
        f"bench link during the upload: {len(links)} looks, {dropped} of them not connected"
        f" (a stalled loop misses the worker's pings and drops it)"
    )


if __name__ == "__main__":
    main()
