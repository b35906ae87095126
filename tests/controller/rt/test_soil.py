"""Soft soil through the run engine: lockstep over the bus equals the batch simulation; at
lockstep and in real time a steady straight run on dry sand holds TERRAIN.md §4's closed
form; a course past the soil's limit ends ``limit`` with the bench in its safe state; the
controller sends ``VehicleState`` at 50 Hz."""

from __future__ import annotations

import math
from pathlib import Path
from typing import cast

import can
import numpy as np
import numpy.typing as npt
import pytest

from controller.analysis.summary import summarise
from controller.data.builtin import load_bench, load_profile
from controller.data.course import parse_course_csv
from controller.data.course_run import course_run
from controller.data.cycle import Cycle
from controller.data.rundata import FILE_COL
from controller.data.terrain import BUILTIN_TERRAINS
from controller.hw.dbc import load_database
from controller.hw.sim_backend import SimBackend
from controller.physics.soil import steady_state
from controller.rt.engine import RunEngine
from controller.sim.run import simulate
from controller.vocabulary import Pace, RunStateCode
from tests.controller.sim.test_course_runs import STEEP

V_KMH = 10.0


def steady_cycle(slope_deg: float, seconds: float) -> Cycle:
    n = round(seconds * 500) + 1
    return Cycle(
        name=f"steady {slope_deg:g} deg",
        t_s=np.arange(n) / 500,
        slope_deg=np.full(n, slope_deg),
        v_target_kmh=np.full(n, V_KMH),
    )


def running_rows(out: Path) -> npt.NDArray[np.float64]:
    rows: npt.NDArray[np.float64] = np.loadtxt(out / "run.csv", delimiter=",", skiprows=1, ndmin=2)
    running: npt.NDArray[np.float64] = rows[rows[:, FILE_COL["run_state"]] == RunStateCode.RUNNING]
    return running


def check_closed_form(rows: npt.NDArray[np.float64], slope_deg: float) -> None:
    closed = steady_state(
        load_profile("20t"), BUILTIN_TERRAINS["dry-sand"], V_KMH / 3.6, math.radians(slope_deg)
    )
    last = rows[-500:]
    for side in "lr":
        slip = float(np.mean(last[:, FILE_COL[f"slip_{side}"]]))
        assert abs(slip - closed.slip) * 100 <= 0.05
        torque = float(np.mean(last[:, FILE_COL[f"T_d_{side}_Nm"]]))
        assert torque == pytest.approx(closed.drive_torque_nm, rel=0.01)
    assert np.all(last[:, FILE_COL["terrain"]] == 1)


def test_lockstep_on_soil_equals_the_batch_simulation_and_the_closed_form(
    tmp_path: Path,
) -> None:
    profile, bench = load_profile("20t"), load_bench("paper")
    cycle = steady_cycle(10.0, 6.0)
    sand = BUILTIN_TERRAINS["dry-sand"]
    backend = SimBackend(pace=Pace.LOCKSTEP, log_path=tmp_path / "can.blf")
    outcome = RunEngine(
        backend, profile, bench, cycle, tmp_path, pace=Pace.LOCKSTEP, terrain=sand
    ).run()
    assert outcome.status == "completed" and outcome.safe_state
    batch = summarise(simulate(profile, bench, cycle, resolution=backend.resolution, terrain=sand))
    for side in ("left", "right"):
        ours = outcome.summary["mu"]["per_side"][side]["filtered"]
        theirs = batch["mu"]["per_side"][side]["filtered"]
        assert ours["within_2pct"] == theirs["within_2pct"]
        assert ours["rms_pct"] == pytest.approx(theirs["rms_pct"], rel=1e-9, abs=1e-12)
    check_closed_form(running_rows(tmp_path), 10.0)
    # VehicleState on the bus, as the run's CAN log has it: 50 Hz, decoded by cantools
    db = load_database()  # cantools' database of bench.dbc
    vehicle = db.get_message_by_name("VehicleState")
    with can.BLFReader(str(tmp_path / "can.blf")) as log:
        frames = [m for m in log if m.arbitration_id == vehicle.frame_id]
    assert len(frames) >= cycle.n_samples // 10 - 1
    decoded = cast(dict[str, float], vehicle.decode(bytes(frames[len(frames) // 2 + 100].data)))
    assert decoded["HullSpeed"] == pytest.approx(V_KMH, abs=0.02)
    assert 0.003 < decoded["SlipL"] < 0.009 and decoded["Distance"] > 1.0


def test_realtime_on_soil_holds_the_closed_form(tmp_path: Path) -> None:
    profile, bench = load_profile("20t"), load_bench("paper")
    outcome = RunEngine(
        SimBackend(pace=Pace.REALTIME),
        profile,
        bench,
        steady_cycle(0.0, 6.0),
        tmp_path,
        pace=Pace.REALTIME,
        terrain=BUILTIN_TERRAINS["dry-sand"],
    ).run()
    assert outcome.status == "completed" and outcome.safe_state, outcome.detail
    check_closed_form(running_rows(tmp_path), 0.0)


@pytest.mark.parametrize("pace", [Pace.FAST, Pace.LOCKSTEP])
def test_a_course_past_the_soils_limit_ends_limit_with_the_bench_safe(
    tmp_path: Path, pace: Pace
) -> None:
    profile = load_profile("20t")
    course = course_run(parse_course_csv("steep", STEEP), profile.drive_wheel_radius_m, 500.0)
    outcome = RunEngine(
        SimBackend(pace=pace),
        profile,
        load_bench("paper"),
        course.cycle,
        tmp_path,
        pace=pace,
        course=course,
    ).run()
    assert outcome.status == "aborted" and outcome.reason == "limit"
    assert outcome.safe_state
    assert "stuck at s = " in outcome.detail and "terrain snow" in outcome.detail
    rows = running_rows(tmp_path)[-2500:]
    assert np.mean(rows[:, FILE_COL["v_vehicle_kmh"]]) < 5.0
    assert np.min(rows[:, FILE_COL["slip_l"]]) > 0.5


def test_a_turn_on_soil_at_lockstep_drives_as_the_batch_simulation(tmp_path: Path) -> None:
    """The driver's sprocket targets in a turn on soil (the braking inner track skids,
    docs/physics.md §18.11) are the batch simulator's: 15 m at 10 km/h on dry sand at
    lockstep over the bus gives the batch run's thrusts and slips over the last second."""
    from tests.controller.sim.test_soil_runs import soil_turn_run

    profile, bench = load_profile("20t"), load_bench("paper")
    batch = soil_turn_run("dry-sand", 15.0, seconds=12.0)
    backend = SimBackend(pace=Pace.LOCKSTEP)
    outcome = RunEngine(
        backend,
        profile,
        bench,
        batch.cycle,
        tmp_path,
        pace=Pace.LOCKSTEP,
        terrain=BUILTIN_TERRAINS["dry-sand"],
    ).run()
    assert outcome.status == "completed" and outcome.safe_state
    rows = running_rows(tmp_path)[-500:]
    for side in "lr":
        ours = float(np.mean(rows[:, FILE_COL[f"thrust_{side}_N"]]))
        theirs = float(np.mean(batch.column(f"thrust_{side}_N")[-500:]))
        assert ours == pytest.approx(theirs, rel=2e-3)
        slip = float(np.mean(rows[:, FILE_COL[f"slip_{side}"]]))
        assert abs(slip - float(np.mean(batch.column(f"slip_{side}")[-500:]))) * 100 < 0.01
