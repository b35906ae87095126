"""Faults on a live system: the worker or the server killed mid-run, operator stop and e-stop.

Real processes: ``ddtv controller`` (the worker, simulated bench) and ``ddtv serve`` run as
subprocesses where a test kills them (SIGKILL: no clean-up, as a power cut or an OOM kill
would); the server of the ``live`` fixture runs in a thread of this process. What must hold:

* the server keeps every row it acknowledged, each sample once, ``k`` = 0, 1, 2, ...;
* those rows are exactly the first rows of the worker's own ``run.csv`` (the authoritative
  record, 9 significant digits);
* a run whose bench goes away ends ``aborted`` (reason ``lost link``); a run whose *server*
  goes away goes on (``safety.on_server_link_lost = "finish"``) and is delivered in full
  after the restart, or stops in a controlled way (``"stop"``) and still arrives complete.
"""

from __future__ import annotations

import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import httpx
import numpy as np
import pytest

from controller.data.rundata import COL, RUN_FILE_COLUMNS, analysis_rows
from controller.rt.loop import SETTLE_TICKS
from server.context import AppContext
from server.db.base import make_engine, make_sessionmaker
from server.db.runstore import read_rows
from server.hub import HubStore
from server.settings import Settings
from tests.server.conftest import LiveServer, WorkerThread, free_port, upload_cycle, wait_for
from tests.server.procs import ServerProc, bearer, ddtv_token, start_worker
from tests.server.runs import (
    ESTOP_CODE,
    RUNNING_CODE,
    STATE,
    FloatArray,
    H,
    K,
    bench_connected,
    bench_parameters,
    check_stored,
    get_run,
    report_rows,
    start_live_run,
    wait_ended,
    worker_rows,
)

# --- a: the worker killed --------------------------------------------------------------


def test_worker_killed_mid_run_keeps_every_acknowledged_row(
    live: LiveServer, tmp_path: Path
) -> None:
    name = "kill-worker"
    runs_dir = tmp_path / "worker-runs"
    worker = start_worker(
        live.ws_url, live.bench_token(name), name, runs_dir, tmp_path / "worker.log"
    )
    try:
        wait_for(lambda: bench_connected(live, name), "the worker to connect", 30)

        def post(url: str, **kw: Any) -> httpx.Response:
            return live.http.post(url, headers=live.headers(), **kw)

        upload_cycle(post, "slopes-20s", 20.0)
        r = post(
            "/api/runs",
            json={
                "profile": "30t",
                "cycle": "slopes-20s",
                "pace": "realtime",
                "bench": name,
                "bench_parameters": bench_parameters(),
            },
        )
        assert r.status_code == 201, r.text
        run_id = r.json()["id"]
        viewer = live.tokens["viewer"]
        wait_for(
            lambda: get_run(live.http, run_id, viewer)["stored_rows"] > 0,
            "rows to be stored",
            20,
        )
        time.sleep(0.5)  # mid-chunk: some rows received, not yet stored
        worker.kill()
        killed_at = time.monotonic()
        done = wait_ended(live.http, run_id, viewer, 15)
        waited = time.monotonic() - killed_at
    finally:
        worker.stop()
    assert done["state"] == "aborted", (done, worker.tail())
    assert done["reason"] == "lost link"
    assert "lost link" in done["detail"]
    assert 2.0 <= waited < 10.0  # lost_link_s is 2 s in the live fixture
    n = done["stored_rows"]
    assert n > 0 and done["samples"] == n
    db_rows = read_rows(live.ctx.sessions, run_id, len(RUN_FILE_COLUMNS))
    report = report_rows(live.http, run_id, viewer)
    check_stored(db_rows, report, worker_rows(runs_dir, done["wire_id"]), n)


# --- b: the server killed --------------------------------------------------------------


@pytest.fixture
def served(tmp_path: Path) -> Iterator[tuple[ServerProc, str]]:
    """``ddtv serve`` as a subprocess on a data dir with an admin token made beforehand."""
    data_dir = tmp_path / "server-data"
    admin = ddtv_token(data_dir, "admin")
    server = ServerProc(free_port(), data_dir, tmp_path / "server.log")
    try:
        yield server.start(admin), admin
    finally:
        server.stop()


