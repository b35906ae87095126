"""E-stop orders: kept per bench until that bench confirms them.

An operator's e-stop becomes one :class:`Order` per bench the hub knows of (connected, or
away with a run or since it was last connected). An order is sent on the bench's link at
once and again at the start of every later connection, before anything else, until the
bench answers with ``estop_ack`` (protocol version 4). A version-3 worker cannot confirm:
its order is sent once and reported not confirmed. Nothing here touches the database or a
thread: the e-stop path shares nothing with the rest of the server.
"""

from __future__ import annotations

import asyncio
import secrets
import time
from collections import deque
from collections.abc import Iterable
from dataclasses import dataclass, field
from datetime import UTC, datetime
from enum import StrEnum

from controller.protocol import CONFIRMING_VERSION, EStop, EStopAck

ORDER_ID_BYTES = 16
"""Random bytes in an order's id (128 bits)."""
ESTOP_SEND_TIMEOUT_S = 0.5
"""Longest wait for one bench's e-stop frame to go out (s); a send that takes longer is
treated as not sent (the order stays pending for the next connection)."""
ESTOP_CONFIRM_TIMEOUT_S = 2.0
"""Longest wait for the benches' confirmations of an e-stop before the API answers (s)."""
RECENT_ORDERS = 200
"""Orders (pending or ended) kept for the record of recent e-stops."""


class OrderState(StrEnum):
    """Where an e-stop order stands."""

    PENDING = "pending"
    """Not confirmed yet: sent again on the bench's next connection."""
    CONFIRMED = "confirmed"
    """The bench answered ``estop_ack``."""
    UNCONFIRMABLE = "unconfirmable"
    """Sent to a version-3 worker, which cannot confirm."""


@dataclass(eq=False)
class Order:
    """One e-stop for one bench."""

    order_id: str
    bench_id: int
    bench_name: str
    detail: str
    placed_at: float = field(default_factory=time.monotonic)
    placed_wall: datetime = field(default_factory=lambda: datetime.now(UTC))
    state: OrderState = OrderState.PENDING
    sends: int = 0
    """Times the order went out (once per connection it was sent on)."""
    ack: EStopAck | None = None
    confirmed_at: float | None = None
    """When the confirmation arrived (monotonic s)."""
    confirmed_wall: datetime | None = None
    done: asyncio.Event = field(default_factory=asyncio.Event)
    """Set once the order is confirmed or found unconfirmable."""

    @property
    def message(self) -> EStop:
        return EStop(detail=self.detail, order_id=self.order_id)

    @property
    def latency_s(self) -> float | None:
        """From the order to its confirmation (s)."""
        return None if self.confirmed_at is None else self.confirmed_at - self.placed_at


class EStopOrders:
    """The e-stop orders, pending per bench, and the recent ones."""

    def __init__(self) -> None:
        self._pending: dict[int, list[Order]] = {}
        self._by_id: dict[str, Order] = {}
        self.recent: deque[Order] = deque(maxlen=RECENT_ORDERS)

    def place(self, benches: Iterable[tuple[int, str]], detail: str) -> list[Order]:
        """An order for each ``(bench id, name)``, pending."""
        orders = []
        for bench_id, name in benches:
            order = Order(secrets.token_hex(ORDER_ID_BYTES), bench_id, name, detail)
            self._pending.setdefault(bench_id, []).append(order)
            self._by_id[order.order_id] = order
            self.recent.append(order)
            orders.append(order)
        return orders

    def pending(self, bench_id: int) -> list[Order]:
        """The bench's orders not confirmed yet, oldest first."""
        return list(self._pending.get(bench_id, ()))

    def has_pending(self, bench_id: int) -> bool:
        return bool(self._pending.get(bench_id))

    def sent(self, order: Order, version: int) -> None:
        """``order`` went out on a link speaking ``version``."""
        order.sends += 1
        if version < CONFIRMING_VERSION and order.state is OrderState.PENDING:
            self._close(order, OrderState.UNCONFIRMABLE)

    def confirm(self, bench_id: int, ack: EStopAck) -> Order | None:
        """The bench's confirmation: the order it confirms, or None when ``ack`` names no
        pending order of this bench (another bench's, or one confirmed already)."""
        order = self._by_id.get(ack.order_id)
        if order is None or order.bench_id != bench_id or order.state is not OrderState.PENDING:
            return None
        order.ack = ack
        order.confirmed_at = time.monotonic()
        order.confirmed_wall = datetime.now(UTC)
        self._close(order, OrderState.CONFIRMED)
        return order

    def _close(self, order: Order, state: OrderState) -> None:
        order.state = state
        pending = self._pending.get(order.bench_id, [])
        if order in pending:
            pending.remove(order)
        if not pending:
            self._pending.pop(order.bench_id, None)
        self._by_id.pop(order.order_id, None)
        order.done.set()
