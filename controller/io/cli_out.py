"""What the command lines write to stdout: JSON documents and the human-readable summary of
a run (``ddtv simulate``, ``ddtv campaign``, ``ddtv controller run``, ...)."""

from __future__ import annotations

import json
from typing import Any, TextIO

import numpy as np

from controller.jsonsafe import json_safe


def _json_default(value: object) -> object:
    if isinstance(value, np.generic):
        return value.item()
    raise TypeError(f"not JSON serialisable: {type(value).__name__}")


def dump_json(doc: Any, out: TextIO) -> None:
    json.dump(json_safe(doc), out, indent=2, default=_json_default, allow_nan=False)
    out.write("\n")


def print_summary(s: dict[str, Any], out: TextIO) -> None:
    """A human-readable summary of one run."""
    head = f"{s['profile']} on {s['bench']}, cycle {s['cycle']}, {s['controller']}"
    out.write(f"{head}: {s['status']}")
    if s["status"] == "unstable":
        out.write(f" at t = {s['unstable_at_s']:.3f} s")
    out.write(f" ({s['duration_s']:.1f} s, {s['n_samples']} samples)\n")
    mu = s["mu"]
    for kind in ("raw", "filtered"):
        m = mu[kind]
        out.write(
            f"  mu {kind:<8} within +-2 %: {100 * m['within_2pct']:7.3f} %   "
            f"+-5 %: {100 * m['within_5pct']:7.3f} %   mean {m['mean_pct']:+.4f} %   "
            f"RMS {m['rms_pct']:.4f} %   max |mu| {m['max_abs_pct']:.3f} %\n"
        )
    out.write(
        f"  ({mu['filter']}; samples with |T_ref| < {mu['exclusion_nm']:g} N m excluded: "
        f"{mu['raw']['n_excluded']})\n"
    )
    for side, m in mu.get("per_side", {}).items():
        f = m["filtered"]
        out.write(
            f"  mu {side:<8} filtered within +-2 %: {100 * f['within_2pct']:7.3f} %   "
            f"+-5 %: {100 * f['within_5pct']:7.3f} %   RMS {f['rms_pct']:.4f} %"
            f"   (|T_ref,j| < {m['exclusion_nm']:g} N m excluded)\n"
        )
    for side, t in s["tracking"].items():
        out.write(
            f"  tracking {side:<5} RMS {t['rms_kmh']:.6f} km/h   max {t['max_abs_kmh']:.5f} "
            f"km/h   lag {t['lag_ms']:.2f} ms\n"
        )
    e = s["energy_kwh"]
    out.write(
        f"  energy   drive {e['drive_l_kwh']:.4f} / {e['drive_r_kwh']:.4f} kWh, regenerated "
        f"{e['regen_l_kwh']:.4f} / {e['regen_r_kwh']:.4f} kWh (left / right)\n"
    )