def _server_killed_run(
    served: tuple[ServerProc, str], tmp_path: Path, policy: str, cycle_s: float
) -> tuple[dict[str, Any], FloatArray, FloatArray, FloatArray]:
    """A realtime run with the bench's ``on_server_link_lost = policy``; the server is
    SIGKILLed a few seconds in and started again. The run's end and its rows (database,
    report, the worker's file)."""
    server, admin = served
    http = httpx.Client(base_url=server.url, timeout=30)
    name = f"link-{policy}"
    r = http.post("/api/benches", json={"name": name}, headers=bearer(admin))
    assert r.status_code == 201, r.text
    runs_dir = tmp_path / "worker-runs"
    worker = start_worker(server.ws_url, r.json()["token"], name, runs_dir, tmp_path / "w.log")
    try:
        wait_for(
            lambda: http.get(f"/api/benches/{name}", headers=bearer(admin)).json()["connected"],
            "the worker to connect",
            30,
        )
        cycle = f"slopes-{cycle_s:g}s"
        upload_cycle(lambda url, **kw: http.post(url, headers=bearer(admin), **kw), cycle, cycle_s)
        r = http.post(
            "/api/runs",
            json={
                "profile": "30t",
                "cycle": cycle,
                "pace": "realtime",
                "bench": name,
                "bench_parameters": bench_parameters(on_server_link_lost=policy),
            },
            headers=bearer(admin),
        )
        assert r.status_code == 201, r.text
        run_id, wire_id = r.json()["id"], r.json()["wire_id"]
        wait_for(lambda: get_run(http, run_id, admin)["stored_rows"] > 0, "stored rows", 20)
        time.sleep(1.5)
        server.kill()
        if policy == "stop":  # away longer than server_link_timeout_s (2 s): it stops

            def stopping() -> bool:
                rows = worker_rows(runs_dir, wire_id)
                return bool(rows.shape[0] > 0 and rows[-1, STATE] != RUNNING_CODE)

            wait_for(stopping, "the worker to stop the run", 15)
        else:
            time.sleep(1.0)
        server.start(admin)
        done = wait_ended(http, run_id, admin, 40)
        # the end the worker delivered (not the server's own lost-link verdict), every row
        wait_for(
            lambda: (d := get_run(http, run_id, admin))["stored_rows"] == d["samples"],
            "the worker to deliver every row",
            15,
        )
        done = get_run(http, run_id, admin)
        wait_for(lambda: (runs_dir / wire_id / "summary.json").exists(), "the run's end", 10)
        assert worker.alive
        # the same worker process, back on the restarted server
        assert "connected to the server (connection 2)" in (tmp_path / "w.log").read_text()
        report = report_rows(http, run_id, admin)
    finally:
        worker.stop()
        http.close()
    engine = make_engine(f"sqlite:///{server.data_dir / 'ddtv.sqlite3'}")
    try:
        db_rows = read_rows(make_sessionmaker(engine), run_id, len(RUN_FILE_COLUMNS))
    finally:
        engine.dispose()
    return done, db_rows, report, worker_rows(runs_dir, wire_id)


def test_server_killed_mid_run_finish_policy_delivers_every_sample(
    served: tuple[ServerProc, str], tmp_path: Path
) -> None:
    done, db_rows, report, file_rows = _server_killed_run(served, tmp_path, "finish", 8.0)
    assert done["state"] == "completed", done
    assert done["reason"] is None
    assert done["safe_state"] is True
    n = done["samples"]
    assert n >= 8.0 / H + 1  # the cycle, then the ramp to rest
    assert done["stored_rows"] == n
    assert file_rows.shape[0] == n  # the worker's record: the same samples, no more
    check_stored(db_rows, report, file_rows, n)


