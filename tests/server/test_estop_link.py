"""An e-stop when the bench's link is cut (a cable pulled: nothing gets through, nothing is
closed), with the real server, worker and simulated bench at realtime: the answer says NOT
CONFIRMED for the bench, and the run never completes: it is e-stopped as the link returns,
or stopped by the worker's own lost-link stop when the link stays away."""

from __future__ import annotations

import threading
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from bench.trust import big_cycle
from controller.data.rundata import RUN_FILE_COLUMNS
from server.db.runstore import read_rows
from server.hub.estop import ESTOP_CONFIRM_TIMEOUT_S, OrderState
from tests.netcut import NetCut
from tests.server.conftest import LiveServer, WorkerThread, wait_for
from tests.server.runs import ESTOP_CODE, start_live_run, wait_ended


@pytest.fixture
def relay(live: LiveServer) -> Iterator[NetCut]:
    cut = NetCut(live.port).start()
    try:
        yield cut
    finally:
        cut.restore()
        cut.stop()


@pytest.fixture
def cut_bench(live: LiveServer, relay: NetCut, tmp_path: Path) -> Iterator[WorkerThread]:
    """sim-1's worker, connected through the relay."""
    worker = WorkerThread(relay.url, live.bench_token("sim-1"), "sim-1", tmp_path / "runs")
    worker.start()
    wait_for(lambda: live.ctx.hub.links, "the worker to connect")
    try:
        yield worker
    finally:
        worker.stop()


def _estop_while_cut(live: LiveServer, relay: NetCut) -> tuple[int, dict[str, object]]:
    run_id = start_live_run(live, 30.0)
    relay.cut()
    started = time.monotonic()
    r = live.http.post("/api/estop", headers=live.headers("viewer"))
    waited_s = time.monotonic() - started
    assert r.status_code == 200, r.text
    answer = r.json()
    assert answer["estopped_benches"] == [] and answer["unreachable_benches"] == ["sim-1"]
    assert answer["all_confirmed"] is False and answer["running_runs"] == [run_id]
    (bench,) = answer["benches"]
    assert bench["confirmed"] is False and bench["confirmed_at"] is None
    assert bench["why_not"] == f"no answer within {ESTOP_CONFIRM_TIMEOUT_S:g} s"
    assert ESTOP_CONFIRM_TIMEOUT_S <= waited_s < ESTOP_CONFIRM_TIMEOUT_S + 5.0  # it answers
    return run_id, bench


def test_an_estop_on_a_cut_link_is_not_confirmed_and_stops_the_run_as_it_returns(
    live: LiveServer, relay: NetCut, cut_bench: WorkerThread
) -> None:
    run_id, bench = _estop_while_cut(live, relay)
    relay.restore()  # before the worker's ping timeout: the held e-stop arrives late
    done = wait_ended(live.http, run_id, live.tokens["viewer"], 30)
    assert (done["state"], done["reason"], done["safe_state"]) == ("aborted", "e-stop", True)
    order = next(o for o in live.ctx.hub.orders.recent if o.order_id == bench["order_id"])
    assert order.state is OrderState.CONFIRMED and order.ack is not None
    assert order.ack.outcome == "estop" and order.latency_s is not None
    assert order.latency_s > ESTOP_CONFIRM_TIMEOUT_S  # after the link returned


def test_an_estop_on_a_link_that_stays_cut_never_lets_the_run_complete(
    live: LiveServer, relay: NetCut, cut_bench: WorkerThread
) -> None:
    """Cut past the worker's ping timeout (5 s) and its lost-link stop (2 s more): the worker
    stops the run on its own; when the link returns, on the worker's new connection, the
    pending order goes first and is confirmed."""
    run_id, bench = _estop_while_cut(live, relay)
    worker = cut_bench.worker
    wait_for(lambda: worker.outcomes, "the worker's own lost-link stop", 30)
    outcome = next(iter(worker.outcomes.values()))
    assert (outcome.status, outcome.reason, outcome.safe_state) == ("aborted", "lost link", True)
    relay.restore()
    done = wait_ended(live.http, run_id, live.tokens["viewer"], 30)
    assert done["state"] == "aborted" and done["reason"] in ("lost link", "e-stop")
    assert done["state"] != "completed"
    order = next(o for o in live.ctx.hub.orders.recent if o.order_id == bench["order_id"])
    wait_for(lambda: order.state is OrderState.CONFIRMED, "the order confirmed", 30)
    assert order.ack is not None and order.ack.outcome in ("idle", "ended", "at rest")


def test_an_estop_during_a_120_mb_upload_stops_the_run_at_once(
    live: LiveServer, live_bench: WorkerThread, tmp_path: Path
) -> None:
    """The lab's case: a realtime run, an operator uploading a 120 MB cycle, and 2 s into
    the upload the e-stop. The upload no longer holds the event loop: the bench confirms,
    the run ends aborted, e-stop, in its safe state; from the loop's e-stop to the safe
    state the bench's own rows span less than a second."""
    path = big_cycle(tmp_path / "big.csv", 120)
    run_id = start_live_run(live, 30.0)
    uploaded: list[int] = []

    def upload() -> None:
        with path.open("rb") as f:
            r = live.http.post(
                "/api/cycles",
                headers=live.headers("operator"),
                data={"name": "big"},
                files={"file": ("big.csv", f, "text/csv")},
                timeout=120,
            )
        uploaded.append(r.status_code)

    up = threading.Thread(target=upload, name="test-upload")
    up.start()
    time.sleep(2.0)  # 2 s into the upload (here it takes about 3.5 s to receive and parse)
    r = live.http.post("/api/estop", headers=live.headers("viewer"))
    up.join(120)
    assert r.status_code == 200 and uploaded == [201], (r.text, uploaded)
    (bench,) = r.json()["benches"]
    assert bench["confirmed"] is True and bench["outcome"] == "estop"
    done = wait_ended(live.http, run_id, live.tokens["viewer"], 30)
    assert (done["state"], done["reason"], done["safe_state"]) == ("aborted", "e-stop", True)
    rows = read_rows(live.ctx.sessions, run_id, len(RUN_FILE_COLUMNS))
    states = rows[:, RUN_FILE_COLUMNS.index("run_state")]
    estop_k = int(np.argmax(states == ESTOP_CODE))
    assert estop_k > 0 and rows.shape[0] - estop_k < 500  # at rest and off within 1 s
