"""The sections of a run's PDF report about its results, each a list of flowables.

Every section works on a failed run too (empty summary, no rows): it then says what is
missing and why, instead of failing the report. What was run (profile, bench, loop,
reproduction record) is in :mod:`server.reports.pdf_setup`. An open-loop experiment's run
(``open_loop`` set) is no load emulation: its report is :func:`experiment_story`.
"""

from __future__ import annotations

from typing import Any

from reportlab.platypus import Flowable, PageBreak  # type: ignore[import-untyped]

from controller.procedures.experiments import experiment_named
from controller.sim.validation import ModelValidation
from controller.vocabulary import EndStatus
from server.reports import figures
from server.reports.experiment import ExperimentSeries
from server.reports.pdf_kit import (
    figure,
    fixed,
    gap,
    heading,
    key_values,
    para,
    pass_cell,
    share_pct,
    sig,
    table,
    text_of,
    verdict_box,
)
from server.reports.pdf_setup import (
    bench_section,
    operation_section,
    profile_section,
    reproduction_section,
)
from server.reports.pdf_terrain import terrain_section
from server.reports.record import RunRecord
from server.reports.series import RunSeries
from server.reports.steering import SteeringSeries


def run_verdict(record: RunRecord) -> bool | None:
    """False unless the run completed; then its criteria's verdict (None without criteria)."""
    if record.meta.get("state") != EndStatus.COMPLETED:
        return False
    return record.passed


def _missing(record: RunRecord, what: str) -> Flowable:
    state = record.meta.get("state") or "unknown"
    reason = record.meta.get("reason") or "no reason given"
    return para(f"{what} not available: the run has no analysis (state {state}, {reason}).")


def title_section(record: RunRecord) -> list[Flowable]:
    m = record.meta
    state, reason, detail = m.get("state"), m.get("reason"), m.get("detail")
    caption = f"state: {text_of(state)}; reason: {text_of(reason)}"
    if detail:
        caption += f"; {detail}"
    facts = [
        ("run", m.get("run_id")),
        (
            "profile",
            f"{text_of(m.get('profile_name'))} (version {text_of(m.get('profile_version'))})",
        ),
        ("cycle", m.get("cycle_name")),
        ("bench", m.get("bench_name")),
        (
            ("experiment", f"{m['open_loop']} (open loop)")
            if m.get("open_loop")
            else ("controller", m.get("controller"))
        ),
        ("pace", m.get("pace")),
        ("terrain", m.get("terrain") or "hard"),
        ("samples", m.get("samples")),
        ("duration", sig(record.summary.get("duration_s"), 6, "s")),
        ("started / ended", f"{text_of(m.get('started_at'))} / {text_of(m.get('ended_at'))}"),
    ]
    if m.get("schedule_name") is not None:
        facts.append(
            (
                "campaign",
                f"{m.get('schedule_name')}, group {text_of(m.get('group_name'))},"
                f" repetition {text_of(m.get('repetition'))}",
            )
        )
    return [
        para("DDTV Bench: run report", "title"),
        para(f"Run {text_of(m.get('run_id'))}", "h2"),
        verdict_box(run_verdict(record), caption),
        gap(),
        key_values(facts),
    ]


def criteria_section(record: RunRecord) -> list[Flowable]:
    out: list[Flowable] = [heading("Acceptance criteria")]
    if not record.criteria:
        return [*out, para("No acceptance criteria were set for this run.")]
    rows: list[list[Any]] = [["criterion", "metric", "condition", "value", "result"]]
    for c in record.criteria:
        rows.append(
            [
                c.label or c.metric,
                c.metric,
                f"{c.op} {c.threshold:g}",
                sig(c.value, 6) if c.value is not None else "n/a (no value)",
                pass_cell(c.passed),
            ]
        )
    return [*out, table(rows, [0.28, 0.27, 0.13, 0.17, 0.15])]


