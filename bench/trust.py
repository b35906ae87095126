"""``python -m bench.trust``: the e-stop and the server under load. Prints; asserts nothing.

One ``ddtv serve --local-bench`` process (SQLite, its simulated bench worker as a child
process) on a fresh data directory, then:

1. E-stop on an idle bench, 20 times, alone and during 50 concurrent API readers (in a
   process of their own, :mod:`bench.readers`, as other users' browsers are): the time from
   the request to the answer (which comes once the bench confirmed) and the bench's
   confirmation latency in the answer (targets: p99 < 50 ms).
2. The same 20 e-stops while a 120 MB cycle is being uploaded, with ``/api/health`` polled
   every 50 ms during the upload (targets: e-stop p99 < 100 ms, health p99 < 100 ms).
3. 50 concurrent readers for 10 s with the bench idle, then during a 500 Hz realtime run:
   requests/s and p99 latency, and the run's loop statistics (overruns) beside those of the
   same run without readers.
4. The lab's case: a realtime run of ``slopes``, a 120 MB upload started, and 2 s into it
   the e-stop: the run's end (aborted, e-stop, safe state), and from the run's rows the
   time from the request to the loop's e-stop and to the bench at rest.
"""

from __future__ import annotations

import asyncio
import contextlib
import subprocess
import sys
import tempfile
import time
from collections.abc import AsyncIterator
from datetime import datetime
from pathlib import Path
from typing import Any

import httpx
import numpy as np

from bench.harness import (
    ROOT,
    Server,
    api_token,
    bearer,
    loop_figures,
    pct,
    start_run,
    upload_cycle,
    wait_end,
)
from bench.server import API_CLIENTS, API_SECONDS, api_load

ESTOPS = 20
SPLIT: list[dict[str, float]] = []
"""Each e-stop answer's Server-Timing (ms): orders (sent and confirmed), queue."""
UPLOAD_MB = 120
HEALTH_EVERY_S = 0.05
RUN_SECONDS = 30.0


def big_cycle(path: Path, megabytes: float) -> Path:
    """A valid cycle CSV of about ``megabytes``: 5 km/h on the flat at 500 Hz, written with
    13 decimals so that it stays under the server's row cap (2,500,000 rows)."""
    line = "{:.13f},0.0000000000000,5.0000000000000\n"
    rows = int(megabytes * 1e6 / len(line.format(1000.0)))
    t = np.arange(rows) * 0.002
    with path.open("w") as f:
        f.write("t_s,slope_deg,v_target_kmh\n")
        block = 200_000
        for i in range(0, rows, block):
            f.write("".join(line.format(v) for v in t[i : i + block]))
    return path


async def stream(path: Path, name: str) -> AsyncIterator[bytes]:
    """The multipart body of a cycle upload, read from ``path`` as it goes."""
    boundary = "ddtvbenchboundary"
    yield (
        f'--{boundary}\r\nContent-Disposition: form-data; name="name"\r\n\r\n{name}\r\n'
        f'--{boundary}\r\nContent-Disposition: form-data; name="file";'
        f' filename="{name}.csv"\r\nContent-Type: text/csv\r\n\r\n'
    ).encode()
    with path.open("rb") as f:
        while chunk := f.read(1 << 20):
            yield chunk
    yield f"\r\n--{boundary}--\r\n".encode()


MULTIPART = "multipart/form-data; boundary=ddtvbenchboundary"


async def estops(url: str, token: str, n: int) -> tuple[list[float], list[float], int]:
    """``n`` e-stops one after another: request-to-answer times (s), the answers'
    confirmation latencies (s), and how many answers were not all confirmed."""
    answers, latencies, unconfirmed = [], [], 0
    async with httpx.AsyncClient(base_url=url, headers=bearer(token), timeout=30) as http:
        for _ in range(n):
            t0 = time.perf_counter()
            r = await http.post("/api/estop")
            answers.append(time.perf_counter() - t0)
            timing = dict(
                (part.split(";dur=")[0].strip(), float(part.split(";dur=")[1]))
                for part in r.headers.get("server-timing", "").split(",")
                if ";dur=" in part
            )
            SPLIT.append(timing)
            doc = r.json()
            unconfirmed += not doc.get("all_confirmed", False)
            latencies += [b["latency_ms"] / 1000 for b in doc["benches"] if b["latency_ms"]]
            await asyncio.sleep(0.05)
    return answers, latencies, unconfirmed


