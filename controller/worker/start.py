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
from controller.data.course import is_course, parse_course_csv
from controller.data.course_run import CourseRun, course_run
from controller.data.cycle import Cycle, parse_cycle_csv
from controller.data.errors import InputError, from_validation_error
from controller.data.profile import VehicleProfile
from controller.data.run_terrain import terrain_from_spec
from controller.data.terrain import Terrain
from controller.hw.interface import BenchBackend
from controller.procedures.experiments import experiment_named
from controller.protocol import Start
from controller.rt.engine import RunEngine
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
    terrain, course = _ground(msg, cycle, profile, bench.sample_rate_hz)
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
            terrain=terrain,
            course=course,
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
    if spec.csv is not None and is_course(spec.csv.partition("\n")[0]):
        return Cycle("course", np.zeros(2), np.zeros(2))  # its clock comes with the course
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


def _ground(
    msg: Start, cycle: Cycle, profile: VehicleProfile, sample_rate_hz: float
) -> tuple[Terrain | None, CourseRun | None]:
    """The run's terrain (``start.terrain``) or, for a course CSV, its course with the
    terrains it names (``start.course_terrains``); bad ones name the field."""
    terrain = terrain_from_spec(msg.terrain)
    files: dict[str, Terrain] = {}
    for i, doc in enumerate(msg.course_terrains):
        t = terrain_from_spec(doc, f"start.course_terrains.{i}")
        assert t is not None
        files[t.name] = t
    spec = msg.cycle
    if spec.csv is None or not is_course(spec.csv.partition("\n")[0]):
        return terrain, None
    if terrain is not None:
        raise InputError("start", "terrain", "a course names its terrains row by row")
    source = spec.name or f"course of run {msg.run_id}"
    course = parse_course_csv(source, spec.csv.encode("utf-8"), files)
    return None, course_run(course, profile.drive_wheel_radius_m, sample_rate_hz, files)
