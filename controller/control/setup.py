"""Build the controller's parameter and state records from a profile and a bench."""

from __future__ import annotations

import math
from collections.abc import Sequence

from controller.control.records import (
    CONTROLLER_PARAMS_DTYPE,
    CONTROLLER_STATE_DTYPE,
    LAW_IMD,
    LAW_SPEED_TRACKING,
    LAWS,
    MAX_TERRAINS,
    Record,
    new_record,
)
from controller.data.bench import BenchConfig
from controller.data.errors import InputError
from controller.data.profile import VehicleProfile
from controller.data.terrain import Terrain
from controller.physics.constants import GRAVITY_M_S2, SIGN_SPEED_M_S
from controller.physics.eri import eri_breakdown
from controller.physics.plant import COULOMB_SPEED_RAD_S
from controller.physics.road_load import road_terms
from controller.physics.soil import side_rotating_inertia_kg_m2
from controller.physics.soil_table import HARD_GROUND_ROW as HARD_GROUND_ROW
from controller.physics.soil_table import soil_table
from controller.physics.steering import side_inertia_of
from controller.vocabulary import ControlLaw


def law_code(name: str) -> int:
    """The code of controller ``name``; an unknown name is an :class:`InputError`."""
    try:
        return LAWS[name]
    except KeyError:
        raise InputError(
            "--controller", name, f"unknown controller (known: {', '.join(LAWS)})"
        ) from None


def controller_params(
    profile: VehicleProfile,
    bench: BenchConfig,
    law: str = ControlLaw.SPEED_TRACKING,
    *,
    paper_literal_eri: bool = False,
    delta: tuple[float, float] = (0.5, 0.5),
    steer: bool = False,
    terrains: Sequence[Terrain | None] = (),
    terrain_codes: Sequence[int] = (),
) -> Record:
    """A ``CONTROLLER_PARAMS_DTYPE`` record: what the bench software knows of vehicle and bench.

    The inertia is the bench's nominal J_t (the controller does not know the true value);
    J_total is the profile's ERI (eq. 13). ``steer`` (a cycle that turns; the profile must
    have its ``steering`` section) takes the coupled two-side reference model with the
    profile's 2 x 2 inertia (docs/physics.md §16.1). ``terrains``: the terrains the run uses,
    by terrain index (None or ``hard`` alone: today's rigid model); with a soft one the
    reference model is the hull and each side on soil (docs/physics.md §18.1).
    ``terrain_codes``: each terrain's run-data code (the column ``terrain``; default 0 for
    all: ``controller.data.run_terrain`` gives them).
    """
    p = new_record(CONTROLLER_PARAMS_DTYPE)
    p["law"] = law_code(law)
    p["j_total_kg_m2"] = eri_breakdown(profile, paper_literal=paper_literal_eri).total
    p["delta"] = delta
    p["mass_kg"] = profile.mass_kg
    p["radius_m"] = profile.drive_wheel_radius_m
    road = road_terms(profile)
    p["rolling_resistance"] = road.rolling_resistance
    p["drag_area_m2"] = road.drag_area_m2
    p["air_density_kg_m3"] = road.air_density_kg_m3
    p["road_linear_n_s_m"] = road.linear_n_s_m
    p["gravity_m_s2"] = GRAVITY_M_S2
    p["sign_speed_m_s"] = SIGN_SPEED_M_S
    model = bench.controller_model()
    h = bench.sample_time_s
    for side in (0, 1):
        m = model.side(side)
        p["j_bench_kg_m2"][side] = m.inertia_kg_m2
        p["damping_nm_s_rad"][side] = m.viscous_damping_nm_s_rad
        p["coulomb_nm"][side] = m.coulomb_friction_nm
        p["lead_samples"][side] = m.command_delay_samples + m.dynamometer_time_constant_s / h
    p["kp"] = bench.kp_nm_s_rad
    p["ki"] = bench.ki_nm_rad
    p["kd"] = bench.gains.kd_nm_s2_rad
    p["derivative_filter_s"] = bench.gains.derivative_filter_s
    p["torque_limit_nm"] = bench.dynamometer.torque_limit_nm
    p["power_limit_w"] = bench.dynamometer.power_limit_w
    if steer:
        j = side_inertia_of(profile, paper_literal=paper_literal_eri)
        st = profile.steering
        if j is None or st is None:
            raise InputError(profile.name, "steering", "a cycle that turns needs this section")
        p["steer"] = 1
        p["j_own_kg_m2"] = j.own_kg_m2
        p["j_cross_kg_m2"] = j.cross_kg_m2
        p["tread_m"] = st.tread_m
        p["contact_length_m"] = st.track_contact_length_m
        p["lateral_resistance_max"] = st.lateral_resistance_max
        p["high_speed"] = int(st.high_speed_correction)
    if any(t is not None for t in terrains):
        _soil_params(p, profile, list(terrains), steer)
    for row, code in enumerate(terrain_codes[:MAX_TERRAINS]):
        p["terrain_code"][row] = code
    return p


