"""The end-to-end tests run whole jobs (learn, replay, navigate, the CLI): all marked slow, so
that ``pytest -m "not slow"`` runs the unit and kit tests alone in a fraction of the time."""

from __future__ import annotations

from pathlib import Path

import pytest

HERE = Path(__file__).resolve().parent


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """Mark every test collected from this folder ``slow``."""
    for item in items:
        if HERE in Path(str(item.path)).resolve().parents:
            item.add_marker(pytest.mark.slow)
