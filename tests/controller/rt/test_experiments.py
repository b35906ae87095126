"""The identification experiments on a bench through the run engine: over the
simulated bench's bus in lockstep (frame for frame the plant's own experiment), on a
standalone simulated bench addressed as CAN hardware (``ddtv sim-bench`` and ``ddtv bench
identify --backend can``: real processes, a real python-can bus, the 500 Hz clock), and an
experiment a limit stops (the bench safe, what was measured kept, the identification
refused)."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import can
import numpy as np
import pytest

from controller.data.bench import BenchConfig
from controller.data.builtin import load_bench
from controller.hw import codec
from controller.hw.dbc import can_resolution
from controller.hw.interface import BenchBackend, open_backend
from controller.hw.unixbus import INTERFACE
from controller.procedures.experiments import EXPERIMENTS
from controller.rt.experiments import (
    ExperimentAbortedError,
    identify_on_bench,
    run_experiment_on_bench,
)
from controller.sim.procedures import run_experiment
from controller.vocabulary import Pace
from tests.controller.procedures.test_identification import COMBINED_TRUTH, check_identified

DDTV = Path(sys.executable).with_name("ddtv")


def sim_lockstep(out_dir: Path) -> BenchBackend:
    return open_backend("sim", pace=Pace.LOCKSTEP, log_path=out_dir / "can.blf")


def test_lockstep_over_the_bus_records_what_the_plant_does(tmp_path: Path) -> None:
    """The torque-steps experiment as a lockstep run over the simulated bench's bus records
    the same command, reported torque and speed as the plant run directly: the engine's
    rows are aligned sample for sample with the experiment's schedule."""
    bench = load_bench("combined")
    steps = EXPERIMENTS[0]
    direct = run_experiment(bench, steps, can_resolution())
    on_bus = run_experiment_on_bench(sim_lockstep, bench, steps, tmp_path, Pace.LOCKSTEP)
    np.testing.assert_allclose(on_bus.command_nm, direct.command_nm, atol=0.5)
    np.testing.assert_allclose(on_bus.reported_nm, direct.reported_nm, atol=0.01)
    np.testing.assert_allclose(on_bus.speed_rad_s, direct.speed_rad_s, atol=1e-3)
    # the run ended as every run does: stopped to rest, torque off, its directory kept
    meta = json.loads((tmp_path / "meta.json").read_text())
    assert meta["status"] == "completed" and meta["safe_state"] is True
    rows = np.genfromtxt(tmp_path / "run.csv", delimiter=",", names=True)
    assert rows["run_state"][-1] == 0
    assert np.isnan(rows["omega_ref_l_rad_s"][: steps.commands_nm(500.0).shape[0]]).all()


def test_a_limit_stops_an_experiment_and_the_identification(tmp_path: Path) -> None:
    """The coastdown spins the shafts up to about 40 rad/s; a bench whose shaft-speed stop
    limit is 25 rad/s stops it in a controlled way. The identification refuses to fit, the
    bench ends at rest with its torque off, and what was measured up to the stop is in the
    experiment's run directory."""
    doc = load_bench("combined").model_dump()
    doc["limits"]["shaft_speed_rad_s"] = {"warn": 20.0, "stop": 25.0, "estop": 60.0}
    bench = BenchConfig.model_validate(doc)
    with pytest.raises(ExperimentAbortedError) as caught:
        identify_on_bench(sim_lockstep, bench, tmp_path, Pace.LOCKSTEP)
    err = caught.value
    assert err.experiment == "coastdown"
    assert err.outcome.label == "aborted (limit)" and err.outcome.safe_state
    assert "shaft_speed_rad_s" in err.outcome.detail
    coastdown = tmp_path / "coastdown"
    rows = np.genfromtxt(coastdown / "run.csv", delimiter=",", names=True)
    assert rows.shape[0] == err.outcome.samples
    running = rows[rows["run_state"] == 1]
    assert 20.0 < np.abs(running["omega_meas_l_rad_s"]).max() < 30.0
    assert rows["run_state"][-1] == 0
    assert abs(rows["omega_meas_l_rad_s"][-1]) < 0.05
    # the first experiment completed and is kept too
    assert json.loads((tmp_path / "torque-steps" / "meta.json").read_text())["safe_state"]


