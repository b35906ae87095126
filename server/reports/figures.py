"""The report's figures as PNG bytes: the paper's Figs. 11-15, from decimated curves.

Each function draws on its own :class:`matplotlib.figure.Figure` with an Agg canvas, so
nothing touches pyplot's global state (the server renders reports from worker threads).
Sizes are for an A4 page, 7 in wide at 150 dpi, fonts 8-9 pt: readable when printed.

* :func:`speed_figure`: Fig. 11 (a), reference vs actual bench speed, one panel per side;
* :func:`torque_figure`: Fig. 11 (b), reference vs actual total load torque (eqs. 24-25);
* :func:`mu_figure`: Fig. 11 (c), mu (eq. 26) per raw sample as a scatter, the filtered mu as
  a line, and the +-2 % and +-5 % bands;
* :func:`slope_figure`: the slope the run drove;
* :func:`path_figure`, :func:`side_torque_figure`, :func:`side_mu_figure`: the steering page:
  the path driven against the cycle's, load torque with its reference per side,
  filtered mu per side;
* :func:`validation_figure`: Figs. 14-15, simulated vs measured bench speed per side and
  their difference (Section 6.2);
* :func:`experiment_figure`: an open-loop experiment's run, per side the dynamometer's
  torque command against the torque its drive reports, and the shaft speeds.
"""

from __future__ import annotations

import io
from typing import Any

import numpy as np
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from controller.sim.validation import ModelValidation
from server.reports.decimate import MinMaxBuckets
from server.reports.experiment import ExperimentSeries
from server.reports.series import KMH_PER_M_S, XY, RunSeries
from server.reports.steering import SteeringSeries

WIDTH_IN = 7.0
DPI = 150
MU_BANDS_PCT = (2.0, 5.0)
MU_MIN_SCALE_PCT = 6.0  # the +-5 % band always in view
MU_MAX_SCALE_PCT = 30.0  # beyond this a few spikes near the exclusion would flatten the rest

_REF: dict[str, Any] = {"color": "black", "linewidth": 1.0, "linestyle": "--"}
_LEFT: dict[str, Any] = {"color": "tab:blue", "linewidth": 0.9}
_RIGHT: dict[str, Any] = {"color": "tab:red", "linewidth": 0.9}


def _figure(height_in: float, rows: int = 1) -> tuple[Figure, list[Axes]]:
    fig = Figure(figsize=(WIDTH_IN, height_in), dpi=DPI, layout="constrained")
    FigureCanvasAgg(fig)
    axes = [fig.add_subplot(rows, 1, i + 1) for i in range(rows)]
    for ax in axes:
        ax.grid(True, linewidth=0.4, alpha=0.6)
        ax.tick_params(labelsize=8)
    return fig, axes


def _png(fig: Figure) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=DPI)
    return buf.getvalue()


def _time_axis(ax: Axes) -> None:
    ax.set_xlabel("Time (s)", fontsize=9)


def speed_figure(series: RunSeries) -> bytes:
    """Fig. 11 (a): reference speed (eq. 19) and actual bench speed, left and right."""
    fig, axes = _figure(4.4, rows=2)
    unit = series.speed_unit
    for ax, side, curve, style in (
        (axes[0], "left", series.speed_left, _LEFT),
        (axes[1], "right", series.speed_right, _RIGHT),
    ):
        ax.plot(*curve, label=f"actual ({side})", **style)
        ax.plot(*series.speed_ref, label="reference", **_REF)
        ax.set_ylabel(f"Speed ({unit})", fontsize=9)
        ax.set_title(f"(a) Speed tracking, {side} side", fontsize=9, loc="left")
        ax.legend(fontsize=8, loc="best")
    _time_axis(axes[1])
    return _png(fig)


