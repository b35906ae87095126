"""Dotted paths of a study's varied parameters: checked against the file formats, then set.

A path is one of the run's own settings (:data:`RUN_PATHS`: ``cycle``, ``terrain``,
``controller``, ``initial_speed_kmh``, and ``profile`` or ``bench`` for the whole file), or
a field of the profile JSON (``profile.mass_kg``) or of the bench JSON
(``bench.delays.command_samples``, ``bench.model.left.inertia_kg_m2``). Pure: no file is
read here.
"""

from __future__ import annotations

import types
import typing
from typing import Any

from pydantic import BaseModel

from controller.data.bench import BenchConfig
from controller.data.profile import VehicleProfile

RUN_PATHS = ("profile", "bench", "cycle", "terrain", "controller", "initial_speed_kmh")
"""Paths naming a setting of the run itself, not a field of a file."""
FILE_MODELS: dict[str, type[BaseModel]] = {"profile": VehicleProfile, "bench": BenchConfig}


def _section_model(annotation: Any) -> type[BaseModel] | None:
    """The pydantic model of a field's annotation (``Steering | None`` -> ``Steering``)."""
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return annotation
    origin = typing.get_origin(annotation)
    if origin in (typing.Union, types.UnionType, typing.Annotated):
        for arg in typing.get_args(annotation):
            found = _section_model(arg)
            if found is not None:
                return found
    return None


def check_path(path: str) -> str | None:
    """Why ``path`` names no variable parameter, or None when it does."""
    if path in RUN_PATHS:
        return None
    root, _, rest = path.partition(".")
    if root not in FILE_MODELS or not rest:
        return (
            "path must be one of " + ", ".join(RUN_PATHS) + ", or profile.FIELD... or"
            " bench.FIELD... (a field of the profile or bench JSON)"
        )
    model: type[BaseModel] | None = FILE_MODELS[root]
    where = root
    for part in rest.split("."):
        if model is None:
            return f"{where} is a value, not a section: it has no field {part}"
        fields = model.model_fields
        if part not in fields:
            return f"{where} has no field {part} (fields: {', '.join(fields)})"
        model = _section_model(fields[part].annotation)
        where = f"{where}.{part}"
    if model is not None:
        return f"{where} is a section: vary one of its fields ({', '.join(model.model_fields)})"
    return None


def set_path(doc: dict[str, Any], parts: list[str], value: Any, defaults: dict[str, Any]) -> None:
    """Set ``doc[parts[0]]...[parts[-1]] = value``; an absent section is taken from
    ``defaults`` (the same path there), else it is an error (``KeyError`` naming it)."""
    node = doc
    for i, part in enumerate(parts[:-1]):
        child = node.get(part)
        if child is None:
            default = defaults.get(part) if isinstance(defaults, dict) else None
            if default is None:
                raise KeyError(".".join(parts[: i + 1]))
            child = typing.cast(dict[str, Any], _copy(default))
            node[part] = child
        node = child
        defaults = defaults.get(part, {}) if isinstance(defaults, dict) else {}
    node[parts[-1]] = value


def _copy(value: Any) -> Any:
    if isinstance(value, dict):
        return {k: _copy(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_copy(v) for v in value]
    return value
