"""The README stays a manual: short, with short lines, working links and the two commands CI runs."""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text(encoding="utf-8")
MAX_LINES = 300
MAX_WIDTH = 200  # characters, outside tables and code blocks


def _prose_lines() -> list[tuple[int, str]]:
    out, in_code = [], False
    for number, line in enumerate(README.splitlines(), 1):
        if line.startswith("```"):
            in_code = not in_code
            continue
        if not in_code and not line.startswith("|") and not line.startswith("<!--"):
            out.append((number, line))
    return out


def test_readme_is_at_most_300_lines() -> None:
    assert len(README.splitlines()) <= MAX_LINES


def test_prose_lines_are_at_most_200_characters() -> None:
    long = [f"line {n}: {len(line)} characters" for n, line in _prose_lines() if len(line) > MAX_WIDTH]
    assert not long, long


def test_relative_links_point_at_files_of_the_checkout() -> None:
    targets = re.findall(r"\]\(([^)#\s]+)(?:#[^)]*)?\)", README)
    missing = [t for t in targets if "://" not in t and not (ROOT / t).exists()]
    assert not missing, missing


def test_the_two_commands_are_there_as_ci_runs_them() -> None:
    ci = (ROOT / ".ci" / "run").read_text(encoding="utf-8")
    assert "scripts/test.sh" in ci
    lines = README.splitlines()
    assert "CROWDNAV_DATA_DIR=../shared/data bash scripts/test.sh" in lines
    assert "CROWDNAV_DATA_DIR=../shared/data bash scripts/train.sh" in lines
