"""The commit-message check of ``make lint`` (tools/check_commits.py) on temporary git
repositories: full, shallow, none."""

from __future__ import annotations

import subprocess
from pathlib import Path

import pytest

from tools.check_commits import MAX_SUBJECT, TRIVIAL_LINES, check, main


@pytest.fixture(autouse=True)
def plain_git(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """git without the user's or the system's configuration (no signing, no hooks)."""
    monkeypatch.setenv("HOME", str(tmp_path))
    monkeypatch.setenv("GIT_CONFIG_NOSYSTEM", "1")
    monkeypatch.setenv("GIT_CONFIG_GLOBAL", str(tmp_path / "no-gitconfig"))
    for var in ("AUTHOR", "COMMITTER"):
        monkeypatch.setenv(f"GIT_{var}_NAME", "Test")
        monkeypatch.setenv(f"GIT_{var}_EMAIL", "test@example.invalid")


def git(repo: Path, *args: str) -> str:
    return subprocess.run(
        ["git", "-C", str(repo), *args], check=True, capture_output=True, text=True
    ).stdout.strip()


def commit(repo: Path, message: str, lines: int = 1, name: str = "file.txt") -> str:
    """A commit changing ``lines`` lines of ``name``; its sha."""
    path = repo / name
    old = path.read_text() if path.exists() else ""
    path.write_text(old + "".join(f"{len(old)} {i}\n" for i in range(lines)))
    git(repo, "add", name)
    git(repo, "commit", "-q", "-m", message)
    return git(repo, "rev-parse", "HEAD")


@pytest.fixture
def repo(tmp_path: Path) -> Path:
    path = tmp_path / "repo"
    path.mkdir()
    git(path, "init", "-q", "-b", "main")
    return path


def test_short_subjects_and_bodies_where_needed_pass(repo: Path) -> None:
    commit(repo, "x" * 200, lines=500)  # before the base: history, as it is
    base = commit(repo, "The base")
    commit(repo, "A typo", lines=TRIVIAL_LINES)
    commit(repo, "s" * MAX_SUBJECT + "\n\nWhy: the body.", lines=300)
    code, lines = check(repo, base)
    assert code == 0, lines
    assert lines[-1].startswith("check_commits: 2 commits since")


def test_a_long_subject_and_a_missing_body_fail(repo: Path) -> None:
    base = commit(repo, "The base")
    long_one = commit(repo, "s" * (MAX_SUBJECT + 1))
    no_body = commit(repo, "Much changed", lines=TRIVIAL_LINES + 1)
    trailer_only = commit(repo, "More\n\nSigned-off-by: Test <t@x>", lines=TRIVIAL_LINES + 1)
    code, lines = check(repo, base)
    assert code == 1
    problems = [line for line in lines if not line.startswith("check_commits")]
    assert len(problems) == 3
    assert problems[2].startswith(f"{long_one[:7]}: the subject is {MAX_SUBJECT + 1} characters")
    assert problems[1].startswith(f"{no_body[:7]}: {TRIVIAL_LINES + 1} lines in 1 files")
    assert problems[0].startswith(trailer_only[:7])


def test_many_files_need_a_body_too(repo: Path) -> None:
    base = commit(repo, "The base")
    for name in ("a", "b", "c"):
        (repo / name).write_text("1\n")
    git(repo, "add", "a", "b", "c")
    git(repo, "commit", "-q", "-m", "Three files")
    assert check(repo, base)[0] == 1


def test_a_shallow_clone_without_the_base_says_so_and_checks_what_it_has(
    repo: Path, tmp_path: Path
) -> None:
    base = commit(repo, "The base")
    commit(repo, "Before the cut, a long one: " + "x" * 80)
    commit(repo, "The newest, a large change whose parents are cut off", lines=400)
    clone = tmp_path / "clone"
    subprocess.run(
        ["git", "clone", "-q", "--depth", "1", f"file://{repo}", str(clone)],
        check=True,
        capture_output=True,
    )
    code, lines = check(clone, base[:7])
    assert code == 0, lines
    assert "not in this shallow clone" in lines[0]
    assert lines[-1].startswith("check_commits: 1 commits since")


def test_outside_a_git_checkout_there_is_nothing_to_check(tmp_path: Path) -> None:
    code, lines = check(tmp_path / "nothing-here")
    assert code == 0 and "not a git checkout" in lines[0]


def test_a_base_a_full_clone_has_not_got_is_an_error(
    repo: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    commit(repo, "Only one")
    assert main(["--repo", str(repo), "--base", "0123456"]) == 2
    assert "not a commit" in capsys.readouterr().err
