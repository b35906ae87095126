"""Every answer is described by the OpenAPI document, exactly: each route is called for real
(a live server and worker, a run at pace fast, a campaign, jobs, a recording) and its answer
validated against the schema the route declares; an answer has no key its schema does not
describe, and a key the schema requires is in every answer (so a response model can neither
drop nor invent a field). And every route declares what it answers."""

from __future__ import annotations

from collections import defaultdict
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import httpx
import jsonschema  # type: ignore[import-untyped]
from fastapi.routing import APIRoute, iter_route_contexts

from server.main import create_app
from server.settings import Settings
from tests.server.conftest import LiveServer, WorkerThread, fast_run, wait_for, wait_run
from tests.server.resources import profile_doc, turn_csv

ENDED = ("completed", "aborted", "failed")
KNOWN_BROKEN: set[tuple[str, str]] = set()
"""Operations that fail today for a reason of their own (the exercise says which)."""
OPEN = {"EStopAnswer", "BenchEStop"}
"""Answer models that are not closed: the e-stop's (``server.api.routes.estop``, on the
safety path, left as it was tuned), which are built as models, never from a dict, so that
no key can be filtered out of them."""

# an integer is an int: 2.0 is not (jsonschema's own "integer" takes it)
StrictValidator = jsonschema.validators.extend(
    jsonschema.Draft202012Validator,
    type_checker=jsonschema.Draft202012Validator.TYPE_CHECKER.redefine(
        "integer", lambda _checker, value: isinstance(value, int) and not isinstance(value, bool)
    ),
)


@dataclass(frozen=True)
class Answer:
    """One call: the operation (method and OpenAPI path), its status, media type and JSON."""

    method: str
    path: str
    status: int
    media_type: str
    body: Any


class Caller:
    """Calls the live server and keeps every answer (``path`` is the OpenAPI path; its
    parameters come as keywords)."""

    def __init__(self, live: LiveServer) -> None:
        self.live = live
        self.answers: list[Answer] = []

    def __call__(
        self,
        method: str,
        path: str,
        role: str | None = "operator",
        expect: int = 200,
        client: httpx.Client | None = None,
        params: dict[str, Any] | None = None,
        json: Any = None,
        data: dict[str, Any] | None = None,
        files: dict[str, Any] | None = None,
        **path_params: Any,
    ) -> Any:
        http = client or self.live.http
        headers = self.live.headers(role) if role is not None else {}
        r = http.request(
            method,
            path.format(**path_params),
            headers=headers,
            params=params,
            json=json,
            data=data,
            files=files,
        )
        assert r.status_code == expect, (method, path, path_params, r.status_code, r.text[:500])
        media_type = r.headers.get("content-type", "").split(";")[0]
        is_json = media_type == "application/json" and r.status_code != 204
        body = r.json() if is_json else None
        self.answers.append(Answer(method.lower(), path, r.status_code, media_type, body))
        return body if is_json else r


def torque_csv(seconds: float) -> bytes:
    """A cycle of drive torques (t_s, slope_deg, T_d_l_Nm, T_d_r_Nm) at 500 Hz."""
    n = round(seconds * 500) + 1
    lines = ["t_s,slope_deg,T_d_l_Nm,T_d_r_Nm"]
    lines += [f"{k * 0.002:.3f},0,100,100" for k in range(n)]
    return ("\n".join(lines) + "\n").encode()


SOIL = {
    "name": "my-sand",
    "n": 1.1,
    "k_c_kn_m_n1": 0.99,
    "k_phi_kn_m_n2": 1528.43,
    "cohesion_kpa": 1.04,
    "friction_angle_deg": 28.0,
    "shear_modulus_k_m": 0.025,
}
STUDY: dict[str, Any] = {
    "name": "answers",
    "base": {"profile": "20t", "cycle": "pivot", "bench": "paper"},
    "vary": [{"path": "profile.mass_kg", "values": [18000, 20000]}],
}
COURSE_CSV = (
    b"s_m,slope_deg,v_target_kmh,curvature_1_m,terrain\n"
    b"0,0,10,0,hard\n50,2,10,0,my-sand\n100,0,10,0,hard\n"
)


def gpx_route(n: int = 60, step_deg: float = 5e-5) -> bytes:
    """A GPX track of ``n`` points about 5.6 m apart going north, climbing 0.1 m a point."""
    points = "".join(
        f'<trkpt lat="{48.0 + i * step_deg:.7f}" lon="11.0"><ele>{500 + 0.1 * i:.2f}</ele></trkpt>'
        for i in range(n)
    )
    return (
        '<?xml version="1.0"?><gpx version="1.1" creator="test"'
        ' xmlns="http://www.topografix.com/GPX/1/1">'
        f"<trk><trkseg>{points}</trkseg></trk></gpx>"
    ).encode()