def test_server_killed_mid_run_stop_policy_stops_and_delivers(
    served: tuple[ServerProc, str], tmp_path: Path
) -> None:
    done, db_rows, report, file_rows = _server_killed_run(served, tmp_path, "stop", 20.0)
    assert done["state"] == "aborted", done
    assert done["reason"] == "lost link"
    assert "server link lost" in done["detail"]  # the worker's end, not the server's verdict
    assert done["safe_state"] is True
    n = done["samples"]
    assert n < 20.0 / H  # stopped before the cycle's end
    assert done["stored_rows"] == n
    assert file_rows.shape[0] == n
    check_stored(db_rows, report, file_rows, n)
    # a controlled stop: running, then braking to rest, then torque off
    running = db_rows[:, STATE] == RUNNING_CODE
    assert running[0] and not running[-1]
    assert not running[int(np.argmin(running)) :].any()
    last = db_rows[-SETTLE_TICKS:]
    np.testing.assert_array_equal(last[:, [COL["T_D_cmd_l_Nm"], COL["T_D_cmd_r_Nm"]]], 0.0)


# --- c: operator stop and e-stop on a live run -------------------------------------------


def _cmd(rows: FloatArray) -> FloatArray:
    cmd: FloatArray = np.abs(rows[:, [COL["T_D_cmd_l_Nm"], COL["T_D_cmd_r_Nm"]]])
    return cmd


