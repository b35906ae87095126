"""An e-stop when the bench's link is cut (a cable pulled: nothing gets through, nothing is
closed), with the real server, worker and simulated bench at realtime: the answer says NOT
CONFIRMED for the bench, and the run never completes: it is e-stopped as the link returns,
or stopped by the worker's own lost-link stop when the link stays away."""

from __future__ import annotations

import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from server.hub.estop import ESTOP_CONFIRM_TIMEOUT_S, OrderState
from tests.netcut import NetCut
from tests.server.conftest import LiveServer, WorkerThread, wait_for
from tests.server.test_faults import _start_live_run, wait_ended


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
    run_id = _start_live_run(live, 30.0)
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
    assert ESTOP_CONFIRM_TIMEOUT_S <= waited_s < ESTOP_CONFIRM_TIMEOUT_S + 2.0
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
