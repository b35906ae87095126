"""One batch run and its JSON-ready summary: exactly what ``ddtv simulate`` computes.

``ddtv simulate`` and every variant of a study (``controller.studies``) call
:func:`simulate_summary`, so a study's row is ``ddtv simulate --json`` of its variant.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from controller.analysis.summary import AnalysisSettings, summarise
from controller.analysis.windows import Windows
from controller.data.bench import BenchConfig
from controller.data.course_run import HARD_GROUND, Ground
from controller.data.cycle import Cycle
from controller.data.profile import VehicleProfile
from controller.sim.run import FloatArray, SimRun, simulate
from controller.vocabulary import ControlLaw


def simulate_summary(
    profile: VehicleProfile,
    bench: BenchConfig,
    cycle: Cycle,
    law: str = ControlLaw.SPEED_TRACKING,
    *,
    ground: Ground = HARD_GROUND,
    initial_speed_kmh: float | None = None,
    paper_literal_eri: bool = False,
    windows: Windows | None = None,
    sink: Callable[[FloatArray], None] | None = None,
    resolution: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0),
) -> tuple[SimRun, dict[str, Any]]:
    """Run ``cycle`` on ``ground`` (``load_run_ground``: a terrain, or a course's) keeping
    no rows (each chunk of rows goes to ``sink``) and summarise it with the Table 3 windows,
    or ``windows`` (start, end in s) when given; ``resolution``: the CAN signals' steps, as
    :func:`~controller.sim.run.simulate` takes them (the bench procedures' batch runs,
    ``controller.sim.procedures``)."""
    settings = AnalysisSettings(windows=windows) if windows else AnalysisSettings()
    run = simulate(
        profile,
        bench,
        cycle,
        law,
        initial_speed_kmh=initial_speed_kmh,
        paper_literal_eri=paper_literal_eri,
        sink=sink,
        keep_rows=False,
        settings=settings,
        resolution=resolution,
        terrain=ground.terrains.soils[0] if ground.course is None else None,
        course=ground.course,
    )
    return run, summarise(run, settings.windows)
