"""Driving cycles: what the test object is asked to do, sampled at the bench rate.

Cycle CSV (public format), one row per sample at 500 Hz, one of three header sets:

* target speed: ``t_s, slope_deg, v_target_kmh`` -- the simulated driver follows it;
* target speed in turns: ``t_s, slope_deg, v_target_kmh, curvature_1_m`` -- and the signed
  curvature of the vehicle centre's path, 1/R in 1/m (positive = left, 0 = straight;
  docs/physics.md §16); |curvature| <= 2 / tread is checked against the profile's tread when
  a run starts (:func:`check_turns`);
* drive-torque replay: ``t_s, slope_deg, T_d_l_Nm, T_d_r_Nm`` -- measured drive torques per
  side are replayed as the test object's output (model validation, Section 6.2).

Rules (each broken rule is an :class:`InputError` naming the file, the column and the rule):
exactly one of the header sets; at least 2 rows; every value a finite number; ``t_s``
strictly increasing with a constant step equal to 1 / sample rate (within 1 us);
|slope_deg| <= 45; |v_target_kmh| <= 150; |T_d| <= 1e6 N m.
"""

from __future__ import annotations

import hashlib
import io
import itertools
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import BinaryIO

import numpy as np
import numpy.typing as npt

from controller.data.errors import InputError
from controller.vocabulary import SAMPLE_RATE_HZ

FloatArray = npt.NDArray[np.float64]

TARGET_COLUMNS = ("t_s", "slope_deg", "v_target_kmh")
TURN_COLUMNS = (*TARGET_COLUMNS, "curvature_1_m")
REPLAY_COLUMNS = ("t_s", "slope_deg", "T_d_l_Nm", "T_d_r_Nm")
TIME_TOLERANCE_S = 1e-6
MAX_SLOPE_DEG = 45.0
MAX_SPEED_KMH = 150.0
MAX_TORQUE_NM = 1e6


@dataclass(frozen=True)
class Cycle:
    """A validated cycle. Exactly one of ``v_target_kmh`` and ``drive_torque_nm`` is set.

    Immutable: its arrays are read-only, so a cycle can be shared (built-in cycles are
    parsed once per process) without one user changing it for the next.
    """

    name: str
    t_s: FloatArray
    slope_deg: FloatArray
    v_target_kmh: FloatArray | None = None
    drive_torque_nm: FloatArray | None = None  # (n, 2): left, right
    sha256: str = ""
    curvature_1_m: FloatArray | None = None
    """Path curvature of a target cycle (1/m, positive = left); None: straight."""

    def __post_init__(self) -> None:
        for value in (
            self.t_s,
            self.slope_deg,
            self.v_target_kmh,
            self.drive_torque_nm,
            self.curvature_1_m,
        ):
            if value is not None:
                value.setflags(write=False)

    @property
    def turns(self) -> bool:
        """Whether the cycle asks for any turn (a non-zero curvature)."""
        return self.curvature_1_m is not None and bool(np.any(self.curvature_1_m != 0.0))

    @property
    def kind(self) -> str:
        return "target" if self.v_target_kmh is not None else "replay"

    @property
    def n_samples(self) -> int:
        return int(self.t_s.shape[0])

    @property
    def sample_time_s(self) -> float:
        return float(self.t_s[1] - self.t_s[0])

    @property
    def duration_s(self) -> float:
        return float(self.t_s[-1] - self.t_s[0])


def validate_cycle(
    source: str,
    columns: dict[str, FloatArray],
    sample_rate_hz: float = SAMPLE_RATE_HZ,
    sha256: str = "",
    skipped_lines: list[int] | None = None,
    held_periods: bool = False,
) -> Cycle:
    """Check ``columns`` against the rules above and build a :class:`Cycle`.

    Errors name the file line of a bad sample: sample i is line i + 2 (after the header),
    plus any blank or comment lines before it (``skipped_lines``). ``held_periods``: a
    time step may be any whole number of periods (a recording of a run whose loop skipped
    deadlines, :func:`hold_skipped`)."""
    skipped = sorted(skipped_lines or [])

    def line(index: int) -> int:
        row = index + 2
        for s in skipped:
            if s <= row:
                row += 1
        return row

    names = tuple(columns)
    if names not in (TARGET_COLUMNS, TURN_COLUMNS, REPLAY_COLUMNS):
        _raise_for_header(source, names)
    n = len(columns["t_s"])
    if n < 2:
        raise InputError(source, "t_s", "a cycle needs at least 2 samples")
    for name, values in columns.items():
        bad = ~np.isfinite(values)
        if bad.any():
            row = line(int(np.argmax(bad)))
            raise InputError(source, name, f"row {row}: value is not a finite number")
    t = columns["t_s"]
    dt = np.diff(t)
    if (dt <= 0).any():
        row = line(int(np.argmax(dt <= 0)) + 1)
        raise InputError(source, "t_s", f"row {row}: time must increase strictly")
    expected = 1.0 / sample_rate_hz
    if (np.abs(dt - expected) > TIME_TOLERANCE_S).any() and (
        np.abs(np.median(dt) - expected) > TIME_TOLERANCE_S
    ):
        raise InputError(
            source,
            "t_s",
            f"sample rate is {1.0 / float(np.median(dt)):.6g} Hz, must be {sample_rate_hz:g} Hz",
        )
    periods = np.maximum(np.rint(dt / expected), 1.0) if held_periods else 1.0
    off = np.abs(dt - periods * expected) > TIME_TOLERANCE_S
    if off.any():
        row = int(np.argmax(off)) + 3
        raise InputError(
            source,
            "t_s",
            f"row {row}: irregular time step {dt[row - 3]:.6g} s, must be {expected:g} s"
            + (" or a whole number of periods" if held_periods else ""),
        )
    _check_range(source, "slope_deg", columns["slope_deg"], MAX_SLOPE_DEG, line)
    if names in (TARGET_COLUMNS, TURN_COLUMNS):
        _check_range(source, "v_target_kmh", columns["v_target_kmh"], MAX_SPEED_KMH, line)
        return Cycle(
            source,
            t,
            columns["slope_deg"],
            v_target_kmh=columns["v_target_kmh"],
            sha256=sha256,
            curvature_1_m=columns.get("curvature_1_m"),
        )
    for name in ("T_d_l_Nm", "T_d_r_Nm"):
        _check_range(source, name, columns[name], MAX_TORQUE_NM, line)
    torque = np.column_stack([columns["T_d_l_Nm"], columns["T_d_r_Nm"]])
    return Cycle(source, t, columns["slope_deg"], drive_torque_nm=torque, sha256=sha256)