def results_section(record: RunRecord) -> list[Flowable]:
    """mu raw and filtered, tracking per side, energy."""
    s = record.summary
    out: list[Flowable] = [heading("Load emulation error µ, eq. (26)")]
    mu = s.get("mu")
    if not isinstance(mu, dict):
        out.append(_missing(record, "µ statistics"))
    else:
        rows: list[list[Any]] = [
            ["", "included", "excluded", "within ±2 %", "within ±5 %", "mean", "RMS", "max |µ|"]
        ]
        for kind, label in (("raw", "raw (500 Hz)"), ("filtered", "filtered (5 Hz)")):
            st = mu.get(kind) or {}
            rows.append(
                [
                    label,
                    text_of(st.get("n_included")),
                    text_of(st.get("n_excluded")),
                    share_pct(st.get("within_2pct")),
                    share_pct(st.get("within_5pct")),
                    fixed(st.get("mean_pct"), 3, "%"),
                    fixed(st.get("rms_pct"), 3, "%"),
                    fixed(st.get("max_abs_pct"), 3, "%"),
                ]
            )
        out.append(table(rows, [0.16, 0.1, 0.1, 0.12, 0.12, 0.13, 0.13, 0.14], align_right_from=1))
        noise = mu.get("noise") or {}
        out.append(
            para(
                f"Samples with |T_ref| < {text_of(mu.get('exclusion_nm'))} N·m are excluded."
                f" Filter: {text_of(mu.get('filter'))}, applied to T_ref and T_act before eq. (26)."
                f" Share of the raw µ variance above the cut-off:"
                f" {share_pct(noise.get('high_frequency_share'), 1)}; torque-sensor noise"
                f" ({text_of(noise.get('torque_noise_nm'))} N·m) alone would give"
                f" {fixed(noise.get('sensor_noise_expected_rms_pct'), 3)} % RMS.",
                "small",
            )
        )
    out.append(heading("Speed tracking and energy"))
    tracking = s.get("tracking")
    if not isinstance(tracking, dict):
        out.append(_missing(record, "Tracking errors"))
    else:
        rows = [["side", "RMS |omega_t - omega_r|", "max |omega_t - omega_r|", "lag"]]
        for side in ("left", "right"):
            tr = tracking.get(side) or {}
            rows.append(
                [
                    side,
                    sig(tr.get("rms_kmh"), 4, "km/h"),
                    sig(tr.get("max_abs_kmh"), 4, "km/h"),
                    sig(tr.get("lag_ms"), 4, "ms"),
                ]
            )
        out.append(table(rows, [0.16, 0.28, 0.28, 0.28], align_right_from=1))
    energy = s.get("energy_kwh")
    if isinstance(energy, dict):
        out.append(gap(2))
        rows = [["side", "drive energy delivered", "regenerated"]]
        for side, key in (("left", "l"), ("right", "r")):
            rows.append(
                [
                    side,
                    fixed(energy.get(f"drive_{key}_kwh"), 4, "kWh"),
                    fixed(energy.get(f"regen_{key}_kwh"), 4, "kWh"),
                ]
            )
        out.append(table(rows, [0.16, 0.42, 0.42], align_right_from=1))
    return [*out, *terrain_section(record)]


def figures_section(series: RunSeries | None) -> list[Flowable]:
    out: list[Flowable] = [heading("Figures (the paper's Fig. 11-13)")]
    if series is None or series.samples == 0:
        return [*out, para("No samples were recorded: nothing to plot.")]
    out.append(
        para(
            f"{series.samples} samples; curves decimated for plotting to the minimum and maximum"
            " of each time bucket (extremes kept); the stored data is not decimated.",
            "small",
        )
    )
    out += [figure(figures.speed_figure(series)), figure(figures.torque_figure(series))]
    out += [figure(figures.mu_figure(series)), figure(figures.slope_figure(series))]
    if series.hull_speed_kmh is not None:
        out.append(figure(figures.vehicle_figure(series)))
    return out


def _mu_row(label: str, st: dict[str, Any]) -> list[Any]:
    return [
        label,
        text_of(st.get("n_included")),
        share_pct(st.get("within_2pct")),
        share_pct(st.get("within_5pct")),
        fixed(st.get("mean_pct"), 3, "%"),
        fixed(st.get("rms_pct"), 3, "%"),
        fixed(st.get("max_abs_pct"), 3, "%"),
    ]


