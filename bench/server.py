"""``python -m bench.server``: campaign-server figures. Prints them; asserts nothing.

One ``ddtv serve --local-bench`` process (SQLite, its own simulated bench worker as a child
process) on a fresh data directory, then:

1. API: 50 concurrent clients (asyncio, httpx, one connection each) loop over
   ``GET /api/runs`` (200 runs in the database: the list shows 100), ``/api/profiles`` and
   ``/api/benches`` for 10 s: requests/s and p50/p99 latency.
2. Browser fan-out: a 500 Hz realtime run of 20 s without browsers (the baseline), then the
   same run with 20 browsers on ``/ws/runs/{id}?hz=50``: each browser's delivery rate (rows
   per second of run time), the delay of each message (arrival minus its newest row's
   ``t_s``, above the smallest such value seen: the pipeline's own floor of a few ms), the
   messages' inter-arrival times, the server's and the worker's CPU, and the worker's loop
   statistics (``loop_stats``: period error p99, overruns) with and without the browsers.
3. Storage: bytes per row of that run in the database (``run_chunks.data``), the implied
   size of a 10-minute run, and the time to store and to read back (``read_rows``) a
   10-minute run (300,000 rows, built from the real run's chunks) in a fresh database.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import statistics
import tempfile
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import httpx
import numpy as np
from sqlalchemy import select, text
from websockets.asyncio.client import connect

from bench.harness import (
    FloatArray,
    H,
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

API_CLIENTS, API_SECONDS = 50, 10.0
BROWSERS, BROWSER_HZ, RUN_SECONDS = 20, 50.0, 20.0
SEEDED_RUNS = 200
TEN_MINUTES_ROWS = 300_000
CHUNK_ROWS = 1000


# --- the database ------------------------------------------------------------------------


@contextlib.contextmanager
def database(data_dir: Path) -> Iterator[Any]:
    """Sessions on the data dir's SQLite database, migrated and seeded."""
    from server.db.base import make_engine, make_sessionmaker, transaction
    from server.db.migrate import upgrade
    from server.seed import seed

    data_dir.mkdir(parents=True, exist_ok=True)
    engine = make_engine(f"sqlite:///{(data_dir / 'ddtv.sqlite3').resolve()}")
    upgrade(engine)
    sessions = make_sessionmaker(engine)
    with transaction(sessions) as db:
        seed(db)
    try:
        yield sessions
    finally:
        engine.dispose()


def new_runs(sessions: Any, count: int, state: str = "completed") -> list[int]:
    """``count`` runs of 30t on slopes on a bench ``archive``."""
    from controller.data.builtin import load_bench
    from server.db.base import transaction
    from server.db.models import Bench, Cycle, Profile
    from server.runs import new_run

    with transaction(sessions) as db:
        bench = db.scalars(select(Bench).where(Bench.name == "archive")).first()
        if bench is None:
            bench = Bench(name="archive", description="runs of the past")
            db.add(bench)
            db.flush()
        profile = db.scalars(select(Profile).where(Profile.name == "30t")).one()
        cycle = db.scalars(select(Cycle).where(Cycle.name == "slopes")).one()
        ids = []
        for _ in range(count):
            run = new_run(
                db,
                profile=profile,
                cycle=cycle,
                bench=bench,
                bench_parameters=load_bench("combined"),
                pace="fast",
                controller="speed-tracking",
                created_by="bench",
            )
            run.state, run.samples = state, 30_000
            ids.append(run.id)
        return ids


# --- 1: API under load ---------------------------------------------------------------------