def say_estops(label: str, answers: list[float], latencies: list[float], bad: int) -> None:
    print(
        f"{len(answers)} e-stops {label}: answered p50 {1000 * pct(answers, 50):.1f} ms,"
        f" p99 {1000 * pct(answers, 99):.1f} ms, max {1000 * max(answers):.1f} ms;"
        f" bench confirmation p50 {1000 * pct(latencies, 50):.1f} ms,"
        f" p99 {1000 * pct(latencies, 99):.1f} ms; not all confirmed: {bad}"
    )
    mine = SPLIT[-len(answers) :]
    if mine and all(mine):
        orders = [m["orders"] for m in mine]
        queue = [m["queue"] for m in mine]
        print(
            f"  in the server: orders sent and confirmed p50 {pct(orders, 50):.1f} ms, p99"
            f" {pct(orders, 99):.1f} ms; the queue's cancellation after them p50"
            f" {pct(queue, 50):.1f} ms, p99 {pct(queue, 99):.1f} ms; the rest is waiting for"
            " the event loop"
        )


def with_readers(url: str, token: str, n: int) -> tuple[list[float], list[float], int]:
    """``n`` e-stops while ``API_CLIENTS`` readers run in a process of their own
    (:mod:`bench.readers`: like other users' browsers, not this client's event loop)."""
    readers = subprocess.Popen([sys.executable, "-m", "bench.readers", url, token], cwd=ROOT)
    try:
        time.sleep(1.5)  # the readers are at full speed
        result = asyncio.run(estops(url, token, n))
    finally:
        readers.wait(timeout=API_SECONDS + 60)
    return result


async def upload(url: str, token: str, path: Path, name: str) -> tuple[float, int]:
    async with httpx.AsyncClient(base_url=url, headers=bearer(token), timeout=300) as http:
        t0 = time.perf_counter()
        r = await http.post(
            "/api/cycles", content=stream(path, name), headers={"Content-Type": MULTIPART}
        )
        return time.perf_counter() - t0, r.status_code


async def health_during(url: str, task: asyncio.Task[Any]) -> list[float]:
    times = []
    async with httpx.AsyncClient(base_url=url, timeout=30) as http:
        while not task.done():
            t0 = time.perf_counter()
            await http.get("/api/health")
            times.append(time.perf_counter() - t0)
            await asyncio.sleep(HEALTH_EVERY_S)
    return times


async def during_upload(
    url: str, token: str, path: Path, name: str
) -> tuple[tuple[float, int], list[float], tuple[list[float], list[float], int]]:
    up = asyncio.create_task(upload(url, token, path, name))
    health = asyncio.create_task(health_during(url, up))
    await asyncio.sleep(1.0)
    stops = await estops(url, token, ESTOPS) if not up.done() else ([], [], 0)
    return await up, await health, stops


def readers_during_run(server: Server, http: httpx.Client, token: str) -> None:
    t0 = time.perf_counter()
    idle = asyncio.run(api_load(server.url, token))
    idle_s = time.perf_counter() - t0
    alone = wait_end(http, start_run(http, "slopes-trust")["id"])
    run = start_run(http, "slopes-trust")
    time.sleep(2.0)
    t0 = time.perf_counter()
    busy = asyncio.run(api_load(server.url, token))
    busy_s = time.perf_counter() - t0
    done = wait_end(http, run["id"])
    for label, lat, took in (("bench idle", idle, idle_s), ("during a realtime run", busy, busy_s)):
        errors = int(lat.pop("errors")[0])
        every = [v for values in lat.values() for v in values]
        print(
            f"{API_CLIENTS} concurrent readers for {API_SECONDS:g} s, {label}:"
            f" {len(every) / took:.0f} requests/s, p50 {1000 * pct(every, 50):.0f} ms,"
            f" p99 {1000 * pct(every, 99):.0f} ms, errors {errors}"
        )
    for label, doc in (("without readers", alone), ("with readers", done)):
        s = loop_figures(doc)
        print(
            f"  the realtime run {label}: {doc['state']} ({doc['reason'] or 'cycle'}),"
            f" overruns {s.get('overruns')} in {s.get('ticks')} ticks, period error p99"
            f" {s.get('period_error_p99_us')} us, max {s.get('period_error_max_us')} us"
        )


