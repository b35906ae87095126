"""The commit-message check of ``make lint``: the commits on the current branch since a fixed
base commit have a subject of at most :data:`MAX_SUBJECT` characters, and a commit that is
not trivial has a body (the why).

A commit is trivial when it changes at most :data:`TRIVIAL_LINES` lines in at most
:data:`TRIVIAL_FILES` files. Merge commits are not checked (their messages are git's).

A shallow clone cut off above the base (CI's) has not got it: the check says so and checks
the commits the clone has; its boundary commits (their parents cut off) count as trivial.
Outside a git checkout it says so and passes.

Usage: ``python tools/check_commits.py [--base REV] [--repo DIR]``; exit 0 when every commit
checked passes, 1 when one does not (each problem on a line of its own), 2 when git fails or
a full clone has not got the base.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

BASE = "6b2b1cb"
"""The head of main before the rule (commits before it are history, as they are)."""
MAX_SUBJECT = 72
"""Characters of a subject at most (what ``git log --oneline`` shows in full)."""
TRIVIAL_LINES = 20
"""Lines changed (added plus deleted) at most in a commit that needs no body."""
TRIVIAL_FILES = 2
"""Files changed at most in a commit that needs no body."""
TRAILERS = ("signed-off-by:", "co-authored-by:", "reviewed-by:", "change-id:")
"""Body lines that are trailers, not a body."""

_SEPARATOR = "\x1e"  # between commits in ``git log`` output
_FIELD = "\x1f"  # between a commit's fields


class GitError(RuntimeError):
    """git failed: its message."""


@dataclass(frozen=True)
class Commit:
    sha: str
    subject: str
    body: str
    lines_changed: int
    files_changed: int

    @property
    def short(self) -> str:
        return self.sha[:7]

    @property
    def trivial(self) -> bool:
        return self.lines_changed <= TRIVIAL_LINES and self.files_changed <= TRIVIAL_FILES

    @property
    def has_body(self) -> bool:
        return any(
            line.strip() and not line.strip().lower().startswith(TRAILERS)
            for line in self.body.splitlines()
        )


def problems(commit: Commit) -> list[str]:
    """What is wrong with ``commit``'s message (nothing: an empty list)."""
    out = []
    if len(commit.subject) > MAX_SUBJECT:
        out.append(
            f"{commit.short}: the subject is {len(commit.subject)} characters"
            f" (at most {MAX_SUBJECT}): {commit.subject[:MAX_SUBJECT]}..."
        )
    if not commit.trivial and not commit.has_body:
        out.append(
            f"{commit.short}: {commit.lines_changed} lines in {commit.files_changed} files"
            f" changed and no body: say why below the subject ({commit.subject[:40]!r})"
        )
    return out


def _git(repo: Path, *args: str) -> str:
    result = subprocess.run(
        ["git", "-C", str(repo), *args], capture_output=True, text=True, check=False
    )
    if result.returncode != 0:
        raise GitError(f"git {' '.join(args)}: {result.stderr.strip()}")
    return result.stdout


def _has_commit(repo: Path, rev: str) -> bool:
    try:
        _git(repo, "cat-file", "-e", f"{rev}^{{commit}}")
    except GitError:
        return False
    return True


def _changes(repo: Path, sha: str) -> tuple[int, int]:
    """(lines changed, files changed) of the non-merge commit ``sha`` (a binary file's
    lines count 0; a root commit against the empty tree)."""
    numstat = _git(repo, "show", "--numstat", "--format=", "--no-renames", sha)
    lines = files = 0
    for row in numstat.splitlines():
        added, deleted, *_ = row.split("\t")
        files += 1
        lines += (int(added) if added.isdigit() else 0) + (int(deleted) if deleted.isdigit() else 0)
    return lines, files


def _shallow_boundary(repo: Path) -> set[str]:
    """The commits a shallow clone has without their parents (none for a full clone)."""
    path = Path(_git(repo, "rev-parse", "--git-path", "shallow").strip())
    if not path.is_absolute():
        path = repo / path
    return set(path.read_text().split()) if path.is_file() else set()


def commits(repo: Path, revision_range: str) -> list[Commit]:
    """The non-merge commits of ``revision_range`` (``git rev-list`` syntax), newest first.
    A shallow clone's boundary commits count as trivial: without their parents, what they
    changed is not known here."""
    boundary = _shallow_boundary(repo)
    fmt = _FIELD.join(("%H", "%s", "%b")) + _SEPARATOR
    log = _git(repo, "log", "--no-merges", f"--format={fmt}", revision_range)
    out = []
    for entry in log.split(_SEPARATOR):
        entry = entry.strip("\n")
        if not entry:
            continue
        sha, subject, body = entry.split(_FIELD)
        lines, files = (0, 0) if sha in boundary else _changes(repo, sha)
        out.append(Commit(sha, subject, body, lines, files))
    return out


def check(repo: Path, base: str = BASE) -> tuple[int, list[str]]:
    """(exit code, lines to print) of the check of ``repo``'s commits since ``base``."""
    try:
        _git(repo, "rev-parse", "--git-dir")
    except (GitError, FileNotFoundError):
        return 0, [f"check_commits: {repo} is not a git checkout: nothing to check"]
    notes = []
    if _has_commit(repo, base):
        revision_range = f"{base}..HEAD"
    elif _git(repo, "rev-parse", "--is-shallow-repository").strip() == "true":
        notes.append(
            f"check_commits: the base {base} is not in this shallow clone: checking the"
            " commits it has"
        )
        revision_range = "HEAD"
    else:
        raise GitError(f"the base {base} is not a commit of {repo}")
    checked = commits(repo, revision_range)
    found = [line for commit in checked for line in problems(commit)]
    summary = f"check_commits: {len(checked)} commits since {base} checked"
    if found:
        return 1, [*notes, *found, f"{summary}: {len(found)} problems"]
    return 0, [*notes, f"{summary}: subjects at most {MAX_SUBJECT} characters, bodies present"]


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--base", default=BASE, help=f"the base commit (default {BASE})")
    parser.add_argument("--repo", default=".", help="the repository (default: here)")
    args = parser.parse_args(argv)
    try:
        code, lines = check(Path(args.repo), args.base)
    except GitError as err:
        print(f"check_commits: {err}", file=sys.stderr)
        return 2
    for line in lines:
        print(line, file=sys.stderr if code else sys.stdout)
    return code


if __name__ == "__main__":
    sys.exit(main())
