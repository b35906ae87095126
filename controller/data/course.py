"""Courses: grade, target speed, curvature and terrain by distance along a route.

A drive cycle gives the grade against time; a course gives it against the distance s the
vehicle has travelled, so a hill stays where it is when the vehicle falls behind (TERRAIN.md
§5). The run looks the course up at the emulated hull's distance.

Course CSV (public format; docs/formats.md, "Courses"): a cycle CSV whose first column is
``s_m``, one row per point of the route, one of four header sets::

    s_m,slope_deg,v_target_kmh
    s_m,slope_deg,v_target_kmh,curvature_1_m
    s_m,slope_deg,v_target_kmh,terrain
    s_m,slope_deg,v_target_kmh,curvature_1_m,terrain

``s_m`` is the distance along the route's surface (m), ``curvature_1_m`` the signed curvature
of the path as in a cycle (1/m, positive = left), ``terrain`` a built-in terrain name or the
name of a terrain uploaded with the course (every row ``hard`` without the column).

Rules (each broken rule is an :class:`InputError` naming the file, the column and the rule,
with the row as a file line, 1 = the header): exactly one of the header sets; at least 2
rows; every number finite; ``s_m`` 0 on the first row and strictly increasing; |slope_deg|
<= 45 (the cycle format's bound); 0 <= v_target_kmh <= 150; ``terrain`` a known name. Blank
and ``#`` lines are skipped.

Between rows the numbers are interpolated linearly in s; the terrain is the segment's: the
row at or before s. Before 0 and past the last row the values of the first and last rows
hold.
"""

from __future__ import annotations

import hashlib
import math
from collections.abc import Callable, Collection, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import overload

import numpy as np
import numpy.typing as npt

from controller.data.cycle import MAX_SLOPE_DEG, MAX_SPEED_KMH
from controller.data.errors import InputError
from controller.data.terrain import FIRST_FILE_TERRAIN_CODE, HARD, terrain_code, terrain_names

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]
_Line = Callable[[int], int]
"""Row index to file line, for the errors."""

BASE_COLUMNS = ("s_m", "slope_deg", "v_target_kmh")
HEADERS = (
    BASE_COLUMNS,
    (*BASE_COLUMNS, "curvature_1_m"),
    (*BASE_COLUMNS, "terrain"),
    (*BASE_COLUMNS, "curvature_1_m", "terrain"),
)
"""The header sets of a course CSV, in the order the columns must come."""
V_FLOOR_KMH = 1.0
"""Floor on the target speed in the nominal duration: a row asking 0 km/h (a stop) counts as
a crawl at this speed, so the duration stays finite."""


@dataclass(frozen=True)
class Course:
    """A validated course: one entry per row, distance ``s_m`` strictly increasing from 0.

    ``terrain_code`` holds each row's terrain as a code: a built-in's run-data code
    (``hard`` 0 ... ``snow`` 5), a file terrain's from 100 on in the order the course first
    uses it; ``terrains`` maps every code the course uses to its name. Immutable: the arrays
    are read-only.
    """

    name: str
    s_m: FloatArray
    slope_deg: FloatArray
    v_target_kmh: FloatArray
    terrain_code: IntArray
    terrains: dict[int, str]
    curvature_1_m: FloatArray | None = None
    """Path curvature (1/m, positive = left); None: the course has no such column."""
    sha256: str = ""

    def __post_init__(self) -> None:
        for value in (
            self.s_m,
            self.slope_deg,
            self.v_target_kmh,
            self.terrain_code,
            self.curvature_1_m,
        ):
            if value is not None:
                value.setflags(write=False)

    @property
    def n_rows(self) -> int:
        return int(self.s_m.shape[0])

    @property
    def length_m(self) -> float:
        """Distance from the first row to the last (m)."""
        return float(self.s_m[-1])

    @property
    def terrain(self) -> tuple[str, ...]:
        """Each row's terrain name."""
        return tuple(self.terrains[int(c)] for c in self.terrain_code)

    @overload
    def slope_deg_at(self, s_m: float) -> float: ...
    @overload
    def slope_deg_at(self, s_m: FloatArray) -> FloatArray: ...
    def slope_deg_at(self, s_m: float | FloatArray) -> float | FloatArray:
        """Grade (deg, positive uphill) at distance ``s_m``, interpolated linearly."""
        return _interp(s_m, self.s_m, self.slope_deg)

    @overload
    def v_target_kmh_at(self, s_m: float) -> float: ...
    @overload
    def v_target_kmh_at(self, s_m: FloatArray) -> FloatArray: ...
    def v_target_kmh_at(self, s_m: float | FloatArray) -> float | FloatArray:
        """Target speed (km/h) at distance ``s_m``, interpolated linearly."""
        return _interp(s_m, self.s_m, self.v_target_kmh)

    @overload
    def curvature_1_m_at(self, s_m: float) -> float: ...
    @overload
    def curvature_1_m_at(self, s_m: FloatArray) -> FloatArray: ...
    def curvature_1_m_at(self, s_m: float | FloatArray) -> float | FloatArray:
        """Path curvature (1/m) at distance ``s_m``, interpolated linearly; 0 (straight)
        when the course has no curvature column."""
        if self.curvature_1_m is None:
            return np.zeros_like(s_m, dtype=np.float64) if isinstance(s_m, np.ndarray) else 0.0
        return _interp(s_m, self.s_m, self.curvature_1_m)

    @overload
    def terrain_code_at(self, s_m: float) -> int: ...
    @overload
    def terrain_code_at(self, s_m: FloatArray) -> IntArray: ...
    def terrain_code_at(self, s_m: float | FloatArray) -> int | IntArray:
        """Terrain code at distance ``s_m``: the segment's, from the row at or before it."""
        row = np.clip(np.searchsorted(self.s_m, s_m, side="right") - 1, 0, self.n_rows - 1)
        if isinstance(s_m, np.ndarray):
            return self.terrain_code[row]
        return int(self.terrain_code[int(row)])

    def terrain_at(self, s_m: float) -> str:
        """Terrain name at distance ``s_m`` (the row at or before it)."""
        return self.terrains[self.terrain_code_at(float(s_m))]

    def nominal_duration_s(self, floor_kmh: float = V_FLOOR_KMH) -> float:
        """Time to drive the course at its target speed: the integral of ds / v_target(s)
        over the course, v_target linear between rows and held at ``floor_kmh`` at least
        (:data:`V_FLOOR_KMH`), computed exactly segment by segment."""
        v = self.v_target_kmh / 3.6
        floor = floor_kmh / 3.6
        steps = np.diff(self.s_m)
        return math.fsum(
            _segment_time_s(float(d), float(a), float(b), floor)
            for d, a, b in zip(steps, v[:-1], v[1:], strict=True)
        )


