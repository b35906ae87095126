"""A run on a live system and its rows three ways: stored by the server, in its report, and
in the worker's own ``run.csv`` (the authoritative record)."""

from __future__ import annotations

import io
from pathlib import Path
from typing import Any

import httpx
import numpy as np
import numpy.typing as npt

from controller.data.rundata import COL, RUN_FILE_COLUMNS, SIM_COLUMNS, analysis_rows
from tests.server.conftest import LiveServer, upload_cycle, wait_for
from tests.server.procs import bearer

H = 0.002  # s per sample at 500 Hz
ENDED = ("completed", "aborted", "failed")
FloatArray = npt.NDArray[np.float64]
K = RUN_FILE_COLUMNS.index("k")
STATE = RUN_FILE_COLUMNS.index("run_state")
RUNNING_CODE, ESTOP_CODE = 1, 3


def bench_parameters(**safety: object) -> dict[str, Any]:
    """The combined bench at its default safety settings, with ``safety`` (the server-link
    policy of a test) on top."""
    return {"base": "combined", "safety": dict(safety)} if safety else {"base": "combined"}


def worker_rows(runs_dir: Path, wire_id: str) -> FloatArray:
    """The complete lines of the worker's ``run.csv`` (a killed worker may leave half a
    line at the end)."""
    text = (runs_dir / wire_id / "run.csv").read_text()
    lines = text.split("\n")[:-1]  # the last piece has no newline: incomplete or empty
    assert lines[0] == ",".join(RUN_FILE_COLUMNS)
    if len(lines) == 1:
        return np.empty((0, len(RUN_FILE_COLUMNS)))
    rows: FloatArray = np.loadtxt(lines[1:], delimiter=",", ndmin=2)
    return rows


def report_rows(http: httpx.Client, run_id: int, token: str) -> FloatArray:
    r = http.get(f"/api/runs/{run_id}/report.csv", headers=bearer(token))
    assert r.status_code == 200, r.text
    assert r.text.splitlines()[0] == ",".join(SIM_COLUMNS)
    table: FloatArray = np.loadtxt(io.StringIO(r.text), delimiter=",", skiprows=1, ndmin=2)
    return table


def check_stored(db_rows: FloatArray, report: FloatArray, file_rows: FloatArray, n: int) -> None:
    """``n`` rows stored, k = 0..n-1 once each, the report's rows, and the worker's first
    ``n`` rows of ``run.csv`` value for value."""
    assert db_rows.shape == (n, len(RUN_FILE_COLUMNS))
    np.testing.assert_array_equal(db_rows[:, K], np.arange(n))
    assert report.shape == (n, len(SIM_COLUMNS))
    # t_s on the bench's clock: from 0, a whole number of periods on (more than one after
    # a deadline the realtime loop skipped)
    periods = np.rint(report[:, COL["t_s"]] / H)
    assert periods[0] == 0 and (np.diff(periods) >= 1).all()
    np.testing.assert_array_equal(report, analysis_rows(db_rows))
    # both are the values rounded to 9 significant digits: equal, NaN where NaN
    m = min(n, file_rows.shape[0])
    np.testing.assert_array_equal(db_rows[:m], file_rows[:m])
    # the worker's file holds every row the server has: rows leave the worker's process
    # before they are sent (controller/rt/recorder.py)
    assert file_rows.shape[0] >= n, (
        f"server has {n} rows, the killed worker's file {file_rows.shape[0]}"
    )


def get_run(http: httpx.Client, run_id: int, token: str) -> dict[str, Any]:
    r = http.get(f"/api/runs/{run_id}", headers=bearer(token))
    assert r.status_code == 200, r.text
    doc: dict[str, Any] = r.json()
    return doc


def wait_ended(http: httpx.Client, run_id: int, token: str, timeout: float) -> dict[str, Any]:
    def ended() -> dict[str, Any] | None:
        doc = get_run(http, run_id, token)
        return doc if doc["state"] in ENDED else None

    result: dict[str, Any] = wait_for(ended, f"run {run_id} to end", timeout)
    return result


def bench_connected(live: LiveServer, name: str) -> bool:
    return any(link.name == name for link in list(live.ctx.hub.links.values()))


def start_live_run(live: LiveServer, seconds: float) -> int:
    def post(url: str, **kw: Any) -> httpx.Response:
        return live.http.post(url, headers=live.headers(), **kw)

    upload_cycle(post, f"slopes-{seconds:g}s", seconds)
    r = post(
        "/api/runs",
        json={
            "profile": "30t",
            "cycle": f"slopes-{seconds:g}s",
            "bench_parameters": bench_parameters(),
        },
    )
    assert r.status_code == 201, r.text
    run_id: int = r.json()["id"]
    wait_for(
        lambda: get_run(live.http, run_id, live.tokens["viewer"])["stored_rows"] >= 1000,
        "two seconds of the run to be stored",
        20,
    )
    return run_id
