"""Identification and verification as jobs on a bench: queued through the API,
run, stored; the identified model saved as a versioned bench parameter set a run can use."""

from __future__ import annotations

import io
import itertools
import re
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import pypdf
import pytest

from controller.hw.interface import BenchBackend, open_backend
from controller.hw.unixbus import INTERFACE
from server.settings import Settings
from tests.controller.procedures.test_identification import COMBINED_TRUTH, check_identified
from tests.server.conftest import Api, LiveServer, WorkerThread, make_api, wait_for
from tests.server.resources import register_bench

DDTV = Path(sys.executable).with_name("ddtv")


def wait_job(api: Api, job_id: int, timeout_s: float = 120.0) -> dict[str, Any]:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        job: dict[str, Any] = api.get(f"/api/jobs/{job_id}").json()
        if job["state"] in ("completed", "failed"):
            return job
        time.sleep(0.2)
    raise AssertionError(f"job {job_id} did not end within {timeout_s} s")


def test_identify_then_verify_a_bench_through_the_api(api: Api) -> None:
    register_bench(api, "sim-a")
    r = api.post("/api/benches/sim-a/identify", json={"bench_parameters": "combined"})
    assert r.status_code == 201, r.text
    job = wait_job(api, r.json()["job_id"])
    assert job["state"] == "completed", job["detail"]
    left = job["result"]["identified"]["left"]
    assert left["inertia_kg_m2"]["value"] == pytest.approx(541.65 * 1.05, rel=0.01)
    assert left["command_delay_samples"]["value"] == 2
    saved = job["result"]["saved_as"]
    assert saved == {"name": "sim-a-identified", "version": 1}
    plot = job["result"]["plots"][0]
    assert plot["name"] == "torque steps"
    assert (
        len(plot["t_s"]) == len(plot["left"]["measured_rad_s"]) == len(plot["left"]["fitted_rad_s"])
    )

    sets = api.get("/api/bench-parameters").json()
    assert [(s["name"], s["current_version"]) for s in sets] == [("sim-a-identified", 1)]
    model = sets[0]["versions"][0]["data"]["model"]
    assert model["source"].startswith("identified ")
    assert "sim-a-identified" in api.get("/api/meta").json()["bench_parameters"]

    # verified with and without the identified model: the unknown friction fails the
    # parasitic-loss check, the identified model passes every check
    plain = api.post("/api/benches/sim-a/verify", json={"profile": "30t"})
    modelled = api.post(
        "/api/benches/sim-a/verify", json={"profile": "30t", "bench_parameters": "sim-a-identified"}
    )
    assert plain.status_code == modelled.status_code == 201
    plain_job = wait_job(api, plain.json()["job_id"])
    modelled_job = wait_job(api, modelled.json()["job_id"])
    assert plain_job["passed"] is False
    failed = [c["name"] for c in plain_job["result"]["checks"] if not c["passed"]]
    assert failed == ["parasitic loss"]
    assert modelled_job["passed"] is True, modelled_job["result"]["checks"]

    history = api.get("/api/benches/sim-a/verifications").json()
    assert [v["id"] for v in history["verifications"]] == [
        modelled.json()["job_id"],
        plain.json()["job_id"],
    ]
    assert history["daily_due_at"] is not None and history["full_due_at"] is not None
    assert history["identifications"][0]["id"] == job["id"]

    # a run can use the identified set, and records it
    run = api.post(
        "/api/runs",
        json={
            "profile": "30t",
            "cycle": "straight",
            "bench": "sim-a",
            "bench_parameters": "sim-a-identified",
        },
    )
    assert run.status_code == 201, run.text
    assert run.json()["reproduction"]["bench_parameters"]["name"] == "sim-a-identified"


def test_bad_job_requests_are_refused_naming_the_field(api: Api) -> None:
    register_bench(api, "sim-b")
    for url, body, field in (
        ("/api/benches/sim-b/verify", {"profile": "nope"}, "profile"),
        ("/api/benches/sim-b/verify", {"profile": "20t", "controller": "x"}, "controller"),
        ("/api/benches/sim-b/identify", {"bench_parameters": "nope"}, "bench_parameters"),
    ):
        r = api.post(url, json=body)
        assert r.status_code == 422, (url, body)
        assert r.json()["detail"][0]["loc"][-1] == field
    assert api.post("/api/benches/nope/identify", json={}).status_code == 404
    assert api.post("/api/benches/sim-b/identify", role="viewer", json={}).status_code == 403
    assert api.get("/api/benches/sim-b/verifications").json()["verifications"] == []


