"""Broken heavy-change test: it keeps hysteresis inside the test (after a heavy change it
halves the threshold for the next comparison), so a result depends on the comparisons before
it. Hysteresis belongs to the learner, which knows the flow of views."""

from __future__ import annotations

from collections.abc import Sequence

from viewatlas.core.contracts import Code, ComponentContext, HeavyChange
from viewatlas.core.hookspecs import hookimpl
from viewatlas.core.registry import Registry
from viewatlas_plugins.levenshtein import Levenshtein, LevenshteinOptions


class Broken(Levenshtein):
    """The default test with one defect."""

    def __init__(self, options: LevenshteinOptions, context: ComponentContext) -> None:
        super().__init__(options, context)
        self._last_heavy = False

    def compare(self, a: Code, b: Code) -> HeavyChange:
        """Heavy above the threshold, or above half of it just after a heavy change."""
        result = super().compare(a, b)
        limit = 0.5 * self.threshold if self._last_heavy else self.threshold
        heavy = result.score > limit
        self._last_heavy = heavy
        return HeavyChange(heavy, result.score, result.prescription)

    def compare_many(self, a: Code, others: Sequence[Code]) -> list[HeavyChange]:
        """One :meth:`compare` per code."""
        return [self.compare(a, b) for b in others]


@hookimpl
def viewatlas_register_heavy_change(registry: Registry) -> None:
    """Register the broken test."""
    registry.add("sticky", Broken, options=LevenshteinOptions, capabilities=("symmetric",))
