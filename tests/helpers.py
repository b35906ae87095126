"""Small builders the tests share."""

from __future__ import annotations

import io
from typing import Any

import numpy as np

from controller.data.bench import BenchConfig
from controller.data.builtin import load_cycle
from controller.data.profile import VehicleProfile
from controller.physics.eri import eri_breakdown


def scaled_profile(base: VehicleProfile, side_inertia_kg_m2: float) -> VehicleProfile:
    """``base`` with every mass scaled so that its per-side ERI is ``side_inertia_kg_m2``."""
    k = side_inertia_kg_m2 / eri_breakdown(base).side
    doc = base.model_dump()
    doc["name"] = f"{base.name}x{k:.3f}"
    doc["mass_kg"] *= k
    doc["track"] = {name: value * k for name, value in doc["track"].items()}
    doc["roadwheels"]["mass_kg"] *= k
    return VehicleProfile.model_validate(doc)


def bench_with(bench: BenchConfig, **sections: dict[str, Any]) -> BenchConfig:
    """``bench`` with some fields of some sections replaced, validated again."""
    doc = bench.model_dump()
    for section, fields in sections.items():
        if isinstance(doc.get(section), dict):
            doc[section].update(fields)
        else:
            doc[section] = fields
    return BenchConfig.model_validate(doc)


def cycle_csv_text(seconds: float, name: str = "slopes") -> str:
    """The first ``seconds`` of built-in cycle ``name`` as cycle CSV text (500 Hz)."""
    full = load_cycle(name)
    assert full.v_target_kmh is not None
    n = round(seconds * 500) + 1
    out = io.StringIO()
    out.write("t_s,slope_deg,v_target_kmh\n")
    table = np.column_stack([full.t_s[:n], full.slope_deg[:n], full.v_target_kmh[:n]])
    np.savetxt(out, table, fmt="%.9g", delimiter=",")
    return out.getvalue()
