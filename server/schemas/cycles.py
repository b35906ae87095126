"""Driving cycles and their previews."""

from __future__ import annotations

from server.schemas.base import Answer, Number, Samples, sometimes


class CyclePublic(Answer):
    id: int
    name: str
    description: str
    builtin: bool
    kind: str
    sha256: str
    n_samples: int
    duration_s: Number
    created_at: str


class CyclePreview(Answer):
    """The cycle decimated for a plot: a speed cycle has ``v_target_kmh`` (and
    ``curvature_1_m`` if it turns), a cycle of drive torques ``T_d_l_Nm`` and ``T_d_r_Nm``."""

    id: int
    name: str
    kind: str
    t_s: Samples
    slope_deg: Samples
    v_target_kmh: Samples | None = sometimes("km/h (a speed cycle)")
    curvature_1_m: Samples | None = sometimes("1/m (a cycle that turns)")
    T_d_l_Nm: Samples | None = sometimes("N m (a cycle of drive torques)")
    T_d_r_Nm: Samples | None = sometimes("N m (a cycle of drive torques)")
