"""The project speaks only of itself: no word in a tracked text file tells how it was made.

What a reader cannot use: work sessions and stages by number, owners, incumbents, issue numbers.
A thing is named by what it is ("the short-history recentring"), not by when it was made.
"""

from __future__ import annotations

import re
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
BINARY = (".pt", ".pth", ".zip", ".png", ".npz", ".pkl", ".rrd")
WORDS = re.compile(
    r"\b(?:session|stage)[-_ ]?\d+"  # a work session or stage by number
    r"|\bowner\b|\bincumbent\b"
    r"|(?:^|[\s(\[])#\d{1,4}\b(?![0-9a-fA-F])",  # issue references; colour codes have hex letters
    re.IGNORECASE,
)


def _tracked_text_files() -> list[Path]:
    try:
        out = subprocess.run(["git", "ls-files"], cwd=ROOT, capture_output=True, text=True, check=True).stdout
    except (OSError, subprocess.CalledProcessError):
        pytest.skip("not a git checkout")
    this = Path(__file__).name
    return [ROOT / p for p in out.splitlines() if not p.endswith(BINARY) and not p.endswith(this)]


def test_no_tracked_file_speaks_of_how_the_project_was_made() -> None:
    hits = []
    for path in _tracked_text_files():
        try:
            text = path.read_text(encoding="utf-8")
        except (UnicodeDecodeError, FileNotFoundError):
            continue
        for number, line in enumerate(text.splitlines(), 1):
            match = WORDS.search(line)
            if match:
                hits.append(f"{path.relative_to(ROOT)}:{number}: {match.group(0).strip()!r}")
    assert not hits, f"{len(hits)} lines speak of how the project was made:\n" + "\n".join(hits[:40])


def _joined(*parts: str) -> str:
    """A flagged phrase, written in pieces so that this file does not hold it."""
    return "".join(parts)


@pytest.mark.parametrize("line", [_joined("see sess", "ion 30"), _joined("the sta", "ge-10 weights"),
                                  "fixed in #11", "(#42)", _joined("the own", "er's choice"),
                                  _joined("the incum", "bent policy")])
def test_the_words_are_found(line: str) -> None:
    assert WORDS.search(line)


@pytest.mark.parametrize("line", ["colour #1f77b4", "a two-stage planner", "step 3 of 12", "x#1"])
def test_ordinary_text_is_not_flagged(line: str) -> None:
    assert not WORDS.search(line)
