"""The ``sim`` backend: :class:`CanBackend` on a bus to the simulated bench's own process.

The simulated drives, sensors and vehicle drive (:mod:`controller.hw.sim_node`) run in a
process of their own, as real hardware is its own node, and exchange the bench's CAN frames
with the loop over a bus of Unix-domain sockets in a private directory
(:mod:`controller.hw.unixbus`: nothing leaves the machine).

In the worker's process, :meth:`SimBackend.prepare` starts the simulated bench for a run;
the copy in the loop's process only opens the bus. :meth:`SimBackend.open` in a process
that did not prepare does both (a bench on a desk: tests, ``bench identify``).
"""

from __future__ import annotations

import contextlib
import dataclasses
import logging
import os
import shutil
import tempfile
from multiprocessing.connection import Connection
from pathlib import Path
from typing import Any

from controller.hw.can_backend import CanBackend
from controller.hw.can_port import CanLog
from controller.hw.interface import Readings, RunSetup
from controller.hw.sim_node import SIM_PRIORITY, Faults, NodeConfig, NodeSnapshot
from controller.hw.sim_process import node_main
from controller.hw.unixbus import INTERFACE
from controller.procs import process_context
from controller.vocabulary import Pace

__all__ = ["SIM_PRIORITY", "Faults", "NodeSnapshot", "SimBackend"]

log = logging.getLogger("ddtv.sim")

NODE_START_TIMEOUT_S = 30.0
"""The simulated bench's process must say ready within this (a cold start imports numba)."""
NODE_STOP_TIMEOUT_S = 5.0


class SimBackend(CanBackend):
    """``sim``: the simulated bench in its own process, over a bus of Unix sockets.

    Options: ``pace`` (``realtime``, ``lockstep`` or ``fast``; at ``fast`` the worker runs
    the batch simulator and the bus is not used), ``log_path``, ``watchdog_s`` (the drives'
    command timeout; default: the bench's safety.drive_watchdog_s), ``faults``
    (:class:`Faults`), ``start_at_rest`` (the simulated bench starts at rest whatever the
    run's start speed, as a real one does: the loop spins it up first,
    :mod:`controller.rt.spinup`; default: it starts at the run's start speed). Any other
    option is an error.
    """

    name = "sim"
    paces = (Pace.REALTIME, Pace.LOCKSTEP, Pace.FAST)

    def __init__(
        self,
        *,
        pace: Pace | str = Pace.REALTIME,
        log_path: Path | None = None,
        watchdog_s: float | None = None,
        faults: Faults | None = None,
        start_at_rest: bool = False,
    ) -> None:
        super().__init__(interface=INTERFACE, pace=pace, log_path=log_path)
        self.config.pop("bitrate", None)
        self.directory: Path | None = None  # the bus: made when the bench is prepared
        self.watchdog_s = watchdog_s
        self.faults = faults or Faults()
        self.start_at_rest = start_at_rest
        self._node: Any = None  # multiprocessing Process, in the process that started it
        self._control: Connection | None = None
        self._prepared = False
        self.final_state: NodeSnapshot | None = None
        """The simulated hardware as its process left it (after :meth:`close`)."""
        self._owner = False  # this copy made the bus directory (and removes it)

    def __getstate__(self) -> dict[str, Any]:
        state = dict(self.__dict__)
        state["_node"] = None  # the node belongs to the process that started it
        state["_control"] = None
        state["_owner"] = False
        return state

    def capabilities(self) -> dict[str, Any]:
        caps = super().capabilities()
        caps["simulated"] = True
        caps["bitrate_bps"] = None
        return caps

    # --- the simulated bench's process ----------------------------------------------------

    def prepare(self, setup: RunSetup) -> None:
        """Start the simulated bench for ``setup`` and wait until it is up."""
        if self._node is not None:
            raise RuntimeError("the simulated bench is already running")
        ctx = process_context()
        self.directory = Path(tempfile.mkdtemp(prefix="ddtv-bus-"))
        self.config["channel"] = str(self.directory)
        if self.start_at_rest:
            setup = dataclasses.replace(
                setup, initial_speed_rad_s=0.0, initial_drive_torque_nm=(0.0, 0.0)
            )
        ours, theirs = ctx.Pipe()
        config = NodeConfig(
            channel=str(self.directory),
            setup=setup,
            watchdog_s=(
                self.watchdog_s
                if self.watchdog_s is not None
                else setup.bench.safety.drive_watchdog_s
            ),
            resolution=self.resolution,
            faults=self.faults,
            owner_pid=os.getpid(),
        )
        node = ctx.Process(target=node_main, args=(config, theirs), name="ddtv-sim-bench")
        node.daemon = True
        node.start()
        theirs.close()
        self._node, self._control = node, ours
        self._owner = True
        if not ours.poll(NODE_START_TIMEOUT_S) or ours.recv() != "ready":
            self._stop_node()
            raise ConnectionError("the simulated bench's process did not start")
        self._prepared = True

    @property
    def node_pid(self) -> int | None:
        """The simulated bench's process id (None when it is not running here)."""
        return int(self._node.pid) if self._node is not None else None

    def snapshot(self) -> NodeSnapshot | None:
        """The simulated hardware's state (its inspection port); None when it is gone."""
        if self._control is None:
            return None
        try:
            self._control.send("snapshot")
            if self._control.poll(2.0):
                snap: NodeSnapshot = self._control.recv()
                return snap
        except (EOFError, OSError):
            pass
        return None

    def bench_lost(self) -> str | None:
        if self._node is None or self._node.exitcode is None:
            return None
        code = int(self._node.exitcode)
        how = f"killed by signal {-code}" if code < 0 else f"exit status {code}"
        return f"the simulated bench's process ended ({how})"

    def _stop_node(self) -> None:
        node, control = self._node, self._control
        self._node = self._control = None
        if node is None:
            return
        if control is not None:
            with contextlib.suppress(OSError, EOFError):
                control.send("stop")
                if control.poll(NODE_STOP_TIMEOUT_S):
                    self.final_state = control.recv()
        node.join(NODE_STOP_TIMEOUT_S)
        if node.is_alive():
            node.terminate()
            node.join(NODE_STOP_TIMEOUT_S)
        if control is not None:
            control.close()

    # --- the loop's side ------------------------------------------------------------------

    def open(self, setup: RunSetup) -> Readings:
        if not self._prepared:
            self.prepare(setup)
        self.bus = self._make_bus()
        if self.log_path is not None and self.frame_sink is None:
            self.can_log = CanLog(self.log_path)
        first = self.read(-1, 1.0)
        if first is None:
            raise ConnectionError("the simulated bench sent nothing")
        return first

    def close(self) -> None:
        super().close()
        if self._node is not None:
            self._stop_node()
        if self._owner and self.directory is not None:
            shutil.rmtree(self.directory, ignore_errors=True)
            self.directory = None
