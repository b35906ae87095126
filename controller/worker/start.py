"""From a ``start`` message to a run engine: the profile, bench and cycle it carries checked
(an :class:`~controller.data.errors.InputError` naming the field if not), the run's backend
made."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
from pydantic import ValidationError

from controller.data.bench import BenchConfig
from controller.data.builtin import cycle_names, load_cycle
from controller.data.cycle import Cycle, parse_cycle_csv
from controller.data.errors import InputError, from_validation_error
from controller.data.profile import VehicleProfile
from controller.hw.interface import BenchBackend
from controller.protocol import Start
from controller.rt.engine import RunEngine

FloatArray = npt.NDArray[np.float64]
BackendFactory = Callable[[str, Path | None], BenchBackend]
"""``backend_factory(pace, log_path)``: a new, unopened backend for one run."""


def engine_for(
    msg: Start,
    out_dir: Path,
    backend_factory: BackendFactory,
    *,
    paces: object,
    can_log_name: str | None,
    on_rows: Callable[[FloatArray], None],
    on_event: Callable[[str, dict[str, Any]], None],
) -> RunEngine:
    """The engine of the run ``msg`` starts, recording in ``out_dir``, on a backend from
    ``backend_factory`` with its CAN log ``can_log_name`` there (None: none). ``paces``: the
    bench's (its capabilities' list; anything else: not checked). ``on_rows`` and
    ``on_event`` are the engine's (:class:`~controller.rt.engine.RunEngine`)."""
    try:
        profile = VehicleProfile.model_validate(msg.profile)
    except ValidationError as err:
        raise from_validation_error("profile", err) from None
    try:
        bench = BenchConfig.model_validate(msg.bench)
    except ValidationError as err:
        raise from_validation_error("bench", err) from None
    cycle = _cycle(msg, bench.sample_rate_hz)
    if isinstance(paces, list) and msg.pace not in paces:
        raise InputError("start", "pace", f"this bench runs at pace {', '.join(paces)}")
    log_path = out_dir / can_log_name if can_log_name else None
    backend = backend_factory(msg.pace, log_path)
    try:
        return RunEngine(
            backend,
            profile,
            bench,
            cycle,
            out_dir,
            law=msg.controller,
            pace=msg.pace,
            initial_speed_kmh=msg.initial_speed_kmh,
            on_rows=on_rows,
            on_event=on_event,
        )
    except Exception:
        backend.close()
        raise


def _cycle(msg: Start, sample_rate_hz: float) -> Cycle:
    spec = msg.cycle
    if spec.builtin is not None:
        if spec.builtin not in cycle_names():
            raise InputError(
                "start",
                "cycle.builtin",
                f"no built-in cycle {spec.builtin!r} (built-in: {', '.join(cycle_names())})",
            )
        return load_cycle(spec.builtin, sample_rate_hz)
    assert spec.csv is not None
    source = spec.name or f"cycle of run {msg.run_id}"
    return parse_cycle_csv(source, spec.csv.encode("utf-8"), sample_rate_hz)
