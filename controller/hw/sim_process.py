"""The simulated bench's process (:class:`~controller.hw.sim_node.SimBench` on a bus of its
own): as the simulated backend's child (:func:`node_main`), or on its own as ``ddtv
sim-bench`` (:func:`serve_standalone`): a bench to address as hardware on a ``ddtv_unix``
bus directory.
"""

from __future__ import annotations

import logging
import signal
from multiprocessing.connection import Connection
from typing import Any

import can

from controller.data.bench import BenchConfig
from controller.data.profile import VehicleProfile
from controller.hw.dbc import can_resolution
from controller.hw.interface import RunSetup
from controller.hw.sim_node import NodeConfig, NodeSnapshot, SimBench
from controller.hw.unixbus import INTERFACE
from controller.vocabulary import Pace

log = logging.getLogger("ddtv.sim")


def serve_standalone(
    channel: str, profile: VehicleProfile, bench: BenchConfig, *, realtime: bool = True
) -> NodeSnapshot:
    """The simulated bench as a node of its own on the ``ddtv_unix`` bus ``channel``, at
    rest, its test object ``profile``'s drive, until SIGINT or SIGTERM; how it was left.
    ``realtime``: SCHED_FIFO where the system allows (logged where not)."""
    setup = RunSetup(profile, bench, 0.0, (0.0, 0.0), False, Pace.REALTIME)
    config = NodeConfig(
        channel=channel,
        setup=setup,
        watchdog_s=bench.safety.drive_watchdog_s,
        resolution=can_resolution(),
    )
    node: SimBench | None = None

    def on_signal(_signum: int, _frame: Any) -> None:
        if node is not None:
            node.running = False

    previous = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    bus = can.Bus(interface=INTERFACE, channel=channel)
    try:
        node = SimBench(config, bus, None)
        if realtime:
            node.take_realtime()
        log.warning("simulated bench %s on %s %s: up", bench.name, INTERFACE, channel)
        node.run()
        return node.snapshot()
    finally:
        bus.shutdown()
        for s, handler in previous.items():
            signal.signal(s, handler)


def node_main(config: NodeConfig, control: Connection) -> None:
    """The simulated bench's process: its bus, its clock, until told to stop."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the worker's to handle

    bench: SimBench | None = None

    def on_term(_signum: int, _frame: Any) -> None:
        if bench is not None:
            bench.running = False

    signal.signal(signal.SIGTERM, on_term)
    bus = can.Bus(interface=INTERFACE, channel=config.channel)
    try:
        bench = SimBench(config, bus, control)
        if config.setup.pace == Pace.REALTIME:
            bench.take_realtime()
        control.send("ready")
        bench.run()
    except BaseException:  # the hardware falls silent; the controller sees it
        log.exception("simulated bench failed")
        raise
    finally:
        bus.shutdown()