def pdf_text(data: bytes) -> str:
    """The certificate's text, whitespace-insensitive (table cells wrap)."""
    reader = pypdf.PdfReader(io.BytesIO(data))
    return re.sub(r"\s+", " ", "\n".join(page.extract_text() for page in reader.pages))


def test_a_completed_verification_has_a_pdf_certificate(api: Api) -> None:
    register_bench(api, "sim-cert")
    assert api.get("/api/jobs/999999/certificate.pdf").status_code == 404
    r = api.post("/api/benches/sim-cert/verify", json={"profile": "30t"})
    assert r.status_code == 201, r.text
    job_id = r.json()["job_id"]
    early = api.get(f"/api/jobs/{job_id}/certificate.pdf")  # queued or running: not yet
    job = wait_job(api, job_id)
    assert early.status_code in (200, 409)
    if early.status_code == 409:
        assert "completed verification" in early.json()["detail"]
    assert job["state"] == "completed", job["detail"]

    pdf = api.get(f"/api/jobs/{job_id}/certificate.pdf", role="viewer")
    assert pdf.status_code == 200, pdf.text
    assert pdf.headers["content-type"] == "application/pdf"
    text = pdf_text(pdf.content)
    assert "sim-cert" in text
    assert "Bench verification certificate: sim-cert" in text
    assert "combined" in text  # the bench parameter set
    assert job["result"]["model_source"] in text
    assert "30t" in text and "speed-tracking" in text
    from controller import __version__

    assert f"DDTV Bench {__version__}" in text
    assert "Runs measured batch simulations of the simulated bench (no runs stored)" in text
    checks = job["result"]["checks"]
    assert len(checks) == 7
    for check in checks:
        # the name, its measured value and its verdict, in that order in its table row
        verdict = "PASS" if check["passed"] else "FAIL"
        row = re.escape(check["name"]) + r" .{0,80}?" + verdict
        assert re.search(row, text), (check["name"], verdict)
    # combined's controller does not know the bench's friction: parasitic loss fails
    assert re.search(r"parasitic loss [^|]{0,40}? FAIL", text)
    assert re.search(r"speed accuracy [^|]{0,40}? PASS", text)
    assert text.count("FAIL") >= 2  # the check's row and the overall verdict

    ident = api.post("/api/benches/sim-cert/identify", json={})
    assert ident.status_code == 201
    refused = api.get(f"/api/jobs/{ident.json()['job_id']}/certificate.pdf")
    assert refused.status_code == 409
    assert "identify job" in refused.json()["detail"]
    wait_job(api, ident.json()["job_id"])  # not left running past the test