def torque_figure(series: RunSeries) -> bytes:
    """Fig. 11 (b): reference load torque (eq. 24) vs actual (eq. 25), both sides, in kN m."""
    fig, (ax,) = _figure(2.6)
    t_act, v_act = series.torque_act_nm
    t_ref, v_ref = series.torque_ref_nm
    ax.plot(t_act, v_act / 1000.0, label="actual T_act (sum of drive torques)", **_LEFT)
    ax.plot(t_ref, v_ref / 1000.0, label="reference T_ref (road load + inertia)", **_REF)
    ax.set_ylabel("Total load torque (kN·m)", fontsize=9)
    ax.set_title("(b) Total load torque", fontsize=9, loc="left")
    ax.legend(fontsize=8, loc="best")
    _time_axis(ax)
    return _png(fig)


def mu_scale_pct(series: RunSeries) -> float:
    """The +- y range of the mu plot: the filtered mu fits, within 6..30 %."""
    filt = series.mu_filtered_pct[1]
    peak = float(np.max(np.abs(filt))) if filt.size else 0.0
    return float(np.clip(1.2 * peak, MU_MIN_SCALE_PCT, MU_MAX_SCALE_PCT))


def mu_figure(series: RunSeries) -> bytes:
    """Fig. 11 (c): mu per raw sample (scatter), filtered mu (line), the +-2 / +-5 % bands."""
    fig, (ax,) = _figure(2.9)
    scale = mu_scale_pct(series)
    t_raw, raw = series.mu_raw_pct
    ax.scatter(
        t_raw,
        np.clip(raw, -scale, scale),
        s=1.5,
        color="tab:gray",
        alpha=0.6,
        linewidths=0,
        label="raw (500 Hz samples)",
    )
    ax.plot(
        *series.mu_filtered_pct,
        color="tab:blue",
        linewidth=0.9,
        label="filtered (5 Hz zero-phase low-pass)",
    )
    ax.axhspan(-MU_BANDS_PCT[0], MU_BANDS_PCT[0], color="tab:green", alpha=0.10, linewidth=0)
    for band, style in zip(MU_BANDS_PCT, ("--", ":"), strict=True):
        for sign in (1.0, -1.0):
            ax.axhline(
                sign * band,
                color="tab:green",
                linestyle=style,
                linewidth=0.9,
                label=f"±{band:g} %" if sign > 0 else None,
            )
    ax.set_ylim(-scale, scale)
    ax.set_ylabel("µ (%)", fontsize=9)
    ax.set_title(
        f"(c) Load emulation error µ (|T_ref| < {series.exclusion_nm:g} N·m excluded)",
        fontsize=9,
        loc="left",
    )
    off = int(np.count_nonzero(np.abs(raw) > scale))
    if off:
        ax.text(
            0.01,
            0.03,
            f"{off} raw points beyond ±{scale:.0f} % drawn at the edge",
            transform=ax.transAxes,
            fontsize=7,
            color="dimgray",
        )
    ax.legend(fontsize=7, loc="upper right", ncols=2, markerscale=4)
    _time_axis(ax)
    return _png(fig)


def path_figure(series: SteeringSeries) -> bytes:
    """The path of the vehicle centre (x-y, m, equal scales): as the bench drove it (its
    speeds integrated) and as the cycle asked for it (v_target and curvature)."""
    fig, (ax,) = _figure(3.6)
    ax.plot(*series.path_target_m, label="cycle (v_target, curvature)", **_REF)
    ax.plot(*series.path_bench_m, label="bench (speeds integrated)", **_LEFT)
    x0, y0 = series.path_bench_m
    ax.plot(x0[:1], y0[:1], "o", color="black", markersize=3, label="start")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x (m)", fontsize=9)
    ax.set_ylabel("y (m)", fontsize=9)
    ax.set_title("Path of the vehicle centre (left turns to +y)", fontsize=9, loc="left")
    ax.legend(fontsize=8, loc="best")
    return _png(fig)


