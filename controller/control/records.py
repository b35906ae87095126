"""Controller parameters and state as numpy records, shared by numba and Python code.

A record is one element of a structured array (``np.void``); numba reads and writes its
fields in compiled code, Python reads them by name. Per-side fields are arrays of two,
index 0 = left, 1 = right.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from controller.vocabulary import ControlLaw

LEFT, RIGHT = 0, 1

LAW_SPEED_TRACKING = 0
LAW_SPEED_TRACKING_PAPER = 1
LAW_IMD = 2

LAWS: dict[str, int] = {
    ControlLaw.SPEED_TRACKING.value: LAW_SPEED_TRACKING,
    ControlLaw.SPEED_TRACKING_PAPER.value: LAW_SPEED_TRACKING_PAPER,
    ControlLaw.IMD.value: LAW_IMD,
}
"""Public controller names (``--controller``) and their codes."""

SOIL_N, SOIL_KC, SOIL_KPHI, SOIL_C, SOIL_TAN_PHI, SOIL_K = range(6)
"""Columns of a terrain's row in ``terrain_table``: n, k_c (N/m^(n+1)), k_phi (N/m^(n+2)),
cohesion (Pa), tan(friction angle), shear deformation modulus K (m)."""
N_SOIL = 6
MAX_TERRAINS = 8
"""Terrains one run can use (a course names at most this many)."""

CONTROLLER_PARAMS_DTYPE = np.dtype(
    [
        ("law", np.int64),
        # emulated vehicle (reference model, eqs. 2, 19-20)
        ("j_total_kg_m2", np.float64),
        ("delta", np.float64, (2,)),
        ("mass_kg", np.float64),
        ("radius_m", np.float64),
        ("rolling_resistance", np.float64),
        ("drag_area_m2", np.float64),
        ("air_density_kg_m3", np.float64),
        ("gravity_m_s2", np.float64),
        ("sign_speed_m_s", np.float64),
        ("road_linear_n_s_m", np.float64),  # a coastdown's B (N s/m); 0 for eq. (2)
        # the bench as the controller knows it, per side (eqs. 21-22; the bench JSON's
        # ``model``, docs/physics.md §17): inertia, total viscous damping, Coulomb friction,
        # and how far ahead the drive torque is predicted (command delay + dynamometer lag,
        # in samples)
        ("j_bench_kg_m2", np.float64, (2,)),
        ("damping_nm_s_rad", np.float64, (2,)),
        ("coulomb_nm", np.float64, (2,)),
        ("lead_samples", np.float64, (2,)),
        # PID (N m s/rad, N m/rad, N m s^2/rad, s)
        ("kp", np.float64),
        ("ki", np.float64),
        ("kd", np.float64),
        ("derivative_filter_s", np.float64),
        # dynamometer rating
        ("torque_limit_nm", np.float64),
        ("power_limit_w", np.float64),
        # skid steering (docs/physics.md §16): 1 = the coupled two-side reference model
        ("steer", np.int64),
        ("j_own_kg_m2", np.float64),
        ("j_cross_kg_m2", np.float64),
        ("tread_m", np.float64),
        ("contact_length_m", np.float64),
        ("lateral_resistance_max", np.float64),
        ("high_speed", np.int64),  # 1 = Wong's high-speed factor on the turning moment
        # soft soil (docs/physics.md §18): 1 = the hull and each side as states of their own
        ("soil", np.int64),
        ("j_side_kg_m2", np.float64),  # J_s: one side's rotating parts
        ("track_width_m", np.float64),
        ("track_length_m", np.float64),
        # per terrain code in use (row = the state's terrain_index): SOIL_* columns, SI
        ("terrain_table", np.float64, (MAX_TERRAINS, N_SOIL)),
        ("terrain_code", np.int64, (MAX_TERRAINS,)),  # run-data code of each row (column terrain)
        # a turn on soft soil (docs/physics.md §18.11): the hull's yaw inertia (kg m^2)
        ("yaw_inertia_soil_kg_m2", np.float64),
    ]
)

CONTROLLER_STATE_DTYPE = np.dtype(
    [
        ("omega_ref_rad_s", np.float64),  # the vehicle's: the mean of the sides'
        ("alpha_ref_rad_s2", np.float64),
        ("omega_ref_side_rad_s", np.float64, (2,)),
        ("alpha_ref_side_rad_s2", np.float64, (2,)),
        ("road_load_nm", np.float64),
        ("integral_nm", np.float64, (2,)),
        ("derivative_nm", np.float64, (2,)),
        ("prev_error_rad_s", np.float64, (2,)),
        ("prev_omega_rad_s", np.float64, (2,)),
        ("saturated", np.float64, (2,)),
        ("command_nm", np.float64, (2,)),
        ("prev_torque_nm", np.float64, (2,)),  # drive torque reading of the previous sample
        ("torque_rate_nm", np.float64, (2,)),  # its filtered change per sample
        # the emulated hull (m/s, m; on hard ground omega_ref R and its integral), each side's
        # slip and thrust (N; on hard ground 0 and the side's road load / R), the terrain's row
        ("v_hull_m_s", np.float64),
        ("s_hull_m", np.float64),
        ("slip", np.float64, (2,)),
        ("thrust_n", np.float64, (2,)),
        ("terrain_index", np.int64),
        ("yaw_rate_rad_s", np.float64),  # the hull's on soil in a turn (positive = left)
    ]
)


def new_record(dtype: np.dtype[np.void]) -> Any:
    """A zeroed record of ``dtype``: a ``np.record`` (fields by name or attribute, in
    Python and in numba alike) viewing its own one-element array."""
    return np.zeros(1, dtype=dtype).view(np.recarray)[0]


Record = Any
"""A numpy record of one of the dtypes above. Its fields are only known at run time, so the
static type is ``Any``; the dtype named in each docstring is the contract."""