async def api_load(url: str, token: str) -> dict[str, list[float]]:
    paths = ("/api/runs", "/api/profiles", "/api/benches")
    latencies: dict[str, list[float]] = {p: [] for p in paths}
    errors = 0
    failures: list[str] = []
    limits = httpx.Limits(max_connections=API_CLIENTS, max_keepalive_connections=API_CLIENTS)
    async with httpx.AsyncClient(
        base_url=url, headers=bearer(token), limits=limits, timeout=30
    ) as http:
        end = time.perf_counter() + API_SECONDS

        async def client(i: int) -> None:
            nonlocal errors
            n = i
            while time.perf_counter() < end:
                path = paths[n % len(paths)]
                n += 1
                t0 = time.perf_counter()
                try:
                    r = await http.get(path)
                    ok = r.status_code == 200
                except httpx.HTTPError as err:
                    ok = False
                    failures.append(repr(err))
                latencies[path].append(time.perf_counter() - t0)
                errors += not ok

        await asyncio.gather(*(client(i) for i in range(API_CLIENTS)))
    latencies["errors"] = [float(errors)]
    if failures:
        print(f"  ({len(failures)} requests failed, the first: {failures[0]})")
    return latencies


def report_api(lat: dict[str, list[float]], elapsed: float) -> None:
    errors = int(lat.pop("errors")[0])
    every = [v for values in lat.values() for v in values]
    parts = ", ".join(
        f"{p.rsplit('/', 1)[1]} {1000 * pct(v, 50):.0f}/{1000 * pct(v, 99):.0f} ms"
        for p, v in lat.items()
    )
    print(
        f"API, {API_CLIENTS} concurrent clients for {elapsed:.0f} s (GET /api/runs of"
        f" {SEEDED_RUNS} runs, /api/profiles, /api/benches): {len(every)} requests,"
        f" {len(every) / elapsed:.0f} requests/s, latency p50 {1000 * pct(every, 50):.0f} ms,"
        f" p99 {1000 * pct(every, 99):.0f} ms (p50/p99: {parts}); errors {errors}"
    )


# --- 2: browsers during a realtime run --------------------------------------------------


@dataclass
class Browser:
    arrivals: list[float] = field(default_factory=list)
    newest_t: list[float] = field(default_factory=list)
    t_rows: list[float] = field(default_factory=list)
    ended: bool = False


async def watch(url: str, token: str, browser: Browser) -> None:
    async with connect(url, additional_headers=bearer(token), compression=None) as ws:
        async for text_msg in ws:
            at = time.monotonic()
            msg = json.loads(text_msg)
            if msg["type"] == "telemetry":
                col = msg["columns"].index("t_s")
                t = [row[col] for row in msg["rows"]]
                browser.arrivals.append(at)
                browser.newest_t.append(t[-1])
                browser.t_rows.extend(t)
            elif msg["type"] == "run_end":
                browser.ended = True
                return


async def run_with_browsers(
    http: httpx.Client, ws_base: str, token: str, cycle: str, browsers: int
) -> tuple[dict[str, Any], list[Browser], float]:
    run = await asyncio.to_thread(start_run, http, cycle)
    watchers = [Browser() for _ in range(browsers)]
    tasks = [
        asyncio.create_task(watch(f"{ws_base}/ws/runs/{run['id']}?hz={BROWSER_HZ:g}", token, b))
        for b in watchers
    ]
    t0 = time.monotonic()
    done = await asyncio.to_thread(wait_end, http, run["id"])
    wall = time.monotonic() - t0
    if tasks:
        await asyncio.wait(tasks, timeout=10)
        for t in tasks:
            t.cancel()
        await asyncio.gather(*tasks, return_exceptions=True)
    return done, watchers, wall