def steering_section(record: RunRecord, steering: SteeringSeries | None) -> list[Flowable]:
    """The steering page of a run that turned: per-side mu, the steering summary,
    the path, per-side torques and mu, and the steady turns beside the closed form."""
    if steering is None:
        return []
    s = record.summary
    out: list[Flowable] = [PageBreak(), heading("Skid steering: load and µ per side")]
    per_side = (s.get("mu") or {}).get("per_side") or {}
    rows: list[list[Any]] = [
        ["side", "included", "within ±2 %", "within ±5 %", "mean", "RMS", "max |µ|"]
    ]
    exclusion = None
    for side in ("left", "right"):
        doc = per_side.get(side) or {}
        exclusion = doc.get("exclusion_nm", exclusion)
        for kind, label in (("filtered", "filtered"), ("raw", "raw")):
            rows.append(_mu_row(f"{side}, {label}", doc.get(kind) or {}))
    out.append(table(rows, [0.2, 0.12, 0.13, 0.13, 0.14, 0.14, 0.14], align_right_from=1))
    st = s.get("steering") or {}
    out.append(
        key_values(
            [
                ("turning samples", text_of(st.get("turning_samples"))),
                ("mean yaw rate |Omega|", sig(st.get("mean_yaw_rate_rad_s"), 4, "rad/s")),
                (
                    "mean turning radius, bench / cycle",
                    f"{sig(st.get('mean_turning_radius_m'), 4, 'm')} /"
                    f" {sig(st.get('mean_target_radius_m'), 4, 'm')}",
                ),
                ("peak outer drive torque", fixed(st.get("peak_outer_torque_nm"), 0, "N·m")),
                ("peak inner drive torque", fixed(st.get("peak_inner_torque_nm"), 0, "N·m")),
            ]
        )
    )
    out.append(
        para(
            "T_ref,j: the road's load on side j at the bench's measured track speeds (side loads"
            " with Nikitin's turning moment and the 2 x 2 inertia, docs/physics.md §16.6);"
            f" T_act,j: side j's torque sensor. |T_ref,j| < {text_of(exclusion)} N·m excluded"
            " (half the vehicle's threshold).",
            "small",
        )
    )
    out += [
        figure(figures.path_figure(steering)),
        figure(figures.side_torque_figure(steering)),
        figure(figures.side_mu_figure(steering, float(exclusion or 0.0))),
    ]
    out.append(heading("Steady turns against the closed form (docs/physics.md §16.3)"))
    if not steering.steady_turns:
        return [*out, para("No turn held one curvature and speed long enough (4 s).")]
    rows = [
        [
            "held",
            "radius cycle / bench",
            "outer: bench",
            "closed form",
            "inner: bench",
            "closed form",
            "speed ratio / kinematic",
        ]
    ]
    for turn in steering.steady_turns:
        rows.append(
            [
                f"{turn.start_s:.1f}-{turn.end_s:.1f} s {turn.direction}",
                f"{turn.target_radius_m:.2f} / {turn.measured_radius_m:.2f} m",
                fixed(turn.outer_nm, 0),
                f"{fixed(turn.closed_outer_nm, 0)} ({_off(turn.outer_nm, turn.closed_outer_nm)})",
                fixed(turn.inner_nm, 0),
                f"{fixed(turn.closed_inner_nm, 0)} ({_off(turn.inner_nm, turn.closed_inner_nm)})",
                f"{turn.speed_ratio:.4f} / {turn.kinematic_ratio:.4f}",
            ]
        )
    out.append(table(rows, [0.17, 0.15, 0.11, 0.16, 0.11, 0.16, 0.14], align_right_from=1))
    out.append(
        para(
            "Means over the second half of each held turn; drive torques in N·m. The closed form"
            " is evaluated at the motion the bench measured (mean speed and turning radius"
            " mean |v| / mean |Omega|), so it checks the emulated load, whatever the driver"
            " reached; in brackets the bench's deviation from it.",
            "small",
        )
    )
    return out


def _off(measured: float, expected: float) -> str:
    if not expected:
        return "-"
    return f"{(measured - expected) / abs(expected) * 100:+.2f} %"


def windows_section(record: RunRecord) -> list[Flowable]:
    out: list[Flowable] = [heading("Load torque per window (Table 3 style)")]
    windows = record.summary.get("windows")
    if not isinstance(windows, list):
        return [*out, _missing(record, "The window table")]
    if not windows:
        return [*out, para("No window of the analysis lies within this run.")]
    rows: list[list[Any]] = [
        [
            "start (s)",
            "end (s)",
            "slope (deg)",
            "reference load (N·m)",
            "actual load (N·m)",
            "error (%)",
            "road load only (N·m)",
        ]
    ]
    for w in windows:
        rows.append(
            [
                fixed(w.get("start_s"), 2),
                fixed(w.get("end_s"), 2),
                fixed(w.get("slope_deg"), 2),
                fixed(w.get("reference_load_nm"), 2),
                fixed(w.get("actual_load_nm"), 2),
                fixed(w.get("error_pct"), 3),
                fixed(w.get("road_load_only_nm"), 2),
            ]
        )
    out.append(table(rows, [0.1, 0.1, 0.11, 0.18, 0.17, 0.13, 0.21], align_right_from=0))
    out.append(
        para(
            "Means over start <= t < end of T_ref (eq. 24) and T_act (eq. 25), both sides;"
            " error = (reference - actual) / reference. Road load only: m g R (f cos theta +"
            " sin theta) at the window's mean slope (docs/physics.md §11).",
            "small",
        )
    )
    return out


def _fit_rows(left: dict[str, Any], right: dict[str, Any]) -> list[list[Any]]:
    rows: list[list[Any]] = [
        ["side", "RMSE (rad/s)", "RMSE (km/h)", "max (rad/s)", "max (km/h)", "NRMSE"]
    ]
    for side, fit in (("left", left), ("right", right)):
        rows.append(
            [
                side,
                sig(fit.get("rmse_rad_s"), 4),
                sig(fit.get("rmse_kmh"), 4),
                sig(fit.get("max_abs_rad_s"), 4),
                sig(fit.get("max_abs_kmh"), 4),
                sig(fit.get("nrmse"), 4),
            ]
        )
    return rows