def side_torque_figure(series: SteeringSeries) -> bytes:
    """Per side: the load torque the bench put on the drive (T_act,j, its torque sensor) and
    the road's (T_ref,j, docs/physics.md §16.6), kN m."""
    fig, axes = _figure(4.4, rows=2)
    _side_torques(
        axes,
        (series.torque_ref_l_nm, series.torque_act_l_nm),
        (series.torque_ref_r_nm, series.torque_act_r_nm),
        measured="actual T_act ({side})",
        reference="reference T_ref (side load + inertia)",
        ylabel="Load torque (kN·m)",
        title="Load torque, {side} side",
    )
    _time_axis(axes[1])
    return _png(fig)


def _side_torques(
    axes: list[Axes],
    left: tuple[XY, XY],
    right: tuple[XY, XY],
    *,
    measured: str,
    reference: str,
    ylabel: str,
    title: str,
) -> None:
    """Per side, on ``axes[0]`` (left) and ``axes[1]`` (right): a measured torque against its
    reference (dashed), each ``(reference, measured)``, in kN m; ``{side}`` in a label or
    the title is the side."""
    for ax, side, (ref, act), style in (
        (axes[0], "left", left, _LEFT),
        (axes[1], "right", right, _RIGHT),
    ):
        ax.plot(act[0], act[1] / 1000.0, label=measured.format(side=side), **style)
        ax.plot(ref[0], ref[1] / 1000.0, label=reference.format(side=side), **_REF)
        ax.set_ylabel(ylabel, fontsize=9)
        ax.set_title(title.format(side=side), fontsize=9, loc="left")
        ax.legend(fontsize=8, loc="best")


def side_mu_figure(series: SteeringSeries, exclusion_nm: float) -> bytes:
    """Filtered mu per side with the +-2 / +-5 % bands."""
    fig, (ax,) = _figure(2.6)
    ax.plot(*series.mu_l_filtered_pct, label="left (filtered)", **_LEFT)
    ax.plot(*series.mu_r_filtered_pct, label="right (filtered)", **_RIGHT)
    for band, style in zip(MU_BANDS_PCT, ("--", ":"), strict=True):
        for sign in (1.0, -1.0):
            ax.axhline(sign * band, color="tab:green", linestyle=style, linewidth=0.9)
    peak = max(
        [
            float(np.nanmax(np.abs(c[1])))
            for c in (series.mu_l_filtered_pct, series.mu_r_filtered_pct)
            if c[1].size and np.isfinite(c[1]).any()
        ]
        or [0.0]
    )
    scale = float(np.clip(1.2 * peak, MU_MIN_SCALE_PCT, MU_MAX_SCALE_PCT))
    ax.set_ylim(-scale, scale)
    ax.set_ylabel("µ (%)", fontsize=9)
    ax.set_title(f"µ per side (|T_ref,j| < {exclusion_nm:g} N·m excluded)", fontsize=9, loc="left")
    ax.legend(fontsize=8, loc="upper right", ncols=2)
    _time_axis(ax)
    return _png(fig)


def vehicle_figure(series: RunSeries) -> bytes:
    """The emulated hull's speed against the reference (top) and each track's slip
    (bottom): a run recorded with the vehicle columns (docs/physics.md §18)."""
    assert series.hull_speed_kmh is not None
    assert series.slip_l is not None and series.slip_r is not None
    fig, axes = _figure(4.0, rows=2)
    axes[0].plot(*series.hull_speed_kmh, label="hull", **_LEFT)
    if series.speed_unit == "km/h":
        axes[0].plot(*series.speed_ref, label="track (reference, omega R)", **_REF)
    axes[0].set_ylabel("Speed (km/h)", fontsize=9)
    axes[0].set_title("Hull speed", fontsize=9, loc="left")
    axes[0].legend(fontsize=8, loc="best")
    axes[1].plot(*series.slip_l, label="left", **_LEFT)
    axes[1].plot(*series.slip_r, label="right", **_RIGHT)
    axes[1].set_ylabel("Slip (0..1)", fontsize=9)
    axes[1].set_title("Track slip", fontsize=9, loc="left")
    axes[1].legend(fontsize=8, loc="best")
    _time_axis(axes[1])
    return _png(fig)


