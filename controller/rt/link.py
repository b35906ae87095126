"""The loop's end of its pipe to the worker: requests in (stop, e-stop, bench lost), events
out (phase changes, alarms, the spin-up). The loop only polls it (one ``poll(2)`` a tick)
and never waits on it; a pipe that closed is a worker that is gone.
"""

from __future__ import annotations

import select
from collections.abc import Iterator
from multiprocessing.connection import Connection
from typing import Any

from controller.rt.phases import Trigger
from controller.vocabulary import Reason

Request = tuple[Trigger, Reason, str]
"""A request: its trigger, reason and detail."""


class WorkerLink:
    """The pipe ``conn`` (None: no worker to talk to)."""

    def __init__(self, conn: Connection | None) -> None:
        self.conn = conn
        self._poller = select.poll()
        if conn is not None:
            self._poller.register(conn.fileno(), select.POLLIN | select.POLLHUP)

    def requests(self) -> Iterator[Request]:
        """The requests that arrived since the last call; a closed pipe last, as
        :attr:`Trigger.WORKER_GONE` (after which the link is silent)."""
        conn = self.conn
        if conn is None or not self._poller.poll(0):
            return  # one poll(2) a tick (Connection.poll builds a selector each call)
        try:
            while conn.poll():
                kind, reason, detail = conn.recv()
                yield Trigger(kind), Reason(reason), detail
        except (EOFError, OSError):
            # the worker is gone: nobody records this run any more; bring the bench down
            self.conn = None
            yield Trigger.WORKER_GONE, Reason.FAULT, "the worker's process is gone"

    def send(self, kind: str, data: dict[str, Any]) -> None:
        """An event for the worker (dropped, and the link silent, when the pipe is closed)."""
        if self.conn is not None:
            try:
                self.conn.send(("event", kind, data))
            except (OSError, ValueError):
                self.conn = None