def report_browsers(done: dict[str, Any], watchers: list[Browser]) -> None:
    rates = []
    for b in watchers:
        rows_t = np.array(b.t_rows)
        span = rows_t[-1] - rows_t[0] if rows_t.size > 1 else 0.0
        rates.append((rows_t.size - 1) / span if span > 0 else 0.0)
    # delay of a message: arrival minus its newest row's t_s, less the smallest such value
    # of the messages after it (the loop's sample clock k * 2 ms falls behind the wall
    # clock by the ticks it skips; that slip only grows, and this takes it out)
    lag = np.array([a - t for b in watchers for a, t in zip(b.arrivals, b.newest_t, strict=True)])
    order = np.argsort([t for b in watchers for t in b.newest_t], kind="stable")
    lag = lag[order]
    floor = np.minimum.accumulate(lag[::-1])[::-1]
    delays = 1000 * (lag - floor)
    slip = 1000 * (floor[-1] - floor[0])
    # spread of one message's arrival over the browsers: the fan-out's own cost
    by_row: dict[float, list[float]] = {}
    for b in watchers:
        for a, t in zip(b.arrivals, b.newest_t, strict=True):
            by_row.setdefault(t, []).append(a)
    spread = [1000 * (max(v) - min(v)) for v in by_row.values() if len(v) == len(watchers)]
    gaps = [1000 * float(g) for b in watchers for g in np.diff(b.arrivals)]
    print(
        f"{len(watchers)} browsers at {BROWSER_HZ:g} Hz during a {RUN_SECONDS:g} s 500 Hz"
        f" realtime run ({done['state']}, {done['samples']} samples): delivery"
        f" {min(rates):.2f}-{max(rates):.2f} rows/s of run time per browser"
        f" (median {statistics.median(rates):.2f}), every browser saw the end:"
        f" {all(b.ended for b in watchers)}; message delay p50 {pct(delays, 50):.0f} ms,"
        f" p99 {pct(delays, 99):.0f} ms (sample clock's slip behind the wall clock over the"
        f" run {slip:.0f} ms); one message's arrival spread over the browsers p50"
        f" {pct(spread, 50):.1f} ms, p99 {pct(spread, 99):.1f} ms;"
        f" inter-arrival p50 {pct(gaps, 50):.0f} ms, p99 {pct(gaps, 99):.0f} ms"
    )


def measured_run(
    server: Server, http: httpx.Client, token: str, cycle: str, browsers: int
) -> tuple[dict[str, Any], list[Browser], dict[str, float]]:
    assert server.proc is not None
    pid = server.proc.pid
    workers = children(pid)
    before = {"server": cpu_seconds(pid), "worker": sum(cpu_seconds(p) for p in workers)}
    done, watchers, wall = asyncio.run(
        run_with_browsers(http, f"ws://127.0.0.1:{server.port}", token, cycle, browsers)
    )
    after = {"server": cpu_seconds(pid), "worker": sum(cpu_seconds(p) for p in workers)}
    cpu = {k: 100 * (after[k] - before[k]) / wall for k in before}
    return done, watchers, cpu


# --- 3: storage -----------------------------------------------------------------------------


def chunk_bytes(data_dir: Path, run_id: int) -> tuple[int, int]:
    """(bytes of run_chunks.data, rows) of a run."""
    from server.db.base import make_engine

    engine = make_engine(f"sqlite:///{(data_dir / 'ddtv.sqlite3').resolve()}")
    try:
        with engine.connect() as conn:
            size, rows = conn.execute(
                text("SELECT sum(length(data)), sum(n_rows) FROM run_chunks WHERE run_id = :r"),
                {"r": run_id},
            ).one()
    finally:
        engine.dispose()
    return int(size), int(rows)


def real_rows(data_dir: Path, run_id: int) -> tuple[FloatArray, list[str]]:
    from server.db.base import make_engine, make_sessionmaker
    from server.db.models import Run
    from server.db.runstore import read_rows

    engine = make_engine(f"sqlite:///{(data_dir / 'ddtv.sqlite3').resolve()}")
    try:
        sessions = make_sessionmaker(engine)
        with sessions() as db:
            run = db.get(Run, run_id)
            assert run is not None and run.columns is not None
            columns = list(run.columns)
        return read_rows(sessions, run_id, len(columns)), columns
    finally:
        engine.dispose()