def cycle_csv(cycle: Cycle) -> bytes:
    """``cycle`` as a cycle CSV (the format :func:`parse_cycle_csv` reads; values to 12
    significant digits)."""
    columns: dict[str, FloatArray] = {"t_s": cycle.t_s, "slope_deg": cycle.slope_deg}
    if cycle.v_target_kmh is not None:
        columns["v_target_kmh"] = cycle.v_target_kmh
        if cycle.curvature_1_m is not None:
            columns["curvature_1_m"] = cycle.curvature_1_m
    else:
        assert cycle.drive_torque_nm is not None
        columns["T_d_l_Nm"] = cycle.drive_torque_nm[:, 0]
        columns["T_d_r_Nm"] = cycle.drive_torque_nm[:, 1]
    lines = [",".join(columns)]
    lines += [",".join(f"{v:.12g}" for v in row) for row in zip(*columns.values(), strict=True)]
    return ("\n".join(lines) + "\n").encode("ascii")


def _raise_for_header(source: str, names: tuple[str, ...]) -> None:
    expected = TARGET_COLUMNS if "v_target_kmh" in names else REPLAY_COLUMNS
    for name in names:
        if name not in TURN_COLUMNS + REPLAY_COLUMNS:
            raise InputError(source, name, "unknown column")
    for name in expected:
        if name not in names:
            raise InputError(source, name, "required column is missing")
    raise InputError(
        source,
        "(header)",
        f"columns must be exactly {', '.join(TARGET_COLUMNS)} or {', '.join(TURN_COLUMNS)} or "
        f"{', '.join(REPLAY_COLUMNS)}",
    )


def check_turns(cycle: Cycle, tread_m: float | None) -> None:
    """A cycle that turns needs a profile with steering (its ``tread_m``), and then
    |curvature| <= 2 / tread: the inner track at most at rest (a pivot turn)."""
    if not cycle.turns:
        return
    assert cycle.curvature_1_m is not None
    if tread_m is None:
        raise InputError(
            cycle.name, "curvature_1_m", "the cycle turns: the profile needs a steering section"
        )
    limit = 2.0 / tread_m
    bad = np.abs(cycle.curvature_1_m) > limit
    if bad.any():
        raise InputError(
            cycle.name,
            "curvature_1_m",
            f"sample {int(np.argmax(bad))}: |value| must be <= 2 / tread = {limit:.6g} 1/m",
        )


def _check_range(
    source: str, name: str, values: FloatArray, limit: float, line: Callable[[int], int]
) -> None:
    bad = np.abs(values) > limit
    if bad.any():
        row = line(int(np.argmax(bad)))
        raise InputError(source, name, f"row {row}: |value| must be <= {limit:g}")


BLOCK_ROWS = 20_000


