"""Uploads: byte caps enforced while reading (413 naming the limit, nothing kept), the role
checked before the body is read, the event loop free while a large upload is parsed, and the
cycle row cap that keeps a run's ``start`` message inside the bench worker's limit."""

from __future__ import annotations

import http.client
import io
import json
import socket
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import httpx
from pydantic import TypeAdapter

from controller.data.builtin import load_bench, load_profile
from controller.protocol import CycleSpec, Start, encode
from controller.worker.session import MAX_MESSAGE_BYTES
from server.uploads import (
    BENCH_JSON_MAX_BYTES,
    CYCLE_JSON_MAX_BYTES,
    CYCLE_MAX_ROWS,
    CYCLE_UPLOAD_MAX_BYTES,
    FORM_FIELD_MAX_BYTES,
    PROFILE_JSON_MAX_BYTES,
    RECORDING_UPLOAD_MAX_BYTES,
    REQUEST_MAX_BYTES,
    START_MARGIN_BYTES,
    WORKER_MESSAGE_MAX_BYTES,
    CycleScan,
    MiB,
    cycle_problem,
    scan_cycle,
)
from tests.server.conftest import Api, LiveServer, cycle_csv, wait_for

HEADER = b"t_s,slope_deg,v_target_kmh\n"


def stored(api: Api) -> dict[str, Any]:
    return {
        what: api.get(f"/api/{what}", role="admin").json()
        for what in ("cycles", "recordings", "profiles", "benches")
    }


def temp_files(api: Api) -> list[Path]:
    folder = api.ctx.settings.data_dir / "tmp"
    return list(folder.iterdir()) if folder.is_dir() else []


def long_cycle(rows: int) -> bytes:
    """A valid cycle CSV of ``rows`` samples at 500 Hz (about 30 bytes a row)."""
    lines = (f"{i * 0.002:.3f},4.000000000,12.000000000\n" for i in range(rows))
    return HEADER + "".join(lines).encode()


# --- the caps ------------------------------------------------------------------------------


def test_the_cycle_caps_fit_the_workers_message_limit() -> None:
    """A run's ``start`` carries the cycle as CSV text in JSON: the cycle's caps leave the
    rest of the message (profile, bench, envelope) its margin under the worker's limit."""
    assert WORKER_MESSAGE_MAX_BYTES == MAX_MESSAGE_BYTES
    assert CYCLE_JSON_MAX_BYTES + START_MARGIN_BYTES == MAX_MESSAGE_BYTES
    # the longest row of the cap's docstring, its line end escaped
    row = ",".join(["-1.2345678901234567e+05"] * 4) + "\n"
    assert len(TypeAdapter(str).dump_json(row)) - 2 == 97
    assert CYCLE_MAX_ROWS * 97 + len(HEADER) <= CYCLE_JSON_MAX_BYTES
    # the byte cap with an escaped CR LF on every row
    assert CYCLE_UPLOAD_MAX_BYTES + 2 * CYCLE_MAX_ROWS <= CYCLE_JSON_MAX_BYTES
    start = Start(
        run_id="r" * 128,
        profile=load_profile("20t").model_dump(mode="json"),
        bench=load_bench("combined").model_dump(mode="json"),
        cycle=CycleSpec(csv="x", name="n" * 128),
        initial_speed_kmh=-123.456,
    )
    rest_bytes = len(encode(start).encode()) - len('"x"')
    assert rest_bytes + PROFILE_JSON_MAX_BYTES + FORM_FIELD_MAX_BYTES < START_MARGIN_BYTES


def test_the_scan_counts_the_csv_as_the_start_message_writes_it() -> None:
    """JSON length as pydantic (``Start``'s encoder) writes the string, every character
    that needs escaping included; rows after the header; the first row not UTF-8."""
    text = "t_s,slope_deg,v_target_kmh\r\n# " + "".join(map(chr, range(128))) + " é ø €\n0,0,0"
    scan = scan_cycle(io.BytesIO(text.encode()))
    assert scan.json_bytes == len(TypeAdapter(str).dump_json(text))
    assert (scan.rows, scan.not_utf8_row) == (3, None)  # the comment's \n too
    # a character split across the scan's 1 MiB blocks is still UTF-8
    split = b"#" * (MiB - 1) + "é".encode() + b"\n0,0,0\n"
    json_bytes = len(TypeAdapter(str).dump_json(split.decode()))
    assert scan_cycle(io.BytesIO(split)) == CycleScan(1, json_bytes, None)
    latin1 = HEADER + b"0,0,0\n# Messung f\xfcr 20 t\n"
    assert scan_cycle(io.BytesIO(latin1)).not_utf8_row == 3
    # the row cap: at it, fine; one more (with or without a final line end), refused
    at_cap = HEADER + b"0,0,0\n" * CYCLE_MAX_ROWS
    assert cycle_problem(io.BytesIO(at_cap)) is None
    for over in (at_cap + b"0,0,0\n", at_cap + b"0,0,0"):
        problem = cycle_problem(io.BytesIO(over))
        assert problem is not None and problem.startswith(f"at most {CYCLE_MAX_ROWS} rows")


