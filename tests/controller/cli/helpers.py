"""What the command-line tests share: ``ddtv`` run in-process, strict JSON, input files."""

from __future__ import annotations

import contextlib
import io
import json
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from controller.cli import main
from controller.data.builtin import load_profile

DDTV = Path(sys.executable).with_name("ddtv")
R = 0.286


def strict_json(text: str) -> Any:
    """Parse JSON and fail on NaN / Infinity, which strict JSON does not have."""

    def refuse(name: str) -> None:
        raise AssertionError(f"non-standard JSON constant {name}")

    return json.loads(text, parse_constant=refuse)


def run(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    code = main(list(argv))
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def run_quiet(*argv: str) -> tuple[int, str]:
    """``main`` with stdout captured, for fixtures wider than a test (no capsys there)."""
    buffer = io.StringIO()
    with contextlib.redirect_stdout(buffer):
        code = main(list(argv))
    return code, buffer.getvalue()


def input_error(capsys: pytest.CaptureFixture[str], *argv: str) -> str:
    """Run a bad command: exit 2, nothing on stdout, one line on stderr (returned)."""
    code, out, err = run(capsys, *argv)
    assert code == 2
    assert out == ""
    lines = err.splitlines()
    assert len(lines) == 1, err
    assert err.endswith("\n")
    assert lines[0].startswith("ddtv: error: ")
    return lines[0]


def profile_doc(**changes: Any) -> dict[str, Any]:
    doc = load_profile("30t").model_dump()
    doc.update(changes)
    return doc


def write_json(path: Path, doc: Any) -> Path:
    path.write_text(json.dumps(doc), encoding="utf-8")
    return path


def write_cycle(path: Path, header: str, rows: list[list[float]]) -> Path:
    body = "\n".join(",".join(repr(float(v)) for v in r) for r in rows)
    path.write_text(header + "\n" + body + "\n", encoding="utf-8")
    return path


def read_sim_csv(path: Path) -> tuple[list[str], np.ndarray]:
    header = path.read_text(encoding="utf-8").partition("\n")[0].split(",")
    return header, np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