def test_identify_on_can_hardware_a_standalone_simulated_bench(tmp_path: Path) -> None:
    """``ddtv sim-bench`` is the combined bench as a CAN node of its own; ``ddtv bench
    identify --backend can`` finds it on the ddtv_unix bus as it would a real bench and
    identifies it within the issue's targets, at 500 Hz on the clock."""
    channel = tmp_path / "bus"
    node = subprocess.Popen(
        [str(DDTV), "sim-bench", "--channel", str(channel), "--bench", "combined"],
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        assert node.stderr is not None
        assert "Ctrl-C ends it" in node.stderr.readline()
        model = tmp_path / "identified.json"
        proc = subprocess.run(
            [
                str(DDTV),
                "bench",
                "identify",
                "--bench",
                "combined",
                "--backend",
                "can",
                "--can-interface",
                INTERFACE,
                "--can-channel",
                str(channel),
                "--runs-dir",
                str(tmp_path / "runs"),
                "--out",
                str(model),
                "--json",
            ],
            capture_output=True,
            text=True,
            timeout=300,
            check=False,
        )
        assert proc.returncode == 0, proc.stderr
        assert "identify: experiment 2/2: coastdown" in proc.stderr
    finally:
        os.kill(node.pid, signal.SIGINT)
        _, left = node.communicate(timeout=30)
    assert node.returncode == 0, left
    # the bench as it was left: drives off, no e-stop needed
    assert "drive status (0, 0), e-stop False" in left
    identified = json.loads(proc.stdout)["identified"]
    # the bench's clock is not the loop's: where its sample falls just before the loop's
    # commands arrive, the command path is a sample longer than the plant's 2 (a real
    # property of this bus, which the controller then compensates); every other value is
    # the plant's within the targets
    check_identified(identified, COMBINED_TRUTH, path_delays=(1,))
    written = load_bench(str(model))  # the same bench, its model section the identified one
    assert written.model is not None and "backend can" in written.model.source
    assert written.model.left.inertia_kg_m2 == pytest.approx(
        identified["left"]["inertia_kg_m2"]["value"]
    )
    assert written.nonideal == load_bench("combined").nonideal
    # each experiment's run directory: safe state reached, a CAN log python-can reads
    (runs,) = (tmp_path / "runs").iterdir()
    for name in ("torque-steps", "coastdown"):
        meta = json.loads((runs / name / "meta.json").read_text())
        assert meta["status"] == "completed" and meta["safe_state"] is True
        assert meta["backend"]["backend"] == "can"
        with can.LogReader(str(runs / name / "can.blf")) as reader:
            first = next(iter(reader))
        assert codec.decode(first.arbitration_id, bytes(first.data))[0]


# --- the verification's runs on the loop --------------------------------------------------


def ddtv_verify(*args: str, timeout_s: float = 600.0) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [str(DDTV), "bench", "verify", *args, "--json"],
        capture_output=True,
        text=True,
        timeout=timeout_s,
        check=False,
    )


def test_verify_through_the_loop_passes_on_the_paper_bench(tmp_path: Path) -> None:
    """Every check as runs of the 500 Hz loop over the bus (lockstep), the simulated bench
    at rest before each run as a real one is: the runs that start at speed spin it up first.
    Every check passes, as in the batch verification, and the open-loop experiments measure
    what the batch ones do."""
    proc = ddtv_verify(
        "--bench",
        "paper",
        "--profile",
        "20t",
        "--backend",
        "sim",
        "--pace",
        "lockstep",
        "--runs-dir",
        str(tmp_path / "runs"),
    )
    assert proc.returncode == 0, proc.stderr + proc.stdout
    doc = json.loads(proc.stdout)
    assert doc["passed"] and "stopped" not in doc
    batch = ddtv_verify("--bench", "paper", "--profile", "20t")
    assert batch.returncode == 0, batch.stderr
    fast = {c["name"]: c for c in json.loads(batch.stdout)["checks"]}
    assert [c["name"] for c in doc["checks"]] == list(fast)
    for check in doc["checks"]:
        assert check["passed"], check
        assert "loop:" not in check["detail"]  # lockstep has no deadlines to keep
        if "response" in check["name"] or "parasitic" in check["name"]:
            assert check["measured"] == pytest.approx(fast[check["name"]]["measured"], rel=1e-6)
    # one run directory per run; a run from 45 km/h began with its spin-up
    assert len(doc["runs"]) == 3 + 1 + 6 + 1 + 2 + 1 + 1
    braking = Path(doc["runs"][7])  # the first braking inertia run: from 45 km/h
    rows = np.genfromtxt(braking / "run.csv", delimiter=",", names=True)
    spin = rows["run_state"] == 5
    assert spin[0] and spin.sum() > 0 and (rows["t_s"][spin] < 0).all()
    assert json.loads((braking / "meta.json").read_text())["safe_state"] is True