def _interp(s_m: float | FloatArray, xp: FloatArray, fp: FloatArray) -> float | FloatArray:
    value = np.interp(s_m, xp, fp)
    return value if isinstance(s_m, np.ndarray) else float(value)


def _segment_time_s(length_m: float, v0_m_s: float, v1_m_s: float, floor_m_s: float) -> float:
    """Time over ``length_m`` while the speed goes linearly from ``v0`` to ``v1`` (m/s),
    never below ``floor``: t = L ln(v1 / v0) / (v1 - v0) where both are above the floor,
    L / floor below it; a segment that crosses the floor is split where it does."""
    lo, hi = min(v0_m_s, v1_m_s), max(v0_m_s, v1_m_s)
    if hi <= floor_m_s:
        return length_m / floor_m_s
    below_m = 0.0
    if lo < floor_m_s:  # the part below the floor, at the floor speed
        below_m = length_m * (floor_m_s - lo) / (hi - lo)
        lo = floor_m_s
    above_m = length_m - below_m
    if hi - lo <= 1e-12 * hi:
        return below_m / floor_m_s + above_m / hi
    return below_m / floor_m_s + above_m * math.log(hi / lo) / (hi - lo)


def is_course(header: str | Sequence[str]) -> bool:
    """Whether a CSV header (the first line, or its column names) is a course's: its first
    column is ``s_m``. A time cycle's first column is ``t_s``."""
    if isinstance(header, str):
        header = header.lstrip("\ufeff").split(",")
    return len(header) > 0 and header[0].strip() == "s_m"


def build_course(
    source: str,
    columns: dict[str, FloatArray],
    terrain: Sequence[str] | None = None,
    file_terrains: Collection[str] = (),
    sha256: str = "",
    lines: Sequence[int] | None = None,
) -> Course:
    """Check the numeric ``columns`` (``s_m``, ``slope_deg``, ``v_target_kmh`` and optionally
    ``curvature_1_m``) and the per-row ``terrain`` names (None: ``hard`` everywhere) against
    the rules above and build a :class:`Course`.

    A terrain name is known when it is built in or one of ``file_terrains`` (the terrains
    uploaded with the course). ``lines`` gives each row's file line for the errors (default:
    row i is line i + 2)."""

    def line(index: int) -> int:
        return lines[index] if lines is not None else index + 2

    n = len(columns["s_m"])
    if n < 2:
        raise InputError(source, "s_m", "a course needs at least 2 rows")
    for name, values in columns.items():
        bad = ~np.isfinite(values)
        if bad.any():
            raise InputError(source, name, f"row {line(int(np.argmax(bad)))}: not a finite number")
    s = columns["s_m"]
    if s[0] != 0.0:
        raise InputError(source, "s_m", f"row {line(0)}: the first distance must be 0")
    step = np.diff(s)
    if (step <= 0).any():
        row = line(int(np.argmax(step <= 0)) + 1)
        raise InputError(source, "s_m", f"row {row}: distance must increase strictly")
    _check_bounds(source, "slope_deg", columns["slope_deg"], -MAX_SLOPE_DEG, MAX_SLOPE_DEG, line)
    _check_bounds(source, "v_target_kmh", columns["v_target_kmh"], 0.0, MAX_SPEED_KMH, line)
    if terrain is not None and len(terrain) != n:
        raise ValueError(f"{len(terrain)} terrain names for {n} rows")
    codes, table = _terrain_codes(source, terrain or [HARD] * n, file_terrains, line)
    return Course(
        source,
        s,
        columns["slope_deg"],
        columns["v_target_kmh"],
        codes,
        table,
        curvature_1_m=columns.get("curvature_1_m"),
        sha256=sha256,
    )


