"""The simulated bench's own clock, on an in-process python-can bus: no process, no sleep."""

from __future__ import annotations

import can
import pytest

from controller.clock.pacer import PacingFast, Tick
from controller.data.bench import BenchConfig
from controller.data.profile import VehicleProfile
from controller.hw import sim_node
from controller.hw.interface import RunSetup
from controller.hw.sim_backend import SimBackend
from controller.hw.sim_frames import transmit
from controller.hw.sim_node import NodeConfig, SimBench
from controller.vocabulary import Pace

LATE = {3: 4, 7: 1}
"""Wait number -> deadlines the node's process missed before it."""
WAITS = 10


def test_deadlines_the_node_missed_are_stepped_through_and_only_the_newest_is_sent(
    profile_30t: VehicleProfile, paper_bench: BenchConfig, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Hardware does not pause while its simulator waits for a CPU: after ``s`` skipped
    deadlines the node steps ``1 + s`` samples, and sends only the newest one's sensor
    frames (an older sample's, sent late, would only be stale)."""
    holder: list[SimBench] = []

    class Late(PacingFast):
        waits = 0

        def wait(self) -> Tick:
            tick = super().wait()
            Late.waits += 1
            if Late.waits == WAITS:
                holder[0].running = False
            skipped = LATE.get(Late.waits, 0)
            return Tick(tick.index, 0, 0, 0, self.period_s, skipped > 0, skipped)

    monkeypatch.setattr(sim_node, "Pacer", Late)
    setup = RunSetup(profile_30t, paper_bench, 0.0, (0.0, 0.0), False, Pace.REALTIME)
    config = NodeConfig("ddtv-node-test", setup, 0.1, SimBackend().resolution)
    with (
        can.Bus(interface="virtual", channel="ddtv-node-test") as node_bus,
        can.Bus(interface="virtual", channel="ddtv-node-test") as controller,
    ):
        bench = SimBench(config, node_bus, None)
        holder.append(bench)
        controller.send(can.Message(arbitration_id=0x7FF, data=b"", is_extended_id=False))
        bench.run()
        speed_left = transmit().sensors[0][1].frame_id
        sent = 0
        while (msg := controller.recv(0.0)) is not None:
            sent += msg.arbitration_id == speed_left
    assert bench.j == WAITS + sum(LATE.values())
    # the hello (before sample 0) and one sample's frames per wait, none for skipped ones
    assert sent == 1 + WAITS