def wait_job(call: Caller, job_id: int) -> dict[str, Any]:
    def ended() -> dict[str, Any] | None:
        job: dict[str, Any] = call.live.http.get(
            f"/api/jobs/{job_id}", headers=call.live.headers("viewer")
        ).json()
        return job if job["state"] in ("completed", "failed") else None

    job: dict[str, Any] = wait_for(ended, f"job {job_id}", timeout=300)
    return job


def exercise(call: Caller) -> None:
    """Every route, with data: each answer kept by ``call``."""
    live = call.live
    # --- auth, users and tokens -------------------------------------------------------
    call("GET", "/api/health", role=None)
    call("GET", "/api/meta", role="viewer")
    call("GET", "/api/auth/session", role=None)
    call("GET", "/api/auth/session", role="viewer")
    call("GET", "/api/auth/me", role="viewer")
    user = call(
        "POST",
        "/api/users",
        role="admin",
        expect=201,
        json={"username": "ana", "password": "correct horse", "role": "operator"},
    )
    call("GET", "/api/users", role="admin")
    call("PATCH", "/api/users/{user_id}", role="admin", json={"role": "viewer"}, user_id=user["id"])
    with httpx.Client(base_url=live.url, timeout=30) as browser:
        login = {"username": "ana", "password": "correct horse"}
        call("POST", "/api/auth/login", role=None, client=browser, json=login)
        call("GET", "/api/auth/session", role=None, client=browser)
        call("GET", "/api/auth/me", role=None, client=browser)
        password = {"password": "battery staple"}
        call("POST", "/api/auth/password", role=None, expect=204, client=browser, json=password)
        call("POST", "/api/auth/logout", role=None, expect=204, client=browser)
    token = call("POST", "/api/tokens", role="admin", expect=201, json={"name": "script"})
    call("GET", "/api/tokens", role="admin")
    call("DELETE", "/api/tokens/{token_id}", role="admin", expect=204, token_id=token["id"])

    # --- profiles ---------------------------------------------------------------------
    call("GET", "/api/profiles", role="viewer")
    call("POST", "/api/profiles", expect=201, json=profile_doc("25t", mass_kg=25000))
    call("GET", "/api/profiles/{ref}", role="viewer", ref="25t")
    call("PUT", "/api/profiles/{ref}", json=profile_doc("25t", mass_kg=25500), ref="25t")
    call("GET", "/api/profiles/{ref}/versions", role="viewer", ref="25t")
    call("POST", "/api/eri", role="viewer", json=profile_doc("with-steering"))
    call("POST", "/api/eri", role="viewer", json=profile_doc("no-steering", steering=None))
    call("POST", "/api/profiles", expect=201, json=profile_doc("gone"))
    call("DELETE", "/api/profiles/{ref}", expect=204, ref="gone")

    # --- cycles: a speed cycle, a turning one, one of drive torques --------------------
    call("GET", "/api/cycles", role="viewer")
    upload = {"file": ("turn.csv", turn_csv(1.0, 15.0), "text/csv")}
    call("POST", "/api/cycles", expect=201, data={"name": "turn-1s"}, files=upload)
    upload = {"file": ("torque.csv", torque_csv(1.0), "text/csv")}
    call("POST", "/api/cycles", expect=201, data={"name": "torque-1s"}, files=upload)
    for ref in ("straight", "turn-1s", "torque-1s"):
        call("GET", "/api/cycles/{ref}", role="viewer", ref=ref)
        preview = call(
            "GET", "/api/cycles/{ref}/preview", role="viewer", params={"points": 50}, ref=ref
        )
    assert "T_d_l_Nm" in preview and "v_target_kmh" not in preview
    call("GET", "/api/cycles/{ref}/cycle.csv", role="viewer", ref="turn-1s")
    call("DELETE", "/api/cycles/{ref}", expect=204, ref="torque-1s")

    # --- terrains and courses: an uploaded soil, a course naming it, a GPS route ---------
    call("GET", "/api/terrains", role="viewer")
    call("POST", "/api/terrains", expect=201, json={**SOIL, "description": "test soil"})
    call("POST", "/api/terrains", expect=201, json={**SOIL, "name": "gone-soil"})
    call("GET", "/api/terrains/{name}", role="viewer", name="my-sand")
    call("DELETE", "/api/terrains/{name}", expect=204, name="gone-soil")
    upload = {"file": ("course.csv", COURSE_CSV, "text/csv")}
    call("POST", "/api/cycles", expect=201, data={"name": "my-course"}, files=upload)
    upload = {"file": ("route.gpx", gpx_route(), "application/gpx+xml")}
    gpx = {"name": "route", "smooth_m": "50", "v_kmh": "15", "terrain": "dry-sand"}
    call("POST", "/api/cycles/gpx", expect=201, data=gpx, files=upload)
    for ref in ("sand-hill", "my-course"):
        call("GET", "/api/cycles/{ref}/course", role="viewer", params={"points": 50}, ref=ref)

    # --- benches: sim-1 connected (the worker), rig-off registered, never connected -----
    call("POST", "/api/benches", role="admin", expect=201, json={"name": "rig-off"})
    call("POST", "/api/benches", role="admin", expect=201, json={"name": "rig-gone"})
    call("POST", "/api/benches/{ref}/token", role="admin", expect=201, ref="rig-off")
    call("DELETE", "/api/benches/{ref}", role="admin", expect=204, ref="rig-gone")

    # --- runs: one finished at pace fast with a criterion, one queued and stopped --------
    criteria = [{"metric": "mu.filtered.within_2pct", "op": ">=", "threshold": 0.5}]
    run = fast_run(live, "slopes-1s", 1.0, "30t", bench="sim-1", criteria=criteria)
    assert run["state"] == "completed", run
    wait_for(
        lambda: live.http.get(f"/api/runs/{run['id']}", headers=live.headers()).json()[
            "validation"
        ],
        "the run's model validation",
    )
    call("GET", "/api/benches", role="viewer")
    call("GET", "/api/benches/{ref}", role="viewer", ref="sim-1")
    queued = call(
        "POST",
        "/api/runs",
        expect=201,
        json={
            "profile": "20t",
            "cycle": "straight",
            "bench": "rig-off",
            "criteria": criteria,
            "terrain": "my-sand",
        },
    )
    call("GET", "/api/runs/{run_id}/series", role="viewer", run_id=queued["id"])
    call("POST", "/api/runs/{run_id}/stop", expect=202, run_id=queued["id"])
    call("GET", "/api/runs", role="viewer")
    call("GET", "/api/runs", role="viewer", params={"state": "completed", "profile": "30t"})
    call("GET", "/api/runs/{run_id}", role="viewer", run_id=run["id"])
    call("GET", "/api/runs/{run_id}/events", role="viewer", run_id=run["id"])
    call("GET", "/api/runs/{run_id}/series", role="viewer", run_id=run["id"])
    series = {"points": 100, "t_from": 0.2, "t_to": 0.8, "columns": "t_s,mu_pct"}
    call("GET", "/api/runs/{run_id}/series", role="viewer", params=series, run_id=run["id"])
    validation = {"points": 50}
    call("GET", "/api/runs/{run_id}/validation", role="viewer", params=validation, run_id=run["id"])
    for report in ("report.csv", "report.pdf", "data.mf4"):
        call("GET", f"/api/runs/{{run_id}}/{report}", role="viewer", run_id=run["id"])
    full = live.http.get(f"/api/runs/{run['id']}/report.csv", headers=live.headers()).content

    # --- recorded data ----------------------------------------------------------------
    csv = b"\n".join(full.split(b"\n")[: 1 + 501]) + b"\n"
    recording = call(
        "POST",
        "/api/recordings",
        expect=201,
        data={"profile": "30t", "name": "export"},
        files={"file": ("run.csv", csv, "text/csv")},
    )
    call("GET", "/api/recordings", role="viewer")
    points = {"points": 50}
    call(
        "GET",
        "/api/recordings/{recording_id}",
        role="viewer",
        params=points,
        recording_id=recording["id"],
    )
    call(
        "GET",
        "/api/recordings/{recording_id}/report.pdf",
        role="viewer",
        recording_id=recording["id"],
    )

    # --- schedules and a campaign -----------------------------------------------------
    group = {"name": "g1", "profile": "20t", "cycle": "slopes-1s", "criteria": criteria}
    body = {"name": "mini", "groups": [group]}
    schedule = call("POST", "/api/schedules", expect=201, json=body)
    call("PUT", "/api/schedules/{ref}", json={**body, "description": "one group"}, ref="mini")
    call("GET", "/api/schedules", role="viewer")
    call("GET", "/api/schedules/{ref}", role="viewer", ref="mini")
    started = call(
        "POST",
        "/api/schedules/{ref}/start",
        expect=201,
        json={"pace": "fast", "bench": "sim-1"},
        ref=schedule["id"],
    )
    call("GET", "/api/campaigns/{campaign_id}", role="viewer", campaign_id=started["campaign_id"])
    for run_id in started["run_ids"]:
        wait_run(live, run_id, ENDED)
    call("GET", "/api/campaigns", role="viewer")
    call("GET", "/api/campaigns/{campaign_id}", role="viewer", campaign_id=started["campaign_id"])
    call("GET", "/api/schedules/{ref}/report.csv", role="viewer", ref="mini")
    call("GET", "/api/schedules/{ref}/report.pdf", role="viewer", ref="mini")
    call("POST", "/api/schedules", expect=201, json={**body, "name": "gone"})
    call("DELETE", "/api/schedules/{ref}", expect=204, ref="gone")

    # --- identification and verification jobs on the simulated bench --------------------
    ident = call("POST", "/api/benches/{ref}/identify", expect=201, json={}, ref="sim-1")
    daily = {"profile": "30t", "daily": True}
    verify = call("POST", "/api/benches/{ref}/verify", expect=201, json=daily, ref="sim-1")
    call("GET", "/api/jobs/{job_id}", role="viewer", job_id=verify["job_id"])
    for job in (ident, verify):
        wait_job(call, job["job_id"])
        call("GET", "/api/jobs/{job_id}", role="viewer", job_id=job["job_id"])
    call("GET", "/api/jobs/{job_id}/certificate.pdf", role="viewer", job_id=verify["job_id"])
    call("GET", "/api/benches/{ref}/verifications", role="viewer", ref="sim-1")
    call("GET", "/api/bench-parameters", role="viewer")
    call("GET", "/api/meta", role="viewer")

    # --- a study of two variants on the server's local cluster --------------------------
    study = call("POST", "/api/studies", expect=202, json=STUDY)
    call("GET", "/api/studies", role="viewer")

    def finished() -> dict[str, Any] | None:
        doc: dict[str, Any] = call.live.http.get(
            f"/api/studies/{study['id']}", headers=call.live.headers("viewer")
        ).json()
        return doc if doc["state"] != "running" else None

    wait_for(finished, f"study {study['id']}", timeout=300)
    call("GET", "/api/studies/{study_id}", role="viewer", study_id=study["id"])
    call("GET", "/api/studies/{study_id}/results.parquet", role="viewer", study_id=study["id"])
    call("GET", "/api/studies/{study_id}/results.csv", role="viewer", study_id=study["id"])

    # --- the e-stop, last: a queued run cancelled, the connected bench confirms ---------
    call(
        "POST",
        "/api/runs",
        expect=201,
        json={"profile": "20t", "cycle": "straight", "bench": "rig-off"},
    )
    call("POST", "/api/estop", role="viewer")