def test_a_run_that_does_not_complete_stops_the_verification(tmp_path: Path) -> None:
    """Dynamometers rated 1000 N m cannot spin the bench up to the daily check's 35 km/h in
    time: its run stops before its cycle, and the verification with it (exit 4: aborted,
    the bench safe), the check not measured, saying why."""
    weak = load_bench("paper").model_dump(mode="json")
    weak["dynamometer"]["torque_limit_nm"] = 1000.0
    path = tmp_path / "weak.json"
    path.write_text(json.dumps(weak))
    proc = ddtv_verify(
        "--bench",
        str(path),
        "--profile",
        "20t",
        "--daily",
        "--backend",
        "sim",
        "--pace",
        "lockstep",
        "--runs-dir",
        str(tmp_path / "runs"),
    )
    assert proc.returncode == 4, proc.stderr + proc.stdout
    doc = json.loads(proc.stdout)
    assert doc["passed"] is False and doc["safe_state"] is True
    assert "spin-up did not reach the start speed" in doc["stopped"]
    (check,) = doc["checks"]
    assert check["passed"] is False and check["detail"].startswith("not measured: run 01-")


def test_verify_on_can_hardware_a_standalone_simulated_bench(tmp_path: Path) -> None:
    """The daily check over ``--backend can`` against ``ddtv sim-bench`` (at rest, 500 Hz on
    the clock): its run spins the bench up to 35 km/h, coasts, stops, and the check
    passes; the bench is left at rest with its drives off."""
    channel = tmp_path / "bus"
    node = subprocess.Popen(
        [str(DDTV), "sim-bench", "--channel", str(channel), "--bench", "paper"],
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        assert node.stderr is not None
        assert "Ctrl-C ends it" in node.stderr.readline()
        proc = ddtv_verify(
            "--bench",
            "paper",
            "--profile",
            "30t",
            "--daily",
            "--backend",
            "can",
            "--can-interface",
            INTERFACE,
            "--can-channel",
            str(channel),
            "--runs-dir",
            str(tmp_path / "runs"),
            timeout_s=300.0,
        )
    finally:
        os.kill(node.pid, signal.SIGINT)
        _, left = node.communicate(timeout=30)
    assert proc.returncode == 0, proc.stderr + proc.stdout
    assert "verify: check 1/1: daily" in proc.stderr
    (check,) = json.loads(proc.stdout)["checks"]
    assert check["passed"] and 0.0 <= check["measured"] <= 1.0, check
    assert node.returncode == 0, left
    assert "drive status (0, 0), e-stop False" in left
    (run,) = json.loads(proc.stdout)["runs"]
    rows = np.genfromtxt(Path(run) / "run.csv", delimiter=",", names=True)
    # the check says how its run's loop kept time: one tick a recorded row, spin-up included
    stats = json.loads((Path(run) / "loop_stats.json").read_text())
    assert stats["ticks"] == rows.size, (stats["ticks"], rows.size)
    assert check["detail"].endswith(f"; loop: {stats['overruns']} overruns in {rows.size} ticks")
    assert rows["run_state"][0] == 5 and rows["omega_meas_l_rad_s"][0] == pytest.approx(0, abs=0.01)
    # the drives' own speeds, the independent reference, are recorded beside the sensors'
    running = rows["run_state"] == 1
    assert (
        np.abs(rows["omega_drive_l_rad_s"][running] - rows["omega_meas_l_rad_s"][running]).max()
        < 0.01
    )
