"""Upload forms (multipart or urlencoded) parsed from the request stream by python-multipart,
in worker threads, under the byte caps of ``server.uploads``.

A form is a pydantic model: its text fields validated as FastAPI validated ``Form``
parameters (an empty text is a missing field; errors with ``loc`` ``["body", field]``), its
``FilePart`` fields files in the data dir. Parts the model does not name are dropped, and
of a name given twice the last counts, so what is kept is bounded by the model's fields.
"""

from __future__ import annotations

import tempfile
from collections.abc import AsyncIterator, Iterator
from contextlib import aclosing, asynccontextmanager, contextmanager
from pathlib import Path
from typing import IO, Annotated, BinaryIO, TypeVar, cast
from urllib.parse import unquote_plus

from fastapi import HTTPException, Request
from fastapi.exceptions import RequestValidationError
from pydantic import BaseModel, PlainValidator, ValidationError, WithJsonSchema
from python_multipart.exceptions import FormParserError
from python_multipart.multipart import MultipartParser, QuerystringParser, parse_options_header
from starlette.concurrency import run_in_threadpool

from server.uploads import (
    FORM_FIELD_MAX_BYTES,
    MULTIPART,
    body_blocks,
    body_errors,
    refuse_declared,
    too_large,
)

F = TypeVar("F", bound=BaseModel)
URLENCODED = "application/x-www-form-urlencoded"


class UploadedFile:
    """A file part of a form, in a temporary file of the data dir (gone once closed)."""

    def __init__(self, filename: str, file: IO[bytes]) -> None:
        self.filename = filename
        self._file = file

    def stream(self) -> BinaryIO:
        """The file from its start (call in a worker thread)."""
        self._file.seek(0)
        return cast(BinaryIO, self._file)

    def path(self) -> Path:
        """The file's path, for readers that open it themselves (a worker thread)."""
        self._file.flush()
        return Path(self._file.name)

    def close(self) -> None:
        self._file.close()


def _expect_file(value: object) -> UploadedFile:
    if not isinstance(value, UploadedFile):
        raise ValueError(f"Expected UploadFile, received: {type(value)}")
    return value


FilePart = Annotated[
    UploadedFile,
    PlainValidator(_expect_file),
    WithJsonSchema(
        {"type": "string", "format": "binary", "contentMediaType": "application/octet-stream"}
    ),
]
"""A form field that is a file (a form model's field of this type)."""


def _decode(raw: bytes | bytearray) -> str:
    """A part's name or text as Starlette decodes it: UTF-8, else Latin-1."""
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError:
        return raw.decode("latin-1")


class _Part:
    """The part being read: where its data goes (a file, a text, or nowhere)."""

    def __init__(self) -> None:
        self.header_name = bytearray()
        self.header_value = bytearray()
        self.disposition = b""
        self.name = ""
        self.filename = ""
        self.file: IO[bytes] | None = None
        self.text: bytearray | None = None