# --- the OpenAPI document's schemas --------------------------------------------------------


def inline(doc: dict[str, Any], schema: Any, refs: int = 0) -> Any:
    """``schema`` with every ``$ref`` into the document replaced by what it names."""
    if isinstance(schema, list):
        return [inline(doc, s, refs) for s in schema]
    if not isinstance(schema, dict):
        return schema
    if "$ref" in schema:
        assert refs < 20, f"a schema that refers to itself: {schema['$ref']}"
        node: Any = doc
        for part in schema["$ref"].removeprefix("#/").split("/"):
            node = node[part]
        rest = {k: v for k, v in schema.items() if k != "$ref"}
        return inline(doc, {**node, **rest}, refs + 1)
    return {k: inline(doc, v, refs) for k, v in schema.items()}


def typed(schema: dict[str, Any]) -> bool:
    """Says what comes back: an object with its properties (or a list of them), not an
    object of anything."""
    if "anyOf" in schema:
        return all(typed(s) for s in schema["anyOf"])
    if schema.get("type") == "array":
        return typed(schema.get("items", {}))
    return bool(schema.get("properties"))


def closed_keys(
    schema: dict[str, Any], value: Any, where: str, seen: dict[str, set[str]]
) -> list[str]:
    """What is wrong with ``value``'s keys: a key its object's schema does not describe, one
    the schema requires and it has not, an object schema left open. ``seen``: the keys met
    per object schema (by title)."""
    if "anyOf" in schema:
        fits = [s for s in schema["anyOf"] if StrictValidator(s).is_valid(value)]
        if not fits:
            return [f"{where}: fits none of its schemas"]
        return closed_keys(fits[0], value, where, seen)
    problems: list[str] = []
    if isinstance(value, dict):
        properties = schema.get("properties")
        if properties is None:  # a free-form document, or a map of one schema
            extra = schema.get("additionalProperties")
            if isinstance(extra, dict) and extra:
                for key, item in value.items():
                    problems += closed_keys(extra, item, f"{where}.{key}", seen)
            return problems
        if schema.get("additionalProperties") is not False and schema.get("title") not in OPEN:
            problems.append(f"{where}: the schema {schema.get('title')} lets other keys in")
        problems += [f"{where}.{k}: not in its schema" for k in value if k not in properties]
        problems += [
            f"{where}.{k}: required, absent" for k in schema.get("required", ()) if k not in value
        ]
        seen[schema.get("title", where)] |= set(value)
        for key, item in value.items():
            if key in properties:
                problems += closed_keys(properties[key], item, f"{where}.{key}", seen)
    elif isinstance(value, list) and isinstance(schema.get("items"), dict):
        for i, item in enumerate(value):
            problems += closed_keys(schema["items"], item, f"{where}[{i}]", seen)
    return problems


