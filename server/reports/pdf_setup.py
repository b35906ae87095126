"""The sections of a run's PDF report about what was run: the vehicle profile and its ERI,
the bench and its non-idealities, the real-time loop and alarms, the reproduction record.
"""

from __future__ import annotations

from typing import Any

from pydantic import ValidationError
from reportlab.platypus import Flowable, KeepTogether, PageBreak  # type: ignore[import-untyped]

from controller.data.bench import BenchConfig
from controller.data.profile import VehicleProfile
from controller.physics.eri import eri_breakdown
from server.reports.csv import summary_value
from server.reports.pdf_kit import (
    FAIL_COLOR,
    NA,
    WARN_COLOR,
    colored,
    fixed,
    gap,
    heading,
    json_block,
    key_values,
    para,
    sig,
    table,
    text_of,
)
from server.reports.record import RunRecord

ERI_KEYS = (
    ("body", "body (vehicle less tracks), eq. (5)"),
    ("track_front", "track front run, per side, eq. (7)"),
    ("track_upper", "track upper run, per side, eq. (8)"),
    ("track_rear", "track rear run, per side, eq. (9)"),
    ("track_lower", "track lower (ground) run, per side"),
    ("track_side", "track, per side, eq. (10)"),
    ("roadwheels_side", "road wheels, per side, eq. (12)"),
    ("total", "total J_total, eq. (13)"),
    ("side", "per side (0.5 J_total), eq. (20)"),
)


def eri_values(record: RunRecord) -> dict[str, Any] | None:
    """The ERI breakdown (kg m²): the summary's, else computed from the profile."""
    eri = record.summary.get("eri_kg_m2")
    if isinstance(eri, dict):
        return eri
    try:
        return eri_breakdown(VehicleProfile.model_validate(record.profile)).as_dict()
    except ValidationError:
        return None


def road_load_pairs(road_load: Any) -> list[tuple[str, str]]:
    """The coastdown coefficients row, when the profile gives its road load that way (then
    the road load comes from them, not from f and C_D A)."""
    if not isinstance(road_load, dict):
        return []
    return [
        (
            "road load F = A + B v + C v² (used instead of f, C_D A)",
            f"A {sig(road_load.get('a_n'), 5, 'N')}, "
            f"B {sig(road_load.get('b_n_s_m'), 5, 'N·s/m')}, "
            f"C {sig(road_load.get('c_n_s2_m2'), 5, 'N·s²/m²')}",
        )
    ]


def profile_section(record: RunRecord) -> list[Flowable]:
    p = record.profile
    out: list[Flowable] = [heading(f"Vehicle profile {text_of(p.get('name'))}")]
    track, rw = p.get("track") or {}, p.get("roadwheels") or {}
    pairs = [
        ("mass (whole vehicle, both tracks)", fixed(p.get("mass_kg"), 1, "kg")),
        ("drive-wheel radius R", fixed(p.get("drive_wheel_radius_m"), 4, "m")),
        (
            "frontal area A, drag coefficient C_D",
            f"{text_of(p.get('frontal_area_m2'))} m², {text_of(p.get('drag_coefficient'))}",
        ),
        ("air density", sig(p.get("air_density_kg_m3"), 4, "kg/m³")),
        ("rolling resistance f", text_of(p.get("rolling_resistance"))),
        *road_load_pairs(p.get("road_load")),
        (
            "approach / departure angle",
            f"{text_of(p.get('approach_angle_deg'))}° / {text_of(p.get('departure_angle_deg'))}°",
        ),
        ("wheel reducer ratio", text_of(p.get("wheel_reducer_ratio"))),
        (
            "track runs per side (front, upper, rear, lower)",
            ", ".join(
                fixed(track.get(k), 1, "kg")
                for k in ("front_kg", "upper_kg", "rear_kg", "lower_kg")
            ),
        ),
        (
            "road wheels per side",
            f"{text_of(rw.get('count_per_side'))} x "
            f"{text_of(rw.get('mass_kg'))} kg, r1 {text_of(rw.get('outer_radius_m'))} m, "
            f"r2 {text_of(rw.get('inner_radius_m'))} m",
        ),
    ]
    out.append(key_values(pairs, 0.4))
    out.append(para("Equivalent rotational inertia at the drive wheels (ERI)", "h2"))
    eri = eri_values(record)
    if eri is None:
        return [*out, para("ERI not available: the record holds no valid profile.")]
    rows: list[list[Any]] = [["part", "key", "ERI (kg m²)"]]
    rows += [[label, key, fixed(eri.get(key), 2)] for key, label in ERI_KEYS]
    out.append(KeepTogether([table(rows, [0.5, 0.22, 0.28], align_right_from=2)]))
    return out


