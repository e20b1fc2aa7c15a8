"""Why a navigation trial ended as it did: the cause ``report.json`` counts."""

from __future__ import annotations

import pytest

from viewatlas.runs.navigate import CAUSES, cause_of


@pytest.mark.parametrize(
    ("success", "route", "arrived", "steps", "lost", "cause"),
    [
        (True, 40, True, 50, 0, "reached"),
        (False, None, False, 0, 0, "no-route"),
        (False, 40, True, 30, 20, "arrived-elsewhere"),
        (False, 40, False, 120, 61, "lost"),
        (False, 40, False, 120, 60, "drifted"),
    ],
)
def test_a_trial_ends_with_one_cause(
    success: bool, route: int | None, arrived: bool, steps: int, lost: int, cause: str
) -> None:
    assert cause_of(success, route, arrived, steps, lost) == cause
    assert cause in CAUSES