# --- caps while reading ----------------------------------------------------------------------


def test_an_upload_over_its_cap_is_413_naming_the_limit_and_keeps_nothing(api: Api) -> None:
    """Each endpoint's cap, declared in the headers or counted as the body comes in."""
    before = stored(api)
    cases: list[tuple[str, str, dict[str, Any], str]] = [
        (
            "/api/cycles",
            "operator",
            {"data": {"name": "big"}, "files": {"file": ("c.csv", cycle_csv(1.0))}},
            f"cycle upload over the {CYCLE_UPLOAD_MAX_BYTES // MiB} MiB limit",
        ),
        (
            "/api/recordings",
            "operator",
            {"data": {"profile": "20t"}, "files": {"file": ("r.csv", b"t_s\n")}},
            f"recording upload over the {RECORDING_UPLOAD_MAX_BYTES // MiB} MiB limit",
        ),
    ]
    caps = {"/api/cycles": CYCLE_UPLOAD_MAX_BYTES, "/api/recordings": RECORDING_UPLOAD_MAX_BYTES}
    for url, role, body, detail in cases:
        # a declared length over the cap: refused from the headers
        headers = {**api.as_(role), "Content-Length": str(caps[url] + 1)}
        r = api.client.post(url, headers=headers, **body)
        assert (r.status_code, r.json()) == (413, {"detail": detail})

    # no declared length (chunked): refused once the bytes received pass the cap
    def chunked(payload: bytes) -> Iterator[bytes]:
        yield from (payload[i : i + 4096] for i in range(0, len(payload), 4096))

    profile = json.dumps({"name": "huge", "pad": "x" * PROFILE_JSON_MAX_BYTES}).encode()
    bench = json.dumps({"name": "huge", "description": "x" * BENCH_JSON_MAX_BYTES}).encode()
    json_cases = [
        ("POST", "/api/profiles", "operator", profile, "profile JSON over the 1 MiB limit"),
        ("PUT", "/api/profiles/20t", "operator", profile, "profile JSON over the 1 MiB limit"),
        ("POST", "/api/eri", "viewer", profile, "profile JSON over the 1 MiB limit"),
        ("POST", "/api/benches", "admin", bench, "bench JSON over the 64 KiB limit"),
    ]
    for method, url, role, payload, detail in json_cases:
        headers = {**api.as_(role), "Content-Type": "application/json"}
        r = api.client.request(method, url, headers=headers, content=chunked(payload))
        assert "content-length" not in r.request.headers
        assert (r.status_code, r.json()) == (413, {"detail": detail}), url
    # one text field of a form over its own cap
    r = api.post(
        "/api/cycles",
        data={"name": "big", "description": "x" * (FORM_FIELD_MAX_BYTES + 1)},
        files={"file": ("c.csv", cycle_csv(1.0))},
    )
    detail = "form field 'description' over the 1 MiB limit"
    assert (r.status_code, r.json()) == (413, {"detail": detail})
    assert stored(api) == before
    assert temp_files(api) == []


def test_upload_forms_answer_as_before(api: Api) -> None:
    """The endpoints parse their forms themselves now; clients see FastAPI's answers."""
    r = api.post("/api/cycles", data={"zzz": "1"}, files={"other": ("a", b"")})
    assert r.status_code == 422
    assert r.json()["detail"] == [
        {"type": "missing", "loc": ["body", "name"], "msg": "Field required", "input": None},
        {"type": "missing", "loc": ["body", "file"], "msg": "Field required", "input": None},
    ]
    r = api.post("/api/cycles", data={"name": "as-text", "file": "t_s\n"})
    (problem,) = r.json()["detail"]
    assert problem["loc"] == ["body", "file"]
    assert problem["msg"] == "Value error, Expected UploadFile, received: <class 'str'>"
    r = api.post("/api/recordings", data={"profile": ""}, files={"file": ("r.csv", b"t_s\n")})
    assert [p["loc"] for p in r.json()["detail"]] == [["body", "profile"]]
    bad = {**api.as_("operator"), "Content-Type": "multipart/form-data; boundary=abc"}
    r = api.client.post("/api/cycles", headers=bad, content=b"not a form")
    assert (r.status_code, r.json()) == (400, {"detail": "Invalid multipart data."})
    # a text field may come as a file part (curl -F description=@notes.txt)
    r = api.post(
        "/api/cycles",
        data={"name": "described"},
        files={"file": ("c.csv", cycle_csv(1.0)), "description": ("d.txt", b"from a file")},
    )
    assert r.status_code == 201, r.text
    assert r.json()["description"] == "from a file"
    assert temp_files(api) == []