def slope_figure(series: RunSeries) -> bytes:
    """The road slope of the run (deg, positive uphill)."""
    fig, (ax,) = _figure(1.9)
    ax.plot(*series.slope_deg, color="tab:brown", linewidth=1.0)
    ax.set_ylabel("Slope (deg)", fontsize=9)
    ax.set_title("Road slope", fontsize=9, loc="left")
    _time_axis(ax)
    return _png(fig)


def validation_curves(
    validation: ModelValidation, radius_m: float, max_buckets: int = 1000, block: int = 50_000
) -> list[XY]:
    """Decimated (t_s, km/h) of simulated left, measured left, simulated right, measured
    right, and the differences left and right, from a :class:`ModelValidation`."""
    kmh = radius_m * KMH_PER_M_S
    buckets = MinMaxBuckets(6, max_buckets)
    sim, rec, t = validation.simulated_rad_s, validation.recorded_rad_s, validation.t_s
    for i in range(0, t.shape[0], block):  # slices, so the km/h copies stay one block
        s, r = sim[i : i + block] * kmh, rec[i : i + block] * kmh
        buckets.add(t[i : i + block], np.column_stack([s[:, 0], r[:, 0], s[:, 1], r[:, 1], s - r]))
    return buckets.result()


def validation_figure(validation: ModelValidation, radius_m: float) -> bytes:
    """Figs. 14-15: measured vs simulated bench speed per side, and simulated - measured."""
    curves = validation_curves(validation, radius_m)
    fig, axes = _figure(5.6, rows=3)
    for ax, side, sim, rec, fit in (
        (axes[0], "left", curves[0], curves[1], validation.left),
        (axes[1], "right", curves[2], curves[3], validation.right),
    ):
        ax.plot(*rec, label="measured (bench)", color="black", linewidth=1.0)
        ax.plot(*sim, label="simulated (model)", color="tab:orange", linewidth=0.9, linestyle="--")
        ax.set_ylabel("Speed (km/h)", fontsize=9)
        ax.set_title(
            f"({'a' if side == 'left' else 'b'}) {side.capitalize()} side: RMSE"
            f" {fit.rmse_kmh:.4g} km/h, max {fit.max_abs_kmh:.4g} km/h, NRMSE {fit.nrmse:.3g}",
            fontsize=9,
            loc="left",
        )
        ax.legend(fontsize=8, loc="best")
    axes[2].plot(*curves[4], label="left", **_LEFT)
    axes[2].plot(*curves[5], label="right", **_RIGHT)
    axes[2].set_ylabel("Sim. - meas. (km/h)", fontsize=9)
    axes[2].set_title("(c) Difference", fontsize=9, loc="left")
    axes[2].legend(fontsize=8, loc="best")
    _time_axis(axes[2])
    return _png(fig)


def has_points(curve: XY) -> bool:
    """True when a decimated curve has anything to draw."""
    return bool(curve[0].size)


def experiment_figure(series: ExperimentSeries) -> bytes:
    """An open-loop experiment: per side the torque command (dashed) and the torque the
    dynamometer's drive reports (kN m, + braking), then both shaft speeds (rad/s)."""
    fig, axes = _figure(6.2, rows=3)
    _side_torques(
        axes,
        (series.command_left_nm, series.reported_left_nm),
        (series.command_right_nm, series.reported_right_nm),
        measured="reported T_D ({side})",
        reference="command T_D,cmd",
        ylabel="Torque (kN·m)",
        title="Dynamometer torque, {side} side (+ braking)",
    )
    axes[2].plot(*series.speed_left_rad_s, label="left", **_LEFT)
    axes[2].plot(*series.speed_right_rad_s, label="right", **_RIGHT)
    axes[2].set_ylabel("Shaft speed (rad/s)", fontsize=9)
    axes[2].set_title("Shaft speed (speed sensor)", fontsize=9, loc="left")
    axes[2].legend(fontsize=8, loc="best")
    _time_axis(axes[2])
    return _png(fig)
