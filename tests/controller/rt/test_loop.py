"""The loop's kernel on an in-process bench (no bus, no process): what each tick sends, the
rows it records, the phase changes it makes and the events it tells."""

from __future__ import annotations

import multiprocessing
from collections.abc import Callable, Iterator
from multiprocessing.connection import Connection
from typing import Any

import numpy as np
import pytest

from controller.clock.pacer import PacingFast, Tick
from controller.data.bench import BenchConfig
from controller.data.profile import VehicleProfile
from controller.hw.interface import DRIVE_OFF, DRIVE_RUNNING, BenchBackend, Readings, RunSetup
from controller.rt.loop import ControlLoop, LoopResult
from controller.rt.pacing import (
    LOCKSTEP_ESTOP_WAIT_S,
    LOCKSTEP_FEEDBACK_TIMEOUT_S,
    LockstepPace,
)
from controller.rt.ring import RowRing
from controller.rt.rows import RING_COL, RING_COLUMNS
from controller.vocabulary import Pace, Phase, RunStateCode
from tests.controller.rt.conftest import part_of

H = 0.002


class Shafts(BenchBackend):
    """Two shafts (J dw/dt = T_d - T_D - B w) whose vehicle drive follows its demand and whose
    drives brake them on an e-stop; every frame the loop sends is kept in :attr:`sent`."""

    name = "shafts"
    paces = (Pace.LOCKSTEP,)

    def __init__(self, bench: BenchConfig, hook: Callable[[int], None] | None = None) -> None:
        self.j, self.b = bench.inertia.total_kg_m2, bench.damping_nm_s_rad
        self.w, self.td, self.dyno = [0.0, 0.0], [0.0, 0.0], [0.0, 0.0]
        self.status = [DRIVE_RUNNING, DRIVE_RUNNING]
        self.demand: tuple[tuple[int, int], tuple[float, float]] = ((0, 0), (0.0, 0.0))
        self.estop = False
        self.hook = hook
        self.sent: list[tuple[Any, ...]] = []
        self.waits: list[tuple[int, float]] = []

    @property
    def resolution(self) -> tuple[float, float, float, float]:
        return (0.5, 0.001, 1.0, 0.01)

    def capabilities(self) -> dict[str, Any]:
        return {}

    def bring_to_safe_state(self, timeout_s: float) -> bool:
        return True

    def readings(self) -> Readings:
        return Readings(
            0,
            (self.td[0], self.td[1]),
            (self.w[0], self.w[1]),
            (self.dyno[0], self.dyno[1]),
            (self.w[0], self.w[1]),
            (self.status[0], self.status[1]),
        )

    def open(self, setup: RunSetup) -> Readings:
        return self.readings()

    def read(self, k: int, timeout_s: float) -> Readings | None:
        self.waits.append((k, timeout_s))
        if self.hook is not None:
            self.hook(k)
        return self.readings()

    def latest(self) -> Readings | None:
        return self.readings()

    def send_demand(self, k: int, mode: tuple[int, int], value: tuple[float, float]) -> None:
        self.demand = (mode, value)

    def send_command(self, k: int, torque_nm: tuple[float, float], enable: bool) -> None:
        self.sent.append(("command", k, torque_nm, enable))

    def send_estop(self) -> None:
        self.estop = True

    def heartbeat(self, run_state: int) -> None:
        pass

    def send_tick(
        self,
        k: int,
        torque_nm: tuple[float, float],
        enable: bool,
        next_mode: tuple[int, int],
        next_value: tuple[float, float],
        run_state: int | None,
        estop: bool,
        vehicle: tuple[float, float, float, float] | None = None,
    ) -> None:
        self.sent.append(("tick", k, torque_nm, enable, run_state, estop))
        self.estop = self.estop or estop
        for i in (0, 1):
            mode, value = self.demand[0][i], self.demand[1][i]
            self.td[i] = 3000.0 * (value - self.w[i]) if mode == 1 else 0.0
            if self.estop or not enable:
                self.status[i], self.dyno[i] = DRIVE_OFF, 0.5 * self.dyno[i]
                if self.estop:
                    self.w[i] = 0.0 if abs(self.w[i]) < 0.01 else 0.97 * self.w[i]
                    continue
            else:
                self.status[i], self.dyno[i] = DRIVE_RUNNING, torque_nm[i]
            self.w[i] += H * (self.td[i] - self.dyno[i] - self.b * self.w[i]) / self.j
            if not enable and abs(self.w[i]) < 0.001:
                self.w[i] = 0.0
        self.demand = (next_mode, next_value)

    def close(self) -> None:
        pass