async def lab_case(url: str, token: str, path: Path) -> tuple[float, dict[str, Any]]:
    up = asyncio.create_task(upload(url, token, path, "big-2"))
    await asyncio.sleep(2.0)
    async with httpx.AsyncClient(base_url=url, headers=bearer(token), timeout=30) as http:
        sent = time.time()
        r = await http.post("/api/estop")
        doc: dict[str, Any] = r.json()
    with contextlib.suppress(Exception):
        await up
    return sent, doc


def say_lab_case(http: httpx.Client, run_id: int, sent: float, doc: dict[str, Any]) -> None:
    done = wait_end(http, run_id)
    bench = doc["benches"][0] if doc.get("benches") else {}
    events = http.get(f"/api/runs/{run_id}/events").json()

    def after(kind: str, state: str | None = None) -> str:
        for e in events:
            if e["kind"] == kind and (state is None or e["data"].get("state") == state):
                return f"{datetime.fromisoformat(e['at']).timestamp() - sent:.2f} s"
        return "never"

    print(
        f"lab case (realtime run, {UPLOAD_MB} MB upload, e-stop 2 s into it): the bench"
        f" {'confirmed' if bench.get('confirmed') else 'did NOT confirm'}"
        f" ({bench.get('latency_ms')} ms); run {done['state']} ({done['reason']}), safe state"
        f" {done['safe_state']}; after the request: loop in e-stop {after('state', 'estop')},"
        f" run ended at rest {after('end')} (target: within 1 s)"
    )


def main() -> None:
    print("DDTV Bench: e-stop and server under load (2-core machine: figures vary)\n")
    with tempfile.TemporaryDirectory() as tmp_name:
        tmp = Path(tmp_name)
        data = tmp / "data"
        admin, viewer = api_token(data, "admin"), api_token(data, "viewer")
        operator = api_token(data, "operator")
        path = big_cycle(tmp / "big.csv", UPLOAD_MB)
        server = Server(data, tmp / "server.log")
        try:
            server.start(admin)
            say_estops("on an idle bench", *asyncio.run(estops(server.url, viewer, ESTOPS)))
            say_estops(
                f"during {API_CLIENTS} concurrent readers",
                *with_readers(server.url, viewer, ESTOPS),
            )
            (took, status), health, stops = asyncio.run(
                during_upload(server.url, operator, path, "big-1")
            )
            print(
                f"a {path.stat().st_size / 1e6:.0f} MB cycle upload: HTTP {status} in"
                f" {took:.1f} s; /api/health during it: {len(health)} answers, p50"
                f" {1000 * pct(health, 50):.1f} ms, p99 {1000 * pct(health, 99):.1f} ms,"
                f" max {1000 * max(health):.1f} ms (target p99 < 100 ms)"
            )
            if stops[0]:
                say_estops("during that upload", *stops)
            with httpx.Client(base_url=server.url, headers=bearer(admin), timeout=60) as http:
                upload_cycle(http, "slopes-trust", RUN_SECONDS)
                readers_during_run(server, http, viewer)
                run = start_run(http, "slopes-trust")
                time.sleep(3.0)
                sent, doc = asyncio.run(lab_case(server.url, operator, path))
                say_lab_case(http, run["id"], sent, doc)
        finally:
            server.stop()


if __name__ == "__main__":
    main()