def bench_section(record: RunRecord) -> list[Flowable]:
    b = record.bench
    out: list[Flowable] = [heading(f"Bench {text_of(b.get('name'))}")]
    try:
        cfg: BenchConfig | None = BenchConfig.model_validate(b)
    except ValidationError:
        cfg = None
    inertia = b.get("inertia") or {}
    dyno, delays, gains = b.get("dynamometer") or {}, b.get("delays") or {}, b.get("gains") or {}
    pairs = [
        (
            "sample rate, plant sub-steps, seed",
            f"{text_of(b.get('sample_rate_hz'))} Hz, "
            f"{text_of(b.get('substeps'))}, {text_of(b.get('seed'))}",
        ),
        (
            "J_t = J_gb + J_D + J_c (per side)",
            fixed(cfg.inertia.total_kg_m2, 2, "kg m²") if cfg else NA,
        ),
        (
            "gearbox, dynamometer, shaft",
            ", ".join(
                fixed(inertia.get(k), 2, "kg m²")
                for k in ("gearbox_kg_m2", "dynamometer_kg_m2", "shaft_kg_m2")
            ),
        ),
        ("damping B", sig(b.get("damping_nm_s_rad"), 5, "N·m s/rad")),
        (
            "dynamometer: time constant, torque limit, power limit",
            ", ".join(
                [
                    sig(dyno.get("time_constant_s"), 4, "s"),
                    fixed(dyno.get("torque_limit_nm"), 0, "N·m"),
                    fixed(dyno.get("power_limit_w"), 0, "W"),
                ]
            ),
        ),
        (
            "delays: command, measurement",
            f"{text_of(delays.get('command_samples'))},"
            f" {text_of(delays.get('measurement_samples'))} samples",
        ),
        (
            "gains: bandwidth, Kp, Ki, Kd",
            f"{text_of(gains.get('bandwidth_rad_s'))} rad/s, "
            f"{sig(cfg.kp_nm_s_rad if cfg else None, 6, 'N·m s/rad')}, "
            f"{sig(cfg.ki_nm_rad if cfg else None, 6, 'N·m/rad')}, "
            f"{text_of(gains.get('kd_nm_s2_rad'))} N·m s²/rad",
        ),
    ]
    out.append(key_values(pairs, 0.4))
    out.append(para("Non-idealities (what the controller does not know)", "h2"))
    nonideal = b.get("nonideal") or {}
    labels = {
        "torque_noise_nm": ("torque-sensor noise (sigma)", "N·m"),
        "encoder_pulses_per_rev": ("encoder pulses per revolution (0: ideal)", ""),
        "coulomb_friction_nm": ("Coulomb friction", "N·m"),
        "viscous_friction_nm_s_rad": ("viscous friction", "N·m s/rad"),
        "true_inertia_factor": ("true bench inertia / J_t", ""),
    }
    rows: list[list[Any]] = [["non-ideality", "value"]]
    for key, value in nonideal.items():
        label, unit = labels.get(key, (key, ""))
        rows.append([label, f"{text_of(value)} {unit}".strip()])
    ideal = cfg is not None and cfg.nonideal == type(cfg.nonideal)()
    out.append(table(rows, [0.6, 0.4]))
    if ideal:
        out.append(para("This bench is ideal: no noise, friction or inertia error.", "small"))
    return out


def operation_section(record: RunRecord) -> list[Flowable]:
    """Loop statistics and alarms."""
    out: list[Flowable] = [heading("Real-time loop and alarms")]
    if record.loop_stats:
        out.append(key_values([(k, v) for k, v in record.loop_stats.items()], 0.4))
    else:
        out.append(para("No loop statistics were recorded (batch run or failed start)."))
    out.append(para("Alarms", "h2"))
    if not record.alarms:
        return [*out, para("No alarms.")]
    rows: list[list[Any]] = [["t (s)", "sample", "quantity", "level", "value", "threshold"]]
    for a in record.alarms:
        level = str(a.get("level", ""))
        cell: Any = colored(level, FAIL_COLOR if level in ("stop", "estop") else WARN_COLOR)
        rows.append(
            [
                fixed(a.get("t_s"), 3),
                text_of(a.get("k")),
                text_of(a.get("quantity")),
                cell if level else NA,
                sig(a.get("value"), 6),
                sig(a.get("threshold"), 6),
            ]
        )
    return [*out, table(rows, [0.12, 0.12, 0.3, 0.12, 0.17, 0.17])]


def reproduction_section(record: RunRecord) -> list[Flowable]:
    s = record.summary
    out: list[Flowable] = [PageBreak(), heading("Reproduction record")]
    out.append(key_values([(str(k), v) for k, v in record.meta.items()], 0.32))
    analysis = [
        (f"analysis {key}", summary_value(s, (key,)))
        for key in (
            "software_version",
            "status",
            "controller",
            "seed",
            "sample_rate_hz",
            "n_samples",
            "cycle_sha256",
            "unstable_at_s",
        )
        if key in s
    ]
    if analysis:
        out += [gap(2), key_values(analysis, 0.32)]
    out += [para("Bench JSON", "h2"), json_block(record.bench)]
    out += [para("Profile JSON", "h2"), json_block(record.profile)]
    return out
