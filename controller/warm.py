"""Compile (or load from numba's cache) everything the loop and the simulated bench run.

Imported by the worker's fork server (:mod:`controller.procs`) before it forks a run's
processes; :func:`warm_up` is safe to call again anywhere (it returns at once then).
"""

from __future__ import annotations

import time
from functools import cache

import numpy as np

from controller.control.course import course_lookup
from controller.control.records import LAWS
from controller.control.setup import controller_params, controller_start
from controller.control.step import controller_step
from controller.data.builtin import load_bench, load_profile
from controller.data.signals import DEMAND_SPEED, quantise
from controller.sim.hardware import build_hardware


@cache
def warm_up() -> float:
    """Call each compiled function once with real arguments; seconds it took."""
    t0 = time.perf_counter()
    profile, bench = load_profile("30t"), load_bench("combined")
    quantise(1.0, 0.01)
    for law in LAWS:
        cp = controller_params(profile, bench, law)
        cs = controller_start(cp, (1000.0, 1000.0, 5.0, 5.0), (900.0, 900.0), 0.0)
        controller_step(cs, cp, 1000.0, 1000.0, 5.0, 5.0, 0.0, bench.sample_time_s)
    course = np.array([[0.0, 0.0, 5.0, 0.0, 0.0, 10.0], [10.0, 0.0, 5.0, 0.0, 0.0, 10.0]])
    course_lookup(course, 1.0, 0, 0.0, np.zeros(6))  # a course's per-tick lookup
    hw = build_hardware(profile, bench, 5.0, (1000.0, 1000.0), resolution=(0.01, 1e-6, 0.01, 0))
    hw.sense(0, np.array([DEMAND_SPEED, DEMAND_SPEED], dtype=np.int64), np.array([5.0, 5.0]))
    hw.actuate(0, 900.0, 900.0)
    return time.perf_counter() - t0


warm_up()
