"""Uploads and other request bodies, read without stalling the event loop.

An endpoint here takes the raw ``Request`` after its role dependency: FastAPI reads form and
body parameters before it runs any dependency, so declaring them would take in the whole
body of a request it then refuses. The body is read chunk by chunk under a byte cap (a
declared ``Content-Length`` over it is refused at once): over it, 413 naming the limit, and
nothing is kept. Parsing and validation run in worker threads; on the loop only chunks are
counted and gathered. Forms are read by ``server.forms``, their file parts kept in temporary
files of the data dir (in memory up to 1 MiB) until the request ends.

Errors keep the shapes FastAPI gave these endpoints: a bad field is a 422 with ``loc``
``["body", field, ...]``, a malformed multipart body a 400.
"""

from __future__ import annotations

import codecs
import email.message
import json
from collections.abc import AsyncGenerator, Sequence
from dataclasses import dataclass
from typing import IO, Any, TypeVar

from fastapi import HTTPException, Request
from fastapi.exceptions import RequestValidationError
from pydantic import BaseModel, ValidationError
from sqlalchemy.orm import Session
from starlette.concurrency import run_in_threadpool
from starlette.requests import ClientDisconnect

KiB = 2**10
MiB = 2**20

CYCLE_UPLOAD_MAX_BYTES = 200 * MiB
"""A cycle upload's request body. With at most ``CYCLE_MAX_ROWS`` rows its CSV is at most
200 MiB + 2 bytes a row (an escaped CR LF) = 205 MiB as JSON text, inside
``CYCLE_JSON_MAX_BYTES`` (characters JSON writes longer still are counted exactly)."""
GPX_UPLOAD_MAX_BYTES = 64 * MiB
"""A GPS route's (GPX) upload: about 400 000 track points, hundreds of kilometres at a point
every few metres. The parser holds every point as objects (some 0.5 kB each), so the cap is
the memory a conversion may take; the course made of it has the cycle caps."""
RECORDING_UPLOAD_MAX_BYTES = 512 * MiB
"""A recording upload's request body (CSV or MDF4 with the form's fields)."""
PROFILE_JSON_MAX_BYTES = 1 * MiB
"""A profile's JSON body (create, new version, ERI); a profile is a few kB."""
BENCH_JSON_MAX_BYTES = 64 * KiB
"""A bench registration's JSON body (a name and a description)."""
FORM_FIELD_MAX_BYTES = 1 * MiB
"""One text field of an upload form (bench parameters as JSON: at most 100 000 characters)."""

REQUEST_MAX_BYTES = 4 * MiB
"""Any other request's body (runs, schedules, sign-in, users, tokens, jobs: JSON of a few
kB): past it, 413 before the rest is read (the app's ``max_body_size``)."""
FORM_SLACK_BYTES = 4 * MiB
"""What an upload form may carry beyond its file (its text fields and multipart framing):
the route's own limit is the file's cap plus this, so the file's cap is the one that names
itself in the 413."""

WORKER_MESSAGE_MAX_BYTES = 256 * MiB
"""The largest message the bench worker takes (``MAX_MESSAGE_BYTES`` of the worker's session,
which the server does not import; a test checks that the two agree)."""
START_MARGIN_BYTES = 16 * MiB
"""Room in a run's ``start`` message for all but the cycle's CSV: the profile, the bench
parameters (fixed-schema documents of a few kB) and the envelope."""
CYCLE_JSON_MAX_BYTES = WORKER_MESSAGE_MAX_BYTES - START_MARGIN_BYTES
"""The most a cycle's CSV may take as JSON text in a run's ``start`` message (240 MiB)."""
CYCLE_SAMPLE_RATE_HZ = 500
"""The sample rate a cycle CSV is parsed at (the core's default), for the row cap's seconds."""
CYCLE_MAX_ROWS = 2_500_000
"""Rows after a cycle CSV's header: 5000 s at 500 Hz. A row of four 23-character numbers
(``-1.2345678901234567e+05``), three commas and a line end is 97 bytes as JSON text (the
line end escaped), so 2.5 million rows take 231 MiB, inside ``CYCLE_JSON_MAX_BYTES``."""

FEED_BYTES = 1 * MiB
"""Body bytes gathered on the loop before a worker thread parses them: few thread hops,
each short."""
SCAN_BYTES = 1 * MiB
"""Block size of the cycle scan: each C call on a block is short, so the loop's thread gets
the GIL between blocks."""

M = TypeVar("M", bound=BaseModel)
MULTIPART = "multipart/form-data"


def size_text(n_bytes: int) -> str:
    return f"{n_bytes // MiB} MiB" if n_bytes % MiB == 0 else f"{n_bytes // KiB} KiB"


