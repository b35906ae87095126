"""Client errors in one shape: FastAPI's own ``{"detail": [{"loc", "msg", "type"}]}``, so
a 422 from a body model and one from the core's file rules read the same."""

from __future__ import annotations

from typing import Any

from fastapi import HTTPException

from controller.data.errors import InputError


def field_error(
    status: int, field: str, rule: str, where: str = "body", kind: str = "value_error"
) -> HTTPException:
    """An error about one field: ``loc`` is ``[where, *field.split(".")]``."""
    loc: list[Any] = [where]
    if field and field != "(document)":
        loc += [int(p) if p.isascii() and p.isdigit() else p for p in field.split(".")]
    return HTTPException(status, detail=[{"loc": loc, "msg": rule, "type": kind}])


def unprocessable(field: str, rule: str, where: str = "body") -> HTTPException:
    return field_error(422, field, rule, where)


def from_input_error(err: InputError, where: str = "body", prefix: str = "") -> HTTPException:
    """A core :class:`InputError` (``<source>: <field>: <rule>``) as a 422."""
    field = f"{prefix}.{err.field}" if prefix and err.field != "(document)" else prefix or err.field
    return unprocessable(field, err.rule, where)


def not_found(what: str, ref: object) -> HTTPException:
    return HTTPException(404, detail=f"no {what} {ref!r}")


def conflict(message: str) -> HTTPException:
    return HTTPException(409, detail=message)