def ten_minutes(tmp: Path, source: FloatArray, columns: list[str]) -> None:
    """Store 300,000 rows (the real run's chunks over and over, k and t_s running on) in a
    fresh database, then read them back."""
    from server.db.base import transaction
    from server.db.runstore import read_rows, store_chunk

    k_col, t_col = columns.index("k"), columns.index("t_s")
    blocks = source.shape[0] // CHUNK_ROWS
    with database(tmp / "ten-minutes") as sessions:
        (run_id,) = new_runs(sessions, 1, state="running")
        t0 = time.perf_counter()
        for i in range(TEN_MINUTES_ROWS // CHUNK_ROWS):
            j = i % blocks
            rows = source[j * CHUNK_ROWS : (j + 1) * CHUNK_ROWS].copy()
            k = np.arange(i * CHUNK_ROWS, (i + 1) * CHUNK_ROWS, dtype=float)
            rows[:, k_col], rows[:, t_col] = k, k * H
            with transaction(sessions) as db:
                store_chunk(db, run_id, i, i, i * CHUNK_ROWS, rows, columns)
        stored = time.perf_counter() - t0
        times = []
        for _ in range(3):
            t0 = time.perf_counter()
            back = read_rows(sessions, run_id, len(columns))
            times.append(time.perf_counter() - t0)
        assert back.shape == (TEN_MINUTES_ROWS, len(columns))
        assert (back[:, k_col] == np.arange(TEN_MINUTES_ROWS)).all()
        size = (tmp / "ten-minutes" / "ddtv.sqlite3").stat().st_size
        wal = tmp / "ten-minutes" / "ddtv.sqlite3-wal"
        size += wal.stat().st_size if wal.exists() else 0
    print(
        f"10-minute run (300,000 rows x {len(columns)} columns, 300 chunks) in a fresh SQLite"
        f" database: stored in {stored:.2f} s (one transaction a chunk), database file"
        f" {size / 1e6:.1f} MB; read back with read_rows in {times[0]:.2f} s (first),"
        f" {statistics.median(times):.2f} s (median of 3) (target < 1 s)"
    )


# --- main ---------------------------------------------------------------------------------


def main() -> None:
    print("DDTV Bench: campaign-server benchmarks (2-core machine: figures vary with load)\n")
    with tempfile.TemporaryDirectory() as tmp_name:
        tmp = Path(tmp_name)
        data = tmp / "data"
        admin, viewer = api_token(data, "admin"), api_token(data, "viewer")
        with database(data) as sessions:
            new_runs(sessions, SEEDED_RUNS)
        server = Server(data, tmp / "server.log")
        try:
            server.start(admin)
            # One request first: the first use of a token in a minute writes its
            # last_used_at; 50 such requests at once (SQLite's one writer, its lock held
            # across the request's thread-pool steps, 15 pooled connections, 40 threads)
            # stall every request for the 30 s pool timeout. That is a finding of its own.
            httpx.get(f"{server.url}/api/benches", headers=bearer(viewer)).raise_for_status()
            t0 = time.perf_counter()
            lat = asyncio.run(api_load(server.url, viewer))
            report_api(lat, time.perf_counter() - t0)

            with httpx.Client(base_url=server.url, headers=bearer(admin), timeout=60) as http:
                upload_cycle(http, "slopes-bench", RUN_SECONDS)
                base, _, base_cpu = measured_run(server, http, viewer, "slopes-bench", 0)
                done, watchers, cpu = measured_run(server, http, viewer, "slopes-bench", BROWSERS)
            report_browsers(done, watchers)
            report_loop("no browsers (baseline)", base, base_cpu)
            report_loop(f"{BROWSERS} browsers", done, cpu)
            b, s = loop_figures(base), loop_figures(done)
            with contextlib.suppress(TypeError, ZeroDivisionError):
                print(
                    f"worker loop with / without browsers: period error p99"
                    f" {s['period_error_p99_us'] / b['period_error_p99_us']:.2f}x,"
                    f" overruns {s['overruns']} vs {b['overruns']}"
                )
        finally:
            server.stop()
        size, rows = chunk_bytes(data, done["id"])
        source, columns = real_rows(data, done["id"])
        print(
            f"storage: {size / rows:.1f} bytes per row in run_chunks.data ({rows} rows x"
            f" {len(columns)} float64 columns, raw {8 * len(columns)} bytes a row); a 10-minute"
            f" run at 500 Hz (300,000 rows) is {TEN_MINUTES_ROWS * size / rows / 1e6:.1f} MB"
        )
        ten_minutes(tmp, source, columns)


if __name__ == "__main__":
    main()
