"""Every stop path ends in the safe state, and the data up to the fault is kept.

Safe state: driver demand zero, both shafts at rest, dynamometer torque off. The simulated
bench's own state is checked, not only what the worker believes.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from controller.control.step import controller_step as real_step
from controller.data.bench import BenchConfig
from controller.data.builtin import load_bench
from controller.data.cycle import validate_cycle
from controller.data.profile import VehicleProfile
from controller.data.signals import DEMAND_ZERO
from controller.hw.interface import DRIVE_OFF, DRIVE_WATCHDOG
from controller.hw.sim_backend import Faults, SimBackend
from controller.rt import commands as commands_module
from controller.rt.engine import Outcome, RunEngine
from controller.vocabulary import Pace
from tests.controller.rt.conftest import K_COL, part_of
from tests.helpers import bench_with

DDTV = Path(sys.executable).with_name("ddtv")


def assert_safe(backend: SimBackend, outcome: Outcome, out_dir: Path) -> np.ndarray:
    hw = backend.final_state  # the simulated bench's own state, as its process ended
    assert outcome.safe_state
    assert hw is not None
    assert np.all(np.abs(hw.omega_rad_s) < 0.06), hw.omega_rad_s
    assert np.all(np.abs(hw.dyno_torque_nm) < 1.0), hw.dyno_torque_nm
    assert all(m == DEMAND_ZERO for m in hw.mode)
    assert all(s == DRIVE_OFF for s in hw.status)
    rows = np.genfromtxt(out_dir / "run.csv", delimiter=",", names=True)
    assert rows.shape[0] == outcome.samples  # every sample up to the end is on disk
    meta = json.loads((out_dir / "meta.json").read_text())
    assert meta["status"] == outcome.label
    return rows


def run(
    tmp_path: Path,
    profile: VehicleProfile,
    bench: BenchConfig,
    seconds: float = 6.0,
    faults: Faults | None = None,
    at_row: int | None = None,
    action: str = "",
    pace: str = "lockstep",
    loop_in: str = "process",
) -> tuple[SimBackend, Outcome, RunEngine]:
    backend = SimBackend(pace=pace, faults=faults)
    holder: dict[str, Any] = {}

    def on_rows(rows: np.ndarray) -> None:
        if at_row is not None and rows[-1, K_COL] >= at_row and not holder.get("done"):
            holder["done"] = True
            getattr(holder["engine"], action)()

    engine = RunEngine(
        backend,
        profile,
        bench,
        part_of("straight", seconds),
        tmp_path,
        pace=pace,
        on_rows=on_rows,
        loop_in=loop_in,
    )
    holder["engine"] = engine
    return backend, engine.run(), engine


def test_completed_run_ends_at_rest(
    tmp_path: Path, profile_30t: VehicleProfile, paper_bench: BenchConfig
) -> None:
    backend, outcome, _ = run(tmp_path, profile_30t, paper_bench, seconds=8.0)
    assert outcome.label == "completed"
    assert_safe(backend, outcome, tmp_path)


def test_the_stop_after_a_heavy_braking_replay_stays_within_the_slope_limit(
    tmp_path: Path, profile_30t: VehicleProfile
) -> None:
    """A replay that ends braking with 9 kN m per side (the inertia check's hardest rate):
    the controlled stop after it turns the dynamometers from about -5.4 kN m (driving) to
    braking, more than the default 5e6 N m/s e-stop slope allows in one sample; the stop's
    command ramps over (at most half that slope), so the run completes at rest."""
    bench = load_bench("combined")
    n = 3 * 500 + 1
    cycle = validate_cycle(
        "braking",
        {
            "t_s": np.arange(n) / 500.0,
            "slope_deg": np.zeros(n),
            "T_d_l_Nm": np.full(n, -9000.0),
            "T_d_r_Nm": np.full(n, -9000.0),
        },
        500.0,
    )
    backend = SimBackend(pace=Pace.LOCKSTEP)
    outcome = RunEngine(
        backend,
        profile_30t,
        bench,
        cycle,
        tmp_path,
        pace=Pace.LOCKSTEP,
        initial_speed_kmh=45.0,
    ).run()
    assert outcome.label == "completed", outcome.detail
    rows = assert_safe(backend, outcome, tmp_path)
    step = np.abs(np.diff(rows["T_D_cmd_l_Nm"])).max()
    assert 4000.0 < step <= 0.5 * 5e6 / 500.0 + 0.01


def test_operator_stop(
    tmp_path: Path, profile_30t: VehicleProfile, paper_bench: BenchConfig
) -> None:
    backend, outcome, _ = run(
        tmp_path, profile_30t, paper_bench, seconds=10.0, at_row=2500, action="request_stop"
    )
    assert outcome.label == "aborted (operator)"
    rows = assert_safe(backend, outcome, tmp_path)
    assert 2500 <= outcome.cycle_samples < 5001
    stopping = rows["run_state"] == 2
    assert stopping.any() and rows["k"][stopping][0] == outcome.cycle_samples


def test_estop_from_the_server_or_api(
    tmp_path: Path, profile_30t: VehicleProfile, paper_bench: BenchConfig
) -> None:
    backend, outcome, _ = run(
        tmp_path, profile_30t, paper_bench, seconds=10.0, at_row=3000, action="request_estop"
    )
    assert outcome.label == "aborted (e-stop)"
    rows = assert_safe(backend, outcome, tmp_path)
    assert (rows["run_state"] == 3).any()
    # the drives braked on their own: commands were zero and disabled during the e-stop
    assert np.all(rows["T_D_cmd_l_Nm"][rows["run_state"] == 3] == 0)


def test_estop_from_the_command_line(
    tmp_path: Path, profile_30t: VehicleProfile, paper_bench: BenchConfig
) -> None:
    backend = SimBackend(pace="lockstep")

    def on_rows(rows: np.ndarray) -> None:
        # early, on a long cycle: the command's process may take seconds to start on a
        # loaded machine, and the run must still be going when it arrives
        if rows[-1, K_COL] >= 200 and not (tmp_path / "ESTOP").exists():
            out = subprocess.run(
                [str(DDTV), "controller", "estop", str(tmp_path)],
                capture_output=True,
                text=True,
                check=False,
            )
            assert out.returncode == 0, out.stderr

    outcome = RunEngine(
        backend,
        profile_30t,
        paper_bench,
        part_of("straight", 40.0),
        tmp_path,
        pace="lockstep",
        on_rows=on_rows,
    ).run()
    assert outcome.label == "aborted (e-stop)"
    assert "command line" in outcome.detail
    assert_safe(backend, outcome, tmp_path)


def test_estop_from_a_signal(tmp_path: Path) -> None:
    """A standalone real-time run: SIGINT e-stops it; exit status 4; the record says why."""
    params = tmp_path.parent / f"{tmp_path.name}-bench.json"
    params.write_text(load_bench("paper").model_dump_json())  # its default safety settings
    proc = subprocess.Popen(
        [
            str(DDTV),
            "controller",
            "run",
            "--bench",
            "sim",
            "--profile",
            "30t",
            "--cycle",
            "straight",
            "--bench-params",
            str(params),
            "--out",
            str(tmp_path),
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline:  # wait until the run is writing
        rows = tmp_path / "run.csv"
        if rows.exists() and rows.stat().st_size > 100_000:
            break
        time.sleep(0.1)
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 4, err
    meta = json.loads((tmp_path / "meta.json").read_text())
    assert meta["status"] == "aborted (e-stop)" and meta["safe_state"] is True
    assert "SIGINT" in meta["detail"]
    assert "aborted (e-stop)" in out


@pytest.mark.parametrize(
    ("level", "label"), [("stop", "aborted (limit)"), ("estop", "aborted (limit)")]
)
def test_limit_violation(
    tmp_path: Path, profile_30t: VehicleProfile, paper_bench: BenchConfig, level: str, label: str
) -> None:
    # the straight cycle passes 15 km/h (14.6 rad/s) at about 5 s
    bench = bench_with(
        paper_bench,
        limits={
            **paper_bench.limits.model_dump(),
            "shaft_speed_rad_s": {"warn": 10.0, level: 12.0},
        },
    )
    backend, outcome, engine = run(tmp_path, profile_30t, bench, seconds=12.0)
    assert outcome.label == label
    assert "shaft_speed_rad_s" in outcome.detail
    assert any(a["level"] == "warn" for a in engine.alarms)
    assert any(a["level"] == level for a in engine.alarms)
    assert_safe(backend, outcome, tmp_path)


def test_lost_can_feedback(
    tmp_path: Path, profile_30t: VehicleProfile, paper_bench: BenchConfig
) -> None:
    backend, outcome, _ = run(
        tmp_path, profile_30t, paper_bench, seconds=10.0, faults=Faults(silence_sensors_at=2500)
    )
    assert outcome.label == "aborted (fault)"
    assert "lost CAN feedback" in outcome.detail
    rows = assert_safe(backend, outcome, tmp_path)
    assert outcome.cycle_samples == 2500  # everything measured before the fault is kept
    assert np.isfinite(rows["omega_meas_l_rad_s"][:2500]).all()


def test_exception_in_the_loop(
    tmp_path: Path,
    profile_30t: VehicleProfile,
    paper_bench: BenchConfig,
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    calls = {"n": 0}

    def failing_step(*args: Any) -> tuple[float, float]:
        calls["n"] += 1
        if calls["n"] == 1500:
            raise RuntimeError("injected fault")
        return real_step(*args)

    # the loop in a thread of this process, so the injected step is the one it calls
    monkeypatch.setattr(commands_module, "controller_step", failing_step)
    backend, outcome, _ = run(tmp_path, profile_30t, paper_bench, seconds=6.0, loop_in="thread")
    assert outcome.label == "aborted (fault)"
    assert "injected fault" in outcome.detail
    rows = assert_safe(backend, outcome, tmp_path)
    assert rows.shape[0] >= 1499


def test_loop_overrun_burst(
    tmp_path: Path,
    profile_30t: VehicleProfile,
    paper_bench: BenchConfig,
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    calls = {"n": 0}

    def slow_step(*args: Any) -> tuple[float, float]:
        calls["n"] += 1
        if calls["n"] > 300:
            time.sleep(0.003)  # longer than the 2 ms period
        return real_step(*args)

    monkeypatch.setattr(commands_module, "controller_step", slow_step)
    bench = bench_with(
        paper_bench,
        safety={**paper_bench.safety.model_dump(), "overrun_limit": 20, "overrun_window": 100},
    )
    backend, outcome, _ = run(
        tmp_path, profile_30t, bench, seconds=6.0, pace="realtime", loop_in="thread"
    )
    assert outcome.label == "aborted (fault)"
    assert "overrun" in outcome.detail
    assert_safe(backend, outcome, tmp_path)
    stats = json.loads((tmp_path / "loop_stats.json").read_text())
    assert stats["overruns"] > 20


def test_simulated_drive_watchdog_turns_torque_off(
    profile_30t: VehicleProfile, paper_bench: BenchConfig
) -> None:
    """Like a real drive: no valid command within its timeout means torque off."""
    from controller.hw.interface import RunSetup

    backend = SimBackend(pace=Pace.REALTIME, watchdog_s=0.05)
    setup = RunSetup(profile_30t, paper_bench, 10.0, (3000.0, 3000.0), False, Pace.REALTIME)
    backend.open(setup)
    try:
        for k in range(100):  # 0.2 s of valid commands: the drive follows them
            backend.send_command(k, (2000.0, 2000.0), True)
            time.sleep(0.002)
        r = backend.read(0, 0.1)
        assert r is not None and all(s != DRIVE_WATCHDOG for s in r.drive_status)
        hw = backend.snapshot()
        assert hw is not None and hw.dyno_torque_nm[0] == pytest.approx(2000.0, abs=50)
        time.sleep(0.3)  # silence: the watchdog trips
        backend.latest()  # what waited in the receive queue while nobody read (10 frames)
        time.sleep(0.02)
        r = backend.latest()
        assert r is not None and all(s == DRIVE_WATCHDOG for s in r.drive_status)
        hw = backend.snapshot()
        assert hw is not None and abs(hw.dyno_torque_nm[0]) < 1.0
    finally:
        backend.close()


def test_run_file_is_flushed_while_running(
    tmp_path: Path, profile_30t: VehicleProfile, paper_bench: BenchConfig
) -> None:
    """A crash loses at most the last second: the file grows while the run goes."""
    sizes: list[int] = []

    def on_rows(rows: np.ndarray) -> None:
        if rows[-1, K_COL] % 500 < 50:  # about once a second: what is on disk now
            sizes.append((tmp_path / "run.csv").read_text().count("\n") - 1)

    backend = SimBackend(pace="realtime")
    RunEngine(
        backend,
        profile_30t,
        paper_bench,
        part_of("straight", 3.0),
        tmp_path,
        pace="realtime",
        on_rows=on_rows,
    ).run()
    assert sizes and max(sizes) > 500
    assert os.path.getsize(tmp_path / "run.csv") > 0
