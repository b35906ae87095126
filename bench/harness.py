"""The campaign server under benchmark, and what the server benchmarks share
(``bench.server``, ``bench.realtime``, ``bench.uploads``, ``bench.trust``,
``bench.console``): ``ddtv serve --local-bench`` as a process on a free port, API tokens,
uploads, runs started and waited for, CPU times, percentiles and the worker loop's
figures."""

from __future__ import annotations

import contextlib
import io
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path
from typing import IO, Any

import httpx
import numpy as np
import numpy.typing as npt

ROOT = Path(__file__).resolve().parents[1]
FloatArray = npt.NDArray[np.float64]
BENCH = "bench-1"
H = 0.002
BENCH_PARAMETERS = {"base": "combined"}
"""The combined bench with its default safety settings."""


def cycle_csv(seconds: float) -> bytes:
    """The first ``seconds`` of the built-in ``slopes`` cycle as cycle CSV."""
    from controller.data.builtin import load_cycle

    full = load_cycle("slopes")
    assert full.v_target_kmh is not None
    n = round(seconds / H) + 1
    out = io.StringIO()
    out.write("t_s,slope_deg,v_target_kmh\n")
    table = np.column_stack([full.t_s[:n], full.slope_deg[:n], full.v_target_kmh[:n]])
    np.savetxt(out, table, fmt="%.9g", delimiter=",")
    return out.getvalue().encode()


# --- processes -------------------------------------------------------------------------


def ddtv(*args: str) -> str:
    out = subprocess.run(
        [sys.executable, "-m", "controller.cli", *args],
        cwd=ROOT,
        check=True,
        capture_output=True,
        text=True,
    )
    return out.stdout


def api_token(data_dir: Path, role: str) -> str:
    """A new API token of ``role`` (``ddtv token create``) in the server's data dir."""
    return ddtv("token", "create", "--role", role, "--data-dir", str(data_dir)).split()[-1]


def upload_cycle(http: httpx.Client, name: str, seconds: float) -> None:
    """The first ``seconds`` of ``slopes`` as the cycle ``name``."""
    http.post(
        "/api/cycles",
        data={"name": name},
        files={"file": ("c.csv", cycle_csv(seconds), "text/csv")},
    ).raise_for_status()


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def cpu_seconds(pid: int) -> float:
    """User + system CPU time of a process so far."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def children(pid: int) -> list[int]:
    found = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            with contextlib.suppress(OSError, IndexError):
                if int((entry / "stat").read_text().rsplit(")", 1)[1].split()[1]) == pid:
                    found.append(int(entry.name))
    return found


class Server:
    """``ddtv serve --local-bench`` on a free port."""

    def __init__(self, data_dir: Path, log: Path) -> None:
        self.port = free_port()
        self.data_dir = data_dir
        self._log: IO[bytes] = log.open("wb")
        self.proc: subprocess.Popen[bytes] | None = None

    @property
    def url(self) -> str:
        return f"http://127.0.0.1:{self.port}"

    def start(self, token: str) -> Server:
        self.proc = subprocess.Popen(
            [
                sys.executable,
                "-m",
                "controller.cli",
                "serve",
                "--port",
                str(self.port),
                "--data-dir",
                str(self.data_dir),
                "--local-bench",
                BENCH,
                "--log-level",
                "warning",
            ],
            cwd=ROOT,
            stdout=self._log,
            stderr=subprocess.STDOUT,
        )
        deadline = time.monotonic() + 60
        with httpx.Client(base_url=self.url, headers=bearer(token), timeout=5) as http:
            while True:
                if self.proc.poll() is not None:
                    raise RuntimeError("the server exited")
                with contextlib.suppress(httpx.TransportError):
                    benches = http.get("/api/benches").json()
                    if any(b["name"] == BENCH and b["connected"] for b in benches):
                        return self
                if time.monotonic() > deadline:
                    raise RuntimeError("the server or its local bench did not come up")
                time.sleep(0.2)

    def stop(self) -> None:
        if self.proc is not None and self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(30)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        self._log.close()


def bearer(token: str) -> dict[str, str]:
    return {"Authorization": f"Bearer {token}"}


def pct(values: list[float] | FloatArray, q: float) -> float:
    return float(np.percentile(np.asarray(values, dtype=float), q))


# --- runs ----------------------------------------------------------------------------------


def start_run(http: httpx.Client, cycle: str) -> dict[str, Any]:
    r = http.post(
        "/api/runs",
        json={
            "profile": "30t",
            "cycle": cycle,
            "bench": BENCH,
            "bench_parameters": BENCH_PARAMETERS,
        },
    )
    r.raise_for_status()
    doc: dict[str, Any] = r.json()
    return doc


def wait_end(http: httpx.Client, run_id: int) -> dict[str, Any]:
    while True:
        doc: dict[str, Any] = http.get(f"/api/runs/{run_id}").json()
        if doc["state"] in ("completed", "aborted", "failed"):
            return doc
        time.sleep(0.25)


def loop_figures(run: dict[str, Any]) -> dict[str, Any]:
    stats = (run.get("summary") or {}).get("loop_stats") or run.get("loop_stats") or {}
    return dict(stats)


def report_loop(label: str, done: dict[str, Any], cpu: dict[str, float]) -> None:
    s = loop_figures(done)
    print(
        f"worker loop, {label}: {done['state']}"
        f"{' (' + done['reason'] + ': ' + done['detail'] + ')' if done['reason'] else ''},"
        f" ticks {s.get('ticks')}, skipped {s.get('skipped')},"
        f" overruns {s.get('overruns')}, period error p50 {s.get('period_error_p50_us')} us,"
        f" p99 {s.get('period_error_p99_us')} us, max {s.get('period_error_max_us')} us,"
        f" compute p99 {s.get('compute_p99_us')} us; CPU server {cpu['server']:.0f} %,"
        f" worker {cpu['worker']:.0f} % (of one core)"
    )
