"""``ddtv serve --local-bench NAME``: the server runs its own simulated bench worker as a
child process, starts it again when it dies, and stops it when the server stops."""

from __future__ import annotations

import contextlib
import os
import signal
import time
from pathlib import Path
from typing import Any

import httpx

from tests.server.conftest import free_port, upload_cycle, wait_for
from tests.server.procs import Proc, bearer, ddtv_token

NAME = "local-1"


def child_pids(pid: int) -> list[int]:
    """Processes whose parent is ``pid``."""
    found = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        with contextlib.suppress(OSError, IndexError, ValueError):
            stat = (entry / "stat").read_text()
            if int(stat.rsplit(")", 1)[1].split()[1]) == pid:
                found.append(int(entry.name))
    return found


def alive(pid: int) -> bool:
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return False
    return stat.rsplit(")", 1)[1].split()[0] != "Z"


def worker_pid(server: Proc) -> int | None:
    """The server's local bench worker (``ddtv controller ... --name NAME``), if running."""
    for pid in child_pids(server.popen.pid):
        with contextlib.suppress(OSError):
            argv = Path(f"/proc/{pid}/cmdline").read_bytes().split(b"\0")
            if b"controller" in argv and NAME.encode() in argv and alive(pid):
                return pid
    return None


def test_local_bench_runs_restarts_and_stops_with_the_server(tmp_path: Path) -> None:
    data_dir = tmp_path / "data"
    admin = ddtv_token(data_dir, "admin")
    port = free_port()
    server = Proc(
        ["serve", "--port", str(port), "--data-dir", str(data_dir), "--local-bench", NAME],
        tmp_path / "server.log",
    )
    http = httpx.Client(base_url=f"http://127.0.0.1:{port}", headers=bearer(admin), timeout=30)
    workers: list[int] = []
    try:

        def bench() -> dict[str, Any] | None:
            with contextlib.suppress(httpx.TransportError):
                r = http.get(f"/api/benches/{NAME}")
                if r.status_code == 200:
                    doc: dict[str, Any] = r.json()
                    return doc
            return None

        def connected() -> bool:
            doc = bench()
            return doc is not None and bool(doc["connected"])

        wait_for(connected, "the local bench to connect", 40)
        doc = bench()
        assert doc is not None and doc["local"] is True
        first: int = wait_for(lambda: worker_pid(server), "the worker process", 10)
        workers.append(first)

        # a run on it, recorded in the data dir
        def post(url: str, **kw: Any) -> httpx.Response:
            return http.post(url, **kw)

        upload_cycle(post, "slopes-2s", 2.0)
        r = http.post("/api/runs", json={"profile": "30t", "cycle": "slopes-2s", "pace": "fast"})
        assert r.status_code == 201, r.text
        run = r.json()
        assert run["bench"] == NAME

        def ended() -> dict[str, Any] | None:
            d: dict[str, Any] = http.get(f"/api/runs/{run['id']}").json()
            return d if d["state"] in ("completed", "aborted", "failed") else None

        done = wait_for(ended, "the run to end", 60)
        assert done["state"] == "completed", done
        assert done["stored_rows"] == done["samples"] > 1000
        run_file = data_dir / "benches" / NAME / "runs" / done["wire_id"] / "run.csv"
        assert len(run_file.read_text().splitlines()) == done["samples"] + 1

        # the worker dies: the server starts another one, which connects again
        os.kill(first, signal.SIGKILL)
        wait_for(lambda: not connected(), "the bench to go offline", 10)
        second: int = wait_for(
            lambda: (pid := worker_pid(server)) not in (None, first) and pid, "a new worker", 20
        )
        workers.append(second)
        wait_for(connected, "the new worker to connect", 30)
        r = http.post("/api/runs", json={"profile": "30t", "cycle": "slopes-2s", "pace": "fast"})
        assert r.status_code == 201, r.text
        run = r.json()
        done = wait_for(ended, "a run on the new worker to end", 60)
        assert done["state"] == "completed", done
    finally:
        http.close()
        server.stop(timeout=30)  # SIGTERM: the server stops its worker, then exits
        time.sleep(0.2)
        leftover = [pid for pid in workers if alive(pid)]
        for pid in leftover:  # ours: a worker the server started and did not stop
            os.kill(pid, signal.SIGKILL)
    # uvicorn exits by the signal it caught, after its graceful shutdown
    assert server.popen.returncode in (0, -signal.SIGTERM), server.tail()
    assert "Finished server process" in server.tail()
    assert not leftover, "the local bench worker outlived the server"
