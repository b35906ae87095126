"""A run's terrains as one table of soil rows, the form the compiled code reads
(docs/physics.md §18): the controller's reference model and the load model of mu alike.

Row ``i`` is terrain index ``i`` (``controller.data.run_terrain``); its columns, SI: n,
k_c (N/m^(n+1)), k_phi (N/m^(n+2)), cohesion (Pa), tan(friction angle), K (m). Hard ground
inside a course of soils is :data:`HARD_GROUND_ROW`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import numpy.typing as npt

from controller.data.terrain import Terrain
from controller.jit import jit
from controller.physics.soil import (
    compaction_resistance_n,
    internal_resistance_n,
    soil_terms,
    thrust_n,
    track_normal_load_n,
)

FloatArray = npt.NDArray[np.float64]

N_SOIL = 6
HARD_GROUND_ROW = (1.0, 0.0, 1e12, 6e5, 1.0, 0.01)
"""A terrain row for hard ground inside a soft course: no sinkage to speak of (k_phi
1e12 N/m^3) and a ceiling of about 1 MN per track (c = 600 kPa over the patch, tan(phi) 1),
several times any drive's thrust, with K = 1 cm, so the track hardly slips (below 0.01 %
at 20 t up 10 deg). K is not smaller because the thrust's slope F_max l / (2 K) must stay
within what the sub-steps' differenced Jacobian resolves (docs/physics.md §18.1). (Courses
of several terrains only; a run on ``hard`` alone keeps the rigid model.)"""


def soil_row(terrain: Terrain | None) -> tuple[float, ...]:
    """One terrain's row (None: hard ground)."""
    if terrain is None:
        return HARD_GROUND_ROW
    soil = soil_terms(terrain)
    return (
        soil.n,
        soil.k_c_n_m_n1,
        soil.k_phi_n_m_n2,
        soil.cohesion_pa,
        math.tan(soil.friction_angle_rad),
        soil.shear_modulus_m,
    )


def soil_table(terrains: Sequence[Terrain | None], rows: int) -> FloatArray:
    """(rows, 6): the terrains' rows, then zeros."""
    table = np.zeros((rows, N_SOIL))
    for i, terrain in enumerate(terrains):
        table[i] = soil_row(terrain)
    return table


@jit
def track_terms(
    row: FloatArray,
    mass_kg: float,
    slope_rad: float,
    gravity_m_s2: float,
    width_m: float,
    length_m: float,
) -> tuple[float, float, float]:
    """(W, R_c, F_max) of one track (N) on soil row ``row`` (docs/physics.md §18.2)."""
    load = track_normal_load_n(mass_kg, slope_rad, gravity_m_s2)
    compaction = compaction_resistance_n(load, width_m, length_m, row[0], row[1], row[2])
    return load, compaction, width_m * length_m * row[3] + load * row[4]


@jit
def soil_side_loads_nm(
    omega_rad_s: FloatArray,
    v_m_s: FloatArray,
    slope_rad: FloatArray,
    row_index: npt.NDArray[np.int64],
    table: FloatArray,
    mass_kg: float,
    radius_m: float,
    rolling_resistance: float,
    gravity_m_s2: float,
    sign_speed_m_s: float,
    width_m: float,
    length_m: float,
    out: FloatArray,
) -> None:
    """Each side's load torque R (F + F_int) (N m) into ``out`` (n, 2) at the sides' speeds
    ``omega_rad_s`` (n, 2) and each track's ground speed ``v_m_s`` (n, 2; the hull's speed
    on both when it goes straight): the soft-soil reference model's load on the shaft
    (docs/physics.md §18.1, §18.11)."""
    for k in range(omega_rad_s.shape[0]):
        row = table[row_index[k]]
        load, _, ceiling = track_terms(row, mass_kg, slope_rad[k], gravity_m_s2, width_m, length_m)
        for side in range(2):
            u = omega_rad_s[k, side] * radius_m
            f = thrust_n(u, v_m_s[k, side], ceiling, length_m, row[5])
            gear = internal_resistance_n(u, load, rolling_resistance, sign_speed_m_s)
            out[k, side] = radius_m * (f + gear)
