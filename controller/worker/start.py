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
from controller.sim.experiments import experiment_named
from controller.vocabulary import Pace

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
    open_loop = _open_loop(msg, cycle, bench)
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
            open_loop_nm=open_loop,
        )
    except Exception:
        backend.close()
        raise


def _open_loop(msg: Start, cycle: Cycle, bench: BenchConfig) -> FloatArray | None:
    """The experiment's dynamometer commands per side ((n, 2) N m) of an ``open_loop`` run,
    checked against its cycle; None for a run of the control law."""
    if msg.open_loop is None:
        return None
    if msg.pace == Pace.FAST:
        raise InputError("start", "open_loop", "an experiment runs on the bench: pace realtime")
    commands = experiment_named(msg.open_loop).side_commands_nm(bench.sample_rate_hz)
    if commands.shape[0] != cycle.n_samples or cycle.kind != "replay":
        raise InputError(
            "start",
            "open_loop",
            f"experiment {msg.open_loop!r} has {commands.shape[0]} samples; its cycle must be"
            f" a torque replay of as many (this one: {cycle.kind}, {cycle.n_samples})",
        )
    return commands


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
