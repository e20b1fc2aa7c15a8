"""Broken heavy-change test: ``compare_many`` trusts a "bound" that is not one (the difference
of the code lengths) and calls pairs heavy that ``compare`` does not."""

from __future__ import annotations

from collections.abc import Sequence

from viewatlas.core.contracts import Code, HeavyChange
from viewatlas.core.hookspecs import hookimpl
from viewatlas.core.registry import Registry
from viewatlas_plugins.levenshtein import Levenshtein, LevenshteinOptions


class Broken(Levenshtein):
    """The default test with one defect."""

    def compare_many(self, a: Code, others: Sequence[Code]) -> list[HeavyChange]:
        """Skip every pair whose lengths differ by one symbol or more."""
        return [
            HeavyChange(True, float(abs(len(a) - len(b))), ())
            if len(a) != len(b)
            else self.compare(a, b)
            for b in others
        ]


@hookimpl
def viewatlas_register_heavy_change(registry: Registry) -> None:
    """Register the broken test."""
    registry.add("hasty", Broken, options=LevenshteinOptions, capabilities=("symmetric",))