class _FormReader:
    """python-multipart's streaming parsers fed block by block (in worker threads, one call
    at a time), with the form's values kept as they end."""

    def __init__(self, content_type: str | None, model: type[BaseModel], tmp_dir: Path) -> None:
        self.model = model
        self.tmp_dir = tmp_dir
        self.files = {n for n, f in model.model_fields.items() if f.annotation is UploadedFile}
        self.values: dict[str, str | UploadedFile] = {}
        self.part = _Part()
        self.parser: MultipartParser | QuerystringParser | None = None
        kind, params = parse_options_header(content_type)
        if kind == MULTIPART.encode():
            if b"boundary" not in params:
                raise HTTPException(400, detail="Missing boundary in multipart.")
            with _parse_errors():
                self.parser = MultipartParser(
                    params[b"boundary"],
                    {
                        "on_part_begin": self._begin,
                        "on_header_field": self._header_field,
                        "on_header_value": self._header_value,
                        "on_header_end": self._header_end,
                        "on_headers_finished": self._headers_finished,
                        "on_part_data": self._data,
                        "on_part_end": self._end,
                    },
                )
        elif kind == URLENCODED.encode():
            self.parser = QuerystringParser(
                {
                    "on_field_start": self._field_begin,
                    "on_field_name": self._field_name,
                    "on_field_data": self._data,
                    "on_field_end": self._field_end,
                }
            )
        # else: FastAPI read the body of another type as an empty form

    def _begin(self) -> None:
        self.part = _Part()

    def _header_field(self, data: bytes, start: int, end: int) -> None:
        self.part.header_name += data[start:end]

    def _header_value(self, data: bytes, start: int, end: int) -> None:
        self.part.header_value += data[start:end]

    def _header_end(self) -> None:
        if self.part.header_name.lower() == b"content-disposition":
            self.part.disposition = bytes(self.part.header_value)
        self.part.header_name.clear()
        self.part.header_value.clear()

    def _headers_finished(self) -> None:
        _, options = parse_options_header(self.part.disposition)
        if b"name" not in options:
            detail = 'The Content-Disposition header field "name" must be provided.'
            raise HTTPException(400, detail=detail)
        part = self.part
        part.name = _decode(options[b"name"])
        if part.name in self.files and b"filename" in options:
            part.filename = _decode(options[b"filename"])
            self.tmp_dir.mkdir(parents=True, exist_ok=True)
            # closed (so deleted) by close(), whatever becomes of the request
            part.file = tempfile.NamedTemporaryFile(dir=self.tmp_dir, prefix="upload-")  # noqa: SIM115
        elif part.name in self.model.model_fields:
            part.text = bytearray()  # a file part for a text field: its text (curl -F f=@x)

    def _field_begin(self) -> None:
        self.part = _Part()
        self.part.text = bytearray()  # every urlencoded field is a text

    def _field_name(self, data: bytes, start: int, end: int) -> None:
        self.part.header_name += data[start:end]
        if len(self.part.header_name) > FORM_FIELD_MAX_BYTES:
            raise too_large("a form field's name", FORM_FIELD_MAX_BYTES)

    def _data(self, data: bytes, start: int, end: int) -> None:
        part = self.part
        if part.file is not None:
            part.file.write(data[start:end])
        elif part.text is not None:
            part.text += data[start:end]
            if len(part.text) > FORM_FIELD_MAX_BYTES:
                name = part.name or unquote_plus(part.header_name.decode("latin-1"))
                raise too_large(f"form field {name!r}", FORM_FIELD_MAX_BYTES)

    def _end(self) -> None:
        part = self.part
        if part.file is not None:
            part.file.flush()
            self._put(part.name, UploadedFile(part.filename, part.file))
            part.file = None
        elif part.text is not None:
            self._put(part.name, _decode(part.text))

    def _field_end(self) -> None:
        name = unquote_plus(self.part.header_name.decode("latin-1"))  # as Starlette decodes
        if name in self.model.model_fields and self.part.text is not None:
            self._put(name, unquote_plus(self.part.text.decode("latin-1")))

    def _put(self, name: str, value: str | UploadedFile) -> None:
        old = self.values.pop(name, None)
        if isinstance(old, UploadedFile):
            old.close()
        self.values[name] = value

    def write(self, block: bytes) -> None:
        assert self.parser is not None
        with _parse_errors():
            self.parser.write(block)

    def finish(self) -> None:
        assert self.parser is not None
        with _parse_errors():
            self.parser.finalize()

    def validated(self) -> BaseModel:
        """The form as its model; 422 as FastAPI's (an empty text is a missing field)."""
        doc = {k: v for k, v in self.values.items() if v != ""}
        try:
            return self.model.model_validate(doc)
        except ValidationError as err:
            raise RequestValidationError(body_errors(err, missing_input=True)) from None

    def close(self) -> None:
        """Remove the files: the form's and a part's the body stopped in."""
        if self.part.file is not None:
            self.part.file.close()
        for value in self.values.values():
            if isinstance(value, UploadedFile):
                value.close()
        self.values.clear()


@contextmanager
def _parse_errors() -> Iterator[None]:
    """A malformed body: 400 as Starlette answered it."""
    try:
        yield
    except FormParserError:
        raise HTTPException(400, detail="Invalid multipart data.") from None


@asynccontextmanager
async def form_upload(
    request: Request, model: type[F], cap_bytes: int, what: str, tmp_dir: Path
) -> AsyncIterator[F]:
    """The body as a form of ``model``'s fields (its ``FilePart`` fields files in
    ``tmp_dir``), read under ``cap_bytes`` and parsed in worker threads; the files go when
    the block ends."""
    content_type = request.headers.get("content-type")
    reader = await run_in_threadpool(_FormReader, content_type, model, tmp_dir)
    try:
        if reader.parser is not None:
            async with aclosing(body_blocks(request, cap_bytes, what)) as blocks:
                async for block in blocks:
                    await run_in_threadpool(reader.write, block)
            await run_in_threadpool(reader.finish)
        else:
            refuse_declared(request, cap_bytes, what)
        form = await run_in_threadpool(reader.validated)
        assert isinstance(form, model)
        yield form
    finally:
        await run_in_threadpool(reader.close)