def declared_properties(schema: Any, out: dict[str, set[str]]) -> dict[str, set[str]]:
    """Every object schema's properties within ``schema``, by title."""
    if isinstance(schema, dict):
        if isinstance(schema.get("properties"), dict):
            out[schema.get("title", "?")] = set(schema["properties"])
        for value in schema.values():
            declared_properties(value, out)
    elif isinstance(schema, list):
        for value in schema:
            declared_properties(value, out)
    return out


def test_every_answer_is_what_its_schema_says(live: LiveServer, live_bench: WorkerThread) -> None:
    """Each route called for real; each answer validated against the schema the route
    declares (an integer is an int), with no key the schema does not describe and every
    key it requires; every key an answer's schema lists is met in some answer; every
    operation of the document answered with success at least once."""
    call = Caller(live)
    exercise(call)
    doc = live.app.openapi()
    problems: list[str] = []
    seen: dict[str, set[str]] = defaultdict(set)
    declared: dict[str, set[str]] = {}
    answered = set()
    for a in call.answers:
        where = f"{a.method.upper()} {a.path} {a.status}"
        if (a.method, a.path) in KNOWN_BROKEN:
            continue
        responses = doc["paths"][a.path][a.method]["responses"]
        assert str(a.status) in responses, f"{where}: the status is not in the document"
        answered.add((a.method, a.path))
        content = responses[str(a.status)].get("content", {})
        if a.status == 204:
            assert not content, f"{where}: a 204 with content"
            continue
        assert a.media_type in content, f"{where}: {a.media_type} is not in {list(content)}"
        if a.media_type != "application/json":
            continue
        schema = inline(doc, content[a.media_type]["schema"])
        declared_properties(schema, declared)
        problems += [
            f"{where}: {e.json_path}: {e.message[:200]}"
            for e in StrictValidator(schema).iter_errors(a.body)
        ]
        problems += closed_keys(schema, a.body, where, seen)
    never = {title: keys - seen[title] for title, keys in declared.items() if keys - seen[title]}
    assert problems == [], "\n".join(problems)
    assert never == {}, "keys a schema lists that no answer had"
    operations = {(m, p) for p, item in doc["paths"].items() for m in item}
    assert operations - KNOWN_BROKEN - answered == set(), "operations the exercise did not answer"