def read_csv_columns(source: str, stream: BinaryIO) -> tuple[dict[str, FloatArray], str, list[int]]:
    """Columns by header name, the SHA-256 and the file lines that held no sample (blank or
    ``#`` comment) of a numeric CSV, read block by block.

    Memory stays near the size of the result however long the file is. A row that does not
    hold one number per column is an :class:`InputError` naming its row (1 = header).
    """
    digest = hashlib.sha256()
    first = stream.readline()
    digest.update(first)
    header = first.decode("utf-8-sig", errors="replace").strip()
    names = [h.strip() for h in header.split(",")]
    if not header or any(not n for n in names):
        raise InputError(source, "(header)", "first line must name the columns")
    if len(set(names)) != len(names):
        raise InputError(source, "(header)", "duplicate column name")
    pieces: list[list[FloatArray]] = [[] for _ in names]
    skipped: list[int] = []
    row = 1
    while True:
        lines = list(itertools.islice(stream, BLOCK_ROWS))
        if not lines:
            break
        for line in lines:
            digest.update(line)
        text = [ln.decode("utf-8", errors="replace") for ln in lines]
        skipped.extend(row + 1 + i for i, ln in enumerate(text) if not _is_data(ln))
        if any(_is_data(ln) for ln in text):
            block = _parse_block(source, text, len(names), row)
            for i, column in enumerate(pieces):
                column.append(block[:, i].copy())
        row += len(lines)
    columns = {}
    for name, column in zip(names, pieces, strict=True):
        columns[name] = np.concatenate(column) if column else np.zeros(0)
        column.clear()
    return columns, digest.hexdigest(), skipped


def _is_data(line: str) -> bool:
    """Blank lines and ``#`` comment lines carry no sample."""
    stripped = line.strip()
    return bool(stripped) and not stripped.startswith("#")


def _parse_block(source: str, lines: list[str], n_cols: int, first_row: int) -> FloatArray:
    """Numbers of ``lines``; rows are counted as file lines (``first_row`` = line before)."""
    try:
        block = np.loadtxt(
            [ln for ln in lines if _is_data(ln)],
            delimiter=",",
            ndmin=2,
            dtype=np.float64,
            comments=None,
        )
    except ValueError:
        block = None
    if block is None or block.shape[1] != n_cols:
        for i, line in enumerate(lines):
            if not _is_data(line):
                continue
            fields = line.strip().split(",")
            try:
                [float(f) for f in fields]
            except ValueError:
                raise InputError(
                    source, "(rows)", f"row {first_row + 1 + i}: not a number"
                ) from None
            if len(fields) != n_cols:
                raise InputError(
                    source,
                    "(rows)",
                    f"row {first_row + 1 + i}: {len(fields)} values, the header names {n_cols}",
                )
        raise InputError(source, "(rows)", f"every row must hold {n_cols} numbers")
    return block


def parse_cycle_stream(
    source: str, stream: BinaryIO, sample_rate_hz: float = SAMPLE_RATE_HZ
) -> Cycle:
    """Parse and validate cycle CSV from a binary ``stream``; ``source`` names it."""
    columns, digest, skipped = read_csv_columns(source, stream)
    return validate_cycle(source, columns, sample_rate_hz, digest, skipped)


def parse_cycle_csv(source: str, data: bytes, sample_rate_hz: float = SAMPLE_RATE_HZ) -> Cycle:
    """Parse and validate cycle CSV ``data`` (bytes of the file); ``source`` names it."""
    return parse_cycle_stream(source, io.BytesIO(data), sample_rate_hz)


def load_cycle(path: Path, sample_rate_hz: float = SAMPLE_RATE_HZ) -> Cycle:
    """Read and validate the cycle CSV at ``path`` (streamed: a 1 h file is fine)."""
    with path.open("rb") as stream:
        return parse_cycle_stream(str(path), stream, sample_rate_hz)


def whole_periods(t_s: FloatArray, h: float) -> FloatArray:
    """The steps between consecutive row times ``t_s`` (s) in whole periods of ``h`` (s):
    1 for regular rows, more after skipped deadlines; 1 where a step is not finite or is
    under one period."""
    periods = np.rint(np.diff(t_s) / h)
    return np.where(np.isfinite(periods) & (periods >= 1.0), periods, 1.0)


def hold_skipped(
    t_s: FloatArray, columns: dict[str, FloatArray], sample_rate_hz: float
) -> tuple[FloatArray, dict[str, FloatArray], npt.NDArray[np.intp]]:
    """Put a recording with skipped sample periods back on the regular grid.

    A deadline the realtime loop skipped leaves no row: the time step there is a whole
    number of periods (``h`` = 1 / ``sample_rate_hz``, s). Each missing sample takes the
    time ``t_s`` (s) of its place on the grid and holds the previous row's ``columns``, as
    the bench held its last command. Returns the grid's ``t_s``, the held ``columns`` and
    the grid indices of the recorded rows. A step that is not a whole number of periods is
    left as it is, for :func:`validate_cycle` to refuse.
    """
    h = 1.0 / sample_rate_hz
    steps = np.rint(np.diff(t_s) / h)
    whole = (steps >= 1) & (np.abs(np.diff(t_s) - steps * h) <= TIME_TOLERANCE_S)
    at = np.concatenate(([0], np.cumsum(steps, dtype=np.intp))).astype(np.intp)
    if not whole.all() or at[-1] + 1 == t_s.shape[0]:
        return t_s, columns, np.arange(t_s.shape[0], dtype=np.intp)
    grid = np.arange(int(at[-1]) + 1, dtype=np.intp)
    row = np.searchsorted(at, grid, side="right") - 1  # the row each grid sample holds
    t_grid = t_s[row] + (grid - at[row]) * h
    return t_grid, {name: values[row] for name, values in columns.items()}, at