def _check_bounds(
    source: str, name: str, values: FloatArray, low: float, high: float, line: _Line
) -> None:
    bad = (values < low) | (values > high)
    if bad.any():
        rule = f"|value| must be <= {high:g}" if low == -high else f"must be {low:g} to {high:g}"
        raise InputError(source, name, f"row {line(int(np.argmax(bad)))}: {rule}")


def _terrain_codes(
    source: str, names: Sequence[str], file_terrains: Collection[str], line: _Line
) -> tuple[IntArray, dict[int, str]]:
    """Each row's terrain code and the code-to-name table; an unknown name is an error."""
    code_of: dict[str, int] = {}
    next_file_code = FIRST_FILE_TERRAIN_CODE
    codes = np.empty(len(names), dtype=np.int64)
    for i, name in enumerate(names):
        code = code_of.get(name)
        if code is None:
            code = terrain_code(name)
            if code is None and name in file_terrains:
                code, next_file_code = next_file_code, next_file_code + 1
            if code is None:
                known = ", ".join([*terrain_names(), *sorted(file_terrains)])
                raise InputError(
                    source, "terrain", f"row {line(i)}: unknown terrain {name!r} (known: {known})"
                )
            code_of[name] = code
        codes[i] = code
    return codes, {code: name for name, code in code_of.items()}


def parse_course_csv(source: str, data: bytes, file_terrains: Collection[str] = ()) -> Course:
    """Parse and validate course CSV ``data`` (the bytes of the file); ``source`` names it.
    ``file_terrains``: the names of the terrains uploaded with the course."""
    text = data.decode("utf-8-sig", errors="replace")
    rows = [(i + 1, ln) for i, ln in enumerate(text.splitlines())]
    if not rows or not rows[0][1].strip():
        raise InputError(source, "(header)", "first line must name the columns")
    names = tuple(h.strip() for h in rows[0][1].split(","))
    if names not in HEADERS:
        _raise_for_header(source, names)
    data_rows = [(n, ln) for n, ln in rows[1:] if _is_data(ln)]
    fields = [_split_row(source, n, ln, len(names)) for n, ln in data_rows]
    lines = [n for n, _ in data_rows]
    columns: dict[str, FloatArray] = {}
    for j, name in enumerate(names):
        if name != "terrain":
            columns[name] = _numbers(source, name, [f[j] for f in fields], lines)
    terrain = [f[-1] for f in fields] if names[-1] == "terrain" else None
    digest = hashlib.sha256(data).hexdigest()
    return build_course(source, columns, terrain, file_terrains, digest, lines)


def _raise_for_header(source: str, names: tuple[str, ...]) -> None:
    for name in names:
        if name not in HEADERS[-1]:
            raise InputError(source, name, "unknown column")
    for name in BASE_COLUMNS:
        if name not in names:
            raise InputError(source, name, "required column is missing")
    raise InputError(
        source,
        "(header)",
        "columns must be s_m, slope_deg, v_target_kmh, then optionally curvature_1_m, "
        "then optionally terrain, in this order",
    )


def _is_data(line: str) -> bool:
    stripped = line.strip()
    return bool(stripped) and not stripped.startswith("#")


def _split_row(source: str, line: int, text: str, n_cols: int) -> list[str]:
    fields = [f.strip() for f in text.split(",")]
    if len(fields) != n_cols:
        raise InputError(
            source, "(rows)", f"row {line}: {len(fields)} values, the header names {n_cols}"
        )
    return fields


def _numbers(source: str, name: str, texts: list[str], lines: list[int]) -> FloatArray:
    values = np.empty(len(texts), dtype=np.float64)
    for i, text in enumerate(texts):
        try:
            values[i] = float(text)
        except ValueError:
            raise InputError(source, name, f"row {lines[i]}: not a number") from None
    return values


def load_course(path: Path, file_terrains: Collection[str] = ()) -> Course:
    """Read and validate the course CSV at ``path``."""
    return parse_course_csv(str(path), path.read_bytes(), file_terrains)


def course_csv(course: Course) -> bytes:
    """``course`` as course CSV (the format :func:`parse_course_csv` reads; numbers to 12
    significant digits, always with the ``terrain`` column)."""
    numbers = [course.s_m, course.slope_deg, course.v_target_kmh]
    header = list(BASE_COLUMNS)
    if course.curvature_1_m is not None:
        numbers.append(course.curvature_1_m)
        header.append("curvature_1_m")
    lines = [",".join([*header, "terrain"])]
    for *values, name in zip(*numbers, course.terrain, strict=True):
        lines.append(",".join([*(f"{v:.12g}" for v in values), name]))
    return ("\n".join(lines) + "\n").encode("utf-8")


def write_course_csv(course: Course, path: Path) -> None:
    """Write ``course`` as course CSV to ``path``."""
    path.write_bytes(course_csv(course))