def validation_section(record: RunRecord, validation: ModelValidation | None) -> list[Flowable]:
    out: list[Flowable] = [
        heading("Model validation (Section 6.2)"),
        para(
            "The run's measured drive torques and slope replayed through the bench model;"
            " simulated vs measured bench speed per side. NRMSE: RMSE over the measured"
            " speed's range.",
            "small",
        ),
    ]
    radius = record.profile.get("drive_wheel_radius_m")
    if validation is not None:
        held = validation.held_samples
        skipped = (
            f" {held} sample periods have no row (deadlines the loop skipped): the replay"
            " held the last inputs through them and compared only recorded samples."
            if held
            else ""
        )
        out.append(para(f"Replay status: {validation.status}.{skipped}"))
        out.append(
            table(
                _fit_rows(validation.left.as_dict(), validation.right.as_dict()),
                [0.15, 0.17, 0.17, 0.17, 0.17, 0.17],
                align_right_from=1,
            )
        )
        if isinstance(radius, int | float) and validation.t_s.size:
            out.append(figure(figures.validation_figure(validation, float(radius))))
        return out
    if isinstance(record.validation, dict):
        v = record.validation
        out.append(para(f"Replay status: {text_of(v.get('status'))} (figure not redrawn here)."))
        out.append(
            table(
                _fit_rows(v.get("left") or {}, v.get("right") or {}),
                [0.15, 0.17, 0.17, 0.17, 0.17, 0.17],
                align_right_from=1,
            )
        )
        return out
    return [*out, para("Not computed for this run.")]


def run_story(
    record: RunRecord,
    validation: ModelValidation | None,
    series: RunSeries | None,
    steering: SteeringSeries | None = None,
) -> list[Flowable]:
    """Every section of the run report, in reading order (the steering page for a run that
    turned)."""
    return [
        *title_section(record),
        *criteria_section(record),
        *results_section(record),
        *figures_section(series),
        *steering_section(record, steering),
        *windows_section(record),
        *validation_section(record, validation),
        *profile_section(record),
        *bench_section(record),
        *operation_section(record),
        *reproduction_section(record),
    ]


def experiment_section(record: RunRecord, series: ExperimentSeries | None) -> list[Flowable]:
    """An open-loop experiment's run: what it commanded, and the command against the torque
    the dynamometers reported, with the shaft speeds."""
    name = str(record.meta.get("open_loop"))
    out: list[Flowable] = [heading(f"Open-loop experiment: {name}")]
    try:
        experiment = experiment_named(name)
    except KeyError:
        out.append(para(f"{name!r} is not an experiment this software knows."))
    else:
        out.append(para(f"{experiment.description}."))
        rows: list[list[Any]] = [["piece", "from", "duration", "command, both sides"]]
        start = 0.0
        for i, (seconds, torque) in enumerate(experiment.schedule, 1):
            rows.append(
                [str(i), fixed(start, 1, "s"), fixed(seconds, 1, "s"), sig(torque, 6, "N·m")]
            )
            start += seconds
        out.append(table(rows, [0.16, 0.28, 0.28, 0.28], align_right_from=1))
    out.append(
        para(
            "The dynamometers were commanded this torque schedule open loop (negative drives the"
            " shaft forward), the test object's drives at 0 N·m, under every limit and stop"
            " path of a run; after it, the controlled stop to rest. No load is emulated, so no"
            " µ, speed tracking or model validation applies. Its record (command, reported"
            " torque, speed) is what the identification fits or the verification check"
            " measures (docs/physics.md §17).",
            "small",
        )
    )
    if series is None or series.samples == 0:
        return [*out, para("No samples were recorded: nothing to plot.")]
    p = series.peak_abs
    rows = [["side", "peak |command|", "peak |reported torque|", "peak |shaft speed|"]]
    for side, j in (("left", 0), ("right", 1)):
        rows.append([side, sig(p[j], 6, "N·m"), sig(p[2 + j], 6, "N·m"), sig(p[4 + j], 5, "rad/s")])
    out.append(table(rows, [0.16, 0.28, 0.28, 0.28], align_right_from=1))
    out.append(
        para(
            f"{series.samples} samples; curves decimated for plotting to the minimum and maximum"
            " of each time bucket (extremes kept); the stored data is not decimated.",
            "small",
        )
    )
    out.append(figure(figures.experiment_figure(series)))
    return out


def experiment_story(record: RunRecord, series: ExperimentSeries | None) -> list[Flowable]:
    """Every section of an open-loop experiment's run report, in reading order: no
    criteria, µ, load-emulation figures, windows or validation (none applies)."""
    return [
        *title_section(record),
        *experiment_section(record, series),
        *bench_section(record),
        *operation_section(record),
        *reproduction_section(record),
    ]
