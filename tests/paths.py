"""Where the test suite's files are, for tests in any of its folders."""

from __future__ import annotations

from pathlib import Path

TESTS = Path(__file__).resolve().parent
"""The test suite's root folder (``tests/``)."""

ROOT = TESTS.parent
"""The repository's root."""

DATA = TESTS / "data"
"""Short cuts of real laser logs and their references (``tests/data/README.md``)."""

BAD_WORLDS = TESTS / "bad_worlds"
"""World files that must each be rejected with one sentence."""