def test_identification_on_a_bench_on_can_runs_its_experiments_as_runs(
    live: LiveServer, tmp_path: Path
) -> None:
    """A bench that is not simulated (the worker on the ``can`` backend, the bench a
    standalone ``ddtv sim-bench`` on a ddtv_unix bus: real processes, 500 Hz): the
    identification job queues each experiment as a run of its own on the bench, waits for
    its data to be stored, and fits them; the runs are ordinary runs (stored, safe state,
    their experiment named). Then the full verification with the identified model, every
    check's runs on the bench: the open-loop ones (response, parasitic loss) as named
    experiments, the others as runs of the check's cycle; the daily check's run starts at
    35 km/h, so the worker spins the bench (at rest) up first; the check measures the
    cycle's samples of the stored run."""
    channel = tmp_path / "bus"
    node = subprocess.Popen(
        [str(DDTV), "sim-bench", "--channel", str(channel), "--bench", "combined"],
        stderr=subprocess.PIPE,
        text=True,
    )

    def on_can(pace: str, log_path: Path | None) -> BenchBackend:
        return open_backend(
            "can", interface=INTERFACE, channel=str(channel), pace=pace, log_path=log_path
        )

    worker = WorkerThread(
        live.ws_url, live.bench_token("can-1"), "can-1", tmp_path / "runs", factory=on_can
    )
    try:
        assert node.stderr is not None and "Ctrl-C ends it" in node.stderr.readline()
        worker.start()
        wait_for(lambda: live.ctx.hub.links, "the worker to connect")
        hdr = live.headers()
        r = live.http.post(
            "/api/benches/can-1/identify", headers=hdr, json={"bench_parameters": "combined"}
        )
        assert r.status_code == 201, r.text
        job = wait_live_job(live, r.json()["job_id"], timeout_s=240.0)
        assert job["state"] == "completed", job["detail"]
        check_identified(job["result"]["identified"], COMBINED_TRUTH, path_delays=(1,))
        assert job["result"]["saved_as"] == {"name": "can-1-identified", "version": 1}
        runs = job["result"]["runs"]
        assert len(runs) == 2
        for run_id, experiment, cycle in zip(
            runs,
            ("torque steps", "coastdown"),
            ("identification-torque-steps", "identification-coastdown"),
            strict=True,
        ):
            run = live.http.get(f"/api/runs/{run_id}", headers=hdr).json()
            assert run["state"] == "completed" and run["safe_state"] is True, run
            assert (run["open_loop"], run["cycle"], run["pace"]) == (experiment, cycle, "realtime")
            assert run["stored_rows"] == run["samples"]
        sets = live.http.get("/api/bench-parameters", headers=hdr).json()
        (stored,) = [s for s in sets if s["name"] == "can-1-identified"]
        source = stored["versions"][-1]["data"]["model"]["source"]
        assert f"experiment runs {runs[0]}, {runs[1]}" in source

        r = live.http.post(
            "/api/benches/can-1/verify",
            headers=hdr,
            json={"profile": "30t", "bench_parameters": "can-1-identified"},
        )
        assert r.status_code == 201, r.text
        job = wait_live_job(live, r.json()["job_id"], timeout_s=600.0)
        assert job["state"] == "completed", job["detail"]
        checks = job["result"]["checks"]
        assert len(checks) == 7 and "stopped" not in job["result"]
        assert [c["name"] for c in checks if not c["passed"]] == []
        check = checks[-1]
        assert check["name"].startswith("daily check")
        assert 0.0 <= check["measured"] <= 1.0  # the worst interval's error over its tolerance
        assert job["passed"] is True
        check_runs = [
            live.http.get(f"/api/runs/{i}", headers=hdr).json() for i in job["result"]["runs"]
        ]
        assert len(check_runs) == 3 + 1 + 6 + 1 + 2 + 1 + 1
        open_loop = {(r["open_loop"], r["cycle"]) for r in check_runs if r["open_loop"]}
        assert open_loop == {
            ("response", "verification-response"),
            ("parasitic", "verification-parasitic"),
        }
        for run in check_runs:
            assert run["state"] == "completed" and run["safe_state"] is True, run
        run_id = check_runs[-1]["id"]
        run = check_runs[-1]
        assert run["state"] == "completed" and run["safe_state"] is True, run
        assert run["cycle"].startswith("verification-coastdown-")
        assert run["profile"] == "30t" and run["reproduction"]["initial_speed_kmh"] == 35.0
        assert run["stored_rows"] == run["samples"]
        # the check says how its run's loop kept time, from the run's stored loop statistics
        stats = run["loop_stats"]
        assert stats["ticks"] == run["samples"]  # one tick a stored row, the spin-up's too
        assert check["detail"].endswith(
            f"; loop: {stats['overruns']} overruns in {stats['ticks']} ticks"
        ), check["detail"]
        rows = live.http.get(
            f"/api/runs/{run_id}/series",
            headers=hdr,
            params={
                "columns": "t_s,run_state,omega_meas_l_rad_s,omega_drive_l_rad_s",
                "points": 200_000,
            },
        )
        assert rows.status_code == 200, rows.text
        series = rows.json()["rows"]
        assert series[0][1] == 5 and series[0][0] < 0  # the spin-up first, before t = 0
        running = [r for r in series if r[1] == 1]
        assert running[0][0] == 0.0
        # the drives' own speeds (the check's independent reference) beside the sensors'
        assert max(abs(r[2] - r[3]) for r in running) < 0.01
        # a time window is the cycle's time, the spin-up's rows before it notwithstanding
        window = live.http.get(
            f"/api/runs/{run_id}/series",
            headers=hdr,
            params={"columns": "t_s", "t_from": 1.0, "t_to": 2.0, "points": 200_000},
        ).json()["rows"]
        # the rows of 1-2 s, on the bench's clock: a period apart, or more after deadlines
        # the loop skipped (a loaded machine's), so their number is not fixed
        times = [r[0] for r in window]
        assert times == [r[0] for r in running if 1.0 <= r[0] <= 2.0]
        assert len(times) > 400 and times[0] >= 1.0 and times[-1] <= 2.0
        steps = [round((b - a) * 500, 6) for a, b in itertools.pairwise(times)]
        assert all(step >= 1 and step == int(step) for step in steps), steps
    finally:
        worker.stop()
        node.send_signal(signal.SIGINT)
        _, left = node.communicate(timeout=30)
    assert node.returncode == 0, left
    assert "drive status (0, 0), e-stop False" in left


