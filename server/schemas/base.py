"""What every answer model is made of: the closed, strict :class:`Answer`, JSON numbers,
bulk samples, keys some answers have, times, and the description of a file answer."""

from __future__ import annotations

from datetime import datetime
from typing import Annotated, Any

from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    PlainSerializer,
    SkipValidation,
    WithJsonSchema,
)


class Answer(BaseModel):
    """An API answer: every key declared, every value as the builder made it."""

    model_config = ConfigDict(strict=True, extra="forbid")


Document = dict[str, Any]
"""A free-form JSON object."""

Number = Annotated[int | float, WithJsonSchema({"type": "number"})]
"""A JSON number, written as it is (an int stays an int, a float a float)."""

_NUMBER_OR_NULL: dict[str, Any] = {"anyOf": [{"type": "number"}, {"type": "null"}]}
Measure = Annotated[int | float, WithJsonSchema(_NUMBER_OR_NULL)]
"""A number that may be undefined: NaN goes out as null."""


def _as_is(value: Any) -> Any:
    return value


def _array(items: dict[str, Any]) -> WithJsonSchema:
    return WithJsonSchema({"type": "array", "items": items})


Samples = Annotated[
    list[float],
    SkipValidation,
    PlainSerializer(_as_is, return_type=Any),
    _array({"type": "number"}),
]
"""A column of samples (``ndarray.tolist()``). Bulk: passed on unchecked and uncopied (an
answer may hold a million values), written as any JSON value."""

MeasuredSamples = Annotated[
    list[float],
    SkipValidation,
    PlainSerializer(_as_is, return_type=Any),
    _array(_NUMBER_OR_NULL),
]
"""A column of measured or simulated samples: numbers, null where undefined (NaN)."""

Rows = Annotated[
    list[list[float | None]],
    SkipValidation,
    PlainSerializer(_as_is, return_type=Any),
    _array({"type": "array", "items": _NUMBER_OR_NULL}),
]
"""Rows of stored samples, one value per column, null where undefined. Bulk, as
:data:`Samples`."""


def _is_none(value: Any) -> bool:
    return value is None


def _present_only(schema: dict[str, Any]) -> None:
    """The schema of a key that is absent rather than null: its type without ``null``."""
    schema.pop("default", None)
    alternatives = [s for s in schema.pop("anyOf") if s.get("type") != "null"]
    schema.update(alternatives[0])


def sometimes(description: str) -> Any:
    """A field some answers have and others have not: None leaves the key out (never
    null), and the schema does not require it."""
    return Field(
        None, exclude_if=_is_none, description=description, json_schema_extra=_present_only
    )


def stamp(value: datetime) -> str:
    """A time the row always has, as ``server.db.runstore.iso`` writes it."""
    return value.isoformat()


def file_answer(media_type: str, what: str) -> dict[int | str, dict[str, Any]]:
    """``responses=`` of a route that answers a file (with ``response_class`` a
    ``Response`` of no media type of its own, so that no JSON answer is described)."""
    text = media_type.startswith("text/")
    schema = {"type": "string"} if text else {"type": "string", "format": "binary"}
    return {200: {"description": what, "content": {media_type: {"schema": schema}}}}
