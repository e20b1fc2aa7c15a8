"""The plugin's own test suite runs viewatlas's conformance kit on it."""

from __future__ import annotations

from collections.abc import Callable

import viewatlas_sonar

from viewatlas.testing import parametrize_with_checks


@parametrize_with_checks([viewatlas_sonar])
def test_sonar_ring_conforms(plugin: object, check: Callable[[object], None]) -> None:
    check(plugin)
