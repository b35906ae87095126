"""A TCP relay on 127.0.0.1 whose link a test can cut: a cable pulled, not a socket closed.

While cut, the relay holds every byte in both directions (the peers see nothing, their
connections stay open, as on a dead network path); when the link returns, what was held
is delivered in order, as TCP does after a short outage. New connections are accepted
while cut and held the same way.
"""

from __future__ import annotations

import asyncio
import contextlib
import threading

CHUNK_BYTES = 65536


class NetCut:
    """Relays 127.0.0.1:``port`` to 127.0.0.1:``target_port`` from a thread of its own."""

    def __init__(self, target_port: int) -> None:
        self.target_port = target_port
        self.port = 0
        self.connections = 0
        self._up: asyncio.Event | None = None
        self._loop: asyncio.AbstractEventLoop | None = None
        self._ready = threading.Event()
        self._stop: asyncio.Event | None = None
        self._thread = threading.Thread(target=self._main, name="test-netcut", daemon=True)

    def start(self) -> NetCut:
        self._thread.start()
        if not self._ready.wait(10):
            raise RuntimeError("the relay did not start")
        return self

    def stop(self) -> None:
        if self._loop is not None and self._stop is not None:
            self._loop.call_soon_threadsafe(self._stop.set)
        self._thread.join(10)

    def cut(self) -> None:
        """From now on nothing gets through (it waits)."""
        assert self._loop is not None and self._up is not None
        self._loop.call_soon_threadsafe(self._up.clear)

    def restore(self) -> None:
        """Everything that waited goes through, and the rest as it comes."""
        assert self._loop is not None and self._up is not None
        self._loop.call_soon_threadsafe(self._up.set)

    @property
    def url(self) -> str:
        return f"ws://127.0.0.1:{self.port}/ws/bench"

    def _main(self) -> None:
        asyncio.run(self._serve())

    async def _serve(self) -> None:
        self._loop = asyncio.get_running_loop()
        self._up = asyncio.Event()
        self._up.set()
        self._stop = asyncio.Event()
        tasks: set[asyncio.Task[None]] = set()

        async def pipe(reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
            assert self._up is not None
            try:
                while data := await reader.read(CHUNK_BYTES):
                    await self._up.wait()
                    writer.write(data)
                    await writer.drain()
            except (ConnectionError, OSError):
                pass
            finally:
                with contextlib.suppress(Exception):
                    writer.close()

        async def relay(reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
            self.connections += 1
            try:
                up_reader, up_writer = await asyncio.open_connection("127.0.0.1", self.target_port)
            except OSError:
                writer.close()
                return
            both = [
                asyncio.create_task(pipe(reader, up_writer)),
                asyncio.create_task(pipe(up_reader, writer)),
            ]
            tasks.update(both)
            await asyncio.wait(both, return_when=asyncio.FIRST_COMPLETED)
            for task in both:
                task.cancel()
            tasks.difference_update(both)

        server = await asyncio.start_server(relay, "127.0.0.1", 0)
        self.port = server.sockets[0].getsockname()[1]
        self._ready.set()
        async with server:
            await self._stop.wait()
            for task in list(tasks):
                task.cancel()