def too_large(what: str, cap_bytes: int) -> HTTPException:
    return HTTPException(413, detail=f"{what} over the {size_text(cap_bytes)} limit")


def refuse_declared(request: Request, cap_bytes: int, what: str) -> None:
    """413 for a declared ``Content-Length`` over ``cap_bytes``, before any of the body."""
    declared = request.headers.get("content-length", "")
    if declared.isdigit() and int(declared) > cap_bytes:
        raise too_large(what, cap_bytes)


async def body_blocks(request: Request, cap_bytes: int, what: str) -> AsyncGenerator[bytes, None]:
    """The request body in blocks of about ``FEED_BYTES``; 413 as soon as a declared length
    or the bytes received pass ``cap_bytes``."""
    refuse_declared(request, cap_bytes, what)
    pending: list[bytes] = []
    pending_bytes = total_bytes = 0
    chunks = request.stream()
    while True:
        try:
            chunk = await anext(chunks)
        except StopAsyncIteration:
            break
        except ClientDisconnect:  # a 400 as FastAPI's body reading gave (no traceback)
            raise HTTPException(400, detail=f"the {what} ended early: the client left") from None
        total_bytes += len(chunk)
        if total_bytes > cap_bytes:
            raise too_large(what, cap_bytes)
        pending.append(chunk)
        pending_bytes += len(chunk)
        if pending_bytes >= FEED_BYTES:
            yield b"".join(pending)
            pending.clear()
            pending_bytes = 0
    if pending_bytes:
        yield b"".join(pending)


async def end_read_transaction(db: Session) -> None:
    """End the transaction the role check read in, so a long upload holds no database
    connection (nor, on SQLite, a read snapshot) while its body comes in."""
    await run_in_threadpool(db.commit)


def body_errors(err: ValidationError, missing_input: bool = False) -> list[Any]:
    """Pydantic's errors as FastAPI reports a body's: ``loc`` under ``body``; a form's
    missing field with input null."""
    out = []
    for e in err.errors(include_url=False):
        e = {**e, "loc": ("body", *e["loc"])}
        if missing_input and e["type"] == "missing":
            e["input"] = None
        out.append(e)
    return out


# --- JSON bodies ---------------------------------------------------------------------------


async def json_body(request: Request, model: type[M], cap_bytes: int, what: str) -> M:
    """The body as ``model``, read under ``cap_bytes`` and validated in a worker thread."""
    blocks = [block async for block in body_blocks(request, cap_bytes, what)]
    return await run_in_threadpool(_json_model, request.headers.get("content-type"), blocks, model)


def _is_json(content_type: str | None) -> bool:
    if not content_type:
        return False
    message = email.message.Message()
    message["content-type"] = content_type
    subtype = message.get_content_subtype()
    return message.get_content_maintype() == "application" and (
        subtype == "json" or subtype.endswith("+json")
    )


def _json_model(content_type: str | None, blocks: Sequence[bytes], model: type[M]) -> M:
    """What FastAPI does with a model body: a body not declared JSON is validated as it
    is (and refused: not an object), an empty one is missing."""
    body = b"".join(blocks)
    if not body:
        missing = {"type": "missing", "loc": ("body",), "msg": "Field required", "input": None}
        raise RequestValidationError([missing])
    value: Any = body
    if _is_json(content_type):
        try:
            value = json.loads(body)
        except json.JSONDecodeError as err:
            bad = {
                "type": "json_invalid",
                "loc": ("body", err.pos),
                "msg": "JSON decode error",
                "input": {},
                "ctx": {"error": err.msg},
            }
            raise RequestValidationError([bad], body=err.doc) from None
        except ValueError:  # not UTF-8 (nor UTF-16 or -32)
            raise HTTPException(400, detail="There was an error parsing the body") from None
    try:
        return model.model_validate(value, from_attributes=True)
    except ValidationError as err:
        raise RequestValidationError(body_errors(err), body=value) from None


def _inline(schema: dict[str, Any]) -> dict[str, Any]:
    """A JSON schema with its ``$defs`` written in place (an operation's schema cannot
    point into the components FastAPI builds only from declared bodies)."""
    defs = schema.pop("$defs", {})

    def walk(node: Any) -> Any:
        if isinstance(node, dict):
            ref = node.get("$ref")
            if isinstance(ref, str) and ref.startswith("#/$defs/"):
                rest = {k: walk(v) for k, v in node.items() if k != "$ref"}
                return {**walk(defs[ref.removeprefix("#/$defs/")]), **rest}
            return {k: walk(v) for k, v in node.items()}
        if isinstance(node, list):
            return [walk(v) for v in node]
        return node

    out: dict[str, Any] = walk(schema)
    return out


