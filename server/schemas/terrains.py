"""Terrains: the built-in ones and those uploaded (``GET /api/terrains``)."""

from __future__ import annotations

from server.schemas.base import Answer, Number


class TerrainPublic(Answer):
    """A terrain and its soil parameters (the public terrain JSON's fields; all null for
    ``hard``, which has no soil)."""

    name: str
    code: int | None
    """Run-data code of a built-in (the column ``terrain``: ``hard`` 0 ... ``snow`` 5);
    None for an uploaded terrain (a run gives it a code from 100 on)."""
    description: str
    soft: bool
    builtin: bool
    n: Number | None
    k_c_kn_m_n1: Number | None
    k_phi_kn_m_n2: Number | None
    cohesion_kpa: Number | None
    friction_angle_deg: Number | None
    shear_modulus_k_m: Number | None
    created_at: str | None
    """When it was uploaded; None for a built-in."""
