"""The size check of ``make lint``: no tracked Python or JavaScript file over
:data:`MAX_FILE_LINES` lines, and no function of the loop's package (:data:`KERNEL`) over
:data:`MAX_KERNEL_FUNCTION_LINES` lines (its docstring included), so the safety-critical
centre stays small as features are added (docs/architecture.md).

Usage: ``python tools/check_sizes.py [--repo DIR]``; exit 0 when every file passes, 1 when
one does not (each problem on a line of its own).
"""

from __future__ import annotations

import argparse
import ast
import subprocess
import sys
from collections.abc import Sequence
from pathlib import Path

MAX_FILE_LINES = 500
"""Lines of a source file at most (tests and benchmarks too)."""
MAX_KERNEL_FUNCTION_LINES = 60
"""Lines of a function in :data:`KERNEL` at most, from ``def`` to its last line."""
KERNEL = "controller/rt/"
"""The loop's package: the 500 Hz kernel and what runs it."""
SUFFIXES = (".py", ".js")


def tracked(repo: Path) -> list[str]:
    """The repository's tracked files (git), else every file under ``repo``."""
    try:
        out = subprocess.run(
            ["git", "-C", str(repo), "ls-files"], check=True, capture_output=True, text=True
        ).stdout
        return out.splitlines()
    except (OSError, subprocess.CalledProcessError):
        return [str(p.relative_to(repo)) for p in repo.rglob("*") if p.is_file()]


def problems(repo: Path, files: Sequence[str]) -> list[str]:
    """Each file over :data:`MAX_FILE_LINES`, each kernel function over its limit."""
    found: list[str] = []
    for name in files:
        if not name.endswith(SUFFIXES) or not (repo / name).is_file():
            continue
        text = (repo / name).read_text(encoding="utf-8")
        lines = text.count("\n") + (0 if text.endswith("\n") or not text else 1)
        if lines > MAX_FILE_LINES:
            found.append(f"{name}: {lines} lines (at most {MAX_FILE_LINES})")
        if name.startswith(KERNEL) and name.endswith(".py"):
            for node in ast.walk(ast.parse(text, filename=name)):
                if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
                    length = (node.end_lineno or node.lineno) - node.lineno + 1
                    if length > MAX_KERNEL_FUNCTION_LINES:
                        found.append(
                            f"{name}:{node.lineno}: {node.name} is {length} lines"
                            f" (at most {MAX_KERNEL_FUNCTION_LINES} in {KERNEL})"
                        )
    return found


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repo", type=Path, default=Path(__file__).resolve().parents[1])
    args = parser.parse_args(argv)
    repo: Path = args.repo
    found = problems(repo, tracked(repo))
    for line in found:
        print(line)
    if not found:
        print("check_sizes: every source file and kernel function within its limit")
    return 1 if found else 0


if __name__ == "__main__":
    sys.exit(main())