def wait_live_job(live: LiveServer, job_id: int, timeout_s: float = 120.0) -> dict[str, Any]:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        job: dict[str, Any] = live.http.get(
            f"/api/jobs/{job_id}", headers=live.headers("viewer")
        ).json()
        if job["state"] in ("completed", "failed"):
            return job
        time.sleep(0.5)
    raise AssertionError(f"job {job_id} did not end within {timeout_s} s")


def offline_can_bench(api: Api, name: str) -> None:
    """A registered bench whose last connection said it is on CAN (not simulated)."""
    from server.db.base import transaction
    from server.db.models import Bench

    bench_id = register_bench(api, name)["id"]
    with transaction(api.ctx.sessions) as db:
        row = db.get(Bench, bench_id)
        assert row is not None
        row.capabilities = {"backend": "can", "paces": ["realtime"], "sides": 2}


def test_an_experiment_run_a_bench_never_starts_is_taken_off_the_queue(
    api: Api, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A bench on CAN that is offline (its capabilities from its last connection): the
    identification queues its first experiment run, waits, gives up and takes the run off
    the queue, so that no open-loop experiment starts unattended when the bench returns."""
    import server.experiment_runs as experiment_runs

    monkeypatch.setattr(experiment_runs, "QUEUE_WAIT_S", 1.0)
    offline_can_bench(api, "rig-off")
    r = api.post("/api/benches/rig-off/identify", json={"bench_parameters": "combined"})
    assert r.status_code == 201, r.text
    job = wait_job(api, r.json()["job_id"], timeout_s=60.0)
    assert job["state"] == "failed"
    # the detail is the reason as it is (no exception type in front)
    assert job["detail"].startswith("run ") and "did not start within 1 s" in job["detail"]
    assert "taken off the queue" in job["detail"]
    (run,) = [x for x in api.get("/api/runs").json() if x.get("open_loop") == "torque steps"]
    assert run["state"] == "aborted" and run["reason"] == "operator"
    assert "identification job gave up" in run["detail"]


def test_a_server_shutdown_ends_a_job_waiting_on_a_bench(settings: Settings) -> None:
    """The server stops while an identification waits for an offline CAN bench: the
    shutdown does not wait out the job's patience, the job ends failed, and its experiment
    run is taken off the queue."""
    from sqlalchemy.orm import sessionmaker

    from server.db.base import make_engine, transaction
    from server.db.models import BenchJob, Run

    gen = make_api(settings)
    api = next(gen)
    offline_can_bench(api, "rig-gone")
    r = api.post("/api/benches/rig-gone/identify", json={"bench_parameters": "combined"})
    assert r.status_code == 201, r.text
    job_id = r.json()["job_id"]
    wait_for(lambda: api.get(f"/api/jobs/{job_id}").json()["state"] == "running", "the job")
    wait_for(lambda: api.get("/api/runs").json(), "its experiment run")
    t0 = time.monotonic()
    with pytest.raises(StopIteration):
        next(gen)  # the app shuts down
    assert time.monotonic() - t0 < 10.0
    engine = make_engine(settings.sqlalchemy_url)  # the app's engine is disposed of
    try:
        with transaction(sessionmaker(engine)) as db:
            job = db.get(BenchJob, job_id)
            assert job is not None and job.state == "failed"
            assert job.detail.startswith("the server shut down while run")
            (run,) = db.query(Run).all()
            assert run.state == "aborted" and run.open_loop == "torque steps"
    finally:
        engine.dispose()