# --- the role before the body ---------------------------------------------------------------


def refused_early(live: LiveServer, path: str, headers: dict[str, str]) -> tuple[int, Any]:
    """Send a request's head declaring a large body (100 MiB for a file upload, 3 MiB for
    JSON: under the app's ``REQUEST_MAX_BYTES``, which refuses more before any route looks
    at the request) and only 64 KiB of it; the answer read while the rest was never sent."""
    declared = 100 * MiB if headers["Content-Type"].startswith("multipart") else 3 * MiB
    head = f"POST {path} HTTP/1.1\r\nHost: 127.0.0.1:{live.port}\r\n"
    head += "".join(f"{k}: {v}\r\n" for k, v in headers.items())
    head += f"Content-Length: {declared}\r\n\r\n"
    with socket.create_connection(("127.0.0.1", live.port), timeout=60) as sock:
        sock.sendall(head.encode() + b"x" * 65536)
        answer = http.client.HTTPResponse(sock)
        answer.begin()
        return answer.status, json.loads(answer.read())


def test_a_refused_upload_is_answered_before_its_body_is_read(live: LiveServer) -> None:
    form = {"Content-Type": "multipart/form-data; boundary=abc"}
    as_json = {"Content-Type": "application/json"}
    viewer = {"Authorization": f"Bearer {live.tokens['viewer']}"}
    operator = {"Authorization": f"Bearer {live.tokens['operator']}"}
    signin = "sign in, or send Authorization: Bearer TOKEN"
    cases = [
        ("/api/cycles", form, 401, signin),
        ("/api/cycles", {**form, **viewer}, 403, "needs the operator role (you are viewer)"),
        ("/api/recordings", form, 401, signin),
        ("/api/profiles", as_json, 401, signin),
        ("/api/benches", {**as_json, **operator}, 403, "needs the admin role (you are operator)"),
        # signed in, but the declared length is over the cap
        ("/api/profiles", {**as_json, **operator}, 413, "profile JSON over the 1 MiB limit"),
    ]
    before = live.http.get("/api/cycles", headers=live.headers("viewer")).json()
    for path, headers, status, detail in cases:
        assert refused_early(live, path, headers) == (status, {"detail": detail}), path
    assert live.http.get("/api/cycles", headers=live.headers("viewer")).json() == before


def test_an_abandoned_upload_leaves_nothing(live: LiveServer) -> None:
    """The file part streams to a temporary file while the body comes in; a client that
    leaves halfway leaves no file and no cycle."""
    tmp = live.ctx.settings.data_dir / "tmp"
    before = live.http.get("/api/cycles", headers=live.headers("viewer")).json()
    head = (
        f"POST /api/cycles HTTP/1.1\r\nHost: 127.0.0.1:{live.port}\r\n"
        f"Authorization: Bearer {live.tokens['operator']}\r\n"
        "Content-Type: multipart/form-data; boundary=b0undary\r\n"
        f"Content-Length: {100 * MiB}\r\n\r\n"
        '--b0undary\r\nContent-Disposition: form-data; name="name"\r\n\r\nleft\r\n'
        '--b0undary\r\nContent-Disposition: form-data; name="file"; filename="c.csv"\r\n\r\n'
    )
    with socket.create_connection(("127.0.0.1", live.port), timeout=60) as sock:
        sock.sendall(head.encode() + HEADER + b"0,0,0\n" * 1_000_000)
        wait_for(lambda: tmp.is_dir() and list(tmp.iterdir()), "the file part on disk")
    wait_for(lambda: not list(tmp.iterdir()), "the abandoned upload's file to go")
    assert live.http.get("/api/cycles", headers=live.headers("viewer")).json() == before


# --- the loop during an upload ----------------------------------------------------------------


class SentMark(io.BytesIO):
    """A file whose last read (httpx has put the whole body on the wire) is timed."""

    sent_at: float | None = None

    def read(self, size: int | None = -1) -> bytes:
        data = super().read(size)
        if not data and self.sent_at is None:
            self.sent_at = time.perf_counter()
        return data