def test_every_route_declares_its_answer(tmp_path: Path) -> None:
    """Every route of the app (but the pages, outside ``/api``) is in the OpenAPI document
    with its success status: 204 without content, a file with its media type, JSON with a
    typed schema (objects with their keys, not a map of anything)."""
    app = create_app(Settings(data_dir=tmp_path / "data"))
    doc = app.openapi()
    # the routes as the document is made from them (an included router's with its prefix)
    routes = [r for r in iter_route_contexts(app.routes) if isinstance(r.original_route, APIRoute)]
    assert len(routes) >= 60
    missing = []
    for route in routes:
        assert route.path is not None
        if not route.include_in_schema:
            if route.path.startswith("/api"):
                missing.append(f"{route.path}: left out of the document")
            continue
        for method in route.methods or ():
            status = str(route.status_code or 200)
            responses = doc["paths"][route.path][method.lower()]["responses"]
            content = responses.get(status, {}).get("content", {})
            if status not in responses:
                missing.append(f"{method} {route.path}: no {status}")
            elif status == "204":
                if content:
                    missing.append(f"{method} {route.path}: a 204 with content")
            elif not content or not all(c.get("schema") for c in content.values()):
                missing.append(f"{method} {route.path}: {status} without a schema")
            elif "application/json" in content:
                schema = inline(doc, content["application/json"]["schema"])
                if not typed(schema):
                    missing.append(f"{method} {route.path}: {status} untyped: {schema}")
    assert missing == [], "\n".join(missing)
