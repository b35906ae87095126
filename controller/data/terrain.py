"""Terrain: the ground the emulated vehicle drives on (docs/physics.md §18).

``hard`` is the model without soil (no track slip, one rigid inertia): the default, and what
every run did before terrains existed. A soft terrain is a soil of Bekker's pressure-sinkage
and Janosi-Hanamoto's shear model (Wong, *Theory of Ground Vehicles*, ch. 2).

Terrain JSON (public format; every field required, no other field)::

    {"name": "my-sand", "n": 1.1, "k_c_kn_m_n1": 0.99, "k_phi_kn_m_n2": 1528.43,
     "cohesion_kpa": 1.04, "friction_angle_deg": 28.0, "shear_modulus_k_m": 0.025}

``n`` is the exponent of sinkage (dimensionless), ``k_c_kn_m_n1`` the cohesive modulus
(kN/m^(n+1)), ``k_phi_kn_m_n2`` the frictional modulus (kN/m^(n+2)), ``cohesion_kpa`` c,
``friction_angle_deg`` phi and ``shear_modulus_k_m`` K, the shear deformation modulus.

Built-in terrains (Wong, Table 2.3; K is our assumption where the table has none) and their
codes, the run-data column ``terrain``: ``hard`` 0, ``dry-sand`` 1, ``sandy-loam`` 2,
``clayey-soil`` 3, ``heavy-clay`` 4, ``snow`` 5. A terrain read from a file has no code of
its own: whoever records it (a run, a course) gives the file terrains it uses codes from
:data:`FIRST_FILE_TERRAIN_CODE` (100) on, and keeps the code-to-terrain table with the record.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any

from pydantic import BaseModel, ConfigDict, Field, model_validator

from controller.data.errors import InputError, parse_json_model

NonNegative = Annotated[float, Field(ge=0, allow_inf_nan=False)]

HARD = "hard"
"""The terrain without soil: today's rigid model (the default)."""
FIRST_FILE_TERRAIN_CODE = 100
"""The first run-data code a caller gives a terrain read from a file (built-ins: 0-5)."""


