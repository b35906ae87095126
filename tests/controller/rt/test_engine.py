"""A run over the bus (and in batch): same numbers as the batch simulator, and its records."""

from __future__ import annotations

import json
import time
from pathlib import Path

import can
import numpy as np
import pytest

from controller.analysis.summary import summarise
from controller.data.bench import BenchConfig
from controller.data.builtin import load_bench, load_profile
from controller.data.profile import VehicleProfile
from controller.data.rundata import COL, RUN_FILE_COLUMNS
from controller.hw import codec
from controller.hw.interface import Readings, RunSetup
from controller.hw.sim_backend import SimBackend
from controller.rt.engine import RunEngine
from controller.sim import simulate
from controller.vocabulary import Pace
from tests.controller.rt.conftest import part_of


@pytest.mark.parametrize("pace", [Pace.LOCKSTEP, Pace.FAST])
@pytest.mark.parametrize("bench_name", ["paper", "combined"])
def test_lockstep_and_fast_runs_equal_the_batch_simulation(
    tmp_path: Path, bench_name: str, pace: Pace
) -> None:
    """Same code, same numbers: the worker's run over the bus (lockstep, the loop's process
    and the simulated bench's process exchanging CAN frames) and its batch run (fast) both
    give the batch simulation's mu summary (the batch modelling the CAN signals'
    resolution), sample for sample; so lockstep and fast give the same summary."""
    profile, bench = load_profile("30t"), load_bench(bench_name)
    cycle = part_of("slopes", 16.0)  # includes the 4 -> 8 deg step at 15 s
    backend = SimBackend(pace=pace)
    outcome = RunEngine(backend, profile, bench, cycle, tmp_path, pace=pace).run()
    batch = summarise(simulate(profile, bench, cycle, resolution=backend.resolution))
    assert outcome.status == "completed" and outcome.safe_state
    assert outcome.cycle_samples == cycle.n_samples
    for kind in ("raw", "filtered"):
        ours, theirs = outcome.summary["mu"][kind], batch["mu"][kind]
        assert ours["n_included"] == theirs["n_included"]
        assert ours["within_2pct"] == theirs["within_2pct"]
        for key in ("mean_pct", "rms_pct", "max_abs_pct"):
            assert ours[key] == pytest.approx(theirs[key], rel=1e-9, abs=1e-12)


def test_run_directory_holds_the_record(
    tmp_path: Path, profile_30t: VehicleProfile, paper_bench: BenchConfig
) -> None:
    cycle = part_of("straight", 4.0)
    outcome = RunEngine(
        SimBackend(pace=Pace.LOCKSTEP, log_path=tmp_path / "can.blf"),
        profile_30t,
        paper_bench,
        cycle,
        tmp_path,
        pace=Pace.LOCKSTEP,
    ).run()
    rows = np.genfromtxt(tmp_path / "run.csv", delimiter=",", names=True)
    assert list(rows.dtype.names or ()) == list(RUN_FILE_COLUMNS)
    assert rows.shape[0] == outcome.samples
    assert (rows["run_state"][: cycle.n_samples] == 1).all()  # then stopping
    assert (rows["run_state"][cycle.n_samples : -1] == 2).all()
    assert rows["run_state"][-1] == 0  # the safe state: torque off, at rest
    np.testing.assert_array_equal(rows["k"], np.arange(outcome.samples))
    meta = json.loads((tmp_path / "meta.json").read_text())
    assert meta["status"] == "completed" and meta["safe_state"] is True
    assert meta["cycle"]["sha256"] == cycle.sha256
    stats = json.loads((tmp_path / "loop_stats.json").read_text())
    assert stats["ticks"] == outcome.samples and "period_error_p99_us" in stats
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["n_samples"] == cycle.n_samples
    # the CAN log reads back with python-can and decodes with the repository's DBC
    names: set[str] = set()
    with can.LogReader(str(tmp_path / "can.blf")) as reader:
        for i, msg in enumerate(reader):
            names.add(codec.decode(msg.arbitration_id, bytes(msg.data))[0])
            if i > 20_000:
                break
    assert {
        "DynoTorqueCmd_L",
        "DynoTorqueCmd_R",
        "TorqueSensor_L",
        "SpeedSensor_R",
        "DriverDemand_L",
        "DriveFeedback_R",
        "Heartbeat_Ctrl",
    } <= names


