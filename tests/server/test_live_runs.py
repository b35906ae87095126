"""Runs on a live server with the real controller worker and simulated bench."""

from __future__ import annotations

import io
from typing import Any

import numpy as np
import pytest

from controller.data.rundata import RUN_COLUMNS
from tests.server.conftest import LiveServer, WorkerThread, upload_cycle, wait_for, wait_run


def test_fast_run_completes_with_every_sample_stored(
    live: LiveServer, live_bench: WorkerThread
) -> None:
    post = lambda url, **kw: live.http.post(url, headers=live.headers(), **kw)  # noqa: E731
    upload_cycle(post, "slopes-2s", 2.0)
    r = post("/api/runs", json={"profile": "30t", "cycle": "slopes-2s", "pace": "fast"})
    assert r.status_code == 201, r.text
    run = r.json()
    assert run["state"] in ("queued", "running")
    done = wait_run(live, run["id"], ("completed", "aborted", "failed"))
    assert done["state"] == "completed", done
    # the cycle's 1001 samples, then the ramp to the safe state (recorded too)
    assert done["samples"] >= 1001
    assert done["stored_rows"] == done["samples"]
    assert done["summary"]["mu"]["filtered"]["n_included"] > 0
    assert done["reproduction"]["cycle_sha256"] == done["cycle_sha256"]
    csv = live.http.get(f"/api/runs/{run['id']}/report.csv", headers=live.headers("viewer"))
    assert csv.status_code == 200
    lines = csv.text.splitlines()
    assert lines[0] == ",".join(RUN_COLUMNS)
    table = np.loadtxt(io.StringIO(csv.text), delimiter=",", skiprows=1)
    assert table.shape == (done["samples"], len(RUN_COLUMNS))
    np.testing.assert_allclose(np.diff(table[:, 0]), 0.002, atol=1e-9)
    wait_for(
        lambda: live.http.get(f"/api/runs/{run['id']}", headers=live.headers("viewer")).json()[
            "validation"
        ],
        "validation",
    )
