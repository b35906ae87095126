"""Names or ids to rows, and bench parameters to a bench configuration.

Wherever the API takes a profile, cycle, bench or schedule, a number is an id and anything
else a name. Bench parameters are a built-in bench name (``paper``, ``combined``) or an
object: ``{"base": "combined", "nonideal": {"torque_noise_nm": 0}}`` is the built-in
``base`` (default ``combined``) with the given fields replaced, section by section; an
object without ``base`` but with every field is a complete bench.
"""

from __future__ import annotations

import copy
from typing import Any, TypeVar

from pydantic import ValidationError
from sqlalchemy import select
from sqlalchemy.orm import Session

from controller.data.bench import BenchConfig
from controller.data.builtin import bench_names, load_bench
from controller.data.errors import InputError, from_validation_error
from server.db.models import (
    Bench,
    BenchParameterSet,
    BenchParameterVersion,
    Cycle,
    Profile,
    ProfileVersion,
    Schedule,
)
from server.errors import from_input_error, not_found, unprocessable

DEFAULT_BENCH = "combined"
T = TypeVar("T", Profile, Cycle, Bench, Schedule)


def by_ref(db: Session, model: type[T], ref: str | int, what: str, field: str | None = None) -> T:
    """The live row named or numbered ``ref``: 404, or 422 on ``field`` when a body field
    names it."""
    text = str(ref).strip()
    row: T | None
    if text.isascii() and text.isdigit():  # "¹" and "٣" are digits to str.isdigit, not to int
        row = db.get(model, int(text)) if len(text) < 10 else None
    else:
        row = db.scalars(select(model).where(model.name == text)).first()
    if row is not None and getattr(row, "deleted_at", None) is not None:
        row = None
    if row is None:
        if field is not None:
            raise unprocessable(field, f"no {what} {text!r}")
        raise not_found(what, text)
    return row


def name_free(
    db: Session, model: type[T], name: str, what: str, except_id: int | None = None
) -> None:
    """422 on ``name`` when another row of ``model`` has it (deleted ones were renamed)."""
    other = db.scalars(select(model).where(model.name == name)).first()
    if other is not None and other.id != except_id:
        raise unprocessable("name", f"a {what} named {name!r} exists")


def _merge(base: dict[str, Any], overrides: dict[str, Any]) -> dict[str, Any]:
    out = copy.deepcopy(base)
    for key, value in overrides.items():
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = _merge(out[key], value)
        else:
            out[key] = value
    return out


def current_profile_version(db: Session, profile: Profile) -> ProfileVersion:
    """The version of ``profile`` that new runs and jobs use: its current one."""
    return db.scalars(
        select(ProfileVersion).where(
            ProfileVersion.profile_id == profile.id,
            ProfileVersion.version == profile.current_version,
        )
    ).one()


def stored_bench(db: Session, name: str) -> BenchConfig | None:
    """The current version of the stored bench parameter set ``name`` (None: no such set)."""
    row = db.scalars(select(BenchParameterSet).where(BenchParameterSet.name == name)).first()
    if row is None:
        return None
    version = db.scalars(
        select(BenchParameterVersion).where(
            BenchParameterVersion.set_id == row.id,
            BenchParameterVersion.version == row.current_version,
        )
    ).one()
    return BenchConfig.model_validate(version.data)


def bench_config(
    parameters: str | dict[str, Any] | None,
    field: str = "bench_parameters",
    db: Session | None = None,
) -> BenchConfig:
    """The bench configuration for ``parameters`` (see the module docstring); a name is a
    built-in bench or, with ``db``, a stored bench parameter set (an identified model); 422
    naming the field for anything wrong."""
    if parameters is None:
        parameters = DEFAULT_BENCH
    if isinstance(parameters, str):
        if parameters in bench_names():
            return load_bench(parameters)
        stored = stored_bench(db, parameters) if db is not None else None
        if stored is None:
            raise unprocessable(
                field,
                f"no built-in bench or stored parameter set {parameters!r}"
                f" (built-in: {', '.join(bench_names())})",
            )
        return stored
    doc = dict(parameters)
    base_name = doc.pop("base", None)
    if base_name is not None or "name" not in doc:
        base_name = base_name or DEFAULT_BENCH
        if not isinstance(base_name, str) or base_name not in bench_names():
            raise unprocessable(
                f"{field}.base",
                f"no built-in bench {base_name!r} (built-in: {', '.join(bench_names())})",
            )
        base = load_bench(base_name).model_dump(mode="json")
        doc = _merge(base, doc)
    try:
        return BenchConfig.model_validate(doc)
    except ValidationError as exc:
        raise from_input_error(from_validation_error(field, exc), prefix=field) from None
    except InputError as exc:
        raise from_input_error(exc, prefix=field) from None
