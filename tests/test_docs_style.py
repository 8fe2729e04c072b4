"""The tree's text says what the project is, not when or how its parts came about.

Docs and comments are a reference: a phrase that dates the work ("the fifth run", "since the
ninth session", "earlier today", a calendar date in a document) or tells how it went ("we
tried") belongs in the version history, not in the tracked files. Every tracked ``*.md`` and
``*.py`` file is scanned; the patterns are narrow so that ordinary text ("a third of", "a
second run finds the checkpoint", a date inside test data) passes.
"""

from __future__ import annotations

import re
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

_ORDINALS = ("first|second|third|fourth|fifth|sixth|seventh|eighth|ninth|tenth|eleventh|"
             "twelfth|thirteenth|fourteenth|fifteenth|sixteenth|seventeenth|eighteenth|"
             "nineteenth|twentieth|thirtieth|twenty-(?:first|second|third|fourth|fifth|sixth|"
             "seventh|eighth|ninth)")
#: Ordinals from the third on: "a second run" is ordinary prose in a test's comments.
_LATER_ORDINALS = _ORDINALS.split("|", 2)[2]

#: (name, pattern) pairs flagged in every scanned file (case-insensitive).
PATTERNS: tuple[tuple[str, str], ...] = (
    ("an ordinal-numbered session", rf"\b(?:{_ORDINALS})\s+session"),
    ("a numbered session", r"\bsessions?\s+#?\d+\b"),
    ("this or another session", r"\b(?:this|last|previous|earlier|next)\s+session\b"),
    ("an ordinal-numbered run", rf"\bthe\s+(?:{_LATER_ORDINALS})\s+(?:recipe\s+)?"
                                r"(?:run|attempt|try|experiment)s?\b"),
    ("how the work went", r"\b(?:we|I)\s+(?:tried|attempted|experimented)\b"),
    ("a relative day", r"\b(?:earlier|later)\s+today\b|\byesterday\b|\blast\s+(?:night|week)\b"),
)
#: Flagged in Markdown only: dates belong to data and code examples, not to documents.
MARKDOWN_PATTERNS: tuple[tuple[str, str], ...] = (
    ("a calendar date", r"\b(?:19|20)\d\d-(?:0[1-9]|1[0-2])-(?:0[1-9]|[12]\d|3[01])\b"),
)
#: This file names the phrases it looks for.
SKIP = {"tests/test_docs_style.py"}


def tracked_text_files() -> list[str]:
    out = subprocess.run(["git", "ls-files", "*.md", "*.py"], cwd=ROOT, capture_output=True,
                         text=True)
    if out.returncode != 0:
        pytest.skip(f"not a git checkout: {out.stderr.strip()}")
    return [p for p in out.stdout.splitlines() if p not in SKIP and (ROOT / p).is_file()]


def hits(path: str, text: str) -> list[str]:
    patterns = PATTERNS + (MARKDOWN_PATTERNS if path.endswith(".md") else ())
    found = []
    for n, line in enumerate(text.splitlines(), 1):
        for name, pattern in patterns:
            m = re.search(pattern, line, flags=re.IGNORECASE)
            if m:
                found.append(f"{path}:{n}: {name}: {m.group(0)!r}")
    return found


@pytest.mark.parametrize("text, flagged", [
    ("Since the ninth session, the recipe clusters with r = 0.025 D.", True),
    ("## Measured: TTSA's state step (twenty-third session)", True),
    ("The first session's short run gave axis 49.6 deg.", True),
    ("(no GPU in this session)", True),
    ("Cart README: the fifth recipe run (seed 4).", True),
    ("we tried a larger radius", True),
    ("measured earlier today on the default preset", True),
    ("Session 12 ran the sweep.", True),
    ("A second run finds the learner's checkpoint and does not train again.", False),
    ("where Cart's axis error is a third of ANCSH's", False),
    ("they are a fifth of an Art-Net training step", False),
    ("one small generated data set for the whole session (pytest's session scope)", False),
    ("Training seconds so far, over every resumed session.", False),
    ("the second run reads the cache", False),
])
def test_patterns_flag_dating_phrases_and_pass_ordinary_text(text, flagged):
    assert bool(hits("x.py", text)) == flagged


def test_dates_are_flagged_in_documents_only():
    assert hits("README.md", "Measured on 2026-12-21.")
    assert not hits("leaderboard/store.py", "Times are ISO strings (``2025-01-31T12:00:00Z``)")
    assert not hits("README.md", "a fingerprint sha256:2025-13-45 is no date")


def test_tracked_text_holds_no_dating_or_diary_phrases():
    found = [h for p in tracked_text_files()
             for h in hits(p, (ROOT / p).read_text(encoding="utf-8", errors="replace"))]
    assert found == [], "\n".join(found)
