"""A run as the worker's run engine follows it: its phase, reason, detail, alarms and
samples so far; the requests to it (thread-safe: server commands, signal handlers, the
command line); the events it tells (the worker's ``run_state`` messages).

The loop decides the run's phases (:mod:`controller.rt.loop`) and the engine follows what
it tells (:meth:`RunStatus._enter`); the engine decides itself only when the loop cannot
tell (its process died) or there is no loop (pace fast): :meth:`RunStatus._on`, by the same
rules (:func:`~controller.rt.phases.transition`).
"""

from __future__ import annotations

import logging
import threading
from collections.abc import Callable
from typing import Any

from controller.rt.phases import Trigger, transition
from controller.vocabulary import Phase, Reason

log = logging.getLogger("ddtv.rt")

EventSink = Callable[[str, dict[str, Any]], None]
"""Where the run's events go: ``sink(kind, data)``."""


class RunStatus:
    """A run's status from its start (running), its events to ``on_event``."""

    def __init__(self, on_event: EventSink | None) -> None:
        self.on_event = on_event
        self._lock = threading.Lock()
        self._requests: list[tuple[Trigger, Reason, str]] = []
        self.phase = Phase.RUNNING
        self.reason: str | None = None
        self.detail = ""
        self.alarms: list[dict[str, Any]] = []
        self.k = 0
        """The samples done (the rows read so far)."""

    # --- requests ---------------------------------------------------------------------

    def request_stop(
        self, reason: Reason | str = Reason.OPERATOR, detail: str = "operator stop"
    ) -> None:
        with self._lock:
            self._requests.append((Trigger.STOP, Reason(reason), detail))

    def request_estop(
        self, reason: Reason | str = Reason.ESTOP, detail: str = "emergency stop"
    ) -> None:
        with self._lock:
            self._requests.append((Trigger.ESTOP, Reason(reason), detail))

    def _take_requests(self) -> list[tuple[Trigger, Reason, str]]:
        with self._lock:
            requests, self._requests = self._requests, []
        return requests

    # --- phases and events ------------------------------------------------------------

    def _enter(
        self, phase: Phase, reason: Reason | None, detail: str, k: int | None = None
    ) -> None:
        """The run's phase as this process knows it (the first reason stays), told to the
        event sink (the worker's ``run_state`` messages) as of sample ``k`` (default: the
        rows read so far)."""
        self.phase = phase
        if reason is not None and self.reason is None:
            self.reason = str(reason)
        self.detail = detail if not self.detail else f"{self.detail}; {detail}"
        data = {"phase": str(phase), "reason": str(reason) if reason else None, "detail": detail}
        self._event("state", data if k is None else {**data, "k": k})

    def _on(self, trigger: Trigger, reason: Reason | None, detail: str) -> None:
        """This process's own decision (:func:`~controller.rt.phases.transition`): the loop
        cannot tell (its process died), or there is no loop (pace fast)."""
        step = transition(self.phase, trigger)
        if step.phase is not None:
            self._enter(step.phase, reason, detail)
        elif step.keeps_reason and reason is not None and self.reason is None:
            self.reason = str(reason)

    def _fail(self, trigger: Trigger, detail: str) -> None:
        log.error("%s", detail)
        self._on(trigger, Reason.FAULT, detail)

    def _event(self, kind: str, data: dict[str, Any]) -> None:
        if self.on_event is not None:
            try:
                self.on_event(kind, {"k": self.k, **data})
            except Exception:
                log.exception("event sink failed")
