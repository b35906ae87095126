"""Fan-out to browsers: a decimated telemetry stream and run events, per subscriber.

Each browser subscribes to a run, a bench, or everything (events only) at a rate ``hz``
(default ``Settings.telemetry_hz``, 50 Hz). Rows are picked on a fixed time grid (the first
row of every ``1/hz`` s bucket of ``t_s``), so every subscriber at one rate sees the same
rows and one encoding serves them all. Every subscriber has a bounded queue drained by its
own sender task; the hub only ever calls ``put_nowait``. A subscriber whose queue is full
loses that message and its rate is halved (down to 1/64 of what it asked for); once its
queue has room again its rate doubles back. A subscriber whose queue has stayed full for
``client_stall_s`` is disconnected. So a slow or stalled browser never slows another
one, the hub, or the controller.

A subscriber to a run first gets ``history``: the last ``HISTORY_S`` seconds of the run
at the default rate, so a page that (re)connects catches up at once.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import logging
import math
import time
from collections import deque
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt
from fastapi import WebSocket

if TYPE_CHECKING:
    from server.settings import Settings

log = logging.getLogger("ddtv.fanout")
FloatArray = npt.NDArray[np.float64]
HISTORY_S = 60.0
MAX_SLOWDOWN = 64


BUCKET_EPS = 1e-6
"""A row at an exact multiple of the interval starts its bucket, however ``t / interval``
rounds (4.76 / 0.02 is 237.99999999999997)."""


def _bucket(t: float, interval_s: float) -> int:
    return math.floor(t / interval_s + BUCKET_EPS)


def _json_rows(rows: FloatArray) -> list[list[float | None]]:
    return [[v if math.isfinite(v) else None for v in row] for row in rows.tolist()]


@dataclass(eq=False)
class Subscriber:
    ws: WebSocket
    topic: tuple[str, int | None]
    hz: float
    queue: asyncio.Queue[str]
    slowdown: int = 1
    last_bucket: dict[int, int] = field(default_factory=dict)
    full_since: float | None = None
    dropped: int = 0
    sent: int = 0
    closed: bool = False
    token_id: int | None = None
    """The token (session or API) the browser signed in with."""
    user_id: int | None = None

    @property
    def interval_s(self) -> float:
        return self.slowdown / self.hz


@dataclass
class _History:
    columns: list[str]
    rows: deque[list[float | None]]
    last_bucket: int = -1
    last_t: float | None = None
    """``t_s`` of the last row seen (picked or not)."""


class Fanout:
    def __init__(self, settings: Settings) -> None:
        self.settings = settings
        self.subscribers: set[Subscriber] = set()
        self.history: dict[int, _History] = {}

    # --- subscribing ---------------------------------------------------------------------

    async def serve(
        self,
        ws: WebSocket,
        topic: tuple[str, int | None],
        hz: float | None,
        token_id: int | None = None,
        user_id: int | None = None,
    ) -> None:
        """Serve one browser (signed in with token ``token_id`` as user ``user_id``) until
        it goes away or is dropped."""
        sub = Subscriber(
            ws=ws,
            topic=topic,
            hz=hz or self.settings.telemetry_hz,
            queue=asyncio.Queue(self.settings.client_queue),
            token_id=token_id,
            user_id=user_id,
        )
        if topic[0] == "run" and topic[1] is not None and topic[1] in self.history:
            h = self.history[topic[1]]
            self._offer(
                sub,
                json.dumps(
                    {
                        "type": "history",
                        "run_id": topic[1],
                        "columns": h.columns,
                        "rows": list(h.rows),
                    }
                ),
            )
            if h.last_t is not None:  # the stream goes on where the history ends
                sub.last_bucket[topic[1]] = _bucket(h.last_t, sub.interval_s)
        self.subscribers.add(sub)
        sender = asyncio.create_task(self._send_loop(sub))
        try:
            while True:
                msg = await ws.receive()
                if msg["type"] == "websocket.disconnect":
                    break
        finally:
            self.subscribers.discard(sub)
            sub.closed = True
            sender.cancel()
            with contextlib.suppress(asyncio.CancelledError, Exception):
                await sender

    async def _send_loop(self, sub: Subscriber) -> None:
        try:
            while True:
                text = await sub.queue.get()
                await sub.ws.send_text(text)
                sub.sent += 1
        except asyncio.CancelledError:
            raise
        except Exception:
            sub.closed = True

    async def close_signed_out(self, token_ids: set[int], user_ids: set[int]) -> int:
        """Close the browsers signed in with one of ``token_ids`` or as one of ``user_ids``
        (a sign-out, a revoked token, a disabled user): how many."""
        gone = [
            s
            for s in list(self.subscribers)
            if s.token_id in token_ids or (s.user_id is not None and s.user_id in user_ids)
        ]
        for sub in gone:
            sub.closed = True
            with contextlib.suppress(Exception):
                await sub.ws.close(1008, "signed out")
        return len(gone)

    async def close_all(self) -> None:
        for sub in list(self.subscribers):
            with contextlib.suppress(Exception):
                await sub.ws.close(1001, "server shutting down")

    def _offer(self, sub: Subscriber, text: str, essential: bool = False) -> None:
        try:
            sub.queue.put_nowait(text)
        except asyncio.QueueFull:
            if essential:  # make room: a state change matters more than one telemetry batch
                with contextlib.suppress(asyncio.QueueEmpty):
                    sub.queue.get_nowait()
                with contextlib.suppress(asyncio.QueueFull):
                    sub.queue.put_nowait(text)
            sub.dropped += 1
            sub.slowdown = min(MAX_SLOWDOWN, sub.slowdown * 2)
            now = time.monotonic()
            if sub.full_since is None:
                sub.full_since = now
            elif now - sub.full_since >= self.settings.client_stall_s and not sub.closed:
                sub.closed = True
                log.info("dropping a stalled browser (%s)", sub.topic)
                asyncio.get_running_loop().create_task(self._drop(sub))
            return
        if sub.full_since is not None and sub.queue.qsize() <= sub.queue.maxsize // 2:
            sub.full_since = None
            sub.slowdown = max(1, sub.slowdown // 2)

    async def _drop(self, sub: Subscriber) -> None:
        with contextlib.suppress(Exception):
            await sub.ws.close(1013, "too slow: dropped")

    # --- publishing (called by the hub, never blocks) ------------------------------------

    def _matches(self, sub: Subscriber, run_id: int | None, bench_id: int | None) -> bool:
        kind, ident = sub.topic
        return (
            kind == "all"
            or (kind == "run" and ident == run_id)
            or (kind == "bench" and ident == bench_id)
        )

    def telemetry(
        self, run_id: int, bench_id: int | None, columns: list[str], rows: FloatArray
    ) -> None:
        if rows.shape[0] == 0:
            return
        t = rows[:, columns.index("t_s")] if "t_s" in columns else np.arange(rows.shape[0]) / 500.0
        finite = np.isfinite(t)
        if not finite.all():  # a row without a time has no place on the time grid
            rows, t = rows[finite], t[finite]
            if rows.shape[0] == 0:
                return
        self._remember(run_id, columns, rows, t)
        cache: dict[tuple[float, int], str | None] = {}
        for sub in list(self.subscribers):
            if sub.closed or sub.topic[0] == "all" or not self._matches(sub, run_id, bench_id):
                continue
            last = sub.last_bucket.get(run_id, -1)
            key = (sub.interval_s, last)
            if key not in cache:
                cache[key] = self._encode(run_id, columns, rows, t, sub.interval_s, last)
            text = cache[key]
            if text is None:
                continue
            sub.last_bucket[run_id] = _bucket(float(t[-1]), sub.interval_s)
            self._offer(sub, text)

    @staticmethod
    def _pick(t: FloatArray, interval_s: float, last_bucket: int) -> npt.NDArray[np.intp]:
        buckets = np.floor(t / interval_s + BUCKET_EPS).astype(np.int64)
        new = np.flatnonzero(np.diff(buckets, prepend=last_bucket) > 0)
        return new

    def _encode(
        self,
        run_id: int,
        columns: list[str],
        rows: FloatArray,
        t: FloatArray,
        interval_s: float,
        last: int,
    ) -> str | None:
        picked = self._pick(t, interval_s, last)
        if picked.size == 0:
            return None
        return json.dumps(
            {
                "type": "telemetry",
                "run_id": run_id,
                "columns": columns,
                "rows": _json_rows(rows[picked]),
            }
        )

    def _remember(self, run_id: int, columns: list[str], rows: FloatArray, t: FloatArray) -> None:
        interval = 1.0 / self.settings.telemetry_hz
        h = self.history.get(run_id)
        if h is None:
            h = self.history[run_id] = _History(
                columns, deque(maxlen=int(HISTORY_S / interval) + 1)
            )
            if len(self.history) > 32:  # forget the oldest runs' histories
                self.history.pop(next(iter(self.history)))
        picked = self._pick(t, interval, h.last_bucket)
        h.last_t = float(t[-1])
        if picked.size:
            h.rows.extend(_json_rows(rows[picked]))
            h.last_bucket = _bucket(h.last_t, interval)

    def run_event(self, run_id: int, bench_id: int | None, doc: dict[str, Any]) -> None:
        text = json.dumps(doc, default=str)
        essential = doc.get("type") != "loop_stats"
        for sub in list(self.subscribers):
            if not sub.closed and self._matches(sub, run_id, bench_id):
                self._offer(sub, text, essential)

    def bench_event(self, bench_id: int, doc: dict[str, Any]) -> None:
        text = json.dumps(doc, default=str)
        for sub in list(self.subscribers):
            if not sub.closed and (sub.topic == ("all", None) or sub.topic == ("bench", bench_id)):
                self._offer(sub, text, True)