def json_openapi(model: type[BaseModel]) -> dict[str, Any]:
    """``openapi_extra`` documenting a JSON body of ``model``."""
    schema = _inline(model.model_json_schema())
    return {"requestBody": {"required": True, "content": {"application/json": {"schema": schema}}}}


def form_openapi(model: type[BaseModel]) -> dict[str, Any]:
    """``openapi_extra`` documenting a multipart form of ``model``'s fields."""
    schema = _inline(model.model_json_schema())
    return {"requestBody": {"required": True, "content": {MULTIPART: {"schema": schema}}}}


BODY_RESPONSES: dict[int | str, dict[str, Any]] = {
    413: {"description": "The body is over the endpoint's limit (named in the detail)"},
    422: {
        "description": "Validation Error",
        "content": {
            "application/json": {"schema": {"$ref": "#/components/schemas/HTTPValidationError"}}
        },
    },
}


# --- a cycle in a start message ------------------------------------------------------------

_SHORT_ESCAPES = b'"\\\x08\x0c\n\r\t'
"""Bytes JSON text writes as two characters."""
_LONG_ESCAPES = bytes(sorted(set(range(0x20)) - set(_SHORT_ESCAPES)))
"""Bytes JSON text writes as six (``\\u00XX``)."""
_NL = b"\n"


@dataclass(frozen=True)
class CycleScan:
    """What a run's ``start`` message makes of a cycle CSV."""

    rows: int
    """Rows after the header (counting stops at the first past ``CYCLE_MAX_ROWS``)."""
    json_bytes: int
    """The file as JSON text (a string, its quotes included)."""
    not_utf8_row: int | None
    """The first row (1 = header) that is not UTF-8 text; None: the file is."""


def scan_cycle(stream: IO[bytes]) -> CycleScan:
    """Scan a cycle CSV block by block (in a worker thread: each C call is on one block,
    so the loop's thread gets the GIL between them)."""
    decoder = codecs.getincrementaldecoder("utf-8")()
    line_ends = 0
    json_bytes = 2  # the quotes
    last = b""
    while block := stream.read(SCAN_BYTES):
        buffered: bytes = decoder.getstate()[0]
        if buffered or not block.isascii():
            try:
                decoder.decode(block)
            except UnicodeDecodeError as err:
                row = line_ends + block.count(_NL, 0, max(err.start - len(buffered), 0)) + 1
                return CycleScan(max(line_ends - 1, 0), json_bytes, row)
        line_ends += block.count(_NL)
        short = len(block) - len(block.translate(None, _SHORT_ESCAPES))
        long = len(block) - len(block.translate(None, _LONG_ESCAPES))
        json_bytes += len(block) + short + 5 * long
        last = block[-1:]
        if line_ends - 1 > CYCLE_MAX_ROWS:
            return CycleScan(line_ends - 1, json_bytes, None)
    lines = line_ends + (last not in (b"", _NL))
    try:
        decoder.decode(b"", final=True)
    except UnicodeDecodeError:
        return CycleScan(max(lines - 1, 0), json_bytes, lines)
    return CycleScan(max(lines - 1, 0), json_bytes, None)


def cycle_problem(stream: IO[bytes]) -> str | None:
    """Why a run's ``start`` message could not carry this cycle CSV, or None: text that is
    not UTF-8 (its row named), more than ``CYCLE_MAX_ROWS`` rows after the header, or more
    than ``CYCLE_JSON_MAX_BYTES`` as JSON text."""
    scan = scan_cycle(stream)
    if scan.not_utf8_row is not None:
        return f"row {scan.not_utf8_row}: not UTF-8 text"
    if scan.rows > CYCLE_MAX_ROWS:
        return _too_many_rows()
    if scan.json_bytes > CYCLE_JSON_MAX_BYTES:
        return (
            f"{scan.json_bytes} bytes as JSON text in a run's start message: more than the"
            f" {size_text(CYCLE_JSON_MAX_BYTES)} the bench worker's"
            f" {size_text(WORKER_MESSAGE_MAX_BYTES)} message limit leaves for the cycle"
        )
    return None


def _too_many_rows() -> str:
    return (
        f"at most {CYCLE_MAX_ROWS} rows after the header"
        f" ({CYCLE_MAX_ROWS // CYCLE_SAMPLE_RATE_HZ} s at {CYCLE_SAMPLE_RATE_HZ} Hz), so that"
        f" a run's start message fits the bench worker's"
        f" {size_text(WORKER_MESSAGE_MAX_BYTES)} message limit"
    )
