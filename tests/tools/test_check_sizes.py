"""The size check finds a file over the limit and a long kernel function, and passes
the rest (a repository made here, not this one)."""

from __future__ import annotations

from pathlib import Path

from tools.check_sizes import MAX_FILE_LINES, MAX_KERNEL_FUNCTION_LINES, main, problems


def function(name: str, body_lines: int) -> str:
    return f"def {name}() -> None:\n" + "    x = 1\n" * (body_lines - 1)


def test_long_files_and_long_kernel_functions_are_named(tmp_path: Path) -> None:
    (tmp_path / "controller" / "rt").mkdir(parents=True)
    (tmp_path / "big.js").write_text("let a = 1;\n" * (MAX_FILE_LINES + 1))
    (tmp_path / "ok.py").write_text("x = 1\n" * MAX_FILE_LINES)
    kernel = tmp_path / "controller" / "rt" / "loop.py"
    kernel.write_text(
        function("short", MAX_KERNEL_FUNCTION_LINES)
        + function("long", MAX_KERNEL_FUNCTION_LINES + 1)
    )
    elsewhere = tmp_path / "server.py"  # long functions outside the kernel are not checked
    elsewhere.write_text(function("long", MAX_KERNEL_FUNCTION_LINES + 5))
    files = ["big.js", "ok.py", "controller/rt/loop.py", "server.py", "README.md"]
    found = problems(tmp_path, files)
    assert found == [
        f"big.js: {MAX_FILE_LINES + 1} lines (at most {MAX_FILE_LINES})",
        f"controller/rt/loop.py:{MAX_KERNEL_FUNCTION_LINES + 1}: long is"
        f" {MAX_KERNEL_FUNCTION_LINES + 1} lines (at most {MAX_KERNEL_FUNCTION_LINES} in"
        " controller/rt/)",
    ]


def test_this_repository_passes() -> None:
    assert main([]) == 0
