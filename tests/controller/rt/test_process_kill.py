"""A SIGKILL of the loop's process or of the simulated bench's process is a stop path too.

The survivors bring the bench to its safe state (the drives' watchdog turns their torque
off; the worker e-stops the bench over the bus where it is still there), the run ends
``aborted (fault)``, and every row up to the kill is kept. Real processes, real signals,
the bench's default safety settings.
"""

from __future__ import annotations

import json
import os
import signal
from pathlib import Path

import numpy as np

from controller.data.bench import BenchConfig
from controller.data.profile import VehicleProfile
from controller.data.signals import DEMAND_ZERO
from controller.hw.interface import DRIVE_OFF
from controller.hw.sim_backend import SimBackend
from controller.rt.engine import Outcome, RunEngine
from controller.vocabulary import Pace
from tests.controller.rt.conftest import K_COL, part_of

KILL_AT_ROW = 1500  # 3 s into the run


def run_and_kill(
    tmp_path: Path, profile: VehicleProfile, bench: BenchConfig, victim: str
) -> tuple[SimBackend, Outcome, int]:
    backend = SimBackend(pace=Pace.REALTIME)
    killed: dict[str, int] = {}

    def on_rows(rows: np.ndarray) -> None:
        if "at" not in killed and rows[-1, K_COL] >= KILL_AT_ROW:
            pid = engine.loop_pid if victim == "loop" else backend.node_pid
            assert pid is not None and pid != os.getpid()
            killed["at"] = int(rows[-1, K_COL])
            os.kill(pid, signal.SIGKILL)

    engine = RunEngine(
        backend,
        profile,
        bench,
        part_of("straight", 20.0),
        tmp_path,
        pace=Pace.REALTIME,
        on_rows=on_rows,
    )
    outcome = engine.run()
    assert "at" in killed, "the run ended before the kill"
    return backend, outcome, killed["at"]


def test_sigkill_of_the_loop_process(
    tmp_path: Path, profile_30t: VehicleProfile, paper_bench: BenchConfig
) -> None:
    backend, outcome, at = run_and_kill(tmp_path, profile_30t, paper_bench, "loop")
    assert outcome.label == "aborted (fault)"
    assert "the loop's process died (killed by signal 9)" in outcome.detail
    assert "brought to its safe state by the worker" in outcome.detail
    assert outcome.safe_state
    # the simulated bench's own state: both shafts at rest, torque off, zero demand
    hw = backend.final_state
    assert hw is not None
    assert np.all(np.abs(hw.omega_rad_s) < 0.06), hw.omega_rad_s
    assert np.all(np.abs(hw.dyno_torque_nm) < 1.0), hw.dyno_torque_nm
    assert all(m == DEMAND_ZERO for m in hw.mode)
    assert all(s == DRIVE_OFF for s in hw.status)
    assert hw.estop  # the worker's e-stop reached the bench
    # every row up to the kill is in the run file, in order
    rows = np.genfromtxt(tmp_path / "run.csv", delimiter=",", names=True)
    assert rows.shape[0] == outcome.samples >= at + 1
    np.testing.assert_array_equal(rows["k"], np.arange(rows.shape[0]))
    assert np.isfinite(rows["omega_meas_l_rad_s"][:at]).all()
    meta = json.loads((tmp_path / "meta.json").read_text())
    assert meta["status"] == "aborted (fault)" and meta["safe_state"] is True


def test_sigkill_of_the_simulated_bench_process(
    tmp_path: Path, profile_30t: VehicleProfile, paper_bench: BenchConfig
) -> None:
    backend, outcome, at = run_and_kill(tmp_path, profile_30t, paper_bench, "bench")
    assert outcome.label == "aborted (fault)"
    # the loop saw its feedback stop and e-stopped; the worker saw the process end
    assert "lost CAN feedback" in outcome.detail or "process ended" in outcome.detail
    assert "drives are without power" in outcome.detail
    assert outcome.safe_state  # de-energised: no torque can act on the shafts
    assert backend.final_state is None  # nothing left to ask
    rows = np.genfromtxt(tmp_path / "run.csv", delimiter=",", names=True)
    assert rows.shape[0] == outcome.samples >= at + 1
    np.testing.assert_array_equal(rows["k"], np.arange(rows.shape[0]))
    assert np.isfinite(rows["omega_meas_l_rad_s"][:at]).all()
    state = rows["run_state"]
    assert (state[:at] == 1).all()
    # the emulation stopped within a feedback timeout of the kill (``at`` is what the
    # recorder had seen when the kill went out; the loop was a block or two further), then
    # the e-stop until the end
    last_running = int(np.flatnonzero(state == 1)[-1])
    assert last_running - at < 250
    assert (state[last_running + 1 :] != 1).all() and state[-1] == 0