class Terrain(BaseModel):
    """A soft soil (docs/physics.md §18.2): Bekker's n, k_c, k_phi and Janosi-Hanamoto's c,
    phi, K. Units in the field names (the kN and kPa of Wong's tables)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    name: Annotated[str, Field(min_length=1, max_length=64)]
    n: Annotated[float, Field(gt=0, le=5, allow_inf_nan=False)]
    """Exponent of sinkage (dimensionless; Wong's soils 0.1-1.6)."""
    k_c_kn_m_n1: NonNegative
    """Cohesive modulus of deformation k_c (kN/m^(n+1))."""
    k_phi_kn_m_n2: NonNegative
    """Frictional modulus of deformation k_phi (kN/m^(n+2))."""
    cohesion_kpa: NonNegative
    """Cohesion c (kPa)."""
    friction_angle_deg: Annotated[float, Field(ge=0, lt=60, allow_inf_nan=False)]
    """Angle of internal shearing resistance phi (deg)."""
    shear_modulus_k_m: Annotated[float, Field(gt=0, le=1, allow_inf_nan=False)]
    """Shear deformation modulus K (m; Wong's soils 0.6-6 cm)."""

    @model_validator(mode="after")
    def _bears_a_load(self) -> Terrain:
        # z0 = (p / (k_c / b + k_phi))^(1/n) needs k_c / b + k_phi > 0, for any width b > 0
        if self.k_c_kn_m_n1 == 0.0 and self.k_phi_kn_m_n2 == 0.0:
            raise ValueError(
                "k_phi_kn_m_n2: must be > 0 when k_c_kn_m_n1 is 0"
                " (k_c / b + k_phi > 0: otherwise the soil bears no load)"
            )
        return self

    @model_validator(mode="after")
    def _gives_traction(self) -> Terrain:
        # F_max = b l c + W tan(phi) must be positive, or nothing could drive on the soil
        if self.cohesion_kpa == 0.0 and self.friction_angle_deg == 0.0:
            raise ValueError(
                "cohesion_kpa: must be > 0 when friction_angle_deg is 0"
                " (F_max = b l c + W tan(phi) > 0: otherwise the soil gives no traction)"
            )
        return self


def _builtin(
    name: str, n: float, k_c: float, k_phi: float, c: float, phi: float, k: float
) -> Terrain:
    return Terrain(
        name=name,
        n=n,
        k_c_kn_m_n1=k_c,
        k_phi_kn_m_n2=k_phi,
        cohesion_kpa=c,
        friction_angle_deg=phi,
        shear_modulus_k_m=k,
    )


BUILTIN_TERRAINS: dict[str, Terrain] = {
    t.name: t
    for t in (
        _builtin("dry-sand", 1.1, 0.99, 1528.43, 1.04, 28.0, 0.025),
        _builtin("sandy-loam", 0.7, 5.27, 1515.04, 1.72, 29.0, 0.025),
        _builtin("clayey-soil", 0.5, 13.19, 692.15, 4.14, 13.0, 0.010),
        _builtin("heavy-clay", 0.11, 1.84, 103.27, 20.69, 6.0, 0.010),
        _builtin("snow", 1.6, 4.37, 196.72, 1.03, 19.7, 0.040),
    )
}
"""The built-in soft soils (Wong, Table 2.3; docs/physics.md §18.6)."""

BUILTIN_TERRAIN_CODES: dict[str, int] = {
    HARD: 0,
    "dry-sand": 1,
    "sandy-loam": 2,
    "clayey-soil": 3,
    "heavy-clay": 4,
    "snow": 5,
}
"""Run-data code of each built-in terrain (the column ``terrain``); stable, public."""

BUILTIN_DESCRIPTIONS: dict[str, str] = {
    HARD: "Hard ground: no soil, no track slip (the rigid model)",
    "dry-sand": "Dry sand (Land Locomotion Lab)",
    "sandy-loam": "Sandy loam (Land Locomotion Lab, 15 % moisture)",
    "clayey-soil": "Clayey soil (Thailand, 38 % moisture)",
    "heavy-clay": "Heavy clay (Waterways Experiment Station, 40 % moisture)",
    "snow": "Snow (US), deep: sinkage beyond the snow depth is not modelled",
}

PARAMETERS = (
    "n",
    "k_c_kn_m_n1",
    "k_phi_kn_m_n2",
    "cohesion_kpa",
    "friction_angle_deg",
    "shear_modulus_k_m",
)
"""The soil fields of a terrain, in the order of the JSON format."""


def terrain_names() -> list[str]:
    """The built-in terrain names in code order, ``hard`` first."""
    return list(BUILTIN_TERRAIN_CODES)


def terrain_code(name: str) -> int | None:
    """The run-data code of the built-in terrain ``name``; None for any other name (a file
    terrain, whose code its caller gives from :data:`FIRST_FILE_TERRAIN_CODE` on)."""
    return BUILTIN_TERRAIN_CODES.get(name)


def list_terrains() -> list[dict[str, Any]]:
    """Every built-in terrain in code order, each ``{"name", "code", "description", "soft"}``
    and the six soil parameters (:data:`PARAMETERS`; ``null`` for ``hard``)."""
    out: list[dict[str, Any]] = []
    for name, code in BUILTIN_TERRAIN_CODES.items():
        soil = BUILTIN_TERRAINS.get(name)
        entry: dict[str, Any] = {
            "name": name,
            "code": code,
            "description": BUILTIN_DESCRIPTIONS[name],
            "soft": soil is not None,
        }
        for field in PARAMETERS:
            entry[field] = None if soil is None else getattr(soil, field)
        out.append(entry)
    return out


def parse_terrain(source: str, data: bytes) -> Terrain:
    """Validate terrain JSON ``data``; any problem is one :class:`InputError` from ``source``.
    A file terrain may not take a built-in's name (the name identifies it in a record)."""
    terrain = parse_json_model(source, data, Terrain)
    if terrain.name in BUILTIN_TERRAIN_CODES:
        raise InputError(
            source, "name", f"{terrain.name!r} is a built-in terrain: give the file its own name"
        )
    return terrain


def load_terrain(ref: str) -> Terrain | None:
    """A built-in terrain name or a terrain JSON file; None for ``hard`` (no soil).

    A built-in name is looked up first, anything else is read as a file."""
    if ref == HARD:
        return None
    if ref in BUILTIN_TERRAINS:
        return BUILTIN_TERRAINS[ref]
    path = Path(ref)
    if not path.is_file():
        known = ", ".join(terrain_names())
        raise InputError(ref, "(file)", f"no such file and no built-in terrain (built-in: {known})")
    return parse_terrain(str(path), path.read_bytes())