def test_health_answers_while_a_large_upload_is_parsed(live: LiveServer) -> None:
    """A cycle of 2 million short rows (27 MB: its parse takes far longer than its
    transfer) and health polls meanwhile."""
    lines = (f"{i * 0.002:.3f},0,0\n" for i in range(2_000_000))
    body = SentMark(HEADER + "".join(lines).encode())
    result: dict[str, Any] = {}

    def upload() -> None:
        with httpx.Client(base_url=live.url, headers=live.headers(), timeout=300) as client:
            r = client.post(
                "/api/cycles", data={"name": "long"}, files={"file": ("long.csv", body)}
            )
        result["answered_at"] = time.perf_counter()
        result["response"] = r

    polls: list[tuple[float, float]] = []
    uploader = threading.Thread(target=upload)
    with httpx.Client(base_url=live.url, timeout=300) as health:
        uploader.start()
        while uploader.is_alive():
            sent = time.perf_counter()
            assert health.get("/api/health").json() == {"status": "ok"}
            polls.append((sent, time.perf_counter()))
            time.sleep(0.005)
    uploader.join()
    r = result["response"]
    assert r.status_code == 201, r.text
    assert r.json()["n_samples"] == 2_000_000
    assert body.sent_at is not None
    # after the body was sent: answers came while the server parsed and stored it, and
    # none waited long beside the upload (the old path, parsing on the loop, held one back
    # for most of this time)
    window_s = result["answered_at"] - body.sent_at
    after = [p for p in polls if p[0] > body.sent_at]
    during = [p for p in after if p[1] < result["answered_at"]]
    assert len(during) >= 3, f"{len(during)} health answers while the upload was processed"
    slowest_s = max(answered - sent for sent, answered in after)
    assert slowest_s < window_s / 4, f"a health answer took {slowest_s:.3f} s of {window_s:.3f}"
    assert list((live.ctx.settings.data_dir / "tmp").iterdir()) == []


# --- the cycle's rows -------------------------------------------------------------------------


def test_a_cycle_a_start_message_cannot_carry_is_422_naming_the_rule(sqlite_api: Api) -> None:
    api = sqlite_api
    before = stored(api)
    too_long = HEADER + b"0,0,0\n" * (CYCLE_MAX_ROWS + 1)
    r = api.post("/api/cycles", data={"name": "too-long"}, files={"file": ("c.csv", too_long)})
    assert r.status_code == 422
    (problem,) = r.json()["detail"]
    assert problem["loc"] == ["body", "file"]
    assert problem["msg"] == (
        f"at most {CYCLE_MAX_ROWS} rows after the header (5000 s at 500 Hz), so that a run's"
        " start message fits the bench worker's 256 MiB message limit"
    )
    # characters JSON writes as six: 41 MiB of them are over the 240 MiB
    escaped = HEADER + b"#" + b"\x01" * (41 * MiB) + b"\n" + long_cycle(2)[len(HEADER) :]
    r = api.post("/api/cycles", data={"name": "escaped"}, files={"file": ("c.csv", escaped)})
    assert r.status_code == 422
    (problem,) = r.json()["detail"]
    assert problem["loc"] == ["body", "file"]
    assert problem["msg"].endswith(
        "bytes as JSON text in a run's start message: more than the 240 MiB the bench"
        " worker's 256 MiB message limit leaves for the cycle"
    )
    latin1 = HEADER + b"0,0,0\n0.002,0,0\n# Messung f\xfcr 20 t\n"
    r = api.post("/api/cycles", data={"name": "latin1"}, files={"file": ("c.csv", latin1)})
    assert r.status_code == 422
    assert r.json()["detail"][0]["msg"] == "row 4: not UTF-8 text"
    assert stored(api) == before


def test_every_other_request_body_has_a_bound(sqlite_api: Api) -> None:
    """A JSON body past ``REQUEST_MAX_BYTES`` (a run request, here) is refused with 413
    before the rest is read, and nothing is queued."""
    body = b'{"profile": "20t", "cycle": "straight", "pad": "' + b"x" * REQUEST_MAX_BYTES + b'"}'
    r = sqlite_api.client.post(
        "/api/runs",
        content=body,
        headers={**sqlite_api.as_("operator"), "Content-Type": "application/json"},
    )
    assert r.status_code == 413, r.text
    assert sqlite_api.get("/api/runs").json() == []
    anonymous = sqlite_api.client.post(
        "/api/profiles", content=body, headers={"Content-Type": "application/json"}
    )
    assert anonymous.status_code == 413  # refused before anything reads it
