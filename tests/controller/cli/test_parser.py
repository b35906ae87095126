"""``ddtv`` itself: command-line errors (exit 2, one line) and ``--version``."""

from __future__ import annotations

import pytest

from controller import __version__
from controller.cli import main
from tests.controller.cli.helpers import input_error


@pytest.mark.parametrize(
    ("argv", "expected"),
    [
        ([], "ddtv: error: command line: ddtv: the following arguments are required: command"),
        (["fly"], "ddtv: error: command line: ddtv: argument command: invalid choice: 'fly'"),
        (["eri"], "ddtv: error: command line: ddtv eri: the following arguments are required"),
        (["eri", "30t", "--colour"], "ddtv: error: command line: ddtv: unrecognized arguments"),
        (["simulate", "--cycle", "straight"], "ddtv: error: command line: ddtv simulate: "),
        (["eri", "40t"], "ddtv: error: 40t: (file): no such file and no built-in profile"),
    ],
)
def test_command_line_errors(
    capsys: pytest.CaptureFixture[str], argv: list[str], expected: str
) -> None:
    assert input_error(capsys, *argv).startswith(expected)


def test_version(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as info:
        main(["--version"])
    assert info.value.code == 0
    assert capsys.readouterr().out == f"ddtv {__version__}\n"
