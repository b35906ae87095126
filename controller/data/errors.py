"""The one error type for bad input: it names the file, the field and the rule broken."""

from __future__ import annotations

import json
from typing import TypeVar

from pydantic import BaseModel, ValidationError

M = TypeVar("M", bound=BaseModel)


class InputError(ValueError):
    """Bad input file or value. ``str(err)`` is one line: ``<source>: <field>: <rule>``."""

    def __init__(self, source: str, field: str, rule: str) -> None:
        self.source = source
        self.field = field
        self.rule = rule
        super().__init__(f"{source}: {field}: {rule}")


def first_problem(err: ValidationError, default_field: str) -> tuple[str, str]:
    """(field, rule) of the first problem pydantic found; ``default_field`` when the problem
    is the whole document. Shared by the file formats and the worker protocol."""
    first = err.errors()[0]
    field = ".".join(str(p) for p in first["loc"]) or default_field
    kind = first["type"]
    if kind == "missing":
        return field, "required field is missing"
    if kind == "extra_forbidden":
        return field, "unknown field"
    ctx = first.get("ctx")
    if ctx and "error" in ctx:
        return field, str(ctx["error"])
    return field, first["msg"]


def from_validation_error(source: str, err: ValidationError) -> InputError:
    """Turn the first problem pydantic found into an :class:`InputError`."""
    field, rule = first_problem(err, "(document)")
    ctx = err.errors()[0].get("ctx")
    if ctx and "error" in ctx:
        # a rule on several fields names the one it is about: "field: rule"
        name, sep, rest = rule.partition(": ")
        if sep and name.isidentifier():
            field = name if field == "(document)" else f"{field}.{name}"
            rule = rest
    return InputError(source, field, rule)


def parse_json_model(source: str, data: bytes, model: type[M]) -> M:
    """Validate JSON ``data`` as ``model``; any problem is one :class:`InputError`."""
    try:
        doc = json.loads(data)
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise InputError(source, "(document)", f"not valid JSON: {exc}") from None
    if not isinstance(doc, dict):
        raise InputError(source, "(document)", "must be a JSON object")
    try:
        return model.model_validate(doc)
    except ValidationError as exc:
        raise from_validation_error(source, exc) from None
