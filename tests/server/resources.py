"""What the REST API tests create through the API: profile documents, registered benches,
turning cycles."""

from __future__ import annotations

from typing import Any

from controller.data.builtin import load_profile
from tests.server.conftest import Api


def profile_doc(name: str = "25t", **changes: Any) -> dict[str, Any]:
    doc = load_profile("20t").model_dump(mode="json")
    doc.update(name=name, **changes)
    return doc


def register_bench(api: Api, name: str = "b1") -> dict[str, Any]:
    r = api.post("/api/benches", role="admin", json={"name": name})
    assert r.status_code == 201, r.text
    doc: dict[str, Any] = r.json()
    return doc


def turn_csv(seconds: float, radius_m: float) -> bytes:
    """A left turn of ``radius_m`` at 10 km/h (cycle CSV with curvature)."""
    n = round(seconds * 500) + 1
    lines = ["t_s,slope_deg,v_target_kmh,curvature_1_m"]
    lines += [f"{k * 0.002:.3f},0,10,{1 / radius_m:.9g}" for k in range(n)]
    return ("\n".join(lines) + "\n").encode()
