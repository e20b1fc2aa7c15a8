"""Broken heavy-change test: it declares ``symmetric`` but charges a symbol that appears half
what it charges one that vanishes, and analyses the pair in the order given."""

from __future__ import annotations

from collections.abc import Sequence

from viewatlas.core.contracts import Code, HeavyChange
from viewatlas.core.hookspecs import hookimpl
from viewatlas.core.registry import Registry
from viewatlas_plugins.levenshtein import Levenshtein, LevenshteinOptions


class Broken(Levenshtein):
    """The default test with one defect."""

    def compare(self, a: Code, b: Code) -> HeavyChange:
        """Analyse ``(a, b)`` as given; insertions cost half."""
        _, edits = self.analyse(a, b)
        pa, pb = self.prepare(a), self.prepare(b)
        score = 0.0
        for op, i, j in edits:
            if op == "delete":
                score += pa.w[i]
            elif op == "insert":
                score += 0.5 * pb.w[j]
        return HeavyChange(score > self.threshold, score, tuple(edits))

    def compare_many(self, a: Code, others: Sequence[Code]) -> list[HeavyChange]:
        """One :meth:`compare` per code."""
        return [self.compare(a, b) for b in others]


@hookimpl
def viewatlas_register_heavy_change(registry: Registry) -> None:
    """Register the broken test."""
    registry.add("one-way", Broken, options=LevenshteinOptions, capabilities=("symmetric",))
