"""A connected controller worker: its websocket, and sending it a message."""

from __future__ import annotations

import asyncio
import logging
import time
from dataclasses import dataclass, field
from typing import Protocol

from controller.protocol import Hello, Message, encode

log = logging.getLogger("ddtv.hub")


class BenchSocket(Protocol):
    """What the hub uses of a worker's websocket (a FastAPI ``WebSocket`` is one)."""

    async def receive_text(self) -> str: ...

    async def send_text(self, data: str) -> None: ...

    async def close(self, code: int = 1000, reason: str | None = None) -> None: ...


@dataclass
class BenchLink:
    """A connected worker."""

    bench_id: int
    name: str
    ws: BenchSocket
    hello: Hello
    active_wire: str | None
    """The run the worker says it runs (its hello, then each heartbeat)."""
    token_id: int | None = None
    """The bench token the connection was opened with (revoking it closes the link)."""
    connected_at: float = field(default_factory=time.monotonic)
    last_heard: float = field(default_factory=time.monotonic)
    """When the worker last said anything (monotonic s)."""
    named_at: float = field(default_factory=time.monotonic)
    """When the hub last heard ``active_wire`` (the hello, then each heartbeat; monotonic s)."""
    send_lock: asyncio.Lock = field(default_factory=asyncio.Lock)
    closed: bool = False
    refused: int = 0
    """Messages of this connection the hub did not take."""

    @property
    def version(self) -> int:
        """The protocol version the worker speaks (its ``hello``'s)."""
        return self.hello.protocol_version

    async def send(self, msg: Message) -> bool:
        """Send ``msg``; False if the socket is closed or dead (the receive loop will
        notice and end the link)."""
        if self.closed:
            return False
        try:
            async with self.send_lock:
                await self.ws.send_text(encode(msg, self.version))
            return True
        except Exception as err:  # a dead socket: the receive loop will notice
            log.info("bench %s: send failed: %s", self.name, err)
            self.closed = True
            return False