@pytest.fixture
def ring() -> Iterator[RowRing]:
    ring = RowRing.create(20_000, len(RING_COLUMNS))
    yield ring
    ring.close()
    ring.unlink()


def run(
    profile: VehicleProfile,
    bench: BenchConfig,
    ring: RowRing,
    seconds: float,
    request: tuple[int, tuple[str, str, str]] | None = None,
) -> tuple[LoopResult, Shafts, np.ndarray, list[Any]]:
    ours, theirs = multiprocessing.Pipe()

    def hook(k: int) -> None:
        if request is not None and k == request[0]:
            ours.send(request[1])

    shafts = Shafts(bench, hook)
    loop = ControlLoop(
        shafts, profile, bench, part_of("straight", seconds), "speed-tracking",
        Pace.LOCKSTEP, ring, theirs,
    )  # fmt: skip
    result = loop.run(shafts.open(RunSetup(profile, bench, 0.0, (0.0, 0.0), False, Pace.LOCKSTEP)))
    return result, shafts, ring.take(), _events(ours)


def _events(conn: Connection) -> list[Any]:
    out = []
    while conn.poll():
        out.append(conn.recv())
    return out


def test_a_completed_run_stops_settles_and_is_safe(
    profile_30t: VehicleProfile, paper_bench: BenchConfig, ring: RowRing
) -> None:
    result, shafts, rows, events = run(profile_30t, paper_bench, ring, 1.0)
    assert (result.phase, result.reason, result.detail, result.safe) == (
        Phase.SAFE,
        None,
        "cycle complete",
        True,
    )
    # the stop is told; settling and the safe state are the run's own progress: not told
    assert [(e[1], e[2]["phase"]) for e in events] == [("state", "stopping")]
    ticks = [s for s in shafts.sent if s[0] == "tick"]
    assert len(ticks) == rows.shape[0] == result.ticks
    # the rows hold, by name, what each tick sent
    for name, side in (("T_D_cmd_l_Nm", 0), ("T_D_cmd_r_Nm", 1)):
        np.testing.assert_array_equal(rows[:, RING_COL[name]], [t[2][side] for t in ticks])
    np.testing.assert_array_equal(rows[:, RING_COL["k"]], np.arange(rows.shape[0]))
    # the cycle ends at rest: the stop's first tick finds the shafts there and turns the
    # torque off in that tick already (settling's command), and it stays off
    enabled = [t[3] for t in ticks]
    first_off = enabled.index(False)
    assert not any(enabled[first_off:])
    state = rows[:, RING_COL["run_state"]]
    assert first_off == int(np.argmax(state == RunStateCode.STOPPING)) == 501
    assert state[-1] == RunStateCode.IDLE
    assert first_off + 25 <= rows.shape[0]  # settled: 25 ticks of torque off at rest
    # heartbeats every 5th tick with the phase's state; no e-stop frame
    assert all((t[4] is not None) == (t[1] % 5 == 0) for t in ticks)
    assert not any(t[5] for t in ticks)
    # lockstep waits for each sample's frames while it controls the shafts (running and
    # stopping), briefly with the torque off (settling)
    waits = dict(shafts.waits)
    assert {waits[k] for k in range(first_off + 1)} == {LOCKSTEP_FEEDBACK_TIMEOUT_S}
    assert {waits[k] for k in range(first_off + 1, len(ticks))} == {LOCKSTEP_ESTOP_WAIT_S}


