"""Commands down to the benches: each idle bench's next queued run (``start``), and the
operator's ``stop`` (e-stops are orders of their own: :mod:`server.hub.estop`)."""

from __future__ import annotations

import asyncio
import contextlib
from collections.abc import Iterator, Mapping

from controller.protocol import Stop
from controller.vocabulary import Reason
from server.hub.bench_link import BenchLink
from server.hub.estop import EStopOrders
from server.hub.ingest import Ingest, Ingests
from server.hub.storage import HubStore


class Dispatcher:
    """Starts queued runs on the connected benches ``links`` (bench id -> link) as they
    become idle; the started runs join ``ingests``."""

    def __init__(
        self,
        store: HubStore,
        links: Mapping[int, BenchLink],
        ingests: Ingests,
        orders: EStopOrders,
    ) -> None:
        self.store = store
        self.links = links
        self.ingests = ingests
        self.orders = orders
        self._holds = 0
        self.starting: dict[int, str] = {}
        """bench id -> wire id of a run sent ``start`` and not yet confirmed."""
        self._lock = asyncio.Lock()

    def confirmed(self, bench_id: int, wire_id: str) -> None:
        """The bench answered for ``wire_id`` (its state, data or end): no longer starting."""
        if self.starting.get(bench_id) == wire_id:
            del self.starting[bench_id]

    @contextlib.contextmanager
    def held(self) -> Iterator[None]:
        """No ``start`` goes out while held (an e-stop cancels the queue meanwhile)."""
        self._holds += 1
        try:
            yield
        finally:
            self._holds -= 1

    async def dispatch(self) -> None:
        """Send the oldest queued run of every idle connected bench its ``start``; none
        while held, nor to a bench with an e-stop order it has not confirmed."""
        if self._holds:
            return
        async with self._lock:
            for bench_id, link in list(self.links.items()):
                if (
                    self._holds
                    or link.closed
                    or self.orders.has_pending(bench_id)
                    or bench_id in self.starting
                    or self.ingests.active(bench_id) is not None
                ):
                    continue
                if link.active_wire is not None:
                    continue  # the worker still runs something the server may not know
                start = await asyncio.to_thread(self.store.next_start, bench_id=bench_id)
                if start is None:
                    continue
                msg, run = start
                self.ingests.add(Ingest.of(run))
                self.starting[bench_id] = msg.run_id
                if not await link.send(msg):
                    self.starting.pop(bench_id, None)

    async def stop_run(self, wire_id: str, bench_id: int | None, detail: str) -> bool:
        """Ask the run's bench for a controlled stop; False when it cannot be reached."""
        link = self.links.get(bench_id) if bench_id is not None else None
        if link is None:
            return False
        return await link.send(Stop(run_id=wire_id, reason=Reason.OPERATOR.value, detail=detail))
