"""The telemetry hub: the server's end of every controller worker's websocket.

It takes the workers' messages (``controller.protocol``), stores the full-rate telemetry
in chunks (``server.db.runstore``) and acknowledges each batch only once it is stored,
keeps the runs' states, sends ``start``, ``stop`` and ``estop`` down, and fans a decimated
stream out to browsers (:mod:`server.fanout`). It never runs the control loop.

Lost links. A bench that drops its connection during a run gets ``lost_link_s`` to come
back; a bench that comes back without the run (a hello or heartbeat after the run's last
``run_state`` that does not name it) gets ``rejoin_grace_s`` to deliver the run's end.
After that the run ends ``aborted`` with reason ``lost link``, keeping every sample stored
until then. If the worker later delivers the rest (it kept its run file), the run's data
are completed and its end is the worker's.

The parts, each depending only on those below it:

* :mod:`server.hub.links`: :class:`Hub`, the worker sessions (one per websocket), the
  e-stop orders' sending, one connection per bench;
* :mod:`server.hub.run_messages`: what the workers say about their runs (taken from the
  run's own bench only), and the supervisor (timed flushes, lost links, failed stores);
* :mod:`server.hub.estop`: the e-stop orders, kept per bench until it confirms;
* :mod:`server.hub.dispatch`: :class:`~server.hub.dispatch.Dispatcher`, ``start`` for each
  idle bench's next queued run, ``stop`` and ``estop``;
* :mod:`server.hub.ingest`: :class:`~server.hub.ingest.Ingest`, the seq/ack bookkeeping of
  one run's telemetry, and :class:`~server.hub.ingest.Ingests`, the runs under way;
* :mod:`server.hub.bench_link`: :class:`~server.hub.bench_link.BenchLink`, one connected
  worker;
* :mod:`server.hub.storage`: :class:`~server.hub.storage.HubStore`, every database read and
  write of the hub.
"""

from server.hub.bench_link import BenchLink
from server.hub.links import Hub
from server.hub.storage import HubStore

__all__ = ["BenchLink", "Hub", "HubStore"]