def test_an_estop_whose_bench_is_gone_is_safe_at_once(
    profile_30t: VehicleProfile, paper_bench: BenchConfig, ring: RowRing
) -> None:
    request = (200, ("bench-lost", "fault", "the bench died"))
    result, shafts, rows, events = run(profile_30t, paper_bench, ring, 1.0, request)
    assert result.safe and result.reason == "fault"
    assert result.detail == "the bench died; the bench is gone: its drives are without power"
    assert [(e[1], e[2]["phase"]) for e in events] == [("state", "estop")]
    last = shafts.sent[-1]
    # taken at tick 201, safe in that tick: torque off, no e-stop frame (nothing to brake)
    assert last[:2] == ("tick", 201) and last[2:4] == ((0.0, 0.0), False) and not last[5]
    assert rows[-1, RING_COL["run_state"]] == RunStateCode.IDLE


def test_an_estop_brakes_with_the_drives_then_settles(
    profile_30t: VehicleProfile, paper_bench: BenchConfig, ring: RowRing
) -> None:
    request = (300, ("estop", "e-stop", "emergency stop"))
    result, shafts, rows, events = run(profile_30t, paper_bench, ring, 2.0, request)
    assert result.safe and result.reason == "e-stop" and result.detail == "emergency stop"
    assert [(e[1], e[2]["phase"]) for e in events] == [("state", "estop")]
    ticks = [s for s in shafts.sent if s[0] == "tick"]
    estop = [t for t in ticks if t[5]]
    assert estop[0][1] == 301  # from the tick the request is taken
    assert all(t[2] == (0.0, 0.0) and not t[3] for t in estop)
    state = rows[:, RING_COL["run_state"]]
    assert (state[301 : 301 + len(estop)] == RunStateCode.ESTOP).all()
    assert state[-1] == RunStateCode.IDLE
    # in the e-stop the sensors may be silent: a short wait for them
    assert (302, LOCKSTEP_ESTOP_WAIT_S) in shafts.waits


class LateTicks(PacingFast):
    """Unpaced ticks, except that the deadlines in :attr:`late` (tick index: deadlines
    skipped before it) were missed, as the realtime pacer reports them."""

    def __init__(self, period_s: float, late: dict[int, int]) -> None:
        super().__init__(period_s)
        self.late = late
        self.index = 0

    def wait(self) -> Tick:
        tick = super().wait()
        self.index += 1
        skipped = self.late.get(self.index, 0)
        return Tick(tick.index, 0, 0, 0, self.period_s, skipped > 0, skipped)


def test_rows_after_skipped_deadlines_keep_the_bench_clock(
    profile_30t: VehicleProfile, paper_bench: BenchConfig, ring: RowRing
) -> None:
    """Deadlines skipped in the cycle push its later rows' ``t_s`` on by a period each
    (the bench's time went on); a skip at or before the first sample does not: the cycle's
    clock starts there. ``k`` still counts the rows."""
    pace = LockstepPace(paper_bench)
    pacer = LateTicks(H, {1: 4, 101: 2, 301: 3})
    pace.pacer = lambda: pacer  # type: ignore[method-assign]
    _ours, theirs = multiprocessing.Pipe()
    shafts = Shafts(paper_bench)
    loop = ControlLoop(
        shafts, profile_30t, paper_bench, part_of("straight", 1.0), "speed-tracking",
        Pace.LOCKSTEP, ring, theirs,
    )  # fmt: skip
    loop._pace = pace
    loop.run(shafts.open(RunSetup(profile_30t, paper_bench, 0.0, (0.0, 0.0), False, Pace.LOCKSTEP)))
    rows = ring.take()
    k, t_s = rows[:, RING_COL["k"]], rows[:, RING_COL["t_s"]]
    np.testing.assert_array_equal(k, np.arange(rows.shape[0]))
    late = np.where(k >= 100, 2, 0) + np.where(k >= 300, 3, 0)
    np.testing.assert_allclose(t_s, (k + late) * H, rtol=0, atol=1e-12)