def test_operator_stop_ramps_the_torque_to_zero(live: LiveServer, live_bench: WorkerThread) -> None:
    run_id = start_live_run(live, 20.0)
    viewer = live.tokens["viewer"]
    r = live.http.post(f"/api/runs/{run_id}/stop", headers=live.headers("viewer"))
    assert r.status_code == 403  # viewers may not stop a run (they may e-stop everything)
    r = live.http.post(f"/api/runs/{run_id}/stop", headers=live.headers("operator"))
    assert r.status_code == 202, r.text
    done = wait_ended(live.http, run_id, viewer, 20)
    assert done["state"] == "aborted", done
    assert done["reason"] == "operator"
    assert done["safe_state"] is True
    n = done["samples"]
    assert n < 20.0 / H and done["stored_rows"] == n
    rows = read_rows(live.ctx.sessions, run_id, len(RUN_FILE_COLUMNS))
    report = report_rows(live.http, run_id, viewer)
    np.testing.assert_array_equal(report, analysis_rows(rows))
    np.testing.assert_array_equal(rows[:, K], np.arange(n))
    running = rows[:, STATE] == RUNNING_CODE
    stop_k = int(np.argmin(running))  # the first sample after the stop
    assert stop_k > 0 and not running[stop_k:].any()
    assert not (rows[stop_k:, STATE] == ESTOP_CODE).any()  # controlled, not an e-stop
    cmd = _cmd(report)
    # braking at the stop deceleration: the command falls, ending at exactly zero
    np.testing.assert_array_equal(cmd[-SETTLE_TICKS:], 0.0)
    braking = cmd[stop_k : n - SETTLE_TICKS]
    assert braking.shape[0] > 10
    tenth = max(1, braking.shape[0] // 10)
    assert (braking[-tenth:].mean(axis=0) < braking[:tenth].mean(axis=0)).all()
    speeds = report[:, [COL["omega_act_l_rad_s"], COL["omega_act_r_rad_s"]]]
    assert (np.abs(speeds[-1]) < 0.05).all() and (np.abs(speeds[stop_k]) > 1.0).any()
    np.testing.assert_allclose(report[-1, [COL["T_D_l_Nm"], COL["T_D_r_Nm"]]], 0.0, atol=100)


def test_estop_by_a_viewer_takes_the_torque_off_at_once(
    live: LiveServer, live_bench: WorkerThread
) -> None:
    r = live.http.post(
        "/api/runs",
        json={"profile": "30t", "cycle": "slopes", "pace": "fast"},
        headers=live.headers("viewer"),
    )
    assert r.status_code == 403, r.text  # a viewer cannot start runs
    run_id = start_live_run(live, 20.0)
    viewer = live.tokens["viewer"]
    r = live.http.post("/api/estop", headers=live.headers("viewer"))
    assert r.status_code == 200, r.text
    answer = r.json()
    assert answer["estopped_benches"] == ["sim-1"] and answer["all_confirmed"] is True
    assert answer["unreachable_benches"] == []
    assert answer["running_runs"] == [run_id]
    (bench,) = answer["benches"]
    # the bench's own word: its loop is in the e-stop, the run named
    assert (bench["bench"], bench["confirmed"], bench["outcome"]) == ("sim-1", True, "estop")
    assert bench["run_id"] == run_id and bench["why_not"] is None
    assert bench["confirmed_at"] and 0 < bench["latency_ms"] < 2000
    done = wait_ended(live.http, run_id, viewer, 20)
    assert done["state"] == "aborted", done
    assert done["reason"] == "e-stop"
    assert done["safe_state"] is True
    n = done["samples"]
    assert done["stored_rows"] == n
    rows = read_rows(live.ctx.sessions, run_id, len(RUN_FILE_COLUMNS))
    report = report_rows(live.http, run_id, viewer)
    np.testing.assert_array_equal(report, analysis_rows(rows))
    np.testing.assert_array_equal(rows[:, K], np.arange(n))
    estop = rows[:, STATE] == ESTOP_CODE
    estop_k = int(np.argmax(estop))
    assert estop_k > 0 and (rows[:estop_k, STATE] == RUNNING_CODE).all()
    cmd = _cmd(report)
    assert (cmd[estop_k - 50 : estop_k] > 0).any()  # it was braking or driving just before
    # e-stop: dynamometer torque off from the e-stop's sample on; the drives brake
    np.testing.assert_array_equal(cmd[estop_k:], 0.0)
    dyno = np.abs(report[:, [COL["T_D_l_Nm"], COL["T_D_r_Nm"]]])
    assert (dyno[-1] < 100.0).all()
    speeds = report[:, [COL["omega_act_l_rad_s"], COL["omega_act_r_rad_s"]]]
    assert (np.abs(speeds[-1]) < 0.05).all()
    events = live.http.get(f"/api/runs/{run_id}/events", headers=live.headers("viewer")).json()
    states = [e["data"].get("state") for e in events if e["kind"] == "state"]
    assert "estop" in states
    (order,) = [e["data"] for e in events if e["kind"] == "estop"]
    assert order["order_id"] == bench["order_id"] and order["confirmed"] is True


# --- a slow database -------------------------------------------------------------------


class SlowStore(HubStore):
    """A database that takes 0.3 s to store a chunk."""

    def store_chunk(self, **chunk: Any) -> None:
        time.sleep(0.3)
        super().store_chunk(**chunk)


def test_slow_database_stores_every_batch_once(tmp_path: Path) -> None:
    """Storing a chunk takes 0.3 s while batches keep arriving (the supervisor's timed
    flush: ``chunk_rows`` is out of reach). None may be taken for a gap and dropped."""
    settings = Settings(
        data_dir=tmp_path / "data", port=free_port(), chunk_rows=100_000, chunk_flush_s=0.5
    )
    live = LiveServer(settings, AppContext(settings, store=SlowStore)).start()
    worker = WorkerThread(live.ws_url, live.bench_token("sim-1"), "sim-1", tmp_path / "runs")
    try:
        hub = live.ctx.hub
        worker.start()
        wait_for(lambda: hub.links, "the worker to connect")

        def post(url: str, **kw: Any) -> httpx.Response:
            return live.http.post(url, headers=live.headers(), **kw)

        upload_cycle(post, "slopes-4s", 4.0)
        r = post("/api/runs", json={"profile": "30t", "cycle": "slopes-4s", "pace": "fast"})
        assert r.status_code == 201, r.text
        run_id = r.json()["id"]
        done = wait_ended(live.http, run_id, live.tokens["viewer"], 60)
        rows = read_rows(live.ctx.sessions, run_id, len(RUN_FILE_COLUMNS))
    finally:
        worker.stop()
        live.stop()
    assert done["state"] == "completed", done
    n = done["samples"]
    assert n > 4.0 / H and done["stored_rows"] == n
    np.testing.assert_array_equal(rows[:, K], np.arange(n))
    np.testing.assert_array_equal(rows, worker_rows(tmp_path / "runs", done["wire_id"]))