def _soil_params(
    p: Record, profile: VehicleProfile, terrains: list[Terrain | None], steer: bool
) -> None:
    """The soft-soil reference model's parameters; a profile or law it cannot take is an
    :class:`InputError` naming why."""
    if profile.tracks is None:
        raise InputError(profile.name, "tracks", "a soft terrain needs this section")
    if int(p["law"]) == LAW_IMD:
        raise InputError(
            "--controller",
            "imd",
            "not on soft soil: IMD emulates one rigid inertia per side, and on soil each side"
            " is only its rotating parts (J_s, docs/physics.md §18.7); use speed-tracking",
        )
    if len(terrains) > MAX_TERRAINS:
        raise InputError(profile.name, "terrain", f"at most {MAX_TERRAINS} terrains in a run")
    p["soil"] = 1
    p["j_side_kg_m2"] = side_rotating_inertia_kg_m2(profile)
    p["track_width_m"] = profile.tracks.width_m
    p["track_length_m"] = profile.tracks.contact_length_m
    p["terrain_table"][:] = soil_table(terrains, MAX_TERRAINS)
    if steer:
        # the hull's yaw inertia on soil: the yaw mode's J_ll - J_lr less the sides' J_s,
        # I_z + m_track B^2 / 2 (docs/physics.md §18.11)
        radius, tread = p["radius_m"], p["tread_m"]
        yaw_mode = p["j_own_kg_m2"] - p["j_cross_kg_m2"] - p["j_side_kg_m2"]
        p["yaw_inertia_soil_kg_m2"] = yaw_mode * tread * tread / (2.0 * radius * radius)


def initial_controller_state(
    p: Record,
    omega0_rad_s: float,
    drive_torque0_nm: tuple[float, float],
    dyno_torque0_nm: tuple[float, float],
    alpha0_rad_s2: float,
) -> Record:
    """A state record that continues a bench already running at ``omega0_rad_s``.

    The PID integrals are preset so that the first command equals the dynamometer's present
    torque (bumpless start), given the measured drive torques and the reference acceleration.
    """
    s = new_record(CONTROLLER_STATE_DTYPE)
    s["omega_ref_rad_s"] = omega0_rad_s
    s["omega_ref_side_rad_s"] = (omega0_rad_s, omega0_rad_s)
    s["prev_omega_rad_s"] = (omega0_rad_s, omega0_rad_s)
    s["prev_torque_nm"] = drive_torque0_nm
    if int(p["law"]) != LAW_IMD:
        for side in (0, 1):
            feedforward = (
                -p["j_bench_kg_m2"][side] * alpha0_rad_s2
                - p["damping_nm_s_rad"][side] * omega0_rad_s
                - p["coulomb_nm"][side] * math.tanh(omega0_rad_s / COULOMB_SPEED_RAD_S)
            )
            if int(p["law"]) == LAW_SPEED_TRACKING:
                feedforward += drive_torque0_nm[side]
            s["integral_nm"][side] = dyno_torque0_nm[side] - feedforward
    s["command_nm"] = dyno_torque0_nm
    s["v_hull_m_s"] = omega0_rad_s * p["radius_m"]  # no slip to start with
    return s


def controller_start(
    p: Record,
    readings: tuple[float, float, float, float],
    dyno_torque_nm: tuple[float, float],
    slope_rad: float,
) -> Record:
    """The controller's state at the start of a run, from what it can read on the bench.

    ``readings`` = (T_l, T_r, omega_l, omega_r) from the torque and speed sensors,
    ``dyno_torque_nm`` the drives' reported torques. The reference model starts at the mean
    bench speed; the PID integrals make the first command equal the present dynamometer
    torque (bumpless). The batch simulator and the real-time worker both start this way.
    """
    from controller.control.step import vehicle_road_load_nm

    t_l, t_r, w_l, w_r = readings
    omega0 = 0.5 * (w_l + w_r)
    alpha0 = (t_l + t_r - vehicle_road_load_nm(p, omega0, slope_rad)) / p["j_total_kg_m2"]
    s = initial_controller_state(p, omega0, (t_l, t_r), dyno_torque_nm, alpha0)
    if p["steer"]:  # in a turn each side's reference starts at its own bench speed
        s["omega_ref_side_rad_s"] = (w_l, w_r)
        if p["soil"]:  # and the hull at their motion, without slip (docs/physics.md §18.11)
            s["yaw_rate_rad_s"] = p["radius_m"] * (w_r - w_l) / p["tread_m"]
    return s
