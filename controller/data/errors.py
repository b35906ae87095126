"""The one error type for bad input: it names the file, the field and the rule broken."""

from __future__ import annotations

from pydantic import ValidationError


class InputError(ValueError):
    """Bad input file or value. ``str(err)`` is one line: ``<source>: <field>: <rule>``."""

    def __init__(self, source: str, field: str, rule: str) -> None:
        self.source = source
        self.field = field
        self.rule = rule
        super().__init__(f"{source}: {field}: {rule}")


def from_validation_error(source: str, err: ValidationError) -> InputError:
    """Turn the first problem pydantic found into an :class:`InputError`."""
    first = err.errors()[0]
    field = ".".join(str(p) for p in first["loc"]) or "(document)"
    kind = first["type"]
    if kind == "missing":
        rule = "required field is missing"
    elif kind == "extra_forbidden":
        rule = "unknown field"
    else:
        rule = first["msg"]
        ctx = first.get("ctx")
        if ctx and "error" in ctx:
            rule = str(ctx["error"])
            # a rule on several fields names the one it is about: "field: rule"
            name, sep, rest = rule.partition(": ")
            if sep and name.isidentifier():
                field = name if field == "(document)" else f"{field}.{name}"
                rule = rest
    return InputError(source, field, rule)