def test_realtime_emulates_as_well_as_fast(tmp_path: Path) -> None:
    """How close realtime comes: the same 10 s of Table 2's slopes (combined bench, default
    safety) at 500 Hz on the clock and in batch. Realtime's dt is the true tick time and its
    readings are whatever the sensors last sent, so it is not sample for sample the batch;
    measured here its filtered mu within +-2 % is 100 % with RMS 0.2 % (fast: 100 %, 0.1 %).
    The bound leaves room for a busy machine's late ticks, not for a worse emulation."""
    profile, bench = load_profile("30t"), load_bench("combined")
    cycle = part_of("slopes", 10.0)
    rt = RunEngine(
        SimBackend(pace=Pace.REALTIME), profile, bench, cycle, tmp_path / "rt", pace=Pace.REALTIME
    ).run()
    fast = RunEngine(
        SimBackend(pace=Pace.FAST), profile, bench, cycle, tmp_path / "fast", pace=Pace.FAST
    ).run()
    assert rt.label == fast.label == "completed"
    ours, batch = rt.summary["mu"]["filtered"], fast.summary["mu"]["filtered"]
    assert ours["n_included"] == batch["n_included"] == cycle.n_samples
    assert ours["within_2pct"] >= 0.995 and batch["within_2pct"] >= 0.999
    assert ours["rms_pct"] <= 0.5
    assert abs(ours["mean_pct"] - batch["mean_pct"]) < 0.1


@pytest.mark.parametrize("pace", [Pace.LOCKSTEP, Pace.FAST])
def test_a_turn_over_the_bus_equals_the_batch_simulation(tmp_path: Path, pace: Pace) -> None:
    """A turning cycle at every pace but real time (docs/physics.md §16): the vehicle drive
    gets a target speed per side on ``DriverDemand_L/R``, the controller's coupled reference
    model runs in the loop's process, and the result is the batch simulation's, sample for
    sample (the batch modelling the CAN signals' resolution)."""
    from tests.controller.sim.test_run import turn_cycle

    profile, bench = load_profile("20t"), load_bench("paper")
    cycle = turn_cycle(8.0)
    backend = SimBackend(pace=pace)
    outcome = RunEngine(backend, profile, bench, cycle, tmp_path, pace=pace).run()
    assert outcome.status == "completed" and outcome.safe_state
    batch_chunks: list[np.ndarray] = []
    batch = simulate(profile, bench, cycle, resolution=backend.resolution, sink=batch_chunks.append)
    theirs = summarise(batch)["mu"]["filtered"]
    assert outcome.summary["mu"]["filtered"]["within_2pct"] == theirs["within_2pct"]
    assert outcome.summary["mu"]["filtered"]["rms_pct"] == pytest.approx(
        theirs["rms_pct"], rel=1e-9, abs=1e-12
    )
    run = np.genfromtxt(tmp_path / "run.csv", delimiter=",", names=True)
    k = cycle.n_samples - 1  # the cycle's last sample: the inner (left) track turns slower
    rows = np.vstack(batch_chunks)
    for name in ("omega_meas_l_rad_s", "omega_meas_r_rad_s", "T_d_l_Nm", "T_d_r_Nm"):
        assert run[name][k] == pytest.approx(rows[k, COL[name]], rel=1e-6)
    assert run["omega_meas_l_rad_s"][k] / run["omega_meas_r_rad_s"][k] < 0.9
    assert run["T_d_l_Nm"][k] < 0 < run["T_d_r_Nm"][k]  # the inner side brakes


class SlowStart(SimBackend):
    """The simulated bench with a slow machine's timing: the loop's setup between opening
    the bench and its first tick takes 0.3 s (the waiting bench repeats its readings every
    10 ms meanwhile, more than the loop's receive queue holds), and the loop's thread
    loses its CPU for 50 ms right after its first demand."""

    def open(self, setup: RunSetup) -> Readings:
        first = super().open(setup)
        time.sleep(0.3)
        return first

    def send_demand(self, k: int, mode: tuple[int, int], value: tuple[float, float]) -> None:
        super().send_demand(k, mode, value)
        if k == 0:
            time.sleep(0.05)


def test_a_slow_start_at_lockstep_does_not_lose_the_first_answer(tmp_path: Path) -> None:
    """Seen on a loaded machine: 'lost CAN feedback: no sensor frame for 2009 ms' at sample
    0. The bench's answer to the first demand found the loop's queue full of its repeated
    readings and was dropped; the loop now empties the queue before its first demand."""
    profile, bench = load_profile("20t"), load_bench("paper")
    outcome = RunEngine(
        SlowStart(pace=Pace.LOCKSTEP),
        profile,
        bench,
        part_of("slopes", 1.0),
        tmp_path,
        pace=Pace.LOCKSTEP,
        loop_in="thread",  # the backend above is the loop's own
    ).run()
    assert (outcome.status, outcome.detail) == ("completed", "cycle complete")
    assert outcome.safe_state
